"""The current state of a logged manifest, kept in memory and followed incrementally.

A :class:`Live` holds the current ``clips`` (or ``reviews``) table at a log ``version`` and
the events since it was loaded, per clip. On each use it looks at the log's files (a few
``stat`` calls) and applies only what was appended since its last look: another process's
commit costs reading that commit's lines, never re-reading a million-clip snapshot. A
commit made in this process updates it directly (:meth:`Live.committed`). One ``Live`` per
dataset directory and manifest per process (:func:`live`).
"""

from __future__ import annotations

import bisect
import contextlib
import json
import os
import threading
from pathlib import Path
from typing import Any, Iterable, Iterator

import pyarrow as pa
import pyarrow.compute as pc

from ..ids import split_clip_id
from .events import Event
from .log import ACTIVE, _batch_line, log_dir, read_events, read_head
from .replay import apply_events
from .snapshot import check_snapshot_file, read_snapshot, snapshot_path, snapshot_retired, snapshot_version

_LIVE: dict[tuple[str, str], "Live"] = {}
_GUARD = threading.Lock()
#: more new events than this (a bulk commit by another process): load the snapshot instead
RELOAD_EVENTS = 50_000
#: row lookups answered by a scan before the clip-id index is built
INDEX_AFTER = 8
#: rows kept as dicts once read (a write reads its clip's row two or three times; reading
#: one row out of the table costs about 0.1 ms): at most this many, then the cache starts over
ROW_CACHE = 4096


def _stat(p: str | Path) -> tuple | None:
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return None
    return (st.st_mtime_ns, st.st_size, st.st_ino)


def _segment_names(root: Path) -> tuple[str, ...]:
    try:
        names = os.listdir(os.path.join(root, "log"))
    except (FileNotFoundError, NotADirectoryError):
        return ()
    return tuple(sorted(n for n in names if n.startswith("seg-")))


class Live:
    """The current table of one logged manifest (``clips`` or ``reviews``) of one dataset."""

    def __init__(self, root: Path, name: str):
        self.root = Path(root)
        self.name = name
        self.lock = threading.RLock()
        self._sig: tuple | None = None
        self._table: pa.Table | None = None
        self.version = 0  # the log version the table is at
        self.start_version = 0  # events after this one are kept in ``by_clip``
        self.by_clip: dict[str, list[Event]] = {}
        #: the same events in log order, and their versions (for :meth:`events_since` of all clips)
        self._ordered: list[Event] = []
        self._versions: list[int] = []
        #: every clip id deleted in the log (``clips``): with the current ids, the ids ever used
        self.retired: set[str] = set()
        self.changed_at = 0  # the last version that changed this manifest (as far as this view knows)
        self._pos: dict[str, int] | None = None
        self._rows: dict[str, dict[str, Any]] = {}  # clip id -> its row as read (see :meth:`row`)
        self._lookups = 0
        self._active: tuple[int | None, int] = (None, 0)  # (inode, bytes read) of active.jsonl
        # the files :meth:`_signature` looks at, as strings: a server asks many times a request
        self._snap_path = str(snapshot_path(self.root, self.name))
        self._active_path = str(log_dir(self.root) / ACTIVE)

    # -- following the files ------------------------------------------------------------
    def _signature(self) -> tuple:
        return (_stat(self._snap_path), _segment_names(self.root), _stat(self._active_path))

    def refresh(self) -> "Live":
        """Catch up with the files (cheap when nothing changed: three ``stat`` calls)."""
        with self.lock:
            sig = self._signature()
            if sig == self._sig and self._table is not None:
                return self
            if self._table is None:
                self._load()
            else:
                if sig[0] != self._sig[0]:
                    check_snapshot_file(self.root, self.name)  # rewritten by another writer, or by hand?
                self._catch_up()
            self._sig = sig  # taken before reading: a change made meanwhile is seen next time
            return self

    def _load(self) -> None:
        table, snap = read_snapshot(self.root, self.name)
        self._table, self.version, self.start_version, self.changed_at = table, snap, snap, snap
        self.by_clip, self._pos, self._active, self._rows = {}, None, (None, 0), {}
        self._ordered, self._versions = [], []
        self.retired = self._retired_at(snap)
        head = read_head(self.root).version
        self._apply(self._new_events(head))
        self.version = max(self.version, head)

    def _retired_at(self, snap: int) -> set[str]:
        """The clip ids deleted up to version ``snap``: recorded in the snapshot, or (a snapshot
        written before they were) read from the log once."""
        if self.name != "clips":
            return set()
        recorded = snapshot_retired(snapshot_path(self.root, self.name))
        if recorded is not None:
            return recorded
        if snap == 0:
            return set()
        return {e.clip_id for e in read_events(self.root, upto=snap) if e.kind == "delete" and not e.is_review}

    def _catch_up(self) -> None:
        head = read_head(self.root).version
        if head < self.version:  # the log is older than what we saw (restored by hand): start over
            self._load()
            return
        if head == self.version:
            return
        events = self._new_events(head)
        if len(events) > RELOAD_EVENTS and snapshot_version(snapshot_path(self.root, self.name)) >= head:
            self._load()  # a bulk commit elsewhere: its snapshot is cheaper to read than its events
            return
        self._apply(events)
        self.version = max(self.version, head)  # every event up to head was read (filtered ones too)

    def _new_events(self, head: int) -> list[Event]:
        """Every event after ``self.version`` (this manifest's, when read from sealed segments)."""
        ino, offset = self._active
        active = log_dir(self.root) / ACTIVE
        st = _stat(active)
        if ino is not None and st is not None and st[2] == ino and st[1] >= offset:
            return self._tail(active)  # the usual case: lines appended to the same file
        for _ in range(3):
            self._active = (None, 0)
            names = _segment_names(self.root)
            # sealed segments first, pushing the review filter down (a bulk import segment is skipped)
            events = read_events(
                self.root, after=self.version, active=False, review_only=self.name == "reviews"
            ) + self._tail(active)
            if _segment_names(self.root) == names:  # no seal renamed active.jsonl meanwhile
                return events
        return read_events(self.root, after=self.version, review_only=self.name == "reviews")

    def _tail(self, active: Path) -> list[Event]:
        """Events of the complete lines appended to ``active.jsonl`` since the last look."""
        try:
            f = open(active, "rb")
        except FileNotFoundError:
            return []
        with f:
            ino = os.fstat(f.fileno()).st_ino
            offset = self._active[1] if self._active[0] == ino else 0
            f.seek(offset)
            data = f.read()
        end = data.rfind(b"\n")
        if end < 0:
            self._active = (ino, offset)
            return []
        lines = [ln for ln in data[:end].split(b"\n") if ln]
        try:  # one parse for all new lines: much cheaper than one json.loads per line
            batches = json.loads(b"[" + b",".join(lines) + b"]")
        except ValueError:
            batches = [_batch_line(active, ln) for ln in lines]  # names the bad line
        self._active = (ino, offset + end + 1)
        return [Event.from_json(ev) for b in batches if int(b["version"]) > self.version for ev in b["events"]]

    def _apply(self, events: list[Event]) -> None:
        """Replay ``events`` (all kinds; this manifest's are kept) and move to their version."""
        if not events:
            return
        mine = [e for e in events if e.is_review == (self.name == "reviews")]
        self.version = max(self.version, events[-1].version)
        if not mine:
            return
        old_n = self._table.num_rows
        self._table = apply_events(self._table, mine, self.name, index=self._pos)
        self.changed_at = mine[-1].version
        if self._pos is not None:
            if any(e.kind == "delete" for e in mine):
                self._pos = None
            else:
                for i, cid in enumerate(self._table.column(0).slice(old_n).to_pylist(), start=old_n):
                    self._pos[cid] = i
        for e in mine:
            self._rows.pop(e.clip_id, None)
        for e in mine:
            self.by_clip.setdefault(e.clip_id, []).append(e)
            self._ordered.append(e)
            self._versions.append(e.version)
            if e.kind == "delete" and self.name == "clips":
                self.retired.add(e.clip_id)

    def committed(self, events: list[Event], version: int) -> None:
        """This process appended ``events`` as ``version`` (holding the lock): apply them.

        Another thread of this process may have read them from the log already (a reader
        refreshing between the append and this call): they are not applied twice."""
        with self.lock:
            if version <= self.version:
                return
            self._apply(events)
            self.version = version

    def resync(self) -> None:
        """After a commit by this process (under the lock) the files are exactly this view."""
        with self.lock:
            active = log_dir(self.root) / ACTIVE
            st = _stat(active)
            self._active = (st[2], st[1]) if st is not None else (None, 0)
            self._sig = self._signature()

    # -- answers ------------------------------------------------------------------------------
    def table(self) -> pa.Table:
        """The current table."""
        with self.lock:
            return self._table

    def row(self, clip_id: str) -> dict[str, Any] | None:
        """The current row of one clip (None when it does not exist): a new dict, the caller's to change."""
        with self.lock:
            got = self._rows.get(clip_id)
            if got is not None:
                return dict(got)
            if self._pos is None and self._lookups < INDEX_AFTER:
                # a short-lived process (one CLI edit) finds its row by a scan (ms at 1M clips)
                # instead of paying for a full id index (about 1 s at 1M clips)
                self._lookups += 1
                p = pc.index(self._table.column(0), clip_id).as_py()
                p = p if p >= 0 else None
            else:
                if self._pos is None:
                    self._pos = {c: i for i, c in enumerate(self._table.column(0).to_pylist())}
                p = self._pos.get(clip_id)
            if p is None:
                return None
            got = self._table.slice(p, 1).to_pylist()[0]
            if len(self._rows) >= ROW_CACHE:
                self._rows.clear()
            self._rows[clip_id] = got
            return dict(got)

    def has(self, clip_id: str) -> bool:
        """Whether ``clip_id`` names a clip now (the row is not read)."""
        with self.lock:
            if clip_id in self._rows:
                return True
            if self._pos is not None:
                return clip_id in self._pos
        return self.row(clip_id) is not None

    def used(self, clip_id: str) -> bool:
        """Whether ``clip_id`` names a clip now or named one that was deleted (ids are never reused)."""
        with self.lock:
            return clip_id in self.retired or self.row(clip_id) is not None

    def fresh_clip_ids(self, video_id: str, n: int = 1, taken: Iterable[str] = ()) -> list[str]:
        """``n`` new ids ``<video_id>_<k>``, k past the largest k this video's clips ever had
        (current, deleted, and ``taken``: ids about to be made in the same batch).

        An id once in the log names that clip forever: a clip made after a delete, a merge or
        a split never gets an old id, so it inherits no review state and no history.
        """
        with self.lock:
            t = self._table
            ids = t.filter(pc.equal(t.column("video_id"), video_id)).column("clip_id").to_pylist()
            prefix = f"{video_id}_"
            old = [c for c in self.retired if c.startswith(prefix)]
            ks = [p[1] for p in map(split_clip_id, [*ids, *old, *taken]) if p is not None and p[0] == video_id]
            top = max(ks, default=0)
            return [f"{video_id}_{top + 1 + i}" for i in range(n)]

    def events_since(self, base_version: int, clip_id: str | None = None) -> list[Event]:
        """This manifest's events after ``base_version`` (of one clip, or all), in log order."""
        with self.lock:
            if clip_id is not None:
                mine = [e for e in self.by_clip.get(clip_id, ()) if e.version > base_version]
            else:
                mine = self._ordered[bisect.bisect_right(self._versions, base_version) :]
            if base_version >= self.start_version:
                return mine
            review = self.name == "reviews"
            older = [
                e
                for e in read_events(self.root, after=base_version, upto=self.start_version, clip_id=clip_id)
                if e.is_review == review
            ]
            return older + mine


_RESOLVED: dict[str, str] = {}


def _resolved(root: Path | str) -> str:
    """``root`` resolved, remembered for absolute paths (a server resolves its dataset's
    path many times a request; a relative path depends on the working directory)."""
    s = os.fspath(root)
    got = _RESOLVED.get(s)
    if got is None:
        got = str(Path(s).resolve())
        if os.path.isabs(s):
            _RESOLVED[s] = got
    return got


_TRUSTED = threading.local()  # .roots: the datasets whose views this thread need not refresh


def live(root: Path, name: str = "clips") -> Live:
    """The process's :class:`Live` for ``root``/``name``, refreshed from disk."""
    key = (_resolved(root), name)
    with _GUARD:
        lv = _LIVE.get(key)
        if lv is None:
            lv = _LIVE[key] = Live(Path(root), name)
    if key[0] in getattr(_TRUSTED, "roots", ()):
        return lv  # current: this thread is the only writer, and its commits update the view
    return lv.refresh()


@contextlib.contextmanager
def sole_writer(root: Path) -> Iterator[None]:
    """While this thread holds the dataset lock for a run of its own commits (a group commit,
    :mod:`.group`), its views of ``root`` are refreshed once, then trusted: no other writer can
    append meanwhile, and each commit of this thread applies itself to them. A write of the
    group then costs no ``stat`` of the log's files per view it reads (each one a wait for the
    interpreter lock on a busy server)."""
    key = _resolved(root)
    for name in ("clips", "reviews"):
        live(root, name)
    roots = getattr(_TRUSTED, "roots", None)
    if roots is None:
        roots = _TRUSTED.roots = set()
    roots.add(key)
    try:
        yield
    finally:
        roots.discard(key)


def loaded(root: Path, name: str = "clips") -> Live | None:
    """The process's :class:`Live` for ``root``/``name`` when one was made already (refreshed),
    else None: for answers that the events in memory make cheaper, and that a short-lived
    process should read from the log instead of loading the whole table for."""
    with _GUARD:
        lv = _LIVE.get((_resolved(root), name))
    return lv.refresh() if lv is not None else None


def events_after(root: Path, version: int, clip_id: str | None = None) -> list[Event] | None:
    """Every event after ``version`` (of one clip, or all), in log order, from this process's
    views of ``clips`` and ``reviews`` (what :func:`~v2c_data.journal.read_events` reads from
    the log, without parsing it); None when this process holds no such views, or they were
    loaded after ``version`` (the log has the older events)."""
    clips, reviews = loaded(root, "clips"), loaded(root, "reviews")
    if clips is None or reviews is None or version < max(clips.start_version, reviews.start_version):
        return None
    return both_since(clips, reviews, version, clip_id)[0]


def both_since(clips: Live, reviews: Live, version: int, clip_id: str | None = None) -> tuple[list[Event], int]:
    """The events of both views after ``version`` (of one clip, or all) in log order, and the
    version they reach: a prefix of the log with no batch missing. The two views are read one
    after the other, so only what both had reached is kept (a batch the later one already has
    is read the next time); a follower that labels what it applied with the returned version
    never skips a batch."""
    with clips.lock:
        ours, at_c = clips.events_since(version, clip_id), clips.version
    with reviews.lock:
        theirs, at_r = reviews.events_since(version, clip_id), reviews.version
    upto = min(at_c, at_r)
    out = [e for e in ours + theirs if e.version <= upto]
    out.sort(key=lambda e: e.seq)
    return out, upto


def forget(root: Path | None = None) -> None:
    """Drop the in-memory views (of ``root``, or all): the next use reads the files again."""
    with _GUARD:
        for key in [k for k in _LIVE if root is None or k[0] == _resolved(root)]:
            del _LIVE[key]
