"""``v2c-data serve-media``: serve an export's media where another tool's page can play and seek it.

Label Studio plays a task's video with ``<video crossorigin="anonymous">``: the browser then
loads it only with an ``Access-Control-Allow-Origin`` header naming Label Studio's origin, and
seeks only when the server answers HTTP Range requests (``206 Partial Content``).
``python -m http.server`` sends neither (the player stays on a spinner; with CORS but no
Range it plays but cannot seek). This is Starlette's static files (their responses answer
Range) behind its CORS middleware, for the origins named, on loopback by default.

>>> from starlette.testclient import TestClient
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp()); _ = (d / "a.webm").write_bytes(bytes(range(100)))
>>> c = TestClient(media_app(d, ["http://localhost:8080"], hosts={"testserver"}))
>>> r = c.get("/a.webm", headers={"range": "bytes=10-19", "origin": "http://localhost:8080"})
>>> r.status_code, r.content == bytes(range(10, 20)), r.headers["access-control-allow-origin"]
(206, True, 'http://localhost:8080')
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.cors import CORSMiddleware
from starlette.routing import Mount
from starlette.staticfiles import StaticFiles

from ..errors import ConfigError
from .security import HostGuard

#: Label Studio's own address when started with ``label-studio start`` (its default port)
DEFAULT_ORIGINS = ("http://localhost:8080", "http://127.0.0.1:8080")


def check_origin(origin: str) -> str:
    """``origin`` as a browser sends it (``scheme://host[:port]``, no path), or ConfigError.

    >>> check_origin("http://localhost:8080/")
    'http://localhost:8080'
    """
    o = origin.strip().rstrip("/")
    if o == "*":
        return o
    scheme, sep, rest = o.partition("://")
    if scheme not in ("http", "https") or not sep or not rest or "/" in rest:
        raise ConfigError(f"origin {origin!r} is not scheme://host[:port] (e.g. http://localhost:8080)")
    return o


def media_app(root: str | os.PathLike, origins: Sequence[str], *, hosts: Iterable[str]) -> Starlette:
    """The app: files under ``root`` (GET/HEAD, Range answered), CORS for ``origins``, Host checked
    against ``hosts`` (the Host header values, port included: a DNS-rebinding page cannot
    read the files through another name)."""
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"{root}: no such folder (give the --out folder of an export)")
    return Starlette(
        routes=[Mount("/", StaticFiles(directory=root), name="media")],
        middleware=[
            Middleware(HostGuard, hosts=set(hosts)),
            Middleware(
                CORSMiddleware,
                allow_origins=[check_origin(o) for o in origins],
                allow_methods=["GET", "HEAD"],
                allow_headers=["range"],
                expose_headers=["content-range", "accept-ranges", "content-length"],
            ),
        ],
    )


def serve_media(
    root: str | os.PathLike,
    *,
    host: str = "127.0.0.1",
    port: int = 8081,
    origins: Sequence[str] = DEFAULT_ORIGINS,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve ``root`` until interrupted; ``on_ready`` gets the URL prefix (for ``--media-url``)."""
    import uvicorn

    from .server import bind, listen_address

    where = listen_address(host)  # a wildcard (every interface) is refused, as for review
    sock = bind(where.address, port)
    real_port = sock.getsockname()[1]
    app = media_app(root, origins, hosts=where.host_headers(real_port))  # the review page's Host rule, IPv6 too
    server = uvicorn.Server(
        uvicorn.Config(
            app,
            log_level=os.environ.get("V2C_REVIEW_LOG", "warning"),
            access_log=False,
            server_header=False,
            lifespan="off",
        )
    )
    (on_ready or (lambda u: print(u, flush=True)))(f"http://{where.shown}:{real_port}")
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()


__all__ = ["media_app", "serve_media", "check_origin", "DEFAULT_ORIGINS"]
