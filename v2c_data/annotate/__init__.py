"""Annotation management: audited edits, versions, review states and agreement.

Every change to a dataset's clips goes through this one API (the CLI, the review page,
scripts, and the bulk commands ``import`` / ``segment`` / ``tag-actions`` / ``split``). A
change is a **batch** of events appended to the dataset's log (``DS/log/``, format in
``schemas/log.json``); one batch = one user action = one undo unit = one new dataset
**version**. ``clips.parquet`` (and ``reviews.parquet``) are a *snapshot* that records the
version it holds; the current clips are the snapshot plus the events since, replayed.
:meth:`v2c_data.Dataset.read` returns exactly that, so every command sees every edit.

Edits are optimistic: each carries the ``base_version`` it read. When another writer has
changed the same field of the same clip since, the edit is refused with
:class:`StaleEditError` (both values shown); edits of different clips or fields never
conflict, nor do the fields stages derive (:mod:`.conflicts`). The dataset lock is held
only while the commit is written, so edits never wait for a stage.

>>> from v2c_data.examples import example_dataset
>>> root = example_dataset("v_1\\n0 9\\nrighthand carry spatula\\n\\n")
>>> from v2c_data import Dataset
>>> ds = Dataset.open(root)
>>> v = current_version(ds)
>>> r = edit_clip(ds, "v_1", end=12, base_version=v, actor="ann", reason="boundary late")
>>> r.version == v + 1, ds.read("clips").column("end_frame").to_pylist()
(True, [12])
>>> [e.field for e in history(ds, "v_1") if e.operation == "update"]
['end_frame']
"""

from __future__ import annotations

from .errors import StaleEditError, EditRefused
from ..journal import Event, EditResult
from .versions import (
    current_version,
    read_clips,
    read_reviews,
    resolve_version,
    tag,
    tags,
    name_a_version,
    VersionDiff,
    diff,
    compact,
    at_version,
)
from .ops import add_clip, delete_clip, edit_clip, merge_clips, relabel, split_clip, parse_map_file
from .history import history
from .revert import revert, undo_batch
from .review import REVIEW_STATUSES, accept, reject, review_queue, review_progress, set_review
from .bulk import commit_clips
from .actor import resolve_actor
from .agree import Agreement, AgreementReport, agreement, cohen_kappa, temporal_iou
from .imports import import_with_updates

__all__ = [
    "import_with_updates",
    "StaleEditError",
    "EditRefused",
    "Event",
    "EditResult",
    "current_version",
    "read_clips",
    "read_reviews",
    "resolve_version",
    "tag",
    "tags",
    "name_a_version",
    "VersionDiff",
    "diff",
    "at_version",
    "edit_clip",
    "add_clip",
    "delete_clip",
    "split_clip",
    "merge_clips",
    "relabel",
    "parse_map_file",
    "history",
    "revert",
    "undo_batch",
    "REVIEW_STATUSES",
    "accept",
    "reject",
    "review_queue",
    "review_progress",
    "set_review",
    "commit_clips",
    "compact",
    "resolve_actor",
    "Agreement",
    "AgreementReport",
    "agreement",
    "cohen_kappa",
    "temporal_iou",
]
