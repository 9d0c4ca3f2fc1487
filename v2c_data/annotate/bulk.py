"""Alias kept for callers of the old name: a bulk change of the clips is a table commit.

Use :meth:`v2c_data.Dataset.commit_table` (with ``base`` / ``base_version`` when the work
was done without the lock).
"""

from __future__ import annotations

from typing import Any

import pyarrow as pa

from ..dataset import Dataset


def commit_clips(
    ds: Dataset, table: pa.Table | Any, *, command: str, actor: str | None = None, reason: str | None = None
) -> pa.Table:
    """Make ``table`` the clips (one logged batch, labelled ``command``); returns the table now.

    >>> import tempfile
    >>> from v2c_data.schemas import get_schema
    >>> ds = Dataset.create(tempfile.mkdtemp() + "/x")
    >>> row = {"clip_id": "v_1", "video_id": "v", "start_frame": 0, "end_frame": 9, "command": "wait",
    ...        "source_format": "csv", "source_file": "a.csv", "source_line": 2}
    >>> commit_clips(ds, get_schema("clips").table_from_rows([row]), command="import").num_rows
    1
    """
    return ds.commit_table("clips", table, command=command, actor=actor, reason=reason).table
