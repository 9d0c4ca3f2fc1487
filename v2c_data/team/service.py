"""The review service for a team: the actor is whoever is logged in, per request.

:class:`TeamService` is the review page's :class:`~v2c_data.review.service.ReviewService`
(one shared set of caches for every user) whose ``actor`` is the user of the request being
served (a context variable the team middleware sets), never a name from the request. On
top of the review service it answers ``/api/session`` with the user's role, permissions
and CSRF token, lets people undo only their own batches (admins anyone's), marks a clip
``fixed`` when a reviewer edits it, and knows the queues ``mine`` and ``annotated``.

>>> from v2c_data.examples import example_dataset
>>> from .db import TeamDB
>>> from .sessions import Session
>>> from .users import add_user
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n")
>>> db = TeamDB(root)
>>> rev = add_user(db, "rita", "reviewer", "pa55word!")
>>> svc = TeamService(root, db)
>>> with as_user(Session("h", rev, "tok", 0.0)):
...     v = svc.clip_view("v_1")["version"]
...     svc.edit("v_1", base_version=v, reason="late end", end=8)["view"]["review"]["status"]
'fixed'
>>> h = svc.history("v_1")["events"]
>>> sorted({(e["actor"], e["field"]) for e in h if e["batch_id"] == h[-1]["batch_id"]})[:3]
[('rita', 'end_frame'), ('rita', 'reviewer'), ('rita', 'status')]
"""

from __future__ import annotations

import functools
import os
from contextlib import contextmanager
from typing import Any, Iterator

from .. import annotate as an
from ..dataset import Dataset
from ..review.restructure import next_clip
from ..review.permissions import PAGE_WRITES, ROUTES
from ..review.principal import Principal, acting, current_principal
from ..review.state import State
from ..review.service import ReviewService
from .assignments import assigned_clips, is_assigned
from .db import TeamDB
from .errors import AccessDenied
from .policy import check_request
from .roles import ALL, PERMISSIONS, allowed, refusal
from .sessions import Session
from .tracks import holders, submit, tracked_videos, user_tracks
from .users import list_users
from .queue_assign import assign_queue  # noqa: F401 (kept importable from here)

#: Queues only a team server has (see :meth:`TeamService.queue`), and their menu labels.
TEAM_QUEUE_MENU = (("mine", "assigned to me"), ("annotated", "annotated, to review"))
TEAM_QUEUES = tuple(q for q, _ in TEAM_QUEUE_MENU)


@contextmanager
def as_user(session: Session) -> Iterator[Session]:
    """Serve what happens inside as ``session``'s user (the app's session authentication runs
    every request's handler so; a notebook or a test can too)."""
    with acting(Principal(session.user.name, session)):
        yield session


def current() -> Session:
    """The session of the request being served; :class:`AccessDenied` outside of one."""
    p = current_principal()
    if p is None or p.session is None:
        raise AccessDenied("not logged in")
    return p.session


class TeamService(ReviewService):
    """A :class:`ReviewService` shared by a team; see the module docs."""

    def __init__(
        self, dataset: Dataset | str | os.PathLike, db: TeamDB, *, default_queue: str = "unreviewed", **kw: Any
    ):
        parts = [p.strip() for p in default_queue.split(",") if p.strip()]
        ours = [p for p in parts if p in TEAM_QUEUES]
        super().__init__(
            dataset,
            actor="team-server",
            default_queue=",".join(p for p in parts if p not in TEAM_QUEUES) or "all",
            **kw,
        )
        if ours:
            self.default_queue = ",".join(ours + [p for p in self.default_queue.split(",") if p != "all"])
        self.db = db
        self._annotated: tuple[int, set[str]] | None = None

    @property
    def actor(self) -> str:
        """The logged-in user's name (what the audit log records as the actor); a team has no default."""
        return current().user.name

    def state(self) -> State:
        """The review state as the logged-in user works on it: on a video given to several people
        (``assign --overlap``) that they hold a track of, only their own track; else the data."""
        p = current_principal()
        base = self.full_state()
        if p is None or p.session is None:
            return self._views.get(base, overlap=self.overlap())
        u = p.session.user
        return self._views.get(base, u.name, frozenset(user_tracks(self.db, u.id)), self.overlap())

    def overlap(self) -> frozenset[str]:
        """The videos given to several people: the team database's (current while the server runs)."""
        return super().overlap() | frozenset(tracked_videos(self.db))

    def track_for(self, video_id: str) -> str | None:
        """The user's name on a video they hold a track of: what they create there is their track's.
        On a video given to others among several, refused (it is theirs to annotate, then adjudicated)."""
        s = current()
        if video_id in user_tracks(self.db, s.user.id):
            return s.user.name
        given = holders(self.db, video_id)
        if given:
            raise an.EditRefused(
                f"video {video_id} is given to {', '.join(given)} to annotate, each in their own track; "
                "it gets clips of its own by adjudication (T on the page)"
            )
        return super().track_for(video_id)

    def gap_skip(self) -> frozenset[str]:
        """The videos with tracks or given to several people, except the user's own."""
        s = current_principal()
        mine = set(user_tracks(self.db, s.session.user.id)) if s is not None and s.session is not None else set()
        return frozenset((set(self.tracks_now()) | set(tracked_videos(self.db))) - mine)

    def waiting_videos(self) -> list[tuple[str, float]]:
        """The videos to adjudicate: for those who adjudicate (an annotator is not shown the agreement)."""
        s = current_principal()
        if s is not None and s.session is not None and not allowed(s.session.user.role, "adjudicate"):
            return []
        return super().waiting_videos()

    def track_holders(self, video_id: str) -> dict[str, float | None]:
        return holders(self.db, video_id)

    def submit_track(self, video_id: str) -> dict[str, Any]:
        """Mark the user's track of ``video_id`` done; says who has and has not submitted yet."""
        s = current()
        if not submit(self.db, s.user.id, video_id):
            raise AccessDenied(
                f"video {video_id} was not given to {s.user.name} among several people (assign --overlap)"
            )
        h = holders(self.db, video_id)
        return {"video_id": video_id, "holders": h, "all_submitted": all(v is not None for v in h.values())}

    def track_of(self, clip_id: str) -> str | None:
        """The track of ``clip_id`` (None: the video's own clips, or an unknown clip)."""
        return self.full_state().track_of(clip_id)

    def session(self) -> dict[str, Any]:
        """The review page's session, plus the user, their role, permissions (and, for the ones
        the role lacks, the reason the server would give: ``refusals``) and CSRF token."""
        s = current()
        out = super().session()
        role = s.user.role
        out.update(
            user=s.user.name,
            role=role,
            permissions=sorted(PERMISSIONS[role]),
            csrf=s.csrf,
            team=True,
            refusals={p: refusal(role, p) for p in ALL if not allowed(role, p)},
        )
        return out

    def clip_view(self, clip_id: str) -> dict[str, Any]:
        """The review page's clip view, plus ``refused``: each page action the user may not take
        on this clip, with the reason (the server's own check: role, and an annotator's assignment)."""
        out = super().clip_view(clip_id)
        out["refused"] = self.refused_here(out["clip"]["video_id"], clip_id)
        return out

    def refused_here(self, video_id: str, clip_id: str | None = None) -> dict[str, str]:
        """``{permission: reason}`` for the page's writes on ``clip_id`` (without one: creating on
        a gap of ``video_id``) the user would be refused, asked of
        :func:`~v2c_data.team.policy.check_request`, the check every request passes."""
        s = current()
        out = {}
        # one state and one answer per question for all the page's routes (they ask the same)
        st = self.full_state()
        video_of, track_of = functools.cache(st.video_of), functools.cache(st.track_of)
        next_of = functools.cache(self.next_of)
        assigned = functools.cache(lambda uid, c, v: is_assigned(self.db, uid, clip_id=c, video_id=v))
        for name in PAGE_WRITES:
            rule = ROUTES[name]
            if rule.scope == "clip" and clip_id is None:
                continue
            params = {"clip_id": clip_id} if rule.scope == "clip" else {"video_id": video_id}
            why = check_request(self.db, s, name, params, video_of, next_of, track_of, assigned)
            if why is not None:
                out[rule.permission] = why
        return out

    def video_of(self, clip_id: str) -> str | None:
        """The video of ``clip_id`` (None for an unknown clip)."""
        return self.full_state().video_of(clip_id)

    def next_of(self, clip_id: str) -> str | None:
        """The clip the page's merge-next would join ``clip_id`` with (None for the last)."""
        nxt = next_clip(self.state(), clip_id)
        return nxt["clip_id"] if nxt is not None else None

    def queue(self, spec: str | None) -> dict[str, Any]:
        """The review queues, plus two of a team, alone or joined with the others by commas:
        ``mine`` (clips assigned to the user) and ``annotated`` (the second stage: clips a team
        member changed since their last accept or reject, or that were never reviewed)."""
        parts = [p.strip() for p in (spec or "").split(",") if p.strip()]
        ours = [p for p in parts if p in TEAM_QUEUES]
        rest = ",".join(p for p in parts if p not in TEAM_QUEUES) or ("all" if ours else "")
        out = super().queue(rest if ours else spec)
        st = self.state()
        sets = {
            "mine": assigned_clips(self.db, current().user.id, {r["clip_id"]: r["video_id"] for r in st.rows}),
            "annotated": self.annotated_ids(st.version),
        }
        out["queues"] = out["queues"] + [list(q) for q in TEAM_QUEUE_MENU]
        out["queue_counts"] = {**out["queue_counts"], **{k: len(v) for k, v in sets.items()}}
        if ours:
            keep = set(st.by_id).intersection(*(sets[q] for q in ours))
            out["ids"] = [c for c in out["ids"] if c in keep]
            out["spec"] = ",".join(ours + ([rest] if rest != "all" else []))
        return out

    def annotated_ids(self, version: int) -> set[str]:
        """Clips a team member changed after the clip's last accept / reject (kept per version)."""
        if self._annotated is not None and self._annotated[0] == version:
            return self._annotated[1]
        members = {u.name for u in list_users(self.db)}
        changed: dict[str, int] = {}
        judged: dict[str, int] = {}
        for e in an.history(self.ds):
            if e.is_review:
                if e.field == "status" and e.new in ("accepted", "rejected", "unreviewed"):
                    judged[e.clip_id] = e.version
            elif e.actor in members:
                changed[e.clip_id] = e.version
        out = {c for c, v in changed.items() if v > judged.get(c, -1)}
        self._annotated = (version, out)
        return out

    def edit(self, clip_id: str, **kw: Any) -> dict[str, Any]:
        """The review service's edit; a reviewer's edit also marks the clip ``fixed``, in the
        same batch (one step in the history, one undo)."""
        kw["marks_fixed"] = current().user.role == "reviewer"
        return super().edit(clip_id, **kw)

    def undo_last(self, clip_id: str, *, base_version: int, reason: str | None = None) -> dict[str, Any]:
        """Undo the clip's newest batch, when it is the user's own (admins: anyone's)."""
        s = current()
        if not allowed(s.user.role, "undo_any"):
            h = self.history(clip_id)
            who = {e["actor"] for e in h["events"] if e["batch_id"] == h["last_batch"]}
            if h["last_batch"] is not None and who != {s.user.name}:
                raise AccessDenied(
                    f"the last change of clip {clip_id} was made by {', '.join(sorted(who))}; "
                    "you can undo only your own changes"
                )
        return super().undo_last(clip_id, base_version=base_version, reason=reason)


__all__ = ["TeamService", "as_user", "current", "assign_queue"]
