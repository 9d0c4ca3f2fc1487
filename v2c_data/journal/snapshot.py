"""Snapshots: ``clips.parquet`` / ``reviews.parquet``, the current state, tagged with the log version they hold.

Every commit rewrites the snapshot of each manifest it changed (atomic replace), so the
files are what any outside reader (pandas, DuckDB, polars, ``datasets``) should see.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Iterable

import pyarrow as pa
import pyarrow.parquet as pq

from ..parquet import read_parquet_checked, write_parquet_checked
from ..errors import SchemaError
from ..schemas import META_LOG_VERSION, get_schema
from .log import sync_deferred

#: The manifests kept as snapshot + log (the one list of them): every commit rewrites their files.
LOGGED = ("clips", "reviews")
SNAPSHOTS = LOGGED


#: Parquet metadata key of ``clips.parquet``: the ids of every clip deleted in the log up to the
#: snapshot's version (JSON list). Ids are never reused, so a new clip's id must avoid these as well
#: as the current ones; keeping them here spares a scan of the whole log at every start.
META_RETIRED = b"v2c.retired_clip_ids"


def snapshot_path(root: Path, name: str) -> Path:
    return Path(root) / f"{name}.parquet"


def snapshot_version(path: Path) -> int:
    """The log version a snapshot holds; 0 for a file written before the log existed."""
    try:
        meta = pq.read_schema(path).metadata or {}
    except (pa.ArrowInvalid, OSError):
        return 0  # read_parquet_checked reports the broken file properly
    v = meta.get(META_LOG_VERSION)
    return int(v) if v and v.isdigit() else 0


def check_snapshot_file(root: Path, name: str) -> None:
    """Refuse a snapshot file replaced by something else (another manifest, a newer schema, junk)."""
    path = snapshot_path(root, name)
    if not path.exists():
        return
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise SchemaError(
            f"{path}: not a readable Parquet file ({e}); restore it or rerun the command that writes it"
        ) from None
    get_schema(name).check_file_schema(schema, str(path))


def read_snapshot(root: Path, name: str) -> tuple[pa.Table, int]:
    """The snapshot table (validated) and its version; an empty table at version 0 when absent."""
    path = snapshot_path(root, name)
    if not path.exists():
        return get_schema(name).arrow.empty_table(), 0
    version = snapshot_version(path)
    return read_parquet_checked(path, name), version


def snapshot_retired(path: Path) -> set[str] | None:
    """The deleted clip ids a ``clips`` snapshot records; None for a file written before they were
    recorded (the caller then reads them from the log)."""
    try:
        meta = pq.read_schema(path).metadata or {}
    except (pa.ArrowInvalid, OSError):
        return None
    raw = meta.get(META_RETIRED)
    if raw is None:
        return None
    try:
        ids = json.loads(raw)
    except ValueError:
        return None
    return {str(i) for i in ids} if isinstance(ids, list) else None


def write_snapshot(
    root: Path, name: str, table: pa.Table, version: int, retired: Iterable[str] | None = None
) -> pa.Table:
    """Write ``table`` atomically as the snapshot of ``name`` at ``version`` (``retired``: the
    deleted clip ids up to that version, recorded in a ``clips`` snapshot)."""
    sync_deferred()  # never ahead of the durable log (group commit, :mod:`.group`)
    # write_parquet_checked conforms the table and sets the metadata: once is enough.
    # keys are unique by construction: checked when a table is committed, kept by replay
    return write_parquet_checked(
        snapshot_path(root, name), table, name, metadata=_meta(name, version, retired), check_keys=False
    )


def _meta(name: str, version: int, retired: Iterable[str] | None) -> dict[bytes, bytes]:
    meta = {**(get_schema(name).arrow.metadata or {}), META_LOG_VERSION: str(version).encode()}
    if name == "clips":
        meta[META_RETIRED] = json.dumps(sorted(retired or ())).encode()
    return meta


def stage_snapshot(root: Path, name: str, table: pa.Table, version: int, retired: Iterable[str] | None = None) -> Path:
    """Write the snapshot of ``name`` at ``version`` beside the real one (durable, not yet in
    place) without holding the dataset lock: what takes time (a 100,000-row file) is done while
    others commit. The caller has read ``table`` and ``version`` under the lock, where the log
    up to ``version`` is durable; :func:`install_snapshot` puts it in place, under the lock."""
    final = snapshot_path(root, name)
    staged = final.with_name(f".{final.name}.{os.getpid()}.{threading.get_ident()}.staged.parquet")
    write_parquet_checked(staged, table, name, metadata=_meta(name, version, retired), check_keys=False)
    return staged


def install_snapshot(root: Path, name: str, staged: Path, version: int) -> bool:
    """Under the dataset lock: the staged snapshot replaces the real one, unless that one is
    at ``version`` or newer already (another writer rewrote it meanwhile); the staged file is
    gone either way. Whether it was put in place."""
    final = snapshot_path(root, name)
    if final.exists() and snapshot_version(final) >= version:
        staged.unlink(missing_ok=True)
        return False
    os.replace(staged, final)
    return True
