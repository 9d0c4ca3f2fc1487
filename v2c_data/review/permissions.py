"""The one permission table: every route of the web app by name, the permission it needs and
what it acts on.

``scope`` says which path parameter names the thing a scoped permission applies to: ``clip``
(``{clip_id}``), ``video`` (``{video_id}``), or None (the dataset). ``public`` routes need no
login (the page's static files, the login form). The app (:mod:`.app`) refuses a route that
is missing here, for everyone; the team's check (:func:`v2c_data.team.policy.check_request`),
``/api/session``'s refusals, each clip view's ``refused`` and the page's keys all read this
table, so a route's permission is written once.

>>> ROUTES["clip.edit"]
Route(permission='edit', scope='clip')
>>> ROUTES["video.create"].scope, ROUTES["team.progress"].permission
('video', 'assign')
>>> sorted({r.permission for r in ROUTES.values()})[:4]
['adjudicate', 'assign', 'comment', 'create']
>>> route_target("clip.split", {"clip_id": "v_3"}), route_target("video.create", {"video_id": "v"})
(('v_3', None), (None, 'v'))
"""

from __future__ import annotations

from typing import Mapping, NamedTuple


class Route(NamedTuple):
    """A route's permission and the kind of thing it acts on (``clip``, ``video`` or None)."""

    permission: str
    scope: str | None = None


PUBLIC = "public"

#: route name -> (permission, scope). Writes first, then reads.
ROUTES: dict[str, Route] = {
    "clip.edit": Route("edit", "clip"),
    "clip.undo": Route("undo", "clip"),
    "clip.review": Route("review", "clip"),
    "clip.comment": Route("comment", "clip"),
    "clip.split": Route("split", "clip"),
    "clip.merge-next": Route("merge", "clip"),
    "clip.delete": Route("delete", "clip"),
    "video.create": Route("create", "video"),  # a new clip on a gap of the video
    "video.submit": Route("submit", "video"),  # an annotator's track of the video is done
    "video.adjudicate": Route("adjudicate", "video"),  # the tracks' result becomes the video's clips
    "implied-action": Route("view"),
    "prefetch": Route("view"),
    "logout": Route("view"),
    "page": Route("view"),
    "session": Route("view"),
    "queue": Route("view"),
    "clip": Route("view", "clip"),
    "clip.preview": Route("view", "clip"),
    "clip.history": Route("view", "clip"),
    "clip.model": Route("view", "clip"),
    "video.locate": Route("view", "video"),
    "video.gap-preview": Route("view", "video"),
    "video.tracks": Route("adjudicate", "video"),  # every track of the video, stacked (reviewers)
    "vocabulary": Route("view"),
    "media": Route("view"),
    "events": Route("view"),
    "team.progress": Route("assign"),  # per-person progress: admins
    "login": Route(PUBLIC),
    "static": Route(PUBLIC),
}

#: The page's writes whose refusals a clip view (``refused``) and the page's keys report,
#: as route names; the page maps its keys to these names and reads their permissions.
PAGE_WRITES = (
    "clip.edit",
    "clip.review",
    "clip.comment",
    "clip.split",
    "clip.merge-next",
    "clip.delete",
    "clip.undo",
    "video.create",
)


def route_target(name: str, params: Mapping[str, str]) -> tuple[str | None, str | None]:
    """``(clip id, video id)`` the route ``name`` acts on, from its path parameters."""
    scope = ROUTES[name].scope
    return (params.get("clip_id") if scope == "clip" else None, params.get("video_id") if scope == "video" else None)


def table() -> dict[str, dict[str, str | None]]:
    """The table as JSON for the page (``/api/session``'s ``routes``)."""
    return {name: {"permission": r.permission, "scope": r.scope} for name, r in ROUTES.items()}


__all__ = ["ROUTES", "Route", "PUBLIC", "PAGE_WRITES", "route_target", "table"]
