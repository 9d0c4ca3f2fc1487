"""The review server: Starlette routes over :class:`~v2c_data.review.service.ReviewService`.

Static page files come from package data (``v2c_data/review/static/``), previews from
``DS/previews/``; everything sits behind :class:`~v2c_data.review.security.GuardMiddleware`
(token, Host/Origin checks, same-origin writes, CSP). :func:`serve` binds 127.0.0.1
unless told otherwise and prints the one URL that carries the token.

>>> from v2c_data.examples import example_dataset
>>> from starlette.testclient import TestClient
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n")
>>> app = create_app(ReviewService(root, actor="rev"), token="s3cret", hosts={"testserver"})
>>> c = TestClient(app, base_url="http://testserver")
>>> c.get("/api/session").status_code
403
>>> c.get("/?token=s3cret", follow_redirects=False).headers["set-cookie"].split(";")[0]
'v2c_review=s3cret'
>>> c.get("/api/queue", params={"spec": "all"}).json()["ids"]
['v_1']
"""

from __future__ import annotations

import errno
import ipaddress
import json
import os
import socket
import sys
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import anyio
import anyio.to_thread
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from .. import annotate as an
from ..errors import ConfigError, DatasetError, V2CError
from ..hardware import usable_cores
from .previews import PREVIEW_DIR
from .restructure import routes as restructure_routes  # create on a gap, split, merge, delete, locate, vocabulary
from .security import COOKIE, Guard, GuardMiddleware, allowed_hosts, new_token
from .service import ReviewService

MAX_BODY = 256 * 1024  # a review request is a few fields; anything bigger is refused unread


def static_dir() -> Path:
    """The folder of the page's HTML, CSS and JavaScript (package data)."""
    return Path(str(resources.files("v2c_data.review") / "static"))


def _json(data: Any, status: int = 200, timing: float | None = None) -> JSONResponse:
    headers = {"cache-control": "no-store"}
    if timing is not None:
        headers["server-timing"] = f"app;dur={timing * 1000:.1f}"
    return JSONResponse(data, status_code=status, headers=headers)


def _error(e: Exception, conflicts: Callable[[], list[dict[str, Any]]] | None = None) -> JSONResponse:
    if isinstance(e, an.StaleEditError):
        rows = conflicts() if conflicts is not None else []
        if not rows and e.field:
            rows = [{"field": e.field, "base": None, "current": e.theirs, "yours": e.yours, "changed_by": e.changed_by}]
        return _json(
            {
                "error": str(e),
                "stale": True,
                "base_version": e.base_version,
                "current_version": e.current_version,
                "conflicts": rows,
            },
            409,
        )
    if isinstance(e, an.EditRefused):
        return _json({"error": str(e)}, 422)
    if getattr(e, "http_status", None):  # e.g. the team server's AccessDenied: 403
        return _json({"error": str(e), "forbidden": e.http_status == 403}, e.http_status)
    if isinstance(e, DatasetError) and "no clip" in str(e):
        return _json({"error": str(e)}, 404)
    return _json({"error": str(e)}, 400)


async def read_body(request: Request, limit: int) -> bytes | None:
    """The request body, or None when it is larger than ``limit`` bytes: refused by its
    ``Content-Length`` unread, and a chunked (or lying) body is not read past the limit."""
    declared = request.headers.get("content-length")
    if declared is not None:
        try:
            if int(declared) > limit:
                return None
        except ValueError:
            return None
    parts, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            return None
        parts.append(chunk)
    return b"".join(parts)


def preview_workers() -> int:
    """How many previews are made at once: half the usable cores (at least 1, at most 4), so
    that API calls, which run in their own threads, always find a core and a thread."""
    return max(1, min(4, usable_cores() // 2))


def _endpoint(
    fn: Callable[..., Any], svc: ReviewService | None = None, limiter: Any = None
) -> Callable[[Request], Any]:
    """Wrap a handler: JSON out, the project's errors as JSON with a status, and its time.
    ``limiter`` (an ``anyio.CapacityLimiter``): the handler runs in threads of its own
    bounded pool (previews), not in the pool the other API calls use."""

    async def run(request: Request) -> Response:
        body: dict[str, Any] = {}
        if request.method == "POST":
            raw = await read_body(request, MAX_BODY)
            if raw is None:
                return _json({"error": f"request body too large (the limit is {MAX_BODY} bytes)"}, 413)
            try:
                body = json.loads(raw or b"{}")
            except (ValueError, RecursionError):  # RecursionError: JSON nested too deep to parse
                return _json({"error": "request body is not JSON (or nested too deep)"}, 400)
            if not isinstance(body, dict):
                return _json({"error": "request body must be a JSON object"}, 400)
        t0 = time.perf_counter()
        try:
            if limiter is not None:
                out = await anyio.to_thread.run_sync(fn, request, body, limiter=limiter)
            else:
                out = await run_in_threadpool(fn, request, body)
        except V2CError as e:
            return await run_in_threadpool(_error, e, _conflicts(svc, request, body) if svc is not None else None)
        except (TypeError, ValueError, KeyError) as e:  # a malformed field from the page
            return _json({"error": f"bad request: {e}"}, 400)
        return out if isinstance(out, Response) else _json(out, timing=time.perf_counter() - t0)

    return run


_WANTED = {
    "start": "start_frame",
    "end": "end_frame",
    "command": "command",
    "action": "action",
    "status": "status",
    "comment": "comment",
}


def _conflicts(svc: ReviewService, request: Request, body: dict[str, Any]) -> Callable[[], list[dict[str, Any]]]:
    def rows() -> list[dict[str, Any]]:
        wanted = {col: body[k] for k, col in _WANTED.items() if body.get(k) is not None}
        try:
            return svc.stale_details(request.path_params["clip_id"], int(body["base_version"]), wanted)
        except (V2CError, KeyError, TypeError, ValueError):
            return []

    return rows


def _int_or_none(v: Any, name: str) -> int | None:
    if v is None or v == "":
        return None
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise ConfigError(f"{name} must be a whole number")
    try:
        return int(v)
    except ValueError:
        raise ConfigError(f"{name} must be a whole number, not {v!r}") from None


def _str_or_none(v: Any, name: str) -> str | None:
    if v is None:
        return None
    if not isinstance(v, str):
        raise ConfigError(f"{name} must be text")
    return v


def _base(body: dict[str, Any]) -> int:
    b = _int_or_none(body.get("base_version"), "base_version")
    if b is None:
        raise ConfigError("base_version is required (the version the page read the clip at)")
    return b


def _routes(svc: ReviewService) -> list[Any]:
    def index(request: Request, body: dict) -> Response:
        return FileResponse(static_dir() / "index.html", headers={"cache-control": "no-store"})

    def session(request: Request, body: dict) -> Any:
        return svc.session()

    def queue(request: Request, body: dict) -> Any:
        return svc.queue(request.query_params.get("spec"))

    def clip(request: Request, body: dict) -> Any:
        return svc.clip_view(request.path_params["clip_id"])

    def preview(request: Request, body: dict) -> Any:
        p = svc.preview(request.path_params["clip_id"])
        rel = p.path.relative_to(svc.ds.root / PREVIEW_DIR).as_posix()
        return p.to_json(f"/media/{rel}?s={p.meta.get('source_mtime_ns', 0)}")

    def history(request: Request, body: dict) -> Any:
        return svc.history(request.path_params["clip_id"])

    def implied(request: Request, body: dict) -> Any:
        return svc.implied_action(_str_or_none(body.get("command"), "command") or "")

    def edit(request: Request, body: dict) -> Any:
        return svc.edit(
            request.path_params["clip_id"],
            base_version=_base(body),
            reason=_str_or_none(body.get("reason"), "reason"),
            start=_int_or_none(body.get("start"), "start"),
            end=_int_or_none(body.get("end"), "end"),
            command=_str_or_none(body.get("command"), "command"),
            action=_str_or_none(body.get("action"), "action"),
        )

    def review(request: Request, body: dict) -> Any:
        return svc.review(
            request.path_params["clip_id"],
            status=_str_or_none(body.get("status"), "status") or "",
            base_version=_base(body),
            comment=_str_or_none(body.get("comment"), "comment"),
        )

    def comment(request: Request, body: dict) -> Any:
        return svc.comment(
            request.path_params["clip_id"],
            comment=_str_or_none(body.get("comment"), "comment") or "",
            base_version=_base(body),
        )

    def undo(request: Request, body: dict) -> Any:
        return svc.undo_last(
            request.path_params["clip_id"], base_version=_base(body), reason=_str_or_none(body.get("reason"), "reason")
        )

    def prefetch(request: Request, body: dict) -> Any:
        ids = body.get("clip_ids") or []
        if not isinstance(ids, list) or not all(isinstance(x, str) for x in ids):
            raise ConfigError("clip_ids must be a list of clip ids")
        return {"queued": svc.prefetch(ids)}

    def media(request: Request, body: dict) -> Response:
        root = (svc.ds.root / PREVIEW_DIR).resolve()
        p = (root / request.path_params["path"]).resolve()
        if root not in p.parents or p.suffix != ".webm" or not p.is_file():
            return _json({"error": "no such preview"}, 404)
        return FileResponse(p, media_type="video/webm", headers={"cache-control": "private, max-age=3600"})

    previews = anyio.CapacityLimiter(preview_workers())  # previews wait for each other, never the API
    R = Route
    return [
        R("/", _endpoint(index)),
        R("/api/session", _endpoint(session)),
        R("/api/queue", _endpoint(queue)),
        R("/api/clip/{clip_id}", _endpoint(clip)),
        R("/api/preview/{clip_id}", _endpoint(preview, limiter=previews)),
        R("/api/clip/{clip_id}/history", _endpoint(history)),
        R("/api/clip/{clip_id}/edit", _endpoint(edit, svc), methods=["POST"]),
        R("/api/clip/{clip_id}/review", _endpoint(review, svc), methods=["POST"]),
        R("/api/clip/{clip_id}/comment", _endpoint(comment, svc), methods=["POST"]),
        R("/api/clip/{clip_id}/undo", _endpoint(undo, svc), methods=["POST"]),
        R("/api/implied-action", _endpoint(implied), methods=["POST"]),
        R("/api/prefetch", _endpoint(prefetch), methods=["POST"]),
        R("/media/{path:path}", _endpoint(media)),
        *restructure_routes(svc, _endpoint, _base, _int_or_none, _str_or_none),
        Mount("/static", app=StaticFiles(directory=static_dir()), name="static"),
    ]


def create_app(
    svc: ReviewService,
    *,
    token: str = "",
    hosts: set[str] | None = None,
    cookie: str = COOKIE,
    guard: Callable[[Any], Any] | None = None,
) -> Any:
    """The ASGI app: the routes behind the guard (token ``token``, Host one of ``hosts``).

    ``guard`` replaces the one-person token guard: it gets the bare routes app and returns
    the app to serve (the team server puts its login, sessions and roles there).
    """
    app = Starlette(routes=_routes(svc))
    if guard is not None:
        return guard(app)
    return GuardMiddleware(app, Guard(token=token, hosts=hosts or set(), cookie=cookie))


@dataclass(frozen=True)
class ListenAddress:
    """Where the server listens: the ``host`` as given, the numeric ``address`` it resolved
    to, and whether that is a loopback address (only this machine can connect)."""

    host: str
    address: str
    loopback: bool
    wildcard: bool = False  # every interface (only with ``allow_wildcard``)


def listen_address(host: str, *, allow_wildcard: bool = False) -> ListenAddress:
    """Resolve ``host`` first, then decide: loopback is fine, a wildcard (every interface,
    however it is spelled: ``0``, ``0.0.0.0``, ``::0``, ``[::]``, ``0x0`` …) is refused unless
    ``allow_wildcard`` (then ``wildcard`` is set), and any other address is allowed (the caller
    warns that other machines can reach it). The one host rule of ``review``, ``serve`` and
    ``serve-media``.

    >>> listen_address("127.1")
    ListenAddress(host='127.1', address='127.0.0.1', loopback=True, wildcard=False)
    >>> listen_address("0x0", allow_wildcard=True).wildcard
    True
    >>> listen_address("::0")
    Traceback (most recent call last):
    ...
    v2c_data.errors.ConfigError: host '::0' is a wildcard address (::, every interface): ...
    """
    name = host.strip()
    name = name[1:-1] if name.startswith("[") and name.endswith("]") else name
    if not name:
        if allow_wildcard:
            return ListenAddress(host, "0.0.0.0", False, True)
        raise ConfigError(
            f"host {host!r} is a wildcard address (every interface): give the one address to listen "
            "on (127.0.0.1, or this machine's LAN address)"
        )
    try:
        infos = socket.getaddrinfo(name, None, 0, socket.SOCK_STREAM)
    except (OSError, UnicodeError) as e:
        raise ConfigError(f"host {host!r} is not an address this machine can listen on ({e})") from None
    addrs = []
    for info in infos:
        ip = ipaddress.ip_address(str(info[4][0]).split("%")[0])
        mapped = getattr(ip, "ipv4_mapped", None)
        addrs.append((str(info[4][0]), mapped or ip))
    for raw, ip in addrs:
        if ip.is_unspecified:
            if allow_wildcard:
                return ListenAddress(host, raw, False, True)
            raise ConfigError(
                f"host {host!r} is a wildcard address ({raw}, every interface): the page checks the one "
                "name it is reached by, so give that address (127.0.0.1, or this machine's LAN "
                "address)"
            )
    return ListenAddress(host, addrs[0][0], all(ip.is_loopback for _, ip in addrs))


def bind(host: str = "127.0.0.1", port: int = 0) -> socket.socket:
    """A listening TCP socket on ``host:port`` (port 0: any free one); ConfigError when taken."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    s = socket.socket(family, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # accepted sockets inherit it: no 40 ms Nagle stalls
    try:
        s.bind((host, port))
    except OSError as e:
        s.close()
        hint = "; choose another port" if e.errno == errno.EADDRINUSE else ""
        raise ConfigError(f"cannot listen on {host}:{port} ({e.strerror or e}){hint}") from None
    s.listen(64)
    s.set_inheritable(True)
    return s


def serve(
    svc: ReviewService,
    *,
    host: str = "127.0.0.1",
    port: int = 0,
    token: str | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Run the server until interrupted; ``on_ready`` gets the URL (with the token) once it listens."""
    where = listen_address(host)  # a wildcard is refused here (the Host check needs the page's one name)
    sock = bind(where.address, port)
    real_port = sock.getsockname()[1]
    token = token or new_token()
    hosts = allowed_hosts(where.address, real_port) | allowed_hosts(where.host.strip("[]"), real_port)
    app = create_app(svc, token=token, hosts=hosts, cookie=f"{COOKIE}_{real_port}")
    shown = f"[{where.address}]" if ":" in where.address else where.address
    url = f"http://{shown}:{real_port}/?token={token}"
    run_server(app, sock, svc, url, on_ready)


def run_server(
    app: Any,
    sock: socket.socket,
    svc: Any,
    url: str,
    on_ready: Callable[[str], None] | None = None,
    **uvicorn_options: Any,
) -> None:
    """Serve ``app`` on the bound ``sock`` until stopped (the review page's and the team
    server's one uvicorn set-up): ``svc`` is warmed up first and closed at the end, ``url``
    goes to ``on_ready`` (default: printed). ``uvicorn_options``: TLS, proxy headers ..."""
    import uvicorn

    svc.warm_up()
    config = uvicorn.Config(
        app,
        log_level=os.environ.get("V2C_REVIEW_LOG", "warning"),
        access_log=False,
        server_header=False,
        date_header=False,
        lifespan="off",
        **uvicorn_options,
    )
    server = uvicorn.Server(config)
    (on_ready or (lambda u: print(u, flush=True)))(url)
    try:
        server.run(sockets=[sock])
    finally:
        svc.close()
        sock.close()
        sys.stdout.flush()


__all__ = ["create_app", "serve", "run_server", "bind", "static_dir", "listen_address", "ListenAddress"]
