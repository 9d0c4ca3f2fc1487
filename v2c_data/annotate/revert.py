"""Undo: a batch's inverse as a new batch, or the whole dataset back to a version or tag.

Nothing is rewritten: a revert is one more batch in the log (command ``revert``), so it can
be reverted itself.
"""

from __future__ import annotations

import os
from typing import Any

from ..dataset import Dataset
from ..journal import Change, EditResult, Live, live, read_events, resolve_version, state_at, table_changes
from ..journal.group import queued
from .actor import resolve_actor
from .errors import EditRefused, StaleEditError
from .rules import check_clip
from .text import checked_text


@queued
def undo_batch(
    ds: Dataset | str | os.PathLike, batch_id: str, *, actor: str | None = None, reason: str = "undo"
) -> EditResult:
    """Undo one batch. Refused (StaleEditError) when a later batch changed the same fields."""
    ds = Dataset.coerce(ds)
    why = checked_text(reason, "reason")
    who = resolve_actor(actor)
    with ds.lock():
        events = [e for e in read_events(ds.root) if e.batch_id == batch_id]
        if not events:
            raise EditRefused(f"{ds.root}: no batch {batch_id!r} in the log (see 'v2c-data history')")
        clips, reviews = live(ds.root, "clips"), live(ds.root, "reviews")
        head = clips.version
        changes: list[Change] = []
        for e in reversed(events):
            lv = reviews if e.is_review else clips
            row = lv.row(e.clip_id)
            if e.kind == "set":
                now = (row or {}).get(e.field) if row is not None else None
                if now != e.new:
                    raise StaleEditError(
                        e.clip_id, e.field, base_version=e.version, current_version=head, yours=e.old, theirs=now
                    )
                changes.append(Change(e.clip_id, "review" if e.is_review else "revert", e.field, e.new, e.old))
            elif e.kind == "create":
                if row is None:
                    raise StaleEditError(
                        e.clip_id,
                        None,
                        base_version=e.version,
                        current_version=head,
                        yours="delete",
                        theirs="already deleted",
                    )
                changes.append(Change(e.clip_id, "review" if e.is_review else "revert", None, row, None))
            else:
                if row is not None and not e.is_review:
                    raise StaleEditError(
                        e.clip_id,
                        None,
                        base_version=e.version,
                        current_version=head,
                        yours="restore",
                        theirs="exists again",
                    )
                changes.append(Change(e.clip_id, "review" if e.is_review else "revert", None, None, e.old))
        _check_undone(ds, clips, batch_id, changes)
        return ds.commit(changes, command="revert", actor=who, reason=f"{why} (batch {batch_id})", base_version=head)


def _check_undone(ds: Dataset, clips: Live, batch_id: str, changes: list[Change]) -> None:
    """Refuse an undo whose clips would break the clip rules (an edit does, an undo must too):
    a start moved since past the end it restores, a restored clip overlapping a newer one."""
    after: dict[str, dict[str, Any] | None] = {}
    for c in changes:
        if c.operation == "review":
            continue
        if c.field is None:
            after[c.clip_id] = dict(c.new) if c.new is not None else None
        else:
            row = after.get(c.clip_id) or dict(clips.row(c.clip_id) or {})
            row[c.field] = c.new
            after[c.clip_id] = row
    kept = {cid: r for cid, r in after.items() if r is not None}
    for cid, row in kept.items():
        old = clips.row(cid)
        try:
            check_clip(
                clips,
                ds.root,
                row,
                held=[(old["start_frame"], old["end_frame"])] if old else [],
                ignore=[c for c in after if c != cid],
            )
            for other, o in kept.items():  # the clips this undo changes, in their new places
                if (
                    other != cid
                    and o["video_id"] == row["video_id"]
                    and o.get("track") == row.get("track")
                    and o["start_frame"] < row["end_frame"]
                    and row["start_frame"] < o["end_frame"]
                ):
                    raise EditRefused(f"clip {cid} would overlap clip {other}, also restored", cid)
        except EditRefused as e:
            raise EditRefused(f"batch {batch_id} is not undone: {e}", cid) from None


def revert(
    ds: Dataset | str | os.PathLike,
    *,
    batch: str | None = None,
    to: int | str | None = None,
    actor: str | None = None,
    reason: str = "revert",
) -> EditResult:
    """Undo one ``batch``, or bring clips and reviews back ``to`` a version or tag.

    ``to``: one batch whose events turn the current state into the state at that version,
    so exporting afterwards gives exactly what exporting at that version gives.
    """
    if (batch is None) == (to is None):
        raise EditRefused("revert needs exactly one of batch= or to=")
    if batch is not None:
        return undo_batch(ds, batch, actor=actor, reason=reason)
    ds = Dataset.coerce(ds)
    why = checked_text(reason, "reason")
    who = resolve_actor(actor)
    with ds.lock():
        v = resolve_version(ds.root, to)
        target: dict[str, Any] = {"clips": state_at(ds.root, "clips", v), "reviews": state_at(ds.root, "reviews", v)}
        changes = table_changes(live(ds.root, "clips").table(), target["clips"], "clips", "revert")
        changes += table_changes(live(ds.root, "reviews").table(), target["reviews"], "reviews", "revert")
        return ds.commit(changes, command="revert", actor=who, reason=f"{why} (to version {v})", base_version=None)
