"""The append-only event log under ``DS/log/`` (format: ``schemas/log.json``).

Layout::

    log/active.jsonl          batches being appended: one JSON line per batch
    log/seg-<first>.jsonl     sealed small batches (renamed from active.jsonl at compaction)
    log/seg-<first>.parquet   one bulk batch (import, tag-actions, split, segment, revert --to)
    log/tags.json             named versions

``<first>`` is the first version the segment holds (12 digits), so names sort in log order.
A line of ``active.jsonl`` is ``{"batch_id", "version", "first_seq", "n", "events": [...]}``
and is written with one ``write`` + ``fsync`` under the dataset lock: a line without its
final newline is a batch that was never acknowledged (the writer was killed), readers skip
it and the next writer cuts it off. Events are never rewritten; sealing only renames.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import getpass
import json
import os
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import pyarrow as pa
import pyarrow.parquet as pq

from .. import __version__
from ..errors import DatasetError
from ..fsutil import atomic_write_with
from ..schemas import META_LOG_FIRST, META_LOG_LAST, META_LOG_SEQ, get_schema
from .events import Change, Event

ACTIVE = "active.jsonl"
BULK_EVENTS = 200  # batches with more events go to their own Parquet segment


@dataclass(frozen=True)
class Head:
    """The newest committed batch: dataset ``version`` and the last event ``seq``."""

    version: int
    seq: int


def log_dir(root: Path) -> Path:
    return Path(root) / "log"


def _segments(root: Path) -> list[Path]:
    d = log_dir(root)
    if not d.is_dir():
        return []
    return sorted(p for p in d.iterdir() if p.name.startswith("seg-") and p.suffix in (".jsonl", ".parquet"))


def _first_version(p: Path) -> int:
    return int(p.stem[4:])


# -- reading ------------------------------------------------------------------------------
def _complete_lines(data: bytes) -> list[bytes]:
    lines = data.split(b"\n")
    lines.pop()  # after the last newline: empty, or a torn (unacknowledged) batch
    return [ln for ln in lines if ln]


def _last_line(path: Path) -> bytes | None:
    """The last complete line of a JSONL file, reading backwards from the end."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        end = f.tell()
        buf = b""
        pos = end
        while pos > 0:
            step = min(1 << 16, pos)
            pos -= step
            f.seek(pos)
            buf = f.read(step) + buf
            cut = buf.rfind(b"\n")
            if cut < 0:
                continue
            complete = buf[:cut]  # drop a torn tail
            start = complete.rfind(b"\n")
            if start >= 0 or pos == 0:
                return complete[start + 1 :] or None
        return None


def _batch_line(path: Path, line: bytes) -> dict[str, Any]:
    try:
        return json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: unreadable log line ({e}); the log was edited by hand?") from None


#: ``active.jsonl`` path -> ((inode, size, mtime), its head): a server asks for the version many
#: times a request, and reading the file's last line (and parsing it) each time was a sixth of
#: a busy server's time. An append changes the size; a seal makes a new file (a new inode).
_HEADS: dict[str, tuple[tuple[int, int, int], Head]] = {}


def read_head(root: Path) -> Head:
    """Version and last sequence number of the log (0, 0 for an empty log)."""
    path = os.path.join(root, "log", ACTIVE)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    if st is not None:
        key = (st.st_ino, st.st_size, st.st_mtime_ns)
        hit = _HEADS.get(path)
        if hit is not None and hit[0] == key:
            return hit[1]
        active = Path(path)
        line = _last_line(active)
        if line:
            b = _batch_line(active, line)
            head = Head(int(b["version"]), int(b["first_seq"]) + int(b["n"]) - 1)
            _HEADS[path] = (key, head)
            return head
    segs = _segments(root)
    if not segs:
        return Head(0, 0)
    last = segs[-1]
    if last.suffix == ".parquet":
        meta = pq.read_schema(last).metadata or {}
        return Head(int(meta[META_LOG_LAST]), int(meta[META_LOG_SEQ]))
    line = _last_line(last)
    if not line:
        raise DatasetError(f"{last}: empty log segment")
    b = _batch_line(last, line)
    return Head(int(b["version"]), int(b["first_seq"]) + int(b["n"]) - 1)


def _jsonl_events(path: Path, after: int, upto: int | None, clip_id: str | None, review: bool) -> list[Event]:
    out: list[Event] = []
    needle = json.dumps(clip_id).encode() if clip_id is not None else None
    for line in _complete_lines(path.read_bytes()):
        if needle is not None and needle not in line:
            continue
        if review and b'"operation":"review"' not in line:
            continue
        b = _batch_line(path, line)
        v = int(b["version"])
        if v <= after or (upto is not None and v > upto):
            continue
        for e in b["events"]:
            if (clip_id is None or e["clip_id"] == clip_id) and (not review or e["operation"] == "review"):
                out.append(Event.from_json(e))
    return out


def _parquet_events(path: Path, after: int, upto: int | None, clip_id: str | None, review: bool) -> list[Event]:
    filters: list[tuple] = [("version", ">", after)]
    if review:
        filters.append(("operation", "=", "review"))
    if upto is not None:
        filters.append(("version", "<=", upto))
    if clip_id is not None:
        filters.append(("clip_id", "=", clip_id))
    t = pq.read_table(path, filters=filters)
    rows = t.to_pylist()
    for r in rows:
        r["old"] = json.loads(r["old"]) if r["old"] is not None else None
        r["new"] = json.loads(r["new"]) if r["new"] is not None else None
    return [Event.from_json(r) for r in rows]


def read_events(
    root: Path,
    *,
    after: int = 0,
    upto: int | None = None,
    clip_id: str | None = None,
    active: bool = True,
    review_only: bool = False,
) -> list[Event]:
    """Events of versions ``after < v <= upto`` (all when ``upto`` is None), in log order.

    ``clip_id`` keeps one clip's events (Parquet segments are read with a pushed-down
    filter, JSONL lines are skipped unless they mention the clip).
    """
    segs = _segments(root)
    out: list[Event] = []
    for i, p in enumerate(segs):
        last = _first_version(segs[i + 1]) - 1 if i + 1 < len(segs) else None
        if last is not None and last <= after:
            continue
        if upto is not None and _first_version(p) > upto:
            break
        out.extend(
            _parquet_events(p, after, upto, clip_id, review_only)
            if p.suffix == ".parquet"
            else _jsonl_events(p, after, upto, clip_id, review_only)
        )
    path = log_dir(root) / ACTIVE
    if active and path.exists():
        out.extend(_jsonl_events(path, after, upto, clip_id, review_only))
    out.sort(key=lambda e: e.seq)
    return out


def active_size(root: Path) -> int:
    """Bytes in ``active.jsonl``: compaction starts when it grows past a limit."""
    p = log_dir(root) / ACTIVE
    return p.stat().st_size if p.exists() else 0


# -- writing (caller holds the dataset lock) ----------------------------------------------
def _repair_active(path: Path) -> None:
    """Cut a torn last line (a batch whose writer was killed before it was acknowledged)."""
    if not path.exists():
        return
    size = path.stat().st_size
    if size == 0:
        return
    with open(path, "rb+") as f:
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return
        pos = size
        keep = 0
        while pos > 0:
            step = min(1 << 16, pos)
            pos -= step
            f.seek(pos)
            cut = f.read(step).rfind(b"\n")
            if cut >= 0:
                keep = pos + cut + 1
                break
        f.truncate(keep)
        os.fsync(f.fileno())


def seal_active(root: Path) -> None:
    """Rename ``active.jsonl`` to ``seg-<first>.jsonl`` (atomic; events are not rewritten)."""
    sync_deferred()  # what was appended is durable before it is sealed
    active = log_dir(root) / ACTIVE
    _repair_active(active)
    if not active.exists() or active.stat().st_size == 0:
        return
    first = _complete_lines(active.read_bytes())[0]
    v = int(_batch_line(active, first)["version"])
    os.replace(active, log_dir(root) / f"seg-{v:012d}.jsonl")
    _fsync_dir(log_dir(root))


def _fsync_dir(d: Path) -> None:
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def default_actor(actor: str | None = None) -> str:
    """Who makes a change: ``actor``, else ``$V2C_ACTOR``, else the login name.

    >>> default_actor("alice")
    'alice'
    """
    if actor:
        return actor
    if os.environ.get("V2C_ACTOR"):
        return os.environ["V2C_ACTOR"]
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name in a bare container
        return f"uid{os.getuid()}"


def stamp(
    changes: Iterable[Change], head: Head, *, command: str, actor: str, reason: str | None, base_version: int | None
) -> tuple[str, list[Event]]:
    """Number and stamp ``changes`` as the next batch after ``head``."""
    batch_id = uuid.uuid4().hex[:12]
    version = head.version + 1
    now = _now()
    # event id = batch id + sequence number: unique (batch ids are random, seqs never repeat)
    events = [
        Event(
            f"{batch_id}-{head.seq + 1 + i}",
            head.seq + 1 + i,
            now,
            actor,
            __version__,
            batch_id,
            version,
            command,
            c.clip_id,
            c.operation,
            c.field,
            c.old,
            c.new,
            base_version,
            reason,
        )
        for i, c in enumerate(changes)
    ]
    return batch_id, events


def append_batch(root: Path, events: list[Event]) -> None:
    """Append one stamped batch durably: a JSONL line, or a Parquet segment when it is big."""
    d = log_dir(root)
    d.mkdir(exist_ok=True)
    if len(events) > BULK_EVENTS:
        seal_active(root)  # keep segment names in log order
        _write_parquet_segment(d / f"seg-{events[0].version:012d}.parquet", events)
        return
    e0 = events[0]
    line = json.dumps(
        {
            "batch_id": e0.batch_id,
            "version": e0.version,
            "first_seq": e0.seq,
            "n": len(events),
            "events": [e.to_json() for e in events],
        },
        separators=(",", ":"),
        ensure_ascii=True,
    )
    path = d / ACTIVE
    _repair_active(path)
    created = not path.exists()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        data = memoryview((line + "\n").encode())
        while data:
            n = os.write(fd, data)
            data = data[n:]
        st = os.fstat(fd)
        # the next read_head of this file is then answered without reading its last line back
        _HEADS[str(path)] = ((st.st_ino, st.st_size, st.st_mtime_ns), Head(e0.version, events[-1].seq))
        if _defer_fsync(fd):
            fd = -1  # synced, and closed, by sync_deferred with the others of its group
        else:
            os.fsync(fd)
    finally:
        if fd >= 0:
            os.close(fd)
    if created:
        _fsync_dir(d)


# -- group commit: one fsync for the batches a thread appends in a row ------------------------
_DEFERRED = threading.local()  # .fds: open descriptors of appended, not yet synced, log files


@contextlib.contextmanager
def deferred_fsync() -> Iterator[None]:
    """In this thread, batches appended meanwhile share one ``fsync`` at the end (group commit,
    :mod:`.group`): the caller holds the dataset lock throughout and acknowledges none of them
    before this block has ended. A seal or a snapshot written meanwhile syncs first, so neither
    ever runs ahead of the durable log."""
    _DEFERRED.fds = []
    try:
        yield
    finally:
        try:
            sync_deferred()
        finally:
            _DEFERRED.fds = None


def _defer_fsync(fd: int) -> bool:
    fds = getattr(_DEFERRED, "fds", None)
    if fds is None:
        return False
    fds.append(fd)
    return True


def sync_deferred() -> None:
    """``fsync`` (and close) what this thread appended since it last synced (a no-op outside
    :func:`deferred_fsync`). One ``fsync`` per file: the descriptors of a group are all of
    ``active.jsonl`` (a seal syncs first), and an fsync makes all of a file's writes durable,
    whichever descriptor made them."""
    fds = getattr(_DEFERRED, "fds", None)
    if not fds:
        return
    _DEFERRED.fds = []
    try:
        last_of = {os.fstat(fd).st_ino: fd for fd in fds}
        for fd in last_of.values():
            os.fsync(fd)
    finally:
        for fd in fds:
            os.close(fd)


def _write_parquet_segment(path: Path, events: list[Event]) -> None:
    sch = get_schema("log")
    dumps = json.JSONEncoder(separators=(",", ":")).encode
    cols: dict[str, list] = {n: [] for n in sch.names}
    for e in events:
        for n in sch.names:
            v = getattr(e, n)
            cols[n].append(v if n not in ("old", "new") or v is None else dumps(v))
    t = pa.Table.from_pydict(cols, schema=sch.arrow)
    # clip order: one clip's history sits in one row group, found through the statistics
    t = t.sort_by([("clip_id", "ascending"), ("seq", "ascending")])
    meta = {
        **(t.schema.metadata or {}),
        META_LOG_FIRST: str(events[0].version).encode(),
        META_LOG_LAST: str(events[-1].version).encode(),
        META_LOG_SEQ: str(events[-1].seq).encode(),
    }
    t = t.replace_schema_metadata(meta)
    atomic_write_with(
        path, lambda tmp: pq.write_table(t, tmp, compression="zstd", row_group_size=4096), suffix=".parquet"
    )
    _fsync_dir(path.parent)


__all__ = [
    "Head",
    "default_actor",
    "read_head",
    "read_events",
    "append_batch",
    "stamp",
    "seal_active",
    "active_size",
    "log_dir",
]
