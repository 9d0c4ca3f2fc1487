"""``import --update``: the changes a tool's file (Label Studio, ELAN, VIA …) makes to clips
that exist, applied as audited edits, checked as ``edit`` checks them, all before anything
is written, in one batch with the import.

The importer (layer 4, :mod:`v2c_data.annotations.importer`) finds the differences; this
module (the edit operations' layer) is the :data:`~v2c_data.annotations.importer.Updater`
it hands them to.

>>> from v2c_data.examples import example_dataset
>>> import pathlib, tempfile
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n")
>>> f = pathlib.Path(tempfile.mkdtemp()) / "train.txt"
>>> _ = f.write_text("v_1\\n0 8\\nwait\\n\\n")
>>> import_with_updates(root, [f], "iit-v2c", actor="ann", reason="end fixed").updated
1
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Sequence

from ..annotations.importer import ImportResult, import_annotations
from ..dataset import Dataset
from ..errors import AnnotationError, Location
from ..journal.live import live
from .actor import resolve_actor
from .errors import EditRefused
from .ops import plan_updates
from .text import checked_text


def import_with_updates(
    dataset: Dataset | str | os.PathLike,
    files: Sequence[str | os.PathLike],
    fmt: str,
    *,
    actor: str | None = None,
    reason: str | None = None,
    **options: Any,
) -> ImportResult:
    """:func:`~v2c_data.annotations.importer.import_annotations` of ``files`` where the changes
    the files make to existing clips (frames, command, action class, split) are applied as
    audited edits by ``actor`` with ``reason`` instead of refused. ``options``: the importer's."""
    who = resolve_actor(actor)
    why = checked_text(reason or f"import --update from {', '.join(Path(f).name for f in files)}", "reason")

    def updater(
        ds: Dataset, updates: dict[str, dict[str, Any]], where: dict[str, tuple[Location, str]]
    ) -> Callable[[], None]:
        changes = planned_updates(ds, updates, where, who)
        return lambda: ds.commit(changes, command="import", actor=who, reason=why) if changes else None

    return import_annotations(dataset, files, fmt, updater=updater, **options)


def planned_updates(
    ds: Dataset, updates: dict[str, dict[str, Any]], where: dict[str, tuple[Location, str]], who: str
) -> list[Any]:
    """The edits an update makes, all checked first: a refusal is a problem naming the file's place.
    Call under ``ds.lock()``."""
    problems = []
    for cid, want in updates.items():
        for k in ("video_id", "released_split"):
            if k in want:
                loc, at = where[cid]
                problems.append(
                    (
                        loc,
                        f"{at}clip {cid}: the file gives it another {k} ({want[k]!r}); an import does "
                        "not move a clip to another video or change what was released (add a clip "
                        "of that video instead, or edit the split)",
                    )
                )
    if problems:
        raise AnnotationError(problems)
    try:
        return plan_updates(ds, live(ds.root), updates, who)
    except EditRefused as e:
        loc, at = where.get(e.clip_id or "", (Location(str(ds.root)), ""))
        raise AnnotationError([(loc, f"{at}{e}")]) from None


__all__ = ["import_with_updates", "planned_updates"]
