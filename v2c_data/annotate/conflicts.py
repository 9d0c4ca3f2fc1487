"""Field-level conflict checks for edits made against a ``base_version``.

An edit is refused only where a field it asks to change was changed by another writer
since its base (three-way: unless both set the same value), or the clip was created or
deleted since. Fields the stages derive (cut file, frame count, clip status, verb, POS
tags, split …) never make a person's edit stale: an edit of the command made while
``segment`` cuts the clip's file is acknowledged, and both results stay.
"""

from __future__ import annotations

from typing import Any, Iterable

from ..dataset import Dataset
from ..journal import Event, Live, live
from .errors import EditRefused, StaleEditError

#: Fields the stages derive (segment, tag-actions, split); a change of them is no conflict for a person.
STAGE_FIELDS = frozenset(
    {
        "clip_path",
        "clip_frames",
        "clip_status",
        "clip_reason",
        "end_frame_original",
        "verb",
        "pos_tags",
        "action_id",
        "split",
        "released_split",
    }
)
#: What a reviewer looks at: a change of these since the reviewer's base makes a review stale.
SEEN_FIELDS = ("start_frame", "end_frame", "command", "action", "video_id")


def _checked_base(lv: Live, clip_id: str, base_version: Any) -> int:
    if base_version is None:
        raise EditRefused("an edit needs the base_version it read (current_version() when it read the clip)", clip_id)
    if isinstance(base_version, bool) or not isinstance(base_version, int) or base_version < 0:
        raise EditRefused(f"base_version {base_version!r} is not a version number", clip_id)
    if base_version > lv.version:
        raise EditRefused(f"base_version {base_version} is newer than the dataset (version {lv.version})", clip_id)
    return base_version


def _conflicting(
    events: Iterable[Event], fields: frozenset[str] | None, row: dict[str, Any] | None, wanted: dict[str, Any]
) -> list[Event]:
    out = []
    for e in events:
        if e.field is None:
            out.append(e)  # created or deleted since
        elif e.field in STAGE_FIELDS and e.field not in wanted:
            continue
        elif fields is None or e.field in fields:
            if e.field in wanted and row is not None and row.get(e.field) == wanted[e.field]:
                continue  # both set the same value
            out.append(e)
    return out


def check_base(
    ds: Dataset,
    lv: Live,
    clip_id: str,
    base_version: int | None,
    wanted: dict[str, Any],
    *,
    review: bool = False,
    whole_clip: bool = False,
) -> None:
    """Refuse (:class:`StaleEditError`) when another writer changed what this edit changes.

    ``wanted`` maps the fields the user asks to change to their new values; with
    ``whole_clip`` (delete, merge) any change of a field a person sets conflicts; with
    ``review`` any change of what a reviewer sees (:data:`SEEN_FIELDS`) or of the review.
    """
    base = _checked_base(lv, clip_id, base_version)
    since = lv.events_since(base, clip_id)
    row = lv.row(clip_id) if since else None  # only a change since the base needs the row
    fields = frozenset(SEEN_FIELDS) if review else (None if whole_clip else frozenset(wanted))
    later = _conflicting(since, fields, row, wanted)
    if review:
        later += live(ds.root, "reviews").events_since(base, clip_id)
        later.sort(key=lambda e: e.seq)
    if not later:
        return
    last = later[-1]
    f = next((e.field for e in reversed(later) if e.field in wanted), None) or last.field
    theirs = (row or {}).get(f) if f and not last.is_review and row is not None else last.new
    raise StaleEditError(
        clip_id,
        f,
        base_version=base,
        current_version=last.version,
        yours=wanted.get(f) if f else None,
        theirs=theirs,
        changed_by=last.actor,
    )
