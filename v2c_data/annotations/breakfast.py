"""Breakfast annotations: segment files (``1-30 SIL``) and frame-wise ground truth.

Segment files (coarse/fine segmentation, ``<video>.avi.labels``) use 1-based inclusive
ranges; clips.parquet is 0-based with an exclusive end, so ``1-30`` becomes ``0 30``.
A label becomes a command by replacing ``_`` with spaces (``take_bowl`` → ``take bowl``).

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "P03_cam01_P03_coffee.txt"
>>> _ = p.write_text("1-30 SIL  \\n31-75 take_cup\\n")
>>> r = parse_breakfast_segments(p)
>>> [(c.start_frame, c.end_frame, c.command) for c in r.records]
[(30, 75, 'take cup')]
"""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import AnnotationError, Location
from ..constants import command_words
from ..ids import id_problem, parse_video_id
from .common import AnnotationFormat, ParseResult, make_record, parse_int, read_text_lines

SILENCE = {"SIL", "sil", "background"}
_SEG = re.compile(r"\s*(\S+)-(\S+)\s+(\S+)\s*")


def video_id_for(path: Path, video_id: str | None = None) -> str | None:
    """Video id of a Breakfast annotation file.

    Accepts ``P03_cam01_P03_coffee.txt`` (the id is the stem), and
    ``P03/cam01/P03_coffee.avi.labels`` (person and camera from the folders).
    """
    if video_id:
        return video_id
    stem = path.name
    for suffix in (".avi.labels", ".labels", ".txt", ".avi"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    if parse_video_id(stem):
        return stem
    cam, person = path.parent.name, path.parent.parent.name
    if stem.startswith(person + "_") and cam:
        if cam == "stereo":
            cam = "stereo01"
        candidate = f"{person}_{cam}_{stem}"
        if parse_video_id(candidate):
            return candidate
    return None


def label_to_command(label: str) -> str:
    """``take_bowl`` → ``take bowl``: words, lower-cased like every command (``SIL`` → ``sil``,
    camel case split: ``put_toppingOnTop`` → ``put topping on top``), as tag-actions reads them.

    >>> label_to_command("take_bowl"), label_to_command("SIL"), label_to_command("put_toppingOnTop")
    ('take bowl', 'sil', 'put topping on top')
    """
    return " ".join(command_words(label))


def _segments_to_records(
    res: ParseResult,
    segs: list[tuple[int, int, str, int]],
    video_id: str,
    fmt: str,
    name: str,
    split: str | None,
    keep_silence: bool,
) -> None:
    k = 0
    for start, end, label, line in segs:
        if label in SILENCE and not keep_silence:
            continue
        k += 1
        bad = id_problem(f"{video_id}_{k}", "clip id")
        if bad:
            res.problems.append((Location(name, line), bad))
            continue
        res.records.append(
            make_record(
                clip_id=f"{video_id}_{k}",
                video_id=video_id,
                start=start,
                end=end,
                command=label_to_command(label),
                split=split,
                fmt=fmt,
                file=name,
                line=line,
            )
        )


def _resolve_video(path: Path, video_id: str | None, res: ParseResult) -> str | None:
    vid = video_id_for(path, video_id)
    if vid is None:
        res.problems.append(
            (
                Location(path.name),
                "cannot tell the video id from the file name (it must be like "
                "P03_cam01_P03_coffee.txt, or P03_coffee.avi.labels in a P03/cam01/ folder); give the video id",
            )
        )
        return None
    bad = id_problem(vid, "video id")
    if bad:
        res.problems.append((Location(path.name), bad))
        return None
    return vid


def parse_breakfast_segments(
    path: str | Path, split: str | None = None, keep_silence: bool = False, video_id: str | None = None
) -> ParseResult:
    """Parse a segment file; SIL segments are dropped unless ``keep_silence``."""
    path = Path(path)
    res = ParseResult()
    vid = _resolve_video(path, video_id, res)
    lines = read_text_lines(path, res, strict_ascii_layout=False)
    segs: list[tuple[int, int, str, int]] = []
    for i, line in enumerate(lines, start=1):
        if line is None:
            continue
        if not line.strip():
            continue
        m = _SEG.fullmatch(line)
        if not m:
            res.problems.append(
                (Location(path.name, i), f"expected 'START-END LABEL' (e.g. '1-30 SIL'), got {line.strip()[:80]!r}")
            )
            continue
        a, err = parse_int(m[1], "start frame")
        b, err2 = parse_int(m[2], "end frame")
        if err or err2:
            res.problems.append((Location(path.name, i), err or err2))  # type: ignore[arg-type]
            continue
        assert a is not None and b is not None
        if a < 1:
            res.problems.append((Location(path.name, i), f"start frame {a} is not 1-based (ranges start at 1)"))
            continue
        if b < a:
            res.problems.append((Location(path.name, i), f"end frame {b} is before start frame {a}"))
            continue
        segs.append((a - 1, b, m[3], i))
    if vid is not None:
        _segments_to_records(res, segs, vid, "breakfast-segments", path.name, split, keep_silence)
    return res


def read_mapping(path: str | Path) -> dict[str, str]:
    """``mapping.txt`` lines ``id label`` (ids 0- or 1-based) → {id: label}."""
    path = Path(path)
    res = ParseResult()
    out: dict[str, str] = {}
    for i, line in enumerate(read_text_lines(path, res, strict_ascii_layout=False), start=1):
        if line is None or not line.strip():
            continue
        parts = line.split()
        if len(parts) != 2 or not parts[0].isdigit():
            res.problems.append((Location(path.name, i), f"expected 'ID LABEL', got {line.strip()[:80]!r}"))
            continue
        out[parts[0]] = parts[1]
    if res.problems:
        raise AnnotationError(res.problems)
    return out


def _mapped(label: str, mapping: dict[str, str], names: set[str], loc: Location, res: ParseResult) -> str | None:
    """A frame's label through the mapping: an id becomes its name, a name is kept (the released
    ground truth holds names, ``SIL``); anything else is a problem at ``loc``."""
    if label in mapping:
        return mapping[label]
    if label in names:
        return label
    res.problems.append((loc, f"label {label!r} is neither an id nor a label name of the mapping file"))
    return None


def parse_breakfast_framewise(
    path: str | Path,
    split: str | None = None,
    keep_silence: bool = False,
    mapping: dict[str, str] | None = None,
    video_id: str | None = None,
) -> ParseResult:
    """Frame-wise ground truth (one label or mapping id per line, frame 0 first) → segments."""
    path = Path(path)
    res = ParseResult()
    vid = _resolve_video(path, video_id, res)
    lines = read_text_lines(path, res, strict_ascii_layout=False)
    # Trailing blank lines are allowed; a blank line inside is a frame without a label.
    while lines and lines[-1] is not None and not lines[-1].strip():
        lines.pop()
    segs: list[tuple[int, int, str, int]] = []
    cur: str | None = None
    start = 0
    names = set(mapping.values()) if mapping is not None else set()
    for f, line in enumerate(lines):
        label = None if line is None else line.strip()
        if not label or " " in label:
            res.problems.append(
                (Location(path.name, f + 1), "expected one label per line" if label else "frame has no label")
            )
            label = None
        elif mapping is not None:
            label = _mapped(label, mapping, names, Location(path.name, f + 1), res)
        if label != cur:
            if cur is not None:
                segs.append((start, f, cur, start + 1))
            cur, start = label, f
    if cur is not None:
        segs.append((start, len(lines), cur, start + 1))
    if vid is not None:
        _segments_to_records(res, segs, vid, "breakfast-framewise", path.name, split, keep_silence)
    return res


ANNOTATION_FORMATS = (
    AnnotationFormat(
        "breakfast-segments",
        lambda path, o: parse_breakfast_segments(path, o.split, o.keep_silence, o.video_id),
        "Breakfast segment files: '1-30 SIL' lines, 1-based and inclusive",
    ),
    AnnotationFormat(
        "breakfast-framewise",
        lambda path, o: parse_breakfast_framewise(path, o.split, o.keep_silence, o.mapping, o.video_id),
        "Breakfast frame-wise ground truth: one label (or mapping id) per frame",
    ),
)
