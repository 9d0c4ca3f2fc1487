"""``v2c-data validate``: every check a dataset should pass, with where each problem came from.

>>> from v2c_data.examples import example_dataset
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\nv_2\\n5 12\\nwait\\n\\n")
>>> [p.code for p in validate_dataset(root).problems]
['overlap']
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from typing import Any, Callable, Iterable

import pyarrow as pa
import pyarrow.compute as pc

from ..constants import ANNOTATABLE, STALE_CLIP
from ..dataset import Dataset
from ..features.store import stored_ranges
from ..errors import SchemaError, VideoError
from ..ids import id_problem, split_clip_id
from ..records import ClipRecord
from .common import markup_problem
from ..video.cut import WRITE_MODES, clip_file_frames_once


@dataclass(frozen=True)
class Problem:
    level: str  # "error" or "warning"
    code: str
    message: str
    clip_id: str | None = None
    where: str | None = None  # source file:line


@dataclass
class ValidationReport:
    problems: list[Problem] = field(default_factory=list)
    clips: int = 0
    videos: int = 0

    def count(self, level: str) -> int:
        return sum(p.level == level for p in self.problems)

    def ok(self, strict: bool = False) -> bool:
        return self.count("error") == 0 and (not strict or self.count("warning") == 0)


def validate_dataset(
    dataset: Dataset | str | os.PathLike, *, only_videos: Iterable[str] | None = None
) -> ValidationReport:
    """Run all checks; a bad manifest is reported as a problem, a missing dataset raises DatasetError.

    ``only_videos``: check the clips of these videos only (every check a clip's problems come
    from looks at its own video: the review page re-checks the videos an edit touched).
    """
    rep = ValidationReport()
    ds = Dataset.coerce(dataset)
    add = rep.problems.append
    try:
        table = ds.read("clips")
        if only_videos is not None:
            table = table.filter(pc.is_in(table["video_id"], pa.array(sorted(set(only_videos)), pa.string())))
        clips = table.to_pylist()
    except SchemaError as e:
        add(Problem("error", "schema", str(e)))
        return rep
    videos: dict[str, dict] = {}
    for manifest in ("videos", "actions"):
        try:
            t = ds.read(manifest).to_pylist()
        except SchemaError as e:
            add(Problem("error", "schema", str(e)))
            continue
        if manifest == "videos":
            videos = {v["video_id"]: v for v in t}
    rep.clips, rep.videos = len(clips), len(videos)

    records = [ClipRecord.from_row(c) for c in clips]
    seen: dict[str, str] = {}
    per_video: dict[str, list[ClipRecord]] = {}
    lanes: dict[tuple[str, str | None], list[ClipRecord]] = {}
    for c in records:
        _check_clip(c, seen, videos, add)
        per_video.setdefault(c.video_id, []).append(c)
        lanes.setdefault((c.video_id, c.track), []).append(c)  # each annotator's track is its own lane
    for (vid, _), cs in lanes.items():
        _check_overlaps(vid, cs, add)
    for c in records:
        if c.clip_path is not None:
            _check_clip_file(ds, c, add)
    for vid, v in sorted(videos.items()) if only_videos is None else ():
        if vid not in per_video and v["status"] in ANNOTATABLE:
            add(Problem("warning", "unannotated", f"video {vid} has no clips yet: none of its frames is annotated"))
    rep.problems.extend(Problem(lv, code, msg, cid) for lv, code, msg, cid in stale_problems(ds, clips))
    return rep


def _check_clip(c: ClipRecord, seen: dict[str, str], videos: dict[str, dict], add: Callable[[Problem], None]) -> None:
    """The checks of one clip: ids, frames, command, and the video it comes from."""
    cid, where = c.clip_id, c.where

    def err(code: str, msg: str, level: str = "error") -> None:
        add(Problem(level, code, msg, cid, where))

    if cid in seen:
        err("duplicate-id", f"clip id {cid} also at {seen[cid]}")
    seen[cid] = where
    bad = id_problem(cid, "clip id") or id_problem(c.video_id, "video id")
    if bad:
        err("unsafe-id", bad)
    parts = split_clip_id(cid)
    if c.source_format == "iit-v2c" and (parts is None or parts[0] != c.video_id):
        err("id-mismatch", f"clip id {cid} does not start with its video id {c.video_id}")
    elif parts is not None and parts[0] != c.video_id:
        err("id-mismatch", f"clip id {cid} does not match its video id {c.video_id}", "warning")
    if c.start_frame < 0 or c.end_frame < 0:
        err("negative-frame", f"negative frame ({c.start_frame}, {c.end_frame})")
    if c.start_frame >= c.end_frame:
        err("empty-range", f"start {c.start_frame} is not before end {c.end_frame}")
    cmd = c.command
    if not cmd.strip():
        err("empty-command", "command is empty")
    elif not cmd.isascii():
        err("non-ascii", f"command {cmd!r} is not ASCII")
    elif cmd != " ".join(cmd.split()):
        err("whitespace", f"command {cmd!r} has stray whitespace", "warning")
    if cmd.strip() and markup_problem(cmd):
        err("markup", markup_problem(cmd), "warning")
    v = videos.get(c.video_id)
    if v is None and videos:
        err(
            "unknown-video",
            f"video {c.video_id} is not in videos.parquet: the dataset does not know it (index it "
            "with `v2c-data segment`, or register it with `v2c-data add-videos`)",
        )
    if v is not None and v.get("frames_decodable") is not None:
        limit = v["frames_decodable"]
        if c.annotated_end > limit:
            level = "warning" if c.end_frame_original is not None else "error"
            err(
                "past-end",
                f"end frame {c.annotated_end} past the {limit} decodable frames of {c.video_id}"
                + (" (clamped by segment)" if level == "warning" else ""),
                level,
            )
    if v is not None and v["status"] in ("missing", "unreadable"):
        err("video", f"video {c.video_id} is {v['status']}: {v.get('reason') or ''}".rstrip(": "))


def _check_clip_file(ds: Dataset, c: ClipRecord, add: Callable[[Problem], None]) -> None:
    """A cut clip file: how it was written is known, it exists inside the dataset, and it holds
    ``clip_frames`` frames, which are the clip's (unless an edit made the file stale)."""

    def err(code: str, msg: str, level: str = "error") -> None:
        add(Problem(level, code, msg, c.clip_id, c.where))

    if c.clip_write_mode is not None and c.clip_write_mode not in WRITE_MODES:
        err("clip-write-mode", f"clip_write_mode {c.clip_write_mode!r} is not one of {', '.join(WRITE_MODES)}")
    elif c.clip_write_mode is None:
        err(
            "clip-write-mode",
            "clip file written before clip_write_mode was recorded; rerun segment --write-clips",
            "warning",
        )
    p = (ds.root / str(c.clip_path)).resolve()
    if ds.root.resolve() not in p.parents or not p.is_file():
        err("clip-file", f"clip file {c.clip_path} is missing (or outside the dataset)")
        return
    try:
        n = clip_file_frames_once(p)
    except VideoError as e:
        err("clip-file", str(e))
        return
    if c.clip_frames is not None and n != c.clip_frames:
        err("clip-frames", f"clip file {c.clip_path} holds {n} frames, clip_frames says {c.clip_frames}")
    elif c.clip_status in ("ok", "clamped") and n != c.end_frame - c.start_frame:
        err(
            "clip-frames",
            f"clip file {c.clip_path} holds {n} frames, the clip {c.start_frame}-{c.end_frame} has "
            f"{c.end_frame - c.start_frame}",
        )


def _check_overlaps(vid: str, cs: list[ClipRecord], add: Callable[[Problem], None]) -> None:
    """A warning for every clip that starts before an earlier clip of the video ends."""
    cs.sort(key=lambda r: (r.start_frame, r.end_frame))
    reach = None  # the clip reaching furthest so far: catches overlaps with non-neighbours
    for b in cs:
        a = reach
        if a is None or b.end_frame > a.end_frame:
            reach = b
        if a is not None and b.start_frame < a.end_frame:
            add(
                Problem(
                    "warning",
                    "overlap",
                    f"clip {b.clip_id} ({b.start_frame}-{b.end_frame}) overlaps "
                    f"{a.clip_id} ({a.start_frame}-{a.end_frame}) in video {vid}",
                    b.clip_id,
                    b.where,
                )
            )


def stale_problems(ds: Dataset, clips: list[dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    """``(level, code, message, clip_id)`` for cut files and features older than their clip.

    A clip marked ``stale`` by an edit has a cut file from its old frames (``segment``
    redoes its video); a feature set whose stored frame range differs from the clip's
    (``extract-features`` recomputes exactly those clips) is reported per clip.
    """
    out = []
    for c in clips:
        if c.get("clip_status") == STALE_CLIP:
            out.append(
                (
                    "warning",
                    "stale-clip",
                    f"clip {c['clip_id']}: {c.get('clip_reason') or 'frames edited'}",
                    c["clip_id"],
                )
            )
    feats = ds.root / "features"
    if not feats.is_dir():
        return out

    frames = {c["clip_id"]: (c["start_frame"], c["end_frame"]) for c in clips}
    for d in sorted(p for p in feats.iterdir() if p.is_dir()):
        try:
            ranges = stored_ranges(d)
        except (OSError, ValueError, KeyError):
            continue  # an unreadable store is the feature checks' business
        for cid, r in sorted(ranges.items()):
            if r is not None and cid in frames and tuple(r) != frames[cid]:
                out.append(
                    (
                        "warning",
                        "stale-features",
                        f"clip {cid}: features/{d.name} were computed from frames {r[0]}-{r[1]}, the clip is now "
                        f"{frames[cid][0]}-{frames[cid][1]}; rerun extract-features",
                        cid,
                    )
                )
    return out
