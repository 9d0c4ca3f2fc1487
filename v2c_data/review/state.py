"""The review page's picture of a dataset: clips with their review state, kept current cheaply.

The first read replays the dataset (snapshot plus log, :mod:`v2c_data.annotate`); after
that, when the version moves, only the events logged since are applied (field changes of
clips and reviews), so accepting a clip in an 11,000-clip dataset does not read it all
again. An event the page cannot apply in place (a clip created or deleted, a long run of
changes) rebuilds from the dataset instead. ``validate``'s per-clip problems are computed
in a background thread per version; until a new result is ready the last one is served,
labelled with the version it is of.

>>> from v2c_data.examples import example_dataset
>>> from v2c_data import annotate as an
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\nv_2\\n9 20\\nwait\\n\\n")
>>> cache = StateCache(Dataset.open(root))
>>> v0 = cache.get().version
>>> _ = an.edit_clip(root, "v_2", start=10, base_version=v0, actor="a", reason="r")
>>> _ = an.accept(root, "v_1", base_version=v0, actor="a")
>>> st = cache.get()
>>> st.by_id["v_2"]["start_frame"], st.by_id["v_1"]["status"], st.version - v0, cache.rebuilds
(10, 'accepted', 2, 1)
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from .. import annotate as an
from ..annotations.tracks import rule_of_rows
from ..annotations.validate import validate_dataset
from ..dataset import Dataset
from ..ids import split_clip_id
from ..journal import live
from ..journal.live import both_since

#: More events than this since the last look: reading the dataset again is as cheap.
MAX_INCREMENTAL = 2000


@dataclass
class State:
    """Everything derived from one dataset version."""

    version: int
    rows: list[dict[str, Any]]
    by_id: dict[str, dict[str, Any]]
    by_video: dict[str, list[dict[str, Any]]]
    reviews: dict[str, dict[str, Any]]
    #: ``video -> names of its tracks`` (several annotators, :mod:`v2c_data.annotations.tracks`);
    #: empty while no clip has a track. Kept by :class:`StateCache` so that no request scans
    #: every row for it per version
    tracks: dict[str, set[str]] = field(default_factory=dict)

    def video_of(self, clip_id: str) -> str | None:
        """The video of ``clip_id`` (None for an unknown clip)."""
        return (self.by_id.get(clip_id) or {}).get("video_id")

    def track_of(self, clip_id: str) -> str | None:
        """The track of ``clip_id`` (None: the video's own clips, or an unknown clip)."""
        return (self.by_id.get(clip_id) or {}).get("track")


def _tracks(rows: list[dict[str, Any]]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for r in rows:
        if r.get("track") is not None:
            out.setdefault(r["video_id"], set()).add(r["track"])
    return out


def _order(lst: list[dict[str, Any]]) -> None:
    lst.sort(key=lambda r: (r["start_frame"], r["end_frame"], r["clip_id"]))


class StateCache:
    """The current :class:`State` of one dataset, followed incrementally (thread-safe)."""

    def __init__(self, ds: Dataset):
        self.ds = ds
        self._state: State | None = None
        self._lock = threading.RLock()
        self.rebuilds = 0

    def get(self) -> State:
        v = an.current_version(self.ds)
        with self._lock:
            st = self._state
            # newer than the version read is as good: another thread applied the batches after it
            # meanwhile (a stale reader used to force a full rebuild: a third of a busy server's time)
            if st is not None and st.version >= v:
                return st
            if st is None or not self._apply_since(st, v):
                self._state = self._build()
            return self._state

    def _build(self) -> State:
        self.rebuilds += 1
        # each table with the version it is at (read together), labelled with the older: what a
        # commit logged meanwhile but not yet applied is applied by the next look (never skipped)
        clips_t, at_c = self.ds.read_versioned("clips")
        reviews_t, at_r = self.ds.read_versioned("reviews")
        clips = clips_t.to_pylist()
        reviews = {r["clip_id"]: r for r in reviews_t.to_pylist()}
        by_video: dict[str, list[dict[str, Any]]] = {}
        for r in clips:
            r["status"] = (reviews.get(r["clip_id"]) or {}).get("status") or "unreviewed"
            by_video.setdefault(r["video_id"], []).append(r)
        for lst in by_video.values():
            _order(lst)
        return State(min(at_c, at_r), clips, {r["clip_id"]: r for r in clips}, by_video, reviews, _tracks(clips))

    def _apply_since(self, st: State, v: int) -> bool:
        """Apply the events after ``st.version`` in place; False when a rebuild is needed."""
        if v < st.version or v - st.version > MAX_INCREMENTAL:
            return False
        # the process's in-memory log (refreshed from disk when another writer appended), not a
        # read and parse of the whole active log file per version: a busy server's largest cost
        events, upto = both_since(live(self.ds.root, "clips"), live(self.ds.root, "reviews"), st.version)
        if len(events) > MAX_INCREMENTAL or any(e.kind != "set" or e.field == "track" for e in events):
            return False  # a clip made, deleted or moved to another track: read again
        if any(e.clip_id not in st.by_id for e in events):
            return False
        moved: set[str] = set()
        for e in events:
            row = st.by_id[e.clip_id]
            if e.is_review:
                st.reviews.setdefault(e.clip_id, {"clip_id": e.clip_id})[e.field] = e.new
                if e.field == "status":
                    row["status"] = e.new or "unreviewed"
            else:
                row[e.field] = e.new
                if e.field in ("start_frame", "end_frame"):
                    moved.add(row["video_id"])
        for vid in moved:
            _order(st.by_video[vid])
        # the version both views had reached when their events were read, not ``v`` (read from the
        # log before): a batch logged but not yet applied to them is applied next time, not skipped
        st.version = max(st.version, upto)
        return True


def track_view(base: State, name: str | None, held: frozenset[str], left_out: frozenset[str]) -> State:
    """What one person works on when videos have tracks (several annotators, see
    :mod:`v2c_data.annotations.tracks`): on the videos they hold a track of (``held``), only
    their own track (clips whose ``track`` is ``name``); elsewhere the video's data, the clips
    the track rule keeps (``left_out``: the clips it leaves out). Rows are shared with ``base``."""
    rows = [r for r in base.rows if (r.get("track") == name if r["video_id"] in held else r["clip_id"] not in left_out)]
    keep = {id(r) for r in rows}
    by_video = {}
    for vid, lst in base.by_video.items():
        mine = [r for r in lst if id(r) in keep]
        if mine:
            by_video[vid] = mine
    return State(base.version, rows, {r["clip_id"]: r for r in rows}, by_video, base.reviews, base.tracks)


class ViewCache:
    """:func:`track_view` of the newest state per person, made once per version; the base
    state itself while no clip has a track (every dataset until ``assign --overlap``)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._version: tuple[int, frozenset[str]] | None = None
        self._left: frozenset[str] | None = None  # None: no clip has a track at this version
        self._views: dict[tuple[str | None, frozenset[str]], State] = {}

    def get(
        self,
        base: State,
        name: str | None = None,
        held: frozenset[str] = frozenset(),
        overlap: frozenset[str] = frozenset(),
    ) -> State:
        """``overlap``: the videos given to several people (their single track is no data)."""
        with self._lock:
            if self._version != (base.version, overlap):
                self._version, self._views = (base.version, overlap), {}
                if base.tracks:
                    rows = ((r["clip_id"], r["video_id"], r.get("track")) for r in base.rows)
                    self._left = rule_of_rows(rows, overlap).left_out
                else:
                    self._left = None
            if self._left is None and not held:
                return base
            key = (name, held)
            view = self._views.get(key)
            if view is None:
                view = self._views[key] = track_view(base, name, held, self._left or frozenset())
            return view


class FlagCache:
    """``clip id -> validate problems``, recomputed in the background when the version moves
    (for the videos the log's events since the last check touched, the rest kept):
    one check at a time (a run of commits, e.g. ``segment``'s one per video, does not start a
    check per version; the first request after a check ends starts the next, of the newest).
    A check of 11,000 clips takes ~0.5 s of the one Python thread that also answers the page,
    so after a check of ``d`` seconds the next waits until ``REST * d`` have passed (and at least
    :data:`MIN_GAP` s): under a stream of edits the checks take at most a third of the process,
    not all of it (on a saturated server, a few percent)."""

    #: rest between background checks, in multiples of the last check's duration
    REST = 2.0
    #: and at least this many seconds between background checks: a flag on the page may lag an
    #: edit by about this much (under 50 writes a second the checks had taken 15 % of the server)
    MIN_GAP = 1.0
    #: seconds after which a check is a full one again (clip files on disk are not in the log)
    FULL_EVERY = 60.0

    def __init__(self, ds: Dataset):
        self.ds = ds
        self._result: tuple[int, dict[str, list[str]]] | None = None
        self._running: int | None = None
        self._next_at = 0.0  # monotonic time before which no background check starts
        self._lock = threading.Lock()
        self._done = threading.Condition(self._lock)
        self.checks = 0  # how many checks ran (for the tests)
        self.full_checks = 0  # of them, over every clip (the others: the videos edits touched)
        self._full_at = 0.0
        self._video_of: dict[str, str] = {}
        self._columns: tuple[Any, Any] | None = None  # the clip id and video id columns _video_of was made of
        self._signature: tuple[Any, ...] = ()

    def get(self, version: int, *, wait: bool = False) -> tuple[int, dict[str, list[str]]]:
        """The newest finished result, and its version; the first call (or ``wait``) computes it now.
        Requests that come while the first check runs wait for it (a restarted server's first
        requests, all at once, make one check, not one each)."""
        with self._lock:
            res, running = self._result, self._running
            if res is not None and res[0] == version:
                return res
            if res is not None and not wait:
                if running is None and time.monotonic() >= self._next_at:  # one at a time, rested
                    self._running = version
                    threading.Thread(target=self._compute, args=(version,), daemon=True, name="v2c-validate").start()
                return res
            if res is None and not wait:
                while self._result is None and self._running is not None:
                    self._done.wait()
                if self._result is not None:
                    return self._result
            if self._running is None:
                self._running = version
        return self._compute(version)

    def _compute(self, version: int) -> tuple[int, dict[str, list[str]]]:
        out: dict[str, list[str]] = {}
        t0 = time.monotonic()
        try:
            # read before the check: a change made while it runs is in the next check's events
            (video_of, columns), signature = self._clip_videos(), self._inputs()
            plan = self._plan(video_of, signature)
            touched = plan[0] if plan is not None else None
            for p in validate_dataset(self.ds, only_videos=touched).problems:
                if p.clip_id:
                    out.setdefault(p.clip_id, []).append(f"{p.level} {p.code}: {p.message}")
            if plan is not None:  # the other videos' clips keep the last check's problems
                touched_set, previous, before = plan
                out.update({c: ps for c, ps in previous.items() if before.get(c) not in touched_set and c not in out})
        except BaseException:
            self._finished(version, None)  # the waiters try themselves
            raise
        t1 = time.monotonic()
        self._next_at = t1 + max(self.MIN_GAP, self.REST * (t1 - t0))
        if touched is None:
            self.full_checks += 1
            self._full_at = t1
        self._video_of, self._columns, self._signature = video_of, columns, signature
        return self._finished(version, out)

    def _plan(
        self, now: dict[str, str], signature: tuple[Any, ...]
    ) -> tuple[set[str], dict[str, list[str]], dict[str, str]] | None:
        """``(videos to check again, the last result, clip -> video then)`` when only the videos
        the log's events since the last check touched need checking (``now``: clip -> video
        now; ``signature``: :meth:`_inputs` now); None: check everything (the first check, a
        changed videos / actions manifest or features, or a full check more than
        :data:`FULL_EVERY` s ago: what the log does not record)."""
        res = self._result
        if res is None or self._signature != signature or time.monotonic() - self._full_at > self.FULL_EVERY:
            return None
        video_of = self._video_of
        touched: set[str] = set()
        for e in an.history(self.ds, since=res[0]):
            for vid in (video_of.get(e.clip_id), now.get(e.clip_id), (split_clip_id(e.clip_id) or (None,))[0]):
                if vid is not None:
                    touched.add(vid)
        return touched, res[1], video_of

    def _clip_videos(self) -> tuple[dict[str, str], tuple[Any, Any]]:
        """``clip id -> video id`` now, and the two columns it is made of: the last check's map
        again while they are unchanged (edits change other columns; at 100,000 clips building
        the map took ~0.1 s of every check)."""
        t = self.ds.read("clips")
        cols = (t.column("clip_id"), t.column("video_id"))
        last = self._columns
        if last is not None and last[0].equals(cols[0]) and last[1].equals(cols[1]):
            return self._video_of, cols
        return dict(zip(cols[0].to_pylist(), cols[1].to_pylist())), cols

    def _inputs(self) -> tuple[Any, ...]:
        """What the checks read besides the logged clips: a change there means a full check."""
        out = []
        for name in ("videos.parquet", "actions.parquet", "features"):
            try:
                st = (self.ds.root / name).stat()
                out.append((name, st.st_mtime_ns, st.st_size))
            except OSError:
                out.append((name, None, None))
        return tuple(out)

    def _finished(self, version: int, out: dict[str, list[str]] | None) -> tuple[int, dict[str, list[str]]] | None:
        with self._lock:
            if out is not None:
                self.checks += 1
                if self._result is None or self._result[0] < version:
                    self._result = (version, out)
            if self._running == version:
                self._running = None
            self._done.notify_all()
            return self._result


__all__ = ["State", "StateCache", "FlagCache"]
