"""Compaction: seal the active log file and make sure the snapshot files are current.

Every commit already rewrites the snapshot files, so compaction only renames
``active.jsonl`` to a sealed segment (events are never rewritten) and rewrites a snapshot
that a killed writer left behind the log. Commits seal automatically once the active file
passes :data:`v2c_data.journal.commit.COMPACT_BYTES`. The caller holds the dataset lock.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from .live import live
from .log import read_head, seal_active
from .snapshot import LOGGED, snapshot_path, snapshot_version, write_snapshot


def compact(root: Path) -> dict[str, Any]:
    """Seal the log's active file; rewrite snapshots older than the log.

    Returns ``{"version", "seconds", "written": [...]}``.
    """
    t0 = time.perf_counter()
    written = []
    head = read_head(root)
    for name in LOGGED:
        p = snapshot_path(root, name)
        lv = live(root, name)
        if (p.exists() and snapshot_version(p) >= lv.changed_at) or (
            not p.exists() and lv.table().num_rows == 0 and name == "reviews"
        ):
            continue
        write_snapshot(root, name, lv.table(), head.version, lv.retired)
        written.append(name)
    seal_active(root)
    for name in LOGGED:
        live(root, name).resync()
    return {"version": head.version, "seconds": time.perf_counter() - t0, "written": written}
