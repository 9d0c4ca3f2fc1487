"""``v2c-data export``: write clips as IIT-V2C text, CSV, JSON Lines or COCO caption references.

An IIT-V2C export of an unchanged IIT-V2C import reproduces the original files byte for
byte: one file per split (``train.txt``, ``test.txt``), records in the order of the
source file and line they were imported from.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

from . import format_iit_v2c
from ..dataset import Dataset
from .proposed import without_proposed
from ..errors import ConfigError
from ..fsutil import atomic_write_bytes
from ..records import ADDED_FORMAT, PROPOSED_FORMAT, ClipRecord

EXPORT_FORMATS = ("iit-v2c", "csv", "jsonl", "coco-captions")
from .tools import EXPORTERS as TOOL_EXPORTERS, MEDIA_OPTIONS  # noqa: E402  (label-studio, elan, via, hf)

EXPORT_FORMATS += tuple(TOOL_EXPORTERS)
TABULAR_COLUMNS = ("clip_id", "video_id", "start_frame", "end_frame", "command", "split", "verb", "action", "action_id")


def _ordered_rows(ds: Dataset) -> list[ClipRecord]:
    """Clips in the order of their annotation files; an added clip (made by an edit or accepted
    from a run's proposals) right after the clip of its video that starts last before it (it
    comes from no file). A run's proposals (review status ``proposed``) are not annotations
    until a person accepts or fixes them: left out."""
    rows = [ClipRecord.from_row(r) for r in without_proposed(ds, ds.read("clips"))[0].to_pylist()]
    added = (ADDED_FORMAT, PROPOSED_FORMAT)
    imported: dict[str, list[ClipRecord]] = {}
    for r in rows:
        if r.source_format not in added:
            imported.setdefault(r.video_id, []).append(r)

    def key(r: ClipRecord) -> tuple:
        if r.source_format not in added:
            return (r.source_file, r.source_line, 0, r.start_frame, r.clip_id)
        same = imported.get(r.video_id, [])
        before = [q for q in same if q.start_frame <= r.start_frame] or same
        if not before:
            return ("\uffff", r.source_line, 1, r.start_frame, r.clip_id)
        nb = max(before, key=lambda q: (q.start_frame, q.clip_id))
        return (nb.source_file, nb.source_line, 1, r.start_frame, r.clip_id)

    rows.sort(key=key)
    return rows


def _by_split(rows: list[ClipRecord]) -> dict[str, list[ClipRecord]]:
    out: dict[str, list[ClipRecord]] = {}
    for r in rows:
        out.setdefault(r.split or "unsplit", []).append(r)
    return dict(sorted(out.items()))


def export_dataset(
    dataset: Dataset | str | os.PathLike, fmt: str, out: str | os.PathLike, **options: Any
) -> list[Path]:
    """Export ``dataset``'s clips in format ``fmt`` into directory ``out``; returns files written.

    Clips a run proposed that nobody accepted or fixed yet (review status ``proposed``) are left out.

    ``options`` go to the tool formats (``hf``: ``features=NAME``, ``license``, ``citation``;
    ``lerobot``: ``camera=KEY``, ``cameras=video|recording``, ``update=True``, ``progress``, see :mod:`v2c_data.lerobot`;
    ``label-studio`` and ``elan``: ``media_url=PREFIX`` (the URL the tool loads each video
    from: PREFIX + its path) and ``playable=True`` (VP8 WebM copies in ``out/media/``, see
    :func:`v2c_data.annotations.tools.media_videos`)).

    >>> from v2c_data.examples import example_dataset
    >>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n", split="test")
    >>> [p.name for p in export_dataset(root, "iit-v2c", root.parent / "out")]
    ['test.txt']
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    if fmt not in EXPORT_FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; choose one of {', '.join(EXPORT_FORMATS)}")
    allowed = {
        "hf": None,
        "label-studio": MEDIA_OPTIONS,
        "elan": MEDIA_OPTIONS,
        "via": MEDIA_OPTIONS,
        "lerobot": ("camera", "cameras", "update", "progress"),
    }.get(fmt, ())
    extra = [k for k, v in options.items() if v not in (None, False) and allowed is not None and k not in allowed]
    if extra:
        raise ConfigError(f"the {fmt} export takes no option {', '.join(extra)}")
    options = {k: v for k, v in options.items() if v not in (None, False)}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = _ordered_rows(ds)
    written: list[Path] = []
    if fmt in TOOL_EXPORTERS:
        return TOOL_EXPORTERS[fmt](ds, rows, out, **options)
    if fmt == "iit-v2c":
        for split, rs in _by_split(rows).items():
            p = out / f"{split}.txt"
            atomic_write_bytes(p, format_iit_v2c(rs))
            written.append(p)
    elif fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(TABULAR_COLUMNS)
        for r in rows:
            w.writerow(["" if getattr(r, c) is None else getattr(r, c) for c in TABULAR_COLUMNS])
        p = out / "clips.csv"
        atomic_write_bytes(p, buf.getvalue().encode())
        written.append(p)
    elif fmt == "jsonl":
        text = "".join(json.dumps({c: getattr(r, c) for c in TABULAR_COLUMNS}) + "\n" for r in rows)
        p = out / "clips.jsonl"
        atomic_write_bytes(p, text.encode())
        written.append(p)
    else:
        for split, rs in _by_split(rows).items():
            p = out / f"captions_{split}.json"
            atomic_write_bytes(p, json.dumps(coco_references(rs), indent=1).encode())
            written.append(p)
    return written


def coco_references(rows: list[ClipRecord]) -> dict[str, Any]:
    """The reference JSON that coco-caption style evaluators read (one caption per clip)."""
    return {
        "info": {"description": "v2c-data export", "version": "1.0"},
        "licenses": [],
        "type": "captions",
        "images": [{"id": r.clip_id, "file_name": r.clip_id} for r in rows],
        "annotations": [{"image_id": r.clip_id, "id": i, "caption": r.command} for i, r in enumerate(rows)],
    }
