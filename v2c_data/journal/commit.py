"""Committing: one batch of changes → one log line (or segment) → current snapshot files.

:func:`commit_changes` is the only way anything changes a logged manifest. The caller
holds the dataset lock (:meth:`v2c_data.Dataset.lock`) for exactly this call; it

1. appends the batch to the log durably (``write`` + ``fsync``: the commit point),
2. applies it to the in-process current state (:mod:`.live`), and
3. rewrites ``clips.parquet`` / ``reviews.parquet`` (the ones the batch changed) with an
   atomic rename, so every outside reader sees the change once the call returns.

A writer killed between 1 and 3 leaves a snapshot older than the log; every reader replays
the events after the snapshot's version, and the next commit rewrites the file.

Work that takes long (a stage) computes against a **base version** without the lock and
commits with :func:`merge_changes`: a three-way, field-level merge of its changes with what
other writers committed since the base (see there).
"""

from __future__ import annotations

import atexit
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..errors import DatasetError, StaleEditError
from ..fsutil import dataset_lock
from ..schemas import get_schema
from .events import REVIEW_OPERATION, Change, EditResult
from .live import Live, _resolved, live
from .log import BULK_EVENTS, active_size, append_batch, read_head, seal_active, stamp
from .snapshot import LOGGED, install_snapshot, snapshot_path, snapshot_version, stage_snapshot, write_snapshot

#: seal active.jsonl into a log segment once it is larger than this (bytes; about 5,000
#: edits), so a process that starts reads at most that much JSON; V2C_COMPACT_BYTES overrides
COMPACT_BYTES = 2 << 20

#: what a stage's field changes are called in the log: ``derive`` for the fields a stage
#: derives (its ``command`` says which stage); older logs say ``tag`` / ``clamp`` for them
DERIVE = "derive"
_OPERATION = {"import": "import", "tag-actions": DERIVE, "segment": DERIVE, "split": DERIVE, "revert": "revert"}


def commit_changes(
    root: Path, changes: list[Change], *, command: str, actor: str, reason: str | None, base_version: int | None
) -> EditResult:
    """Append ``changes`` as one batch and make the snapshot files current (caller holds the lock).

    Returns the new version (the old one, with 0 events, when ``changes`` is empty; the files
    are made current then too).
    """
    views = {name: live(root, name) for name in LOGGED}
    head = read_head(root)
    if not changes:
        # nothing to log, but a snapshot a killed writer left behind the log is brought up to date
        # here too: a stage whose last commit has nothing left to change still leaves current files
        if _COALESCING.get(_resolved(root)) is None:
            write_current_files(root, views)
        return EditResult(head.version, None, 0, [])
    _check_no_reused_id(views["clips"], changes)
    batch_id, events = stamp(changes, head, command=command, actor=actor, reason=reason, base_version=base_version)
    append_batch(root, events)
    version = head.version + 1
    for lv in views.values():
        lv.committed(events, version)
    flusher = _COALESCING.get(_resolved(root))
    if flusher is not None:
        flusher.poke()  # acknowledged once logged; the files follow within the flusher's delay
    else:
        write_current_files(root, views)
    if active_size(root) > int(os.environ.get("V2C_COMPACT_BYTES", COMPACT_BYTES)):
        seal_active(root)
    for lv in views.values():
        lv.resync()
    return EditResult(version, batch_id, len(events), list(dict.fromkeys(c.clip_id for c in changes)))


def _check_no_reused_id(clips: Live, changes: list[Change]) -> None:
    """Refuse a new clip under the id of a deleted one, whatever path made it: ids are never
    reused (only reverting that very delete brings the id back, as the same clip)."""
    for c in changes:
        if (
            c.operation != REVIEW_OPERATION
            and c.old is None
            and c.new is not None
            and c.field is None
            and c.operation != "revert"
            and c.clip_id in clips.retired
        ):
            raise DatasetError(
                f"clip id {c.clip_id} belonged to a deleted clip; ids are never reused (a new "
                "clip gets a new id; revert the delete to bring that clip back)"
            )


def write_current_files(root: Path, views: dict[str, Live]) -> list[str]:
    """Rewrite the snapshot files that are behind their current table (caller holds the lock)."""
    written = []
    for name, lv in views.items():
        if _file_behind(root, lv):
            write_snapshot(root, name, lv.table(), lv.version, lv.retired)
            written.append(name)
    return written


class _Flusher:
    """Rewrites one dataset's snapshot files at most every ``delay`` seconds after commits."""

    def __init__(self, root: Path, delay: float):
        self.root, self.delay = Path(root), delay
        self.due = threading.Event()
        self.stop = False
        self.thread = threading.Thread(target=self._run, name=f"v2c-flush-{self.root.name}", daemon=True)
        self.thread.start()

    def poke(self) -> None:
        self.due.set()

    def _run(self) -> None:
        while not self.stop:
            self.due.wait()
            time.sleep(self.delay)  # coalesce: the edits of this window make one rewrite
            self.flush()

    def flush(self) -> None:
        """Rewrite the files behind their tables. The lock is held to read what to write (the
        log is durable up to it there) and to put it in place, not while the files are written:
        a 100,000-row snapshot took long enough to set a busy server's edit p95."""
        self.due.clear()
        with dataset_lock(self.root, wait=True):
            views = {name: live(self.root, name) for name in LOGGED}
            todo = [
                (name, lv.table(), lv.version, set(lv.retired))
                for name, lv in views.items()
                if _file_behind(self.root, lv)
            ]
        staged = [
            (name, version, stage_snapshot(self.root, name, t, version, retired)) for name, t, version, retired in todo
        ]
        with dataset_lock(self.root, wait=True):
            views = {name: live(self.root, name) for name in LOGGED}  # another writer's commits are read first
            for name, version, path in staged:
                install_snapshot(self.root, name, path, version)
            for lv in views.values():
                lv.resync()  # the snapshot files changed, by this process, under the lock


_COALESCING: dict[str, _Flusher] = {}


def coalesce_snapshot_writes(root: Path, delay: float = 0.5) -> None:
    """In this process, acknowledge commits to ``root`` once logged; rewrite the files after ``delay``.

    For a server taking many edits (the review page): an edit costs the log append only, and
    ``clips.parquet`` / ``reviews.parquet`` are current at most ``delay`` seconds (plus one
    rewrite) after the last edit; the process flushes them at exit too. Readers through
    :class:`v2c_data.Dataset` see every edit at once (they follow the log).
    """
    key = _resolved(root)
    if key not in _COALESCING:
        _COALESCING[key] = _Flusher(Path(root), delay)


def flush_coalesced() -> None:
    """Rewrite now every file a coalescing dataset of this process has pending (also run at exit)."""
    for f in list(_COALESCING.values()):
        if f.due.is_set():
            f.flush()


atexit.register(flush_coalesced)


def _file_behind(root: Path, lv: Live) -> bool:
    """The snapshot file misses a change (a writer was killed before rewriting it)."""
    p = snapshot_path(root, lv.name)
    if not p.exists():
        return lv.name == "clips" or lv.table().num_rows > 0
    return snapshot_version(p) < lv.changed_at


def table_changes(old: pa.Table, new: pa.Table, name: str, command: str) -> list[Change]:
    """Field-by-field difference between two tables of manifest ``name`` (vectorised)."""
    sch = get_schema(name)
    pk = sch.primary_key
    review = name == "reviews"  # review states change only through review events
    op = REVIEW_OPERATION if review else _OPERATION.get(command, "update")
    old_ids, new_ids = old.column(pk), new.column(pk)
    changes: list[Change] = []
    added = new.filter(pc.invert(pc.is_in(new_ids, value_set=old_ids)))
    for row in added.to_pylist():
        # a clip brought back by a revert keeps its id, and says so (only a revert may: ids are never reused)
        made = {"import": "import", "revert": "revert"}.get(command, "create")
        changes.append(Change(row[pk], op if review else made, None, None, row))
    removed = old.filter(pc.invert(pc.is_in(old_ids, value_set=new_ids)))
    for row in removed.to_pylist():
        changes.append(Change(row[pk], op if review else "delete", None, row, None))
    common = new.filter(pc.is_in(new_ids, value_set=old_ids))
    if common.num_rows:
        before = old.take(pc.index_in(common.column(pk), value_set=old_ids))
        ids = common.column(pk)
        for c in sch.names:
            if c == pk:
                continue
            a, b = before.column(c), common.column(c)
            same = pc.or_(pc.fill_null(pc.equal(a, b), False), pc.and_(pc.is_null(a), pc.is_null(b)))
            idx = np.flatnonzero(~same.to_numpy(zero_copy_only=False))
            if len(idx):
                ia = pa.array(idx)
                for cid, o, n in zip(ids.take(ia).to_pylist(), a.take(ia).to_pylist(), b.take(ia).to_pylist()):
                    changes.append(Change(cid, op, c, o, n))
    return changes


# -- three-way merge ------------------------------------------------------------------------------
@dataclass
class Merged:
    """The result of :func:`merge_changes`: what to commit and what was left to the others.

    ``kept`` lists ``(clip_id, field)`` pairs another writer changed since the base that
    this writer also derived: their value stays. ``recompute`` holds the clips whose
    inputs moved since the base (their derived fields were not written: compute again).
    ``dropped`` holds the clips deleted since the base (nothing written for them).
    """

    changes: list[Change] = field(default_factory=list)
    kept: list[tuple[str, str]] = field(default_factory=list)
    recompute: set[str] = field(default_factory=set)
    dropped: set[str] = field(default_factory=set)


def merge_changes(
    lv: Live, ours: Iterable[Change], base_version: int, *, derived: Iterable[str] = (), inputs: Iterable[str] = ()
) -> Merged:
    """Three-way, field-level merge of ``ours`` (computed from ``base_version``) with the present.

    Per change of ``ours`` against the events other writers committed after the base:

    - the field was not touched since: written (``old`` is the present value);
    - touched, and now equal to ours: nothing to write;
    - touched, and ``field`` is one this writer **derives**: the other value is kept;
    - touched otherwise: :class:`StaleEditError` (nothing is committed).

    A clip one of whose ``inputs`` changed since the base gets none of its derived fields
    written and is listed in ``recompute``. Clips created since the base conflict with a
    create of ours unless equal; clips deleted since the base are dropped.
    """
    derived, inputs = frozenset(derived), frozenset(inputs)
    touched: dict[str, dict[str | None, Any]] = {}
    for e in lv.events_since(base_version):
        touched.setdefault(e.clip_id, {})[e.field] = e
    out = Merged()
    for c in ours:
        theirs = touched.get(c.clip_id)
        if not theirs:
            out.changes.append(c)
            continue
        _merge_one(lv, c, theirs, base_version, derived, inputs, out)
    return out


def _merge_one(
    lv: Live, c: Change, theirs: dict[str | None, Any], base: int, derived: frozenset, inputs: frozenset, out: Merged
) -> None:
    now = lv.row(c.clip_id)
    if c.field is None:  # a whole-row create or delete of ours
        if c.new is not None and now is not None and {k: now.get(k) for k in c.new} != c.new:
            _conflict(c, base, lv, theirs, now)
        if c.new is None and now is not None and any(k is not None or v.kind != "delete" for k, v in theirs.items()):
            _conflict(c, base, lv, theirs, now)
        if (c.new is None) == (now is None):
            return  # already so
        out.changes.append(Change(c.clip_id, c.operation, None, now if c.new is None else None, c.new))
        return
    if now is None:
        out.dropped.add(c.clip_id)
        return
    if c.field in derived and inputs & theirs.keys():
        out.recompute.add(c.clip_id)
        return
    if c.field not in theirs and None not in theirs:
        out.changes.append(Change(c.clip_id, c.operation, c.field, now.get(c.field), c.new))
    elif now.get(c.field) == c.new:
        return
    elif c.field in derived:
        out.kept.append((c.clip_id, c.field))
    else:
        _conflict(c, base, lv, theirs, now)


def _conflict(c: Change, base: int, lv: Live, theirs: dict[str | None, Any], now: dict[str, Any] | None) -> None:
    e = theirs.get(c.field) or next(iter(theirs.values()))
    raise StaleEditError(
        c.clip_id,
        c.field,
        base_version=base,
        current_version=lv.version,
        yours=c.new,
        theirs=(now or {}).get(c.field) if c.field else e.new,
        changed_by=e.actor,
    )


__all__ = [
    "COMPACT_BYTES",
    "commit_changes",
    "coalesce_snapshot_writes",
    "flush_coalesced",
    "table_changes",
    "merge_changes",
    "Merged",
    "BULK_EVENTS",
]
