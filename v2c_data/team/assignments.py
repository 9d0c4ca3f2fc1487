"""Who works on what: clips and whole videos assigned to users, in the team database.

An assignment names one user per clip (or per video: every clip of it, including clips
created there later). Assigning again moves the work to the new user. Annotators may
change only what is assigned to them (:mod:`.roles`).

>>> import tempfile
>>> from .db import TeamDB
>>> from .users import add_user
>>> db = TeamDB(tempfile.mkdtemp())
>>> ana = add_user(db, "ana", "annotator", "pa55word!")
>>> assign(db, "ana", clips=["v_1", "v_2"], videos=["w"], by="admin")
3
>>> is_assigned(db, ana.id, clip_id="v_1", video_id="v"), is_assigned(db, ana.id, clip_id="w_9", video_id="w")
(True, True)
>>> sorted(assigned_clips(db, ana.id, {"v_1": "v", "v_3": "v", "w_1": "w"}))
['v_1', 'w_1']
"""

from __future__ import annotations

import time
from typing import Iterable, Mapping

from .db import TeamDB
from .users import get_user


def assign(db: TeamDB, name: str, *, clips: Iterable[str] = (), videos: Iterable[str] = (), by: str) -> int:
    """Assign clips and/or whole videos to user ``name``; returns how many assignments were written."""
    u = get_user(db, name)
    now = time.time()
    rows = [("clip", c, u.id, now, by) for c in dict.fromkeys(clips)]
    rows += [("video", v, u.id, now, by) for v in dict.fromkeys(videos)]
    with db.write() as c:
        c.executemany(
            "INSERT INTO assignments (kind, target, user_id, assigned_at, assigned_by) VALUES (?, ?, ?, ?, ?) "
            "ON CONFLICT (kind, target) DO UPDATE SET user_id = excluded.user_id, "
            "assigned_at = excluded.assigned_at, assigned_by = excluded.assigned_by",
            rows,
        )
    return len(rows)


def unassign(db: TeamDB, *, clips: Iterable[str] = (), videos: Iterable[str] = ()) -> int:
    """Drop the assignments of these clips and videos; returns how many there were."""
    keys = [("clip", c) for c in clips] + [("video", v) for v in videos]
    with db.write() as c:
        before = c.total_changes
        c.executemany("DELETE FROM assignments WHERE kind = ? AND target = ?", keys)
        return c.total_changes - before


def _targets(db: TeamDB, user_id: int) -> tuple[set[str], set[str]]:
    with db.read() as c:
        rows = c.execute("SELECT kind, target FROM assignments WHERE user_id = ?", (user_id,)).fetchall()
        tracks = {r[0] for r in c.execute("SELECT video_id FROM tracks WHERE user_id = ?", (user_id,))}
    return {t for k, t in rows if k == "clip"}, {t for k, t in rows if k == "video"} | tracks


def is_assigned(db: TeamDB, user_id: int, *, clip_id: str | None, video_id: str | None) -> bool:
    """Whether the clip (or its video) is assigned to the user; a track of the video
    (``assign --overlap``, :mod:`.tracks`) assigns the video, for the user's own track."""
    with db.read() as c:
        row = c.execute(
            "SELECT 1 FROM assignments WHERE user_id = ? AND ((kind = 'clip' AND target = ?) OR "
            "(kind = 'video' AND target = ?)) UNION ALL SELECT 1 FROM tracks WHERE user_id = ? AND video_id = ?",
            (user_id, clip_id, video_id, user_id, video_id),
        ).fetchone()
    return row is not None


def assigned_clips(db: TeamDB, user_id: int, video_of: Mapping[str, str]) -> set[str]:
    """The clips of ``video_of`` (clip id -> video id) assigned to the user, directly or by video."""
    clips, videos = _targets(db, user_id)
    return {cid for cid, vid in video_of.items() if cid in clips or vid in videos}


def assignment_counts(db: TeamDB) -> dict[str, dict[str, int]]:
    """``user name -> {"clips": n, "videos": m}`` assigned now."""
    with db.read() as c:
        rows = c.execute(
            "SELECT u.name, a.kind, COUNT(*) FROM assignments a JOIN users u ON u.id = a.user_id "
            "GROUP BY u.name, a.kind"
        ).fetchall()
    out: dict[str, dict[str, int]] = {}
    for name, kind, n in rows:
        out.setdefault(name, {"clips": 0, "videos": 0})[f"{kind}s"] = int(n)
    return out


__all__ = ["assign", "unassign", "is_assigned", "assigned_clips", "assignment_counts"]
