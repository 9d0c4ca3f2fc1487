"""``v2c-data import``: parse annotation files and merge them into clips.parquet.

Importing is all-or-nothing by default: one bad record rejects the whole import and
nothing is written. With ``skip_bad`` the good records are imported and the bad ones are
written, with reasons, to ``rejects.jsonl``. Re-importing the same records changes
nothing; a clip id that exists with other content is an error naming both sources.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "train.txt").write_text("P03_cam01_P03_coffee_1\\n0 45\\nrighthand take cup\\n\\n")
>>> r = import_annotations(d / "ds", [d / "train.txt"], "iit-v2c")
>>> r.added, r.unchanged
(1, 0)
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence


from . import parse_file, read_mapping
from ..actions.tag import action_ids
from ..dataset import Dataset
from ..errors import AnnotationError, Location
from ..fsutil import atomic_write_bytes
from ..ids import split_clip_id
from ..journal.live import live
from ..records import ClipRecord
from ..schemas import get_schema


#: ``import --update``'s hook: given the dataset (locked), ``{clip id: {field: the file's value}}``
#: and where in the file each clip is, it checks every change (raising before anything is
#: written) and returns what commits them, called after the import's own commit.
Updater = Callable[[Dataset, dict[str, dict[str, Any]], dict[str, tuple[Location, str]]], Callable[[], None]]


@dataclass
class ImportResult:
    """What an import did. ``deleted``: clips of the files that were deleted in this dataset since
    (ids are never reused, so an import does not bring them back; ``revert`` does)."""

    added: int = 0
    unchanged: int = 0
    rejected: int = 0
    files: list[str] = field(default_factory=list)
    problems: list[tuple[Location, str]] = field(default_factory=list)
    rejects_path: Path | None = None
    total_clips: int = 0
    deleted: list[str] = field(default_factory=list)
    updated: int = 0  # existing clips changed as the files say (``update``)


def import_annotations(
    dataset: Dataset | str | os.PathLike,
    files: Sequence[str | os.PathLike],
    fmt: str,
    split: str | None = None,
    skip_bad: bool = False,
    keep_silence: bool = False,
    mapping: str | os.PathLike | None = None,
    video_id: str | None = None,
    *,
    fps: float | None = None,
    updater: Updater | None = None,
) -> ImportResult:
    """Import annotation ``files`` of format ``fmt`` into ``dataset`` (created if missing).

    ``fps``: the videos' frame rate, for formats that count time (ELAN, VIA, Label Studio).
    A file that gives an existing clip other frames, command, action class (a Label Studio
    label) or split is refused, naming the clip, where in the file and what differs; with an
    ``updater`` those changes go to it instead (``import --update``:
    :func:`v2c_data.annotate.import_with_updates` applies them as audited edits, checked before
    anything is written).
    Files that give no clip at all (every record bad, even with ``skip_bad``, or none in
    them) raise :class:`~v2c_data.errors.AnnotationError`: an import never "succeeds" empty.
    """
    if isinstance(dataset, Dataset):
        ds: Dataset | None = dataset
    else:  # open now (a broken dataset fails early); create only once the input is good
        ds = Dataset.open(dataset) if (Path(dataset) / "dataset.json").exists() else None
    mapping_d = read_mapping(mapping) if mapping else None
    result = ImportResult(files=[str(f) for f in files])
    opts = dict(split=split, keep_silence=keep_silence, mapping=mapping_d, video_id=video_id, fps=fps)
    new_records, generated, where_of, action_of, rejects = _parse_all(files, fmt, result, opts)
    if not new_records:  # records or tasks found but no clip made (all bad, or nothing to import): said, exit 1
        raise AnnotationError(
            result.problems
            or [(Location(str(f)), f"no clips found in this {fmt} file: nothing was imported") for f in files]
        )
    if ds is None:
        if result.problems and not skip_bad:
            raise AnnotationError(result.problems)
        ds = Dataset.open(dataset, create=True)
    # Merged without the lock against the clips as of ``base_version``; committed against it.
    base, base_version = ds.read_versioned("clips")
    existing = [ClipRecord.from_row(r) for r in base.to_pylist()]
    by_id = {r.clip_id: r for r in existing}
    merged = list(existing)
    batch: dict[str, ClipRecord] = {}
    lv = live(ds.root)
    by_content = {_content_key(r): r for r in existing}
    known_actions = action_ids(ds) if action_of else {}
    updates: dict[str, dict[str, Any]] = {}
    new_actions: dict[str, str] = {}
    update_where: dict[str, tuple[Location, str]] = {}
    for i, rec in enumerate(new_records):
        cid = rec.clip_id
        if i in generated:
            # a segment without an id of ours (a region added in another tool): the clip it equals,
            # else a new clip, with a fresh id where the made-up one is used (never a used id: that
            # would read as a move of another clip)
            if _content_key(rec) in by_content:
                result.unchanged += 1
                continue
            if cid in by_id or cid in batch or cid in lv.retired:
                cid = lv.fresh_clip_ids(rec.video_id, 1, taken=batch)[0]
                rec = dataclasses.replace(rec, clip_id=cid, clip_index=split_clip_id(cid)[1])
        elif cid in lv.retired and cid not in by_id:
            result.deleted.append(cid)  # deleted here since: not brought back by an import
            continue
        old = by_id.get(cid) or batch.get(cid)
        if old is None:
            if action_of.get(i) in known_actions:  # else not a class here (yet): tag-actions derives one
                new_actions[cid] = action_of[i]
            batch[cid] = rec
            continue
        diff = _differences(old, rec, action_of.get(i), tool=i in where_of)
        if not diff:
            result.unchanged += 1
            continue
        loc = Location(rec.source_file, None if i in where_of else rec.source_line)
        at = f"{where_of[i]}: " if i in where_of else ""
        if updater is not None and cid in by_id:
            updates[cid] = {k: new for k, _, new in diff}
            update_where[cid] = (loc, at)
            continue
        what = ", ".join(f"{k}: {o!r} vs {n!r}" for k, o, n in diff)
        hint = "; pass --update to apply the file's changes as audited edits" if cid in by_id else ""
        msg = f"{at}clip {cid} differs from the one imported from {old.where} ({what}){hint}"
        result.problems.append((loc, msg))
        rejects.append({"file": loc.file, "line": loc.line, "reason": msg, "text": None})
    if result.problems and not skip_bad:
        raise AnnotationError(result.problems)
    for cid, a in new_actions.items():  # a new clip keeps the tool's action class (a known one)
        batch[cid] = dataclasses.replace(batch[cid], action=a, action_id=known_actions[a])
    merged.extend(batch.values())
    result.added = len(batch)
    result.rejected = len(rejects)
    result.total_clips = len(merged)
    with ds.lock():
        commit_updates = updater(ds, updates, update_where) if updates and updater is not None else None
        if batch or not ds.has("clips"):
            new = get_schema("clips").table_from_rows([r.to_row() for r in merged])
            ds.commit_table("clips", new, command="import", base=base, base_version=base_version)
        if commit_updates is not None:
            commit_updates()
        result.updated = len(updates)
        _record_sources(ds, files, fmt, result, rejects)
    return result


def _record_sources(
    ds: Dataset, files: Sequence[str | os.PathLike], fmt: str, result: ImportResult, rejects: list[dict[str, Any]]
) -> None:
    """The files as the dataset's sources, and the rejects (``skip_bad``) in ``rejects.jsonl``."""
    for src in (q for f in files for q in _source_files(Path(f))):
        ds.add_source(src, kind=f"annotations:{fmt}")
    ds.save_meta()
    if rejects:
        result.rejects_path = ds.root / "rejects.jsonl"
        text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in rejects)
        atomic_write_bytes(result.rejects_path, text.encode())


def _parse_all(
    files: Sequence[str | os.PathLike], fmt: str, result: ImportResult, opts: dict[str, Any]
) -> tuple[list[ClipRecord], set[int], dict[int, str], dict[int, str], list[dict[str, Any]]]:
    """Every file's records, with (by position) those whose id the parser made up, where in a
    tool's file each is (task/region/tier: no useful line), the action class the file gives;
    and the rejects. Problems go to ``result``."""
    records: list[ClipRecord] = []
    generated: set[int] = set()
    where_of: dict[int, str] = {}
    action_of: dict[int, str] = {}
    rejects: list[dict[str, Any]] = []
    for f in files:
        parsed = parse_file(Path(f), fmt, **opts)
        n = len(records)
        generated |= {n + i for i, r in enumerate(parsed.records) if r.clip_id in parsed.generated_ids}
        for i, r in enumerate(parsed.records):
            if r.clip_id in parsed.where:
                where_of[n + i] = parsed.where[r.clip_id]
            if r.clip_id in parsed.actions:
                action_of[n + i] = parsed.actions[r.clip_id]
        records.extend(parsed.records)
        result.problems.extend(parsed.problems)
        for loc, msg in parsed.problems:
            rejects.append({"file": loc.file, "line": loc.line, "reason": msg, "text": parsed.rejected_text.get(loc)})
    return records, generated, where_of, action_of, rejects


def _differences(old: ClipRecord, rec: ClipRecord, action: str | None, *, tool: bool) -> list[tuple[str, Any, Any]]:
    """``(field, ours, the file's)`` for each field the file gives the clip otherwise. A tool's
    file (Label Studio, ELAN, VIA) was exported from the clips as they are now, so its split is
    the clip's current split; a release file's is the released split."""
    out = [
        (k, _annotated(old, k), getattr(rec, k))
        for k in ("video_id", "start_frame", "end_frame", "command")
        if _annotated(old, k) != getattr(rec, k)
    ]
    if tool:
        if rec.released_split is not None and rec.released_split != old.split:
            out.append(("split", old.split, rec.released_split))
    elif old.released_split != rec.released_split:
        out.append(("released_split", old.released_split, rec.released_split))
    if action is not None and action != old.action:
        out.append(("action", old.action, action))
    return out


def _content_key(rec: ClipRecord) -> tuple[Any, ...]:
    return (rec.video_id, rec.start_frame, _annotated(rec, "end_frame"), rec.command)


def _source_files(p: Path) -> list[Path]:
    """A file, or the files of a directory (an exported Hugging Face dataset)."""
    return sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]


def _annotated(rec: ClipRecord, key: str) -> Any:
    """A clip field as annotated: segment may have clamped end_frame (original kept)."""
    return rec.annotated_end if key == "end_frame" else getattr(rec, key)
