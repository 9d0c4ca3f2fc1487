"""VIA 3 (VGG Image Annotator, video) temporal-segment CSV, both ways.

VIA 3 exports one CSV row per metadata item: ``metadata_id, file_list, flags,
temporal_coordinates, spatial_coordinates, metadata``, after ``#`` comment lines that
define the attributes (``# ATTRIBUTE = {...}``). A temporal segment has
``temporal_coordinates`` ``[t_start, t_end]`` in seconds and empty ``spatial_coordinates``;
``metadata`` maps attribute ids to values (option ids for radio/select attributes).

**Export** writes ``via/clips.csv`` with three text attributes on temporal segments
(``FILE1_Z2_XY0``): ``command``, ``clip_id``, ``split``; times are each frame boundary in
seconds (6 decimals, :mod:`.timecode`); a ``# V2C_FPS = {video: fps}`` comment records
the frame rates. **Import** takes the command from the attribute named ``command``, else
the only attribute there is; the video id from the first file name in ``file_list``.
A still frame ``[t]`` or a region with spatial coordinates is not a segment: a located
error. Times go to the nearest frame boundary at the asked frame rate, else the video's own
(``V2C_VIDEOS``, ``V2C_FPS``), else 15.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from ..errors import Location
from ..ids import split_clip_id
from .breakfast import video_id_for
from .common import ParseResult, annotated_end, read_text_lines
from .segments import Segment, segments_to_records
from .timecode import DEFAULT_FPS, fps_problem, frame_to_seconds, seconds_to_frame

FORMAT = "via"
HEADER = ("metadata_id", "file_list", "flags", "temporal_coordinates", "spatial_coordinates", "metadata")
ANCHOR = "FILE1_Z2_XY0"  # VIA 3: an attribute of a temporal segment in a video
TEXT = 1
NOT_EXPORTED = (
    "action/verb/pos_tags (derived; rerun tag-actions)",
    "end_frame clamping by segment (the annotated end is exported)",
)
ATTRIBUTES = {
    "1": {
        "aname": "command",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "the clip's command",
        "options": {},
        "default_option_id": "",
    },
    "2": {
        "aname": "clip_id",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "v2c-data clip id",
        "options": {},
        "default_option_id": "",
    },
    "3": {
        "aname": "split",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "train / test / …",
        "options": {},
        "default_option_id": "",
    },
}


# -- export ------------------------------------------------------------------------------------
def export_via(rows: list[dict[str, Any]], out: Path, videos: dict[str, dict[str, Any]]) -> bytes:
    """The VIA 3 CSV text of ``rows`` (the caller writes it to ``via/clips.csv``)."""
    fps = {vid: float(videos.get(vid, {}).get("fps") or DEFAULT_FPS) for vid in sorted({r["video_id"] for r in rows})}
    buf = io.StringIO()
    buf.write("# Exported using v2c-data for VGG Image Annotator (VIA 3)\n")
    buf.write("# - temporal coordinate of [1.349,2.741] denotes a temporal segment from 1.349 s to 2.741 s\n")
    buf.write('# FLAG_ID = {"RESERVED_FOR_FUTURE":1}\n')
    buf.write("# ATTRIBUTE = " + json.dumps(ATTRIBUTES, separators=(",", ":")) + "\n")
    media_of = media_files(sorted(fps), videos)
    buf.write("# V2C_FPS = " + json.dumps(fps, separators=(",", ":")) + "\n")
    buf.write(
        "# V2C_VIDEOS = "
        + json.dumps({media_of[v]: {"video_id": v, "fps": fps[v]} for v in fps}, separators=(",", ":"))
        + "\n"
    )
    buf.write("# CSV_HEADER = " + ",".join(HEADER) + "\n")
    w = csv.writer(buf, lineterminator="\n", quoting=csv.QUOTE_NONNUMERIC)
    views = {vid: i for i, vid in enumerate(fps, start=1)}
    for r in sorted(rows, key=lambda r: (r["video_id"], r["start_frame"], r["clip_id"])):
        vid = r["video_id"]
        f = fps[vid]
        media = media_of[vid]
        t = f"[{frame_to_seconds(int(r['start_frame']), f)},{frame_to_seconds(annotated_end(r), f)}]"
        meta = {"1": r["command"], "2": r["clip_id"]}
        if r.get("split"):
            meta["3"] = r["split"]
        w.writerow(
            [
                f"{views[vid]}_{r['clip_id']}",
                json.dumps([media]),
                0,
                t,
                "[]",
                json.dumps(meta, separators=(",", ":"), ensure_ascii=False),
            ]
        )
    return buf.getvalue().encode("utf-8")


def media_files(video_ids: list[str], videos: dict[str, dict[str, Any]]) -> dict[str, str]:
    """The file each video is named by in a VIA export: its path under the video root (unique:
    two cameras of one Breakfast recording share a file name, ``P03_coffee.avi``), else
    ``<video id>.avi``."""
    out, seen = {}, set()
    for vid in video_ids:
        path = videos.get(vid, {}).get("path") or f"{vid}.avi"
        if path in seen:
            path = f"{vid}/{PurePosixPath(path).name}"
        seen.add(path)
        out[vid] = path
    return out


def video_of_file(file: str, clip_videos: set[str], named: dict[str, Any]) -> tuple[str | None, str]:
    """The video id behind a VIA file name, and how it was found (for messages).

    In order: the map a v2c-data export writes (``named``: file -> {video_id, fps}); the video
    of the clip ids its segments carry (``<video id>_<k>``), when they agree; the Breakfast layout
    (``P03/cam01/P03_coffee.avi`` -> ``P03_cam01_P03_coffee``); the file name without extension.

    >>> video_of_file("P03/cam01/P03_coffee.avi", set(), {})
    ('P03_cam01_P03_coffee', 'the Breakfast layout of its path')
    >>> video_of_file("x/P03_coffee.avi", {"P03_cam02_P03_coffee"}, {})
    ('P03_cam02_P03_coffee', "its segments' clip ids")
    """
    entry = named.get(file)
    if isinstance(entry, dict) and isinstance(entry.get("video_id"), str):
        return entry["video_id"], "the export's V2C_VIDEOS"
    if len(clip_videos) == 1:
        return next(iter(clip_videos)), "its segments' clip ids"
    if len(clip_videos) > 1:
        return None, f"its segments' clip ids name {len(clip_videos)} videos ({', '.join(sorted(clip_videos)[:3])})"
    p = PurePosixPath(file.replace("\\", "/"))
    laid_out = video_id_for(Path(str(p)))
    if laid_out is not None and "/" in str(p):
        return laid_out, "the Breakfast layout of its path"
    stem = p.name.rsplit(".", 1)[0] if "." in p.name else p.name
    return (stem or None), "its file name"


# -- import ------------------------------------------------------------------------------------
def parse_via(path: str | os.PathLike, split: str | None = None, fps: float | None = None) -> ParseResult:
    """Parse a VIA 3 temporal-segment CSV export (see the module docs)."""
    path = Path(path)
    res = ParseResult()
    name = path.name
    lines = read_text_lines(path, res, strict_ascii_layout=False)
    attrs: dict[str, dict[str, Any]] = {}
    rates: dict[str, Any] = {}
    named: dict[str, Any] = {}
    raw: list[_Row] = []
    for i, line in enumerate(lines, start=1):
        if line is None or not line.strip():
            continue
        if line.startswith("#"):
            why = _comment(line, attrs, rates, named)
            if why:
                res.problems.append((Location(name, i), why))
            continue
        try:
            vals = next(csv.reader(io.StringIO(line)), [])
        except csv.Error as e:
            res.problems.append((Location(name, i), f"not a CSV line: {e}"))
            continue
        if vals and vals[0] == HEADER[0]:
            continue  # a header row written as data
        row, why = _row_segment(vals, attrs, i)
        if why:
            res.problems.append((Location(name, i), why))
            res.rejected_text[Location(name, i)] = line[:2000]
        elif row is not None:
            row.text = line[:2000]
            raw.append(row)
    segments_to_records(_segments(raw, named, rates, fps, name, res), FORMAT, name, split, res)
    return res


@dataclass
class _Row:
    """A temporal segment as VIA wrote it: its file, times in seconds, attributes."""

    file: str
    times: list[Any]
    command: str
    clip_id: str | None
    split: str | None
    line: int
    where: str
    text: str = ""


def _segments(
    rows: list[_Row], named: dict[str, Any], rates: dict[str, Any], fps: float | None, name: str, res: ParseResult
) -> list[Segment]:
    """Segments of ``rows``, each file's video and frame rate resolved (:func:`video_of_file`);
    two files that read as one video are refused rather than merged."""
    clip_videos: dict[str, set[str]] = {}
    for r in rows:
        ck = split_clip_id(r.clip_id) if r.clip_id else None
        clip_videos.setdefault(r.file, set()).update([ck[0]] if ck else [])
    resolved = {f: video_of_file(f, clip_videos[f], named) for f in clip_videos}
    files_of: dict[str, list[str]] = {}
    for f, (vid, _how) in resolved.items():
        if vid is not None:
            files_of.setdefault(vid, []).append(f)
    out = []
    for r in rows:
        vid, how = resolved[r.file]
        loc = Location(name, r.line)
        why = None
        if vid is None:
            why = f"file {r.file!r}: no video id ({how})"
        elif len(files_of[vid]) > 1:
            others = [f for f in files_of[vid] if f != r.file]
            why = (
                f"files {r.file!r} and {others[0]!r} both read as video {vid} (from {how}): name the videos "
                "(a v2c-data export carries them in '# V2C_VIDEOS') instead of merging two videos"
            )
        else:
            entry = named.get(r.file) if isinstance(named.get(r.file), dict) else {}
            rate = fps or entry.get("fps") or rates.get(vid) or DEFAULT_FPS
            try:
                start, end = (seconds_to_frame(t, rate) for t in r.times)
            except (ValueError, TypeError):
                why = f"temporal coordinates {r.times!r:.60} are not times in seconds"
        if why:
            res.problems.append((loc, why))
            res.rejected_text[loc] = r.text
            continue
        out.append(Segment(vid, start, end, r.command, clip_id=r.clip_id, split=r.split, line=r.line, where=r.where))
    return out


def _comment(line: str, attrs: dict[str, dict[str, Any]], rates: dict[str, Any], named: dict[str, Any]) -> str | None:
    key, sep, value = line[1:].partition("=")
    key = key.strip()
    if not sep or key not in ("ATTRIBUTE", "ATTRIBUTES", "V2C_FPS", "V2C_VIDEOS"):
        return None
    try:
        obj = json.loads(value)
    except (json.JSONDecodeError, RecursionError):
        return f"# {key} is not valid JSON"
    if not isinstance(obj, dict):
        return f"# {key} is not a JSON object"
    if key == "V2C_VIDEOS":
        for f, entry in obj.items():
            if not isinstance(entry, dict) or not isinstance(entry.get("video_id"), str):
                return f'# V2C_VIDEOS: file {str(f)[:40]}: expected {{"video_id": …, "fps": …}}'
            if entry.get("fps") is not None and fps_problem(entry["fps"]):
                return f"# V2C_VIDEOS: file {str(f)[:40]}: {fps_problem(entry['fps'])}"
        named.update(obj)
        return None
    if key == "V2C_FPS":
        for vid, f in obj.items():
            if fps_problem(f):
                return f"# V2C_FPS: video {str(vid)[:40]}: {fps_problem(f)}"
        rates.update(obj)
        return None
    for aid, a in obj.items():  # VIA 3.0.x writes {"1": {...}}; older builds {"1": "name"}
        attrs[str(aid)] = a if isinstance(a, dict) else {"aname": str(a), "type": TEXT, "options": {}}
    return None


def _row_segment(vals: list[str], attrs: dict[str, dict[str, Any]], line: int) -> tuple[_Row | None, str | None]:
    if len(vals) < len(HEADER) or any(v.strip() for v in vals[len(HEADER) :]):
        return None, f"expected the {len(HEADER)} VIA columns ({', '.join(HEADER)}), got {len(vals)}"
    mid, files, _flags, tc, sc, meta = vals[: len(HEADER)]
    try:
        files_l, tc_l, sc_l, meta_d = (json.loads(x) for x in (files, tc, sc, meta))
    except (json.JSONDecodeError, RecursionError):
        return None, "file_list, temporal_coordinates, spatial_coordinates and metadata must be JSON"
    if not (isinstance(files_l, list) and files_l and isinstance(files_l[0], str)):
        return None, f"file_list {files[:60]!r} names no video file"
    if not isinstance(sc_l, list) or sc_l:
        return None, f"metadata {mid[:40]!r} has spatial coordinates: a region, not a temporal segment"
    if not isinstance(tc_l, list) or len(tc_l) != 2:
        return None, (
            f"temporal coordinates {tc[:60]} are not [start, end] (a still frame or a region is not a segment)"
        )
    if not isinstance(meta_d, dict):
        return None, "metadata is not a JSON object"
    values = {attrs.get(k, {}).get("aname", k): _value(attrs.get(k), v) for k, v in meta_d.items()}
    if "command" in values:
        command = values["command"]
    elif len(values) == 1:
        command = next(iter(values.values()))
    else:
        return None, f"no 'command' attribute among {', '.join(map(str, values))[:80] or 'none'}"
    if not isinstance(command, str):
        return None, f"command {command!r} is not text"
    cid, sp = values.get("clip_id"), values.get("split")
    if cid is not None and not isinstance(cid, str) or sp is not None and not isinstance(sp, str):
        return None, "clip_id and split must be text"
    return _Row(files_l[0], tc_l, command, cid or None, sp or None, line, f"metadata {mid[:40]}"), None


def _value(attr: dict[str, Any] | None, v: Any) -> Any:
    """A metadata value as text: radio/select option ids become their option names."""
    if attr and attr.get("type") in (3, 4) and isinstance(attr.get("options"), dict) and isinstance(v, str):
        return attr["options"].get(v, v)
    return v


# the ``via`` import format is registered in :mod:`.via_project`, which reads a project JSON and
# hands a CSV to :func:`parse_via`
