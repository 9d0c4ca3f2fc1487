"""Replaying events onto a manifest table: snapshot + log = current state.

Replay is vectorised: events are first folded per clip in Python (O(events)), then each
changed column is patched with one ``replace_with_mask`` and deleted rows are filtered
out, so replaying 10,000 edits onto 1,000,000 clips costs about one column copy each.

A server applies its writes one at a time, a cell or two each: a column copy per write
(about 0.5 ms at 11,000 clips) was the largest share of a write's own work. A few cells are
patched by slicing the column around them instead (no copy: the column gains chunks, and is
copied into one again once it holds :data:`MAX_CHUNKS`), and a caller that keeps the row
positions of the clip ids passes them (``index``) instead of a probe of every id.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..schemas import get_schema
from .events import Event

#: cells of one column patched by slicing (more: one ``replace_with_mask`` copy)
FEW_CELLS = 8
#: a column patched by slicing is copied into one chunk again when it holds this many
MAX_CHUNKS = 64


@dataclass
class ClipState:
    """The net effect of events on one clip: ``row`` (whole row, created/replaced),
    ``delta`` (fields set on the snapshot's row) or ``gone`` (deleted)."""

    row: dict[str, Any] | None = None
    delta: dict[str, Any] = field(default_factory=dict)
    gone: bool = False


def inverse(events: Iterable[Event]) -> list[Event]:
    """The events that undo ``events`` (in reverse order, old and new swapped).

    >>> from v2c_data.journal.events import Event
    >>> e = Event("e", 1, "t", "a", "0", "b", 1, "edit", "v_1", "update", "end_frame", 9, 12, 0, None)
    >>> (inverse([e])[0].old, inverse([e])[0].new)
    (12, 9)
    """
    out = []
    for e in reversed(list(events)):
        out.append(
            Event(
                e.event_id,
                e.seq,
                e.time,
                e.actor,
                e.tool_version,
                e.batch_id,
                e.version,
                e.command,
                e.clip_id,
                e.operation,
                e.field,
                e.new,
                e.old,
                e.base_version,
                e.reason,
            )
        )
    return out


def fold(events: Iterable[Event], *, review: bool) -> dict[str, ClipState]:
    """Net state per clip of the clip events (``review=False``) or review events (``True``)."""
    states: dict[str, ClipState] = {}
    for e in events:
        if e.is_review != review:
            continue
        st = states.get(e.clip_id)
        if st is None:
            st = states[e.clip_id] = ClipState()
        kind = e.kind
        if kind == "create":
            states[e.clip_id] = ClipState(row=dict(e.new))
        elif kind == "delete":
            states[e.clip_id] = ClipState(gone=True)
        elif st.row is not None:
            st.row[e.field] = e.new
        elif st.gone and not review:
            continue  # a field set on a deleted clip cannot happen in a valid log; ignore it
        else:
            st.gone = False
            st.delta[e.field] = e.new
    return states


def apply_events(
    table: pa.Table, events: Iterable[Event], schema_name: str, index: Mapping[str, int] | None = None
) -> pa.Table:
    """``table`` (a manifest at some version) with ``events`` replayed in order.

    For ``reviews`` a field set on a clip without a row creates the row (status
    ``unreviewed`` until set). ``index``, when given, maps every clip id of ``table`` to its
    row (what :class:`~v2c_data.journal.live.Live` keeps).
    """
    review = schema_name == "reviews"
    states = fold(events, review=review)
    if not states:
        return table
    sch = get_schema(schema_name)
    pk = sch.primary_key
    ids = list(states)
    # hash the few touched ids and probe the table's ids (hashing a million ids costs 10x more)
    if index is not None:
        pos = [index.get(c) for c in ids]
    else:
        table_ids = table.column(pk)
        hit = np.flatnonzero(pc.is_in(table_ids, value_set=pa.array(ids, pa.string())).to_numpy(zero_copy_only=False))
        where = dict(zip(table_ids.take(pa.array(hit, pa.int64())).to_pylist(), hit.tolist()))
        pos = [where.get(c) for c in ids]
    n = table.num_rows
    updates: dict[str, list[tuple[int, Any]]] = {}
    deleted: list[int] = []
    created: list[dict[str, Any]] = []
    for cid, p in zip(ids, pos):
        st = states[cid]
        if p is None:
            if st.row is not None:
                created.append(st.row)
            elif review and not st.gone:
                created.append({"clip_id": cid, "status": "unreviewed", **st.delta})
            continue
        if st.gone:
            deleted.append(p)
            continue
        fields = st.row if st.row is not None else st.delta
        for k, v in fields.items():
            if k != pk:
                updates.setdefault(k, []).append((p, v))
    out = table
    for name, pairs in updates.items():
        pairs.sort(key=lambda x: x[0])
        i = out.schema.get_field_index(name)
        f = out.schema.field(name)
        repl = pa.array([v for _, v in pairs], type=f.type)
        if len(pairs) <= FEW_CELLS:
            col = _patched(out.column(i), [p for p, _ in pairs], repl)
        else:
            mask = np.zeros(n, dtype=bool)
            mask[[p for p, _ in pairs]] = True
            col = pc.replace_with_mask(out.column(i).combine_chunks(), pa.array(mask), repl)
        out = out.set_column(i, f, col)
    if deleted:
        keep = np.ones(n, dtype=bool)
        keep[deleted] = False
        out = out.filter(pa.array(keep))
    if created:
        # new rows as a chunk of their own (a server creates a review row per first review),
        # copied into one chunk once there are many
        out = pa.concat_tables([out, sch.table_from_rows(created)])
        if out.num_columns and out.column(0).num_chunks > MAX_CHUNKS:
            out = out.combine_chunks()
    return out


def _patched(col: pa.ChunkedArray, rows: list[int], values: pa.Array) -> pa.ChunkedArray:
    """``col`` with ``values`` at the sorted positions ``rows``: the slices around them and the
    new values as chunks (nothing copied), one chunk again once there are too many.

    >>> _patched(pa.chunked_array([[1, 2, 3]]), [1], pa.array([9])).to_pylist()
    [1, 9, 3]
    """
    chunks: list[pa.Array] = []
    at = 0
    for k, r in enumerate(rows):
        if r > at:
            chunks += col.slice(at, r - at).chunks
        if r >= at:
            chunks.append(values.slice(k, 1))
            at = r + 1
    chunks += col.slice(at).chunks
    out = pa.chunked_array([c for c in chunks if len(c)], type=col.type)
    return pa.chunked_array([out.combine_chunks()], type=col.type) if out.num_chunks > MAX_CHUNKS else out
