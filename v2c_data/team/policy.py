"""Which permission each request of the review page needs, and the check itself.

Reads (GET, HEAD) need ``view``, but for the few in ``READ_ROUTES`` (the team's progress). Every write route is listed with its permission and
what it acts on: one clip (``(?P<clip>...)`` in the pattern) or one video
(``(?P<video>...)``, e.g. creating a clip there). An annotator's scoped write needs that
clip, or its video, assigned to them. A write route missing from the list is refused to
everyone but admins (a route added to the page later stays closed until it is given a
permission here: one line).

>>> rule_for("POST", "/api/clip/v_1/review")
('review', 'v_1')
>>> rule_for("POST", "/api/clip/v_1/edit"), rule_for("GET", "/api/clip/v_1")
(('edit', 'v_1'), ('view', None))
>>> rule_for("POST", "/api/something-new")
('admin-only', None)
>>> scope_of("POST", "/api/clip/P03_cam01_P03_tea_4/undo")
('undo', 'P03_cam01_P03_tea_4', None)
>>> scope_of("POST", "/api/video/P03_cam01_P03_tea/create"), rule_for("POST", "/api/clip/v_1/merge-next")
(('create', None, 'P03_cam01_P03_tea'), ('merge', 'v_1'))
"""

from __future__ import annotations

import re
from typing import Callable
from urllib.parse import unquote

from .assignments import is_assigned
from .db import TeamDB
from .roles import allowed, needs_assignment, refusal
from .sessions import Session

SAFE = ("GET", "HEAD")
#: (path pattern, permission); ``(?P<clip>...)`` marks the clip the request acts on.
WRITE_ROUTES: list[tuple[re.Pattern, str]] = [
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/edit"), "edit"),
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/undo"), "undo"),
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/review"), "review"),
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/comment"), "comment"),
    (re.compile(r"/api/video/(?P<video>[^/]+)/create"), "create"),  # a new clip on a gap of the video
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/split"), "split"),
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/merge-next"), "merge"),
    (re.compile(r"/api/clip/(?P<clip>[^/]+)/delete"), "delete"),
    (re.compile(r"/api/implied-action"), "view"),
    (re.compile(r"/api/prefetch"), "view"),
]


#: Reads that only some roles may make (the team's progress: admins).
READ_ROUTES: list[tuple[re.Pattern, str]] = [(re.compile(r"/api/team/.*"), "assign")]


def scope_of(method: str, path: str) -> tuple[str, str | None, str | None]:
    """``(permission, clip id, video id)`` a request needs and acts on (ids None when unscoped)."""
    if method in SAFE:
        return next((perm for pat, perm in READ_ROUTES if pat.fullmatch(path)), "view"), None, None
    for pat, perm in WRITE_ROUTES:
        m = pat.fullmatch(path)
        if m:
            g = {k: unquote(v) for k, v in m.groupdict().items() if v}
            return perm, g.get("clip"), g.get("video")
    return "admin-only", None, None


def rule_for(method: str, path: str) -> tuple[str, str | None]:
    """``(permission, clip id or None)`` a request needs; ``admin-only`` for an unlisted write."""
    perm, clip, _ = scope_of(method, path)
    return perm, clip


def check_request(
    db: TeamDB,
    session: Session,
    method: str,
    path: str,
    video_of: Callable[[str], str | None],
    next_of: Callable[[str], str | None] = lambda clip: None,
) -> str | None:
    """None when the session's user may make this request, else the reason for a 403.

    ``video_of`` maps a clip id to its video id (None for an unknown clip); ``next_of`` to
    the next clip of its video (None for the last), which a merge changes too, so an
    annotator's merge needs both clips assigned.
    """
    perm, clip, video = scope_of(method, path)
    role = session.user.role
    if perm == "admin-only":
        return None if role == "admin" else f"{role}s may not do this: the team server opens this action to admins only"
    if not allowed(role, perm):
        return refusal(role, perm)
    if (clip is not None or video is not None) and needs_assignment(role, perm):
        vid = video if video is not None else video_of(clip or "")
        if not is_assigned(db, session.user.id, clip_id=clip, video_id=vid):
            what = f"clip {clip}" if clip is not None else f"video {video}"
            return f"{what} is not assigned to {session.user.name}; ask an admin to assign it"
        nxt = next_of(clip) if perm == "merge" and clip is not None else None
        if nxt is not None and not is_assigned(db, session.user.id, clip_id=nxt, video_id=video_of(nxt)):
            return (
                f"clip {nxt}, which a merge of {clip} with the next clip changes too, is not assigned to "
                f"{session.user.name}; ask an admin to assign it"
            )
    return None


__all__ = ["rule_for", "scope_of", "check_request", "WRITE_ROUTES"]
