"""Layer 2 of the storage stack: the journal of the logged manifests (``clips``, ``reviews``).

Bottom to top: :mod:`.events` (one event per field change, with actor and reason) →
:mod:`.log` (``DS/log/``: the append-only JSONL file and sealed segments) → :mod:`.replay`
(events applied to a table) → :mod:`.snapshot` (``clips.parquet`` / ``reviews.parquet``,
the current state) → :mod:`.live` (the current state kept in memory) → :mod:`.commit`
(one batch: log, then snapshot files; the three-way merge) → :mod:`.versions` (the state
at a version, version names, diffs) and :mod:`.compaction`.

The journal works on a dataset directory (a ``Path``) and knows nothing of
:class:`v2c_data.Dataset`, which sits on top of it and holds the lock around each commit.
"""

from __future__ import annotations

from .commit import COMPACT_BYTES, Merged, commit_changes, merge_changes, table_changes
from .compaction import compact
from .events import EVENT_FIELDS, REVIEW_OPERATION, Change, EditResult, Event
from .live import Live, live
from .log import read_events, read_head
from .snapshot import LOGGED
from .versions import VersionDiff, diff, head_version, name_version, resolve_version, state_at, version_names

__all__ = [
    "COMPACT_BYTES",
    "Merged",
    "commit_changes",
    "merge_changes",
    "table_changes",
    "compact",
    "EVENT_FIELDS",
    "REVIEW_OPERATION",
    "Change",
    "EditResult",
    "Event",
    "Live",
    "live",
    "read_events",
    "read_head",
    "LOGGED",
    "VersionDiff",
    "diff",
    "head_version",
    "name_version",
    "resolve_version",
    "state_at",
    "version_names",
]
