"""Shared pieces of the annotation parsers and exporters: reading with precise problems, records."""

from __future__ import annotations

import re

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TypeVar

from ..errors import Location
from ..ids import id_problem
from ..records import ClipRecord

INT64_MAX = 2**63 - 1
MAX_LINE = 10_000  # longest line worth parsing; a longer one is reported, not parsed

# Columns an importer fills; the rest of clips.parquet is filled by later commands.
CONTENT_FIELDS = ("video_id", "start_frame", "end_frame", "command", "released_split")


@dataclass(frozen=True)
class ParseOptions:
    """What an importer may tell a parser beyond the file: a split for every clip, whether to
    keep Breakfast's silence segments, a label mapping (id -> label), a video id and the
    videos' frame rate."""

    split: str | None = None
    keep_silence: bool = False
    mapping: dict[str, str] | None = None
    video_id: str | None = None
    fps: float | None = None  # the videos' frame rate, for formats that count time


@dataclass(frozen=True)
class AnnotationFormat:
    """One importable annotation format: its name (``--format``), a parser and one line of help.

    A module of :mod:`v2c_data.annotations` offers formats by defining
    ``ANNOTATION_FORMATS = (AnnotationFormat(...), ...)``; the package finds it there.
    """

    name: str
    parse: Callable[[Path, ParseOptions], "ParseResult"]
    description: str


@dataclass
class ParseResult:
    """Records parsed from one file, plus every problem found (with its location)."""

    records: list[ClipRecord] = field(default_factory=list)
    problems: list[tuple[Location, str]] = field(default_factory=list)
    # Raw text of the rejected records, for rejects.jsonl: Location -> text
    rejected_text: dict[Location, str] = field(default_factory=dict)
    # ids the parser made up (a segment of a tool's file that named no clip of ours): an import
    # into a dataset matches these by content or gives them fresh ids, never a used one
    generated_ids: set[str] = field(default_factory=set)
    # an annotation tool's file (Label Studio, ELAN, VIA): where each clip was read (task, region,
    # tier …, for messages: these files have no useful line) and the action class the tool gave it
    where: dict[str, str] = field(default_factory=dict)
    actions: dict[str, str] = field(default_factory=dict)


class DocumentProblem(Exception):
    """Raised by a whole-document decoder (see :func:`load_document`): the file is not a
    document of its format; ``line`` is where, when the decoder knows."""

    def __init__(self, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.message, self.line = message, line


_Doc = TypeVar("_Doc")


def load_document(path: Path, max_bytes: int, decode: Callable[[bytes], _Doc], result: ParseResult) -> _Doc | None:
    """Read a file of at most ``max_bytes`` and decode it as a whole (XML, JSON); None, with
    the problem recorded in ``result``, when it is larger, unreadable or ``decode`` raises
    :class:`DocumentProblem`. Formats that cannot stream share the size cap and messages here.

    >>> res = ParseResult(); load_document(Path("no-such.json"), 2**20, bytes.decode, res) is None
    True
    """
    name = path.name
    try:
        if path.stat().st_size > max_bytes:
            result.problems.append((Location(name), f"file is larger than {max_bytes >> 20} MiB"))
            return None
        data = path.read_bytes()
    except OSError as e:
        result.problems.append((Location(name), f"cannot read file: {e.strerror or e}"))
        return None
    try:
        return decode(data)
    except DocumentProblem as e:
        result.problems.append((Location(name, e.line), e.message))
        return None


def rows_by_video(rows: list[dict[str, Any]]) -> list[tuple[str, list[dict[str, Any]]]]:
    """clips.parquet rows grouped per video for the per-video export formats: videos in id
    order, each video's rows in the order given.

    >>> rows_by_video([{"video_id": "b"}, {"video_id": "a"}])
    [('a', [{'video_id': 'a'}]), ('b', [{'video_id': 'b'}])]
    """
    by_video: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_video.setdefault(r["video_id"], []).append(r)
    return sorted(by_video.items())


def read_text_lines(path: Path, result: ParseResult, strict_ascii_layout: bool = True) -> list[str | None]:
    """Read a file as LF-separated lines, recording encoding/layout problems.

    Returns one entry per line (without the newline); an entry is None when the line
    could not be decoded or is too long, so callers can skip it but still count lines.
    ``strict_ascii_layout`` reports BOMs, CRLF endings and tabs as problems (IIT-V2C is
    ASCII with LF endings); without it they are tolerated and stripped.
    """
    name = path.name
    try:
        data = path.read_bytes()
    except OSError as e:
        result.problems.append((Location(str(path)), f"cannot read file: {e.strerror or e}"))
        return []
    if not data:
        result.problems.append((Location(name, 1), "file is empty"))
        return []
    if data.startswith(b"\xef\xbb\xbf"):
        if strict_ascii_layout:
            result.problems.append(
                (Location(name, 1), "file starts with a UTF-8 byte-order mark (BOM); save it without BOM")
            )
        data = data[3:]
    raw_lines = data.split(b"\n")
    if raw_lines and raw_lines[-1] == b"":
        raw_lines.pop()  # the newline that ends the last line
    lines: list[str | None] = []
    for i, raw in enumerate(raw_lines, start=1):
        if raw.endswith(b"\r"):
            if strict_ascii_layout:
                result.problems.append(
                    (Location(name, i), "line ends with CRLF; expected LF line endings (convert with dos2unix)")
                )
            raw = raw[:-1]
        if len(raw) > MAX_LINE:
            result.problems.append(
                (Location(name, i), f"line is {len(raw)} bytes long; expected a short annotation line")
            )
            lines.append(None)
            continue
        if b"\x00" in raw:
            result.problems.append((Location(name, i), "line contains a NUL byte"))
            lines.append(None)
            continue
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            result.problems.append(
                (Location(name, i), f"not valid UTF-8 (byte 0x{raw[e.start]:02x} at column {e.start + 1})")
            )
            lines.append(None)
            continue
        if "\t" in text and strict_ascii_layout:
            result.problems.append((Location(name, i), "line contains a tab; fields are separated by single spaces"))
            lines.append(None)
            continue
        lines.append(text)
    return lines


def parse_int(text: str, what: str) -> tuple[int | None, str | None]:
    """Parse a non-negative decimal integer that fits int64; (value, None) or (None, why)."""
    if not text.isascii() or not text.isdigit():
        return None, f"{what} {text!r} is not a non-negative integer"
    v = int(text)
    if v > INT64_MAX:
        return None, f"{what} {text} does not fit in 64 bits"
    return v, None


def command_problem(command: str) -> str | None:
    """Why ``command`` is not a well-formed command, or None."""
    if not command.strip():
        return "command is missing (empty line)"
    if "\n" in command or "\r" in command:
        return f"command {command!r} spans lines (a command is one line of words)"
    if command != command.strip() or "  " in command:
        return f"stray whitespace in command {command!r} (words are separated by single spaces)"
    return None


_MARKUP = re.compile(r"[<>&\"'`]|[\x00-\x1f\x7f]")


def markup_problem(command: str) -> str | None:
    """Why ``command`` holds what is no word: markup (``<script>``, ``<img onerror=…>``: ``< > & " ' ```)
    or control characters; None for words. The page shows commands as text either way; a
    command like that is a paste or an attack, not an annotation.

    >>> markup_problem("righthand carry spatula") is None
    True
    >>> markup_problem('<img src=x onerror=alert(1)>')
    "command '<img src=x onerror=alert(1)>' holds markup or control characters ('<'); commands are words"
    """
    m = _MARKUP.search(command)
    if m is None:
        return None
    return f"command {command!r} holds markup or control characters ({m.group()!r}); commands are words"


def annotated_end(row: dict[str, Any]) -> int:
    """The end frame as annotated: ``segment`` may have clamped ``end_frame`` to the frames
    a video really decodes, keeping the annotated one in ``end_frame_original``.

    >>> annotated_end({"end_frame": 20, "end_frame_original": 30}), annotated_end({"end_frame": 20})
    (30, 20)
    """
    orig = row.get("end_frame_original")
    return int(orig if orig is not None else row["end_frame"])


def make_record(
    *,
    clip_id: str,
    video_id: str,
    start: int,
    end: int,
    command: str,
    split: str | None,
    fmt: str,
    file: str,
    line: int,
) -> ClipRecord:
    """A clips.parquet row as an importer makes it (person/camera/activity derived).

    >>> make_record(clip_id="v_1", video_id="v", start=0, end=9, command="wait", split=None, fmt="csv",
    ...             file="a.csv", line=2).clip_index
    1
    """
    return ClipRecord.from_annotation(
        clip_id=clip_id,
        video_id=video_id,
        start=start,
        end=end,
        command=command,
        split=split,
        fmt=fmt,
        file=file,
        line=line,
    )


def check_ids(clip_id: str, video_id: str) -> str | None:
    return id_problem(clip_id, "clip id") or id_problem(video_id, "video id")


def split_from_name(path: Path) -> str | None:
    """'train' / 'test' / 'val' when the file name says so."""
    stem = path.name.lower()
    for s in ("train", "test", "val"):
        if s in stem:
            return s
    return None
