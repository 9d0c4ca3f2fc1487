"""The review page's routes over :class:`~v2c_data.review.service.ReviewService`, each with
a name (its permission is in :mod:`.permissions`), and the request helpers they share: the
JSON body read under a size limit, the project's errors as JSON answers with the status
each error class carries (``http_status``: a stale edit 409, a refused edit 422, an unknown
clip 404, access denied 403; anything else 400), and the handler run in a thread as the
request's principal (:mod:`.principal`).

The app around them (host checks, authentication, the permission check) is :mod:`.app`.
"""

from __future__ import annotations

import json
import time
from contextlib import nullcontext
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import anyio
import anyio.to_thread
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from .. import annotate as an
from ..errors import ConfigError, V2CError
from ..hardware import usable_cores
from .previews import PREVIEW_DIR
from .principal import Principal, acting
from .adjudication import routes as adjudication_routes  # tracks stacked, adjudicate, submit
from .restructure import routes as restructure_routes  # create on a gap, split, merge, delete, locate, vocabulary
from .service import ReviewService

PRINCIPAL_KEY = "v2c.principal"  # where the app's front door leaves the request's principal in the ASGI scope

MAX_BODY = 256 * 1024  # a review request is a few fields; anything bigger is refused unread


def static_dir() -> Path:
    """The folder of the page's HTML, CSS and JavaScript (package data)."""
    return Path(str(resources.files("v2c_data.review") / "static"))


def json_response(data: Any, status: int = 200, timing: float | None = None) -> JSONResponse:
    headers = {"cache-control": "no-store"}
    if timing is not None:
        headers["server-timing"] = f"app;dur={timing * 1000:.1f}"
    return JSONResponse(data, status_code=status, headers=headers)


def error_response(e: Exception, conflicts: Callable[[], list[dict[str, Any]]] | None = None) -> JSONResponse:
    """The one mapping of the project's errors to answers: the status the error class carries
    (``http_status``), else 400; a stale edit also lists its conflicting fields."""
    status = int(getattr(e, "http_status", None) or 400)
    if isinstance(e, an.StaleEditError):
        rows = conflicts() if conflicts is not None else []
        if not rows and e.field:
            rows = [{"field": e.field, "base": None, "current": e.theirs, "yours": e.yours, "changed_by": e.changed_by}]
        return json_response(
            {
                "error": str(e),
                "stale": True,
                "base_version": e.base_version,
                "current_version": e.current_version,
                "conflicts": rows,
            },
            status,
        )
    return json_response({"error": str(e), **({"forbidden": True} if status == 403 else {})}, status)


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


class PreviewGate:
    """Previews (a clip's, a gap's) are made in threads of their own bounded pool, never in the
    pool the other API calls use, and each person has at most ``per_user`` of them in the
    making at once: more wait their turn (a page asks for one at a time; a script asking for
    many cannot take the whole pool from the others)."""

    def __init__(self, workers: int, per_user: int = 2):
        self.limiter = anyio.CapacityLimiter(workers)
        self.per_user = per_user
        self._shares: dict[str, anyio.Semaphore] = {}  # used from the event loop only

    def share(self, who: str) -> anyio.Semaphore:
        """``who``'s share of the pool (made on first use)."""
        if who not in self._shares:
            self._shares[who] = anyio.Semaphore(self.per_user)
        return self._shares[who]


def endpoint(
    fn: Callable[..., Any], svc: ReviewService | None = None, gate: PreviewGate | None = None
) -> Callable[[Request], Any]:
    """Wrap a handler ``fn(request, body)``: JSON in and out, the project's errors as JSON with
    their status (:func:`error_response`), its time, and run as the request's principal.
    ``svc`` (writes): a stale edit's answer lists the conflicting fields. ``gate``
    (previews): the handler runs in the gate's pool, within the person's share."""

    async def run(request: Request) -> Response:
        body: dict[str, Any] = {}
        if request.method == "POST":
            raw = await read_body(request, MAX_BODY)
            if raw is None:
                return json_response({"error": f"request body too large (the limit is {MAX_BODY} bytes)"}, 413)
            try:
                body = json.loads(raw or b"{}")
            except (ValueError, RecursionError):  # RecursionError: JSON nested too deep to parse
                return json_response({"error": "request body is not JSON (or nested too deep)"}, 400)
            if not isinstance(body, dict):
                return json_response({"error": "request body must be a JSON object"}, 400)
        t0 = time.perf_counter()
        principal = request.scope.get(PRINCIPAL_KEY)
        who = principal.actor if isinstance(principal, Principal) else ""
        # no principal: an app built without authentication (some tests): the service's own actor
        with acting(principal) if isinstance(principal, Principal) else nullcontext():
            try:
                if gate is not None:
                    async with gate.share(who):
                        out = await anyio.to_thread.run_sync(fn, request, body, limiter=gate.limiter)
                else:
                    out = await run_in_threadpool(fn, request, body)
            except V2CError as e:
                conflicts = _conflicts(svc, request, body) if svc is not None else None
                return await run_in_threadpool(error_response, e, conflicts)
            except (TypeError, ValueError, KeyError) as e:  # a malformed field from the page
                return json_response({"error": f"bad request: {e}"}, 400)
        return out if isinstance(out, Response) else json_response(out, timing=time.perf_counter() - t0)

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


def page_routes(svc: ReviewService) -> list[Any]:
    """The review page's routes over ``svc``, named as in :data:`.permissions.ROUTES`."""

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
            return json_response({"error": "no such preview"}, 404)
        return FileResponse(p, media_type="video/webm", headers={"cache-control": "private, max-age=3600"})

    previews = PreviewGate(preview_workers())  # previews wait for each other, never the API
    R = Route
    return [
        R("/", endpoint(index), name="page"),
        R("/api/session", endpoint(session), name="session"),
        R("/api/queue", endpoint(queue), name="queue"),
        R("/api/clip/{clip_id}", endpoint(clip), name="clip"),
        R("/api/preview/{clip_id}", endpoint(preview, gate=previews), name="clip.preview"),
        R("/api/clip/{clip_id}/history", endpoint(history), name="clip.history"),
        R("/api/clip/{clip_id}/edit", endpoint(edit, svc), methods=["POST"], name="clip.edit"),
        R("/api/clip/{clip_id}/review", endpoint(review, svc), methods=["POST"], name="clip.review"),
        R("/api/clip/{clip_id}/comment", endpoint(comment, svc), methods=["POST"], name="clip.comment"),
        R("/api/clip/{clip_id}/undo", endpoint(undo, svc), methods=["POST"], name="clip.undo"),
        R("/api/implied-action", endpoint(implied), methods=["POST"], name="implied-action"),
        R("/api/prefetch", endpoint(prefetch), methods=["POST"], name="prefetch"),
        R("/media/{path:path}", endpoint(media), name="media"),
        *restructure_routes(svc, endpoint, _base, _int_or_none, _str_or_none, previews=previews),
        *adjudication_routes(svc, endpoint, _base),
        Mount("/static", app=StaticFiles(directory=static_dir()), name="static"),
    ]


__all__ = ["page_routes", "endpoint", "error_response", "json_response", "read_body", "static_dir", "MAX_BODY"]
