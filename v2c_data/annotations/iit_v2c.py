"""IIT-V2C ``train.txt`` / ``test.txt``: 4-line records (id, 'start end', command, blank).

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "train.txt"
>>> _ = p.write_text("P03_cam01_P03_coffee_1\\n0 45\\nrighthand take cup\\n\\n")
>>> r = parse_iit_v2c(p)
>>> r.records[0].video_id, r.records[0].end_frame, r.records[0].split
('P03_cam01_P03_coffee', 45, 'train')
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ..errors import Location
from ..ids import id_problem, split_clip_id
from ..records import ClipRecord
from .common import (
    AnnotationFormat,
    ParseResult,
    check_ids,
    command_problem,
    make_record,
    parse_int,
    read_text_lines,
    split_from_name,
)

FORMAT = "iit-v2c"
ANNOTATION_FORMATS = (
    AnnotationFormat(
        FORMAT,
        lambda path, o: parse_iit_v2c(path, o.split),
        "IIT-V2C train.txt/test.txt: clip id, 'start end', command, blank line",
    ),
)
EXPECT = "records are 4 lines: clip id, 'start end', command, blank line"


def parse_iit_v2c(path: str | Path, split: str | None = None) -> ParseResult:
    """Parse one IIT-V2C annotation file; the split comes from the file name unless given."""
    path = Path(path)
    res = ParseResult()
    split = split or split_from_name(path)
    if split is None:
        res.problems.append(
            (Location(path.name), "cannot tell the split from the file name; give the split (e.g. split='train')")
        )
    elif id_problem(split, "split"):
        res.problems.append((Location(path.name), str(id_problem(split, "split"))))
    lines = read_text_lines(path, res)
    name = path.name
    seen: dict[str, int] = {}
    i, n = 0, len(lines)
    while i < n:
        first = i + 1  # 1-based line number of this record
        if lines[i] is not None and lines[i] == "":
            res.problems.append((Location(name, first), f"unexpected blank line ({EXPECT})"))
            i += 1
            continue
        block = lines[i : i + 4]
        problem = _record_problem(block, n - i)
        if problem is None:
            clip_id, frames, command = block[0], block[1], block[2]
            assert clip_id is not None and frames is not None and command is not None
            start, end = (int(x) for x in frames.split(" "))
            video_id = split_clip_id(clip_id)[0]  # type: ignore[index]
            if clip_id in seen:
                problem = (0, f"clip id {clip_id} already used at line {seen[clip_id]}")
            else:
                seen[clip_id] = first
                res.records.append(
                    make_record(
                        clip_id=clip_id,
                        video_id=video_id,
                        start=start,
                        end=end,
                        command=command,
                        split=split,
                        fmt=FORMAT,
                        file=name,
                        line=first,
                    )
                )
                i += 4
                continue
        offset, msg = problem
        res.problems.append((Location(name, first + offset), msg))
        res.rejected_text[Location(name, first + offset)] = "\n".join(x or "" for x in block)
        if offset == 3 and len(block) == 4 and block[3] is not None and block[3] != "":
            # Only the blank line is missing: the next record starts where it should have been.
            i += 3
            continue
        # Resynchronise: the next record starts after the next blank line.
        j = i + 1
        while j < n and lines[j] != "":
            j += 1
        i = j + 1
    return res


def _record_problem(block: list[str | None], remaining: int) -> tuple[int, str] | None:
    """(line offset, message) of the first problem in a 4-line block, or None."""
    if remaining < 4:
        if remaining == 3 and all(x for x in block):
            return 3, "file ends without the blank line that closes the last record (files end with '\\n\\n')"
        return 0, f"incomplete record at end of file: {remaining} line(s) ({EXPECT})"
    for k, line in enumerate(block):
        if line is None:
            return k, "line could not be read (see the encoding problem reported for it)"
    clip_id, frames, command, blank = block  # type: ignore[misc]
    if clip_id != clip_id.strip():
        return 0, f"stray whitespace around clip id {clip_id!r}"
    parts = split_clip_id(clip_id)
    if parts is None:
        return 0, f"clip id {clip_id!r} is not '<video id>_<k>' ({EXPECT})"
    bad = check_ids(clip_id, parts[0])
    if bad:
        return 0, bad
    fields = frames.split(" ")
    if len(fields) != 2:
        return 1, f"expected 'start end' (two integers separated by one space), got {frames!r}"
    start, err = parse_int(fields[0], "start frame")
    if err:
        return 1, err
    end, err = parse_int(fields[1], "end frame")
    if err:
        return 1, err
    assert start is not None and end is not None
    if start >= end:
        return 1, f"start frame {start} is not before end frame {end} (end is exclusive)"
    bad = command_problem(command)
    if bad:
        return 2, bad
    if blank != "":
        return 3, f"expected a blank line after the command, got {blank!r} ({EXPECT})"
    return None


def format_iit_v2c(records: Iterable[ClipRecord]) -> bytes:
    """Serialise records back to the released layout (each record ends with a blank line)."""
    out = []
    for r in records:
        # The annotated end, not the one segment clamped to the decodable frames.
        out.append(f"{r.clip_id}\n{r.start_frame} {r.annotated_end}\n{r.command}\n\n")
    return "".join(out).encode("utf-8")
