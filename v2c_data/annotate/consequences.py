"""What else an edit changes: the action of a changed command (as tag-actions derives it),
a cut clip file made stale by changed frames."""

from __future__ import annotations

from typing import Any

from ..actions.tag import action_ids, derive_tags
from ..constants import STALE_CLIP as STALE
from ..dataset import Dataset
from .errors import EditRefused


def checked_action(ds: Dataset, action: str, clip_id: str | None = None) -> tuple[str, int | None]:
    """``(action, action_id)`` for an action class the dataset knows, else EditRefused."""
    ids = action_ids(ds)
    if not ids:
        raise EditRefused(f"{ds.root}: no action classes yet; run 'v2c-data tag-actions' first", clip_id)
    if action not in ids:
        shown = ", ".join(sorted(ids)[:12]) + (" ..." if len(ids) > 12 else "")
        raise EditRefused(
            f"unknown action class {action!r} (classes: {shown}); new classes come from tag-actions --override", clip_id
        )
    return action, ids[action]


def retag(ds: Dataset, commands: list[str]) -> dict[str, dict[str, Any]]:
    """Verb, action, action_id and pos_tags of each command, as tag-actions would set them
    (:func:`v2c_data.actions.tag.derive_tags`); empty when the dataset was never tagged."""
    return derive_tags(ds, commands)


def range_consequences(old: dict[str, Any], new: dict[str, Any]) -> None:
    """Mark ``new`` stale when its frames changed and segment had cut or checked the clip."""
    if (old["start_frame"], old["end_frame"]) == (new["start_frame"], new["end_frame"]):
        return
    if old.get("end_frame_original") is not None:
        new["end_frame_original"] = None  # a person set the end: no longer a clamped annotation
    if old.get("clip_path") is not None or old.get("clip_status") is not None:
        new["clip_status"] = STALE
        new["clip_reason"] = (
            f"frames edited from {old['start_frame']}-{old['end_frame']} to "
            f"{new['start_frame']}-{new['end_frame']}; rerun segment (and extract-features)"
        )
