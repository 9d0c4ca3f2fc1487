"""Shared by the annotation-tool formats (Label Studio, ELAN, VIA): segments → clip records.

The tools hold *segments on a video's timeline*; a clip id is ours. Each importer turns
what it read into :class:`Segment` s and hands them here, which checks them the same way
for every tool and names the clips: a segment that carries a clip id (our exports write
it) keeps it, the others get ``<video id>_<k>``, k counting 1, 2, … in start order per
video and skipping the k already taken.

>>> from v2c_data.annotations.common import ParseResult
>>> res = ParseResult()
>>> segs = [Segment("vid", 30, 50, "wait", line=3), Segment("vid", 0, 30, "righthand take cup", line=2)]
>>> [(r.clip_id, r.start_frame) for r in segments_to_records(segs, "elan", "a.eaf", None, res)]
[('vid_1', 0), ('vid_2', 30)]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence, TypeVar

from ..errors import ConfigError, Location
from ..ids import id_problem, split_clip_id
from ..records import ClipRecord
from .common import INT64_MAX, AnnotationFormat, ParseOptions, ParseResult, check_ids, command_problem, make_record
from .timecode import fps_problem

T = TypeVar("T")


@dataclass
class Segment:
    """One labelled stretch of a video: frames ``[start, end)``, as an importer read it."""

    video_id: str
    start: int
    end: int
    command: str
    clip_id: str | None = None  # as written by the tool (None: name it)
    split: str | None = None
    line: int | None = None  # where in the file, for messages
    where: str = ""  # more context for messages (task, tier, region)
    action: str | None = None  # the action class the tool labelled it with (Label Studio's label)


def segment_problem(s: Segment) -> str | None:
    """Why ``s`` cannot be a clip, or None."""
    if s.start < 0:
        return f"segment starts before the video (frame {s.start})"
    if s.end <= s.start:
        return (
            f"segment [{s.start}, {s.end}) holds no frame (end is exclusive; a segment shorter than one "
            "frame rounds to nothing)"
        )
    if s.end > INT64_MAX:
        return f"end frame {s.end} does not fit in 64 bits"
    if not isinstance(s.command, str):
        return "command is not text"
    bad = command_problem(s.command)
    if bad:
        return bad
    if s.split is not None:
        return id_problem(s.split, "split")
    return None


def segments_to_records(
    segments: list[Segment], fmt: str, file: str, split: str | None, res: ParseResult
) -> list[ClipRecord]:
    """Check ``segments``, name them, and append clips.parquet rows to ``res.records``.

    Bad segments become located problems in ``res``; ``split`` is the split of segments
    that carry none. Returns the records added.
    """
    good: list[Segment] = []
    for s in segments:
        bad = check_ids(s.clip_id, s.video_id) if s.clip_id else id_problem(s.video_id, "video id")
        bad = bad or segment_problem(s)
        if bad:
            _problem(res, file, s, bad)
        else:
            good.append(s)
    taken: dict[str, set[int]] = {}
    seen: dict[str, Segment] = {}
    for s in good:
        if s.clip_id:
            ck = split_clip_id(s.clip_id)
            if ck and ck[0] == s.video_id:
                taken.setdefault(s.video_id, set()).add(ck[1])
    out = []
    next_k: dict[str, int] = {}
    for s in sorted(good, key=lambda s: (s.video_id, s.start, s.end, s.line or 0)):
        cid = s.clip_id
        if not cid:
            k = next_k.get(s.video_id, 1)
            while k in taken.get(s.video_id, ()):
                k += 1
            next_k[s.video_id] = k + 1
            cid = f"{s.video_id}_{k}"
            res.generated_ids.add(cid)
        if cid in seen:
            other = seen[cid]
            _problem(res, file, s, f"clip id {cid} is used twice (also {other.where or f'line {other.line}'})")
            continue
        seen[cid] = s
        if s.where:
            res.where[cid] = s.where
        if s.action:
            res.actions[cid] = s.action
        out.append(
            make_record(
                clip_id=cid,
                video_id=s.video_id,
                start=s.start,
                end=s.end,
                command=s.command,
                split=s.split or split,
                fmt=fmt,
                file=file,
                line=s.line or 1,
            )
        )
    out.sort(key=lambda r: (r.source_line, r.clip_id))
    res.records.extend(out)
    return out


def _problem(res: ParseResult, file: str, s: Segment, msg: str) -> None:
    loc = Location(file, s.line)
    res.problems.append((loc, f"{s.where}: {msg}" if s.where else msg))
    res.rejected_text[loc] = f"{s.video_id} [{s.start}, {s.end}) {s.command!r}"[:2000]


def tool_format(
    name: str, parse: Callable[[Path, str | None, float | None], ParseResult], description: str
) -> AnnotationFormat:
    """An :class:`AnnotationFormat` of a tool that counts time: checks the asked frame rate first."""

    def run(path: Path, o: ParseOptions) -> ParseResult:
        why = fps_problem(o.fps) if o.fps is not None else None
        if why:
            raise ConfigError(f"fps: {why}")
        return parse(path, o.split, o.fps)

    return AnnotationFormat(name, run, description)


def agent_of(command: str) -> str:
    """The agent word a command starts with (``righthand`` …), or ``command`` for the rest."""
    first = command.split(" ", 1)[0]
    return first if first in AGENTS else "command"


AGENTS = ("righthand", "lefthand", "bothhand", "body")


def runs(values: Sequence[T]) -> list[tuple[int, int, T]]:
    """``(start, end, value)`` of each run of equal values (end exclusive): per-frame labels as
    segments (LeRobot's tasks on import, the segmentation metrics of ``agree``).

    >>> runs([3, 3, 1, 1, 1, 3])
    [(0, 2, 3), (2, 5, 1), (5, 6, 3)]
    """
    out: list[tuple[int, int, T]] = []
    start = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            out.append((start, i, values[start]))
            start = i
    return out


def frame_labels(spans: Iterable[tuple[int, int, str | None]], frames: int) -> list[str]:
    """Each of ``frames`` frames' label: that of the ``(start, end, label)`` span covering it
    (end exclusive, clamped to the frames), else ``""`` (no label: a gap, background): segments
    as per-frame labels, the inverse of :func:`runs`.

    >>> frame_labels([(1, 3, "wait"), (5, 9, "cut")], 6)
    ['', 'wait', 'wait', '', '', 'cut']
    """
    out = [""] * frames
    for start, end, label in spans:
        for i in range(max(0, start), min(frames, end)):
            out[i] = label or ""
    return out
