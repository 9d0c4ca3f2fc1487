"""The story of a dataset or one clip, from the log."""

from __future__ import annotations

import os

from ..dataset import Dataset
from ..journal import Event, read_events, resolve_version
from ..journal.live import events_after


def history(
    ds: Dataset | str | os.PathLike,
    clip_id: str | None = None,
    *,
    since: int | str | None = None,
    batch: str | None = None,
) -> list[Event]:
    """Events of ``clip_id`` (all clips when None) after version ``since`` (number or name), in order.

    ``batch`` keeps one batch. Reading one clip's history touches only the log, never the
    manifests; sealed Parquet segments are read with a pushed-down clip filter.
    """
    ds = Dataset.coerce(ds)
    after = resolve_version(ds.root, since) if since is not None else 0
    # a process that follows the dataset (a server) has the recent events in memory already
    events = events_after(ds.root, after, clip_id)
    if events is None:
        events = read_events(ds.root, after=after, clip_id=clip_id)
    if batch is not None:
        events = [e for e in events if e.batch_id == batch]
    return events
