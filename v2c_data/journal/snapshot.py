"""Snapshots: ``clips.parquet`` / ``reviews.parquet``, the current state, tagged with the log version they hold.

Every commit rewrites the snapshot of each manifest it changed (atomic replace), so the
files are what any outside reader (pandas, DuckDB, polars, ``datasets``) should see.
"""
from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..parquet import read_parquet_checked, write_parquet_checked
from ..errors import SchemaError
from ..schemas import META_LOG_VERSION, get_schema

#: The manifests kept as snapshot + log (the one list of them): every commit rewrites their files.
LOGGED = ("clips", "reviews")
SNAPSHOTS = LOGGED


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
        raise SchemaError(f"{path}: not a readable Parquet file ({e}); restore it or rerun the command that "
                          "writes it") from None
    get_schema(name).check_file_schema(schema, str(path))


def read_snapshot(root: Path, name: str) -> tuple[pa.Table, int]:
    """The snapshot table (validated) and its version; an empty table at version 0 when absent."""
    path = snapshot_path(root, name)
    if not path.exists():
        return get_schema(name).arrow.empty_table(), 0
    version = snapshot_version(path)
    return read_parquet_checked(path, name), version


def write_snapshot(root: Path, name: str, table: pa.Table, version: int) -> pa.Table:
    """Write ``table`` atomically as the snapshot of ``name`` at ``version``."""
    sch = get_schema(name)
    meta = {**(sch.arrow.metadata or {}), META_LOG_VERSION: str(version).encode()}
    # write_parquet_checked conforms the table and sets the metadata: once is enough.
    # keys are unique by construction: checked when a table is committed, kept by replay
    return write_parquet_checked(snapshot_path(root, name), table, name, metadata=meta, check_keys=False)
