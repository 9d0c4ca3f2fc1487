"""Videos given to several annotators (``assign --overlap K``): who holds a track of which
video, and who has submitted theirs, in the team database.

Each holder annotates the video in their own track (clips whose ``track`` is their name,
see :mod:`v2c_data.annotations.tracks`) and sees only that track of it until every holder
has submitted; a reviewer then adjudicates (:func:`v2c_data.annotate.consensus.adjudicate`).
The assignment is balanced: each video goes to the K named annotators who hold the fewest
tracks so far (ties: in the order named).

>>> import tempfile
>>> from .db import TeamDB
>>> from .users import add_user
>>> db = TeamDB(tempfile.mkdtemp())
>>> for n in ("ana", "ben", "cleo"):
...     _ = add_user(db, n, "annotator", "pa55word!")
>>> assign_overlap(db, ["v1", "v2", "v3"], ["ana", "ben", "cleo"], 2, by="admin")
{'ana': 2, 'ben': 2, 'cleo': 2}
>>> holders(db, "v1"), holders(db, "v2")
({'ana': None, 'ben': None}, {'cleo': None, 'ana': None})
"""

from __future__ import annotations

import threading
import time
from typing import Any, Iterable

from .db import TeamDB
from .errors import TeamError
from .users import get_user


def assign_overlap(db: TeamDB, videos: Iterable[str], names: list[str], k: int, *, by: str) -> dict[str, int]:
    """Give each of ``videos`` to ``k`` of ``names`` (balanced); returns each name's new tracks.

    A video already held by some of them keeps those holders and gets the rest; a name that
    is not an annotator of the team is refused before anything is written.
    """
    users = [get_user(db, n) for n in dict.fromkeys(names)]
    if not 1 <= k <= len(users):
        raise TeamError(f"--overlap {k}: needs 1 to {len(users)} (the number of people named in --to)")
    bad = [u.name for u in users if u.role != "annotator"]
    if bad:
        raise TeamError(f"{bad[0]} is a {get_user(db, bad[0]).role}, not an annotator: tracks are annotators' work")
    now = time.time()
    with db.write() as c:
        load = {u.id: 0 for u in users}
        for uid, n in c.execute("SELECT user_id, COUNT(*) FROM tracks GROUP BY user_id"):
            if uid in load:
                load[uid] = int(n)
        new = {u.name: 0 for u in users}
        for vid in dict.fromkeys(videos):
            have = {r[0] for r in c.execute("SELECT user_id FROM tracks WHERE video_id = ?", (vid,))}
            need = k - len(have)  # every holder counts, named in --to this time or not
            order = sorted((u for u in users if u.id not in have), key=lambda u: (load[u.id], users.index(u)))
            for u in order[: max(0, need)]:
                c.execute(
                    "INSERT INTO tracks (video_id, user_id, assigned_at, assigned_by) VALUES (?, ?, ?, ?)",
                    (vid, u.id, now, by),
                )
                load[u.id] += 1
                new[u.name] += 1
    forget(db)
    return new


def holders(db: TeamDB, video_id: str) -> dict[str, float | None]:
    """``name -> submitted_at`` (None: not yet) of the video's track holders, in assignment order."""
    with db.read() as c:
        rows = c.execute(
            "SELECT u.name, t.submitted_at FROM tracks t JOIN users u ON u.id = t.user_id WHERE t.video_id = ? "
            "ORDER BY t.assigned_at, t.rowid",
            (video_id,),
        ).fetchall()
    return {r[0]: r[1] for r in rows}


#: How long a server keeps an answer of :func:`user_tracks` / :func:`tracked_videos`: a request
#: asks several times (its route's check, the user's view, the gaps), and each ask was a new
#: SQLite connection. An ``assign --overlap`` run while the server is up applies within this.
CACHE_S = 2.0
_CACHE: dict[tuple[str, Any], tuple[float, Any]] = {}
_CACHE_LOCK = threading.Lock()


def _cached(db: TeamDB, key: Any, read: Any) -> Any:
    k = (str(db.path), key)
    now = time.monotonic()
    with _CACHE_LOCK:
        hit = _CACHE.get(k)
        if hit is not None and now - hit[0] < CACHE_S:
            return hit[1]
    value = read()
    with _CACHE_LOCK:
        _CACHE[k] = (now, value)
    return value


def forget(db: TeamDB) -> None:
    """Drop the cached answers of ``db`` (this process changed its tracks)."""
    with _CACHE_LOCK:
        for k in [k for k in _CACHE if k[0] == str(db.path)]:
            del _CACHE[k]


def user_tracks(db: TeamDB, user_id: int) -> dict[str, float | None]:
    """``video_id -> submitted_at`` of the videos the user holds a track of (see :data:`CACHE_S`)."""

    def read() -> dict[str, float | None]:
        with db.read() as c:
            q = "SELECT video_id, submitted_at FROM tracks WHERE user_id = ?"
            return {r[0]: r[1] for r in c.execute(q, (user_id,))}

    return dict(_cached(db, ("user", user_id), read))


def tracked_videos(db: TeamDB) -> dict[str, dict[str, float | None]]:
    """``video_id -> {name: submitted_at}`` of every video given to several people (see :data:`CACHE_S`)."""

    def read() -> dict[str, dict[str, float | None]]:
        with db.read() as c:
            rows = c.execute(
                "SELECT t.video_id, u.name, t.submitted_at FROM tracks t JOIN users u ON u.id = t.user_id "
                "ORDER BY t.assigned_at, t.rowid"
            ).fetchall()
        out: dict[str, dict[str, float | None]] = {}
        for vid, name, at in rows:
            out.setdefault(vid, {})[name] = at
        return out

    return {v: dict(h) for v, h in _cached(db, "all", read).items()}


def submit(db: TeamDB, user_id: int, video_id: str) -> bool:
    """Mark the user's track of the video submitted; False when they hold none."""
    with db.write() as c:
        cur = c.execute(
            "UPDATE tracks SET submitted_at = COALESCE(submitted_at, ?) WHERE user_id = ? AND video_id = ?",
            (time.time(), user_id, video_id),
        )
        done = cur.rowcount > 0
    forget(db)
    return done


__all__ = ["assign_overlap", "holders", "user_tracks", "tracked_videos", "submit"]
