"""The team's check of one request: the route's permission (from the one table,
:mod:`v2c_data.review.permissions`) against the user's role and, for an annotator's scoped
write, the assignment.

A route missing from the table is refused to everyone (a route added to the page later stays
closed until it is given a permission there: one line; a test checks every route has one).

>>> from v2c_data.review.permissions import ROUTES
>>> ROUTES["clip.review"].permission, ROUTES["clip.merge-next"]
('review', Route(permission='merge', scope='clip'))
"""

from __future__ import annotations

from typing import Callable, Mapping

from ..review.permissions import PUBLIC, ROUTES, route_target
from .assignments import is_assigned
from .db import TeamDB
from .roles import allowed, needs_assignment, refusal
from .sessions import Session
from .tracks import user_tracks

SAFE = ("GET", "HEAD")


def check_request(
    db: TeamDB,
    session: Session,
    route: str,
    params: Mapping[str, str],
    video_of: Callable[[str], str | None],
    next_of: Callable[[str], str | None] = lambda clip: None,
    track_of: Callable[[str], str | None] = lambda clip: None,
    assigned: Callable[[int, str | None, str | None], bool] | None = None,
) -> str | None:
    """None when the session's user may use the route named ``route`` (with path parameters
    ``params``), else the reason for a 403.

    ``video_of`` maps a clip id to its video id (None for an unknown clip); ``next_of`` to
    the next clip of its video (None for the last), which a merge changes too, so an
    annotator's merge needs both clips assigned; ``track_of`` to the clip's track (None: the
    video's own clips): an annotator changes only their own track of a video given to several.
    ``assigned(user_id, clip_id, video_id)`` answers the assignment (default: the team database,
    :func:`~v2c_data.team.assignments.is_assigned`; one page view asks it the same many times).
    """
    rule = ROUTES.get(route)
    if rule is None:
        return f"route {route!r} has no entry in the permission table: closed to everyone"
    perm = rule.permission
    if perm == PUBLIC:
        return None
    if assigned is None:
        assigned = lambda uid, clip, vid: is_assigned(db, uid, clip_id=clip, video_id=vid)  # noqa: E731
    role = session.user.role
    if not allowed(role, perm):
        return refusal(role, perm)
    clip, video = route_target(route, params)
    blind = _blind(db, session, clip, video_of, track_of, write=perm not in ("view", "adjudicate"))
    if blind is not None:
        return blind
    if (clip is not None or video is not None) and needs_assignment(role, perm):
        vid = video if video is not None else video_of(clip or "")
        if not assigned(session.user.id, clip, vid):
            what = f"clip {clip}" if clip is not None else f"video {video}"
            return f"{what} is not assigned to {session.user.name}; ask an admin to assign it"
        nxt = next_of(clip) if perm == "merge" and clip is not None else None
        if nxt is not None and not assigned(session.user.id, nxt, video_of(nxt)):
            return (
                f"clip {nxt}, which a merge of {clip} with the next clip changes too, is not assigned to "
                f"{session.user.name}; ask an admin to assign it"
            )
    return None


def _blind(
    db: TeamDB,
    session: Session,
    clip: str | None,
    video_of: Callable[[str], str | None],
    track_of: Callable[[str], str | None],
    *,
    write: bool,
) -> str | None:
    """Several people annotating one video work blind to each other: on a video they hold a
    track of, a person reads and changes only their own track (not another's, not the video's
    own clips), by any route; and nobody but an admin changes a clip of someone's track."""
    if clip is None:
        return None
    track, me = track_of(clip), session.user.name
    vid = video_of(clip)
    if vid is not None and track != me and vid in user_tracks(db, session.user.id):
        return f"clip {clip} is not in your track of video {vid}: the others' work stays hidden until adjudication"
    if write and track is not None and track != me and session.user.role != "admin":
        return f"clip {clip} is in {track}'s track of video {vid}: it changes only by {track}, or by adjudication"
    return None


__all__ = ["check_request", "SAFE"]
