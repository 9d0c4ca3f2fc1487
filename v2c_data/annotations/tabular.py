"""Users' own annotations: CSV (header row) or JSON Lines, one clip per row.

Columns: ``clip_id``, ``start_frame``, ``end_frame``, ``command`` (required), ``video_id``
(derived from ``clip_id`` by its last ``_`` when absent), ``split`` (optional); ``verb``,
``action``, ``action_id`` are accepted and ignored.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "mine.csv"
>>> _ = p.write_text("clip_id,start_frame,end_frame,command,split\\nvid1_1,0,40,righthand take cup,train\\n")
>>> parse_tabular(p, "csv").records[0].video_id
'vid1'
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from ..errors import Location
from ..ids import id_problem, split_clip_id
from .common import AnnotationFormat, ParseResult, check_ids, command_problem, make_record, parse_int, read_text_lines

REQUIRED = ("clip_id", "start_frame", "end_frame", "command")
# Columns our own csv/jsonl export writes that are derived data: accepted and ignored
# (tag-actions recomputes them), so an export imports back.
IGNORED = ("verb", "action", "action_id")
KNOWN = REQUIRED + ("video_id", "split", "clip_index") + IGNORED
ANNOTATION_FORMATS = (
    AnnotationFormat(
        "csv",
        lambda path, o: parse_tabular(path, "csv", o.split),
        "CSV with a header: clip_id, start_frame, end_frame, command [, video_id, split]",
    ),
    AnnotationFormat(
        "jsonl",
        lambda path, o: parse_tabular(path, "jsonl", o.split),
        "JSON Lines, one object per clip with the CSV's keys",
    ),
)


def parse_tabular(path: str | Path, fmt: str, split: str | None = None) -> ParseResult:
    """Parse a ``csv`` or ``jsonl`` file of clips."""
    path = Path(path)
    res = ParseResult()
    lines = read_text_lines(path, res, strict_ascii_layout=False)
    rows: list[tuple[int, dict[str, Any]]] = []
    if fmt == "csv":
        if not _csv_rows(lines, path.name, res, rows):
            return res
    else:
        for i, line in enumerate(lines, start=1):
            if line is None or not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as e:
                res.problems.append((Location(path.name, i), f"not valid JSON: {e.msg}"))
                continue
            if not isinstance(obj, dict):
                res.problems.append((Location(path.name, i), "expected a JSON object per line"))
                continue
            rows.append((i, obj))
    seen: dict[str, int] = {}
    for i, row in rows:
        rec, why = _row_to_record(row, split, fmt, path.name, i)
        if why:
            res.problems.append((Location(path.name, i), why))
            res.rejected_text[Location(path.name, i)] = json.dumps(row, default=str)[:2000]
            continue
        assert rec is not None
        if rec.clip_id in seen:
            res.problems.append(
                (Location(path.name, i), f"clip id {rec.clip_id} already used at line {seen[rec.clip_id]}")
            )
            continue
        seen[rec.clip_id] = i
        res.records.append(rec)
    return res


def _csv_rows(lines: list[str | None], name: str, res: ParseResult, rows: list[tuple[int, dict[str, Any]]]) -> bool:
    """Read CSV records (RFC 4180: a quoted field may hold commas and newlines) into ``rows``
    as ``(line where the record starts, row)``; False when there is no usable header.

    The csv module reads the whole text, so a record can span lines; ``reader.line_num``
    gives the line each record starts on. Lines :func:`read_text_lines` could not decode
    (already reported) are read as empty lines, so the line numbers stay those of the file.
    """
    first = next((i for i, line in enumerate(lines) if line is not None), None)
    if first is None:
        return False
    reader = csv.reader(f"{line or ''}\n" for line in lines[first:])
    header_line = first + 1
    try:
        cols = next(reader, [])
    except csv.Error as e:
        res.problems.append((Location(name, header_line), f"not a CSV header: {e}"))
        return False
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        res.problems.append(
            (
                Location(name, header_line),
                f"header lacks column(s) {', '.join(missing)}; expected {', '.join(REQUIRED)}",
            )
        )
        return False
    while True:
        line_no = first + reader.line_num + 1  # the line this record starts on
        try:
            vals = next(reader)
        except StopIteration:
            return True
        except csv.Error as e:
            res.problems.append((Location(name, line_no), f"not a CSV line: {e}"))
            continue
        if not vals or (len(vals) == 1 and not vals[0].strip()):
            continue  # a blank line
        if len(vals) != len(cols):
            res.problems.append((Location(name, line_no), f"expected {len(cols)} fields, got {len(vals)}"))
            continue
        rows.append((line_no, dict(zip(cols, vals))))


def _row_to_record(row: dict[str, Any], split: str | None, fmt: str, name: str, line: int):
    missing = [c for c in REQUIRED if row.get(c) in (None, "")]
    if missing:
        return None, f"missing value for {', '.join(missing)}"
    unknown = [c for c in row if c not in KNOWN]
    if unknown:
        return None, f"unknown column(s) {', '.join(map(str, unknown))}; known: {', '.join(KNOWN)}"
    clip_id = str(row["clip_id"])
    video_id = row.get("video_id") or None
    if video_id is None:
        parts = split_clip_id(clip_id)
        if parts is None:
            return None, f"no video_id, and clip id {clip_id!r} is not '<video id>_<k>'"
        video_id = parts[0]
    video_id = str(video_id)
    bad = check_ids(clip_id, video_id)
    if bad:
        return None, bad
    vals = []
    for col in ("start_frame", "end_frame"):
        v = row[col]
        if isinstance(v, bool) or not isinstance(v, (int, str)):
            return None, f"{col} {v!r} is not an integer"
        n, err = parse_int(str(v).strip(), col.replace("_", " "))
        if err:
            return None, err
        vals.append(n)
    start, end = vals
    if start >= end:
        return None, f"start frame {start} is not before end frame {end} (end is exclusive)"
    command = row["command"]
    if not isinstance(command, str):
        return None, "command is not a string"
    bad = command_problem(command)
    if bad:
        return None, bad
    sp = row.get("split") or split
    if sp is not None:
        if not isinstance(sp, str):
            return None, f"split {sp!r} is not a string"
        bad = id_problem(sp, "split")
        if bad:
            return None, bad
    return make_record(
        clip_id=clip_id,
        video_id=video_id,
        start=start,
        end=end,
        command=command,
        split=sp,
        fmt=fmt,
        file=name,
        line=line,
    ), None
