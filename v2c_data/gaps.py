"""What is not annotated yet: videos with no clips, and the gaps between a video's clips.

A **gap** is a frame range ``[start, end)`` of an indexed video that no clip covers: the
whole video when it has no clip (``add-videos`` registered it), the frames before the
first clip, between two clips, or after the last one (when the video's length is known:
``frames_decodable``, else ``frames_reported``). Proposed clips (``propose``) cover their
frames like any other clip. Videos that are missing or unreadable have no gaps: nothing
there can be annotated.

>>> [(g.start, g.end) for g in clip_gaps([(0, 10), (12, 20)], length=25)]
[(10, 12), (20, 25)]
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from typing import Any, Iterable

from .annotate import EditRefused, StaleEditError, add_clip, history
from .constants import ANNOTATABLE
from .dataset import Dataset


@dataclass(frozen=True)
class Gap:
    """Frames ``[start, end)`` of ``video_id`` that no clip covers; ``whole_video`` when it has no clip."""

    video_id: str
    start: int
    end: int
    whole_video: bool = False

    @property
    def frames(self) -> int:
        return self.end - self.start

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "frames": self.frames, "kind": "video" if self.whole_video else "gap"}


def clip_gaps(
    ranges: Iterable[tuple[int, int]], length: int | None, video_id: str = "", min_frames: int = 1
) -> list[Gap]:
    """The gaps of one video with clips ``ranges`` (``(start, end)``) and ``length`` frames (None: unknown).

    >>> [(g.start, g.end, g.whole_video) for g in clip_gaps([], length=8)]
    [(0, 8, True)]
    """
    spans = sorted((int(s), int(e)) for s, e in ranges)
    if not spans:
        return [Gap(video_id, 0, int(length), True)] if length and length >= min_frames else []
    out, cursor = [], 0
    for s, e in spans:
        if s - cursor >= min_frames:
            out.append(Gap(video_id, cursor, s))
        cursor = max(cursor, e)
    if length is not None and length - cursor >= min_frames:
        out.append(Gap(video_id, cursor, int(length)))
    return out


def video_lengths(ds: Dataset, rows: Iterable[dict[str, Any]] | None = None) -> dict[str, int | None]:
    """``video id -> frames`` of the annotatable indexed videos (decodable, else reported; None: unknown).

    ``rows``: the ``videos`` rows when the caller has them (else read).
    """
    out: dict[str, int | None] = {}
    for r in ds.read("videos").to_pylist() if rows is None else rows:
        if r["status"] in ANNOTATABLE:
            n = r["frames_decodable"] if r["frames_decodable"] is not None else r["frames_reported"]
            out[r["video_id"]] = int(n) if n else None
    return out


def find_gaps(
    dataset: Dataset | str | os.PathLike,
    *,
    videos: Iterable[str] | None = None,
    min_frames: int = 1,
    clips: list[dict[str, Any]] | None = None,
    lengths: dict[str, int | None] | None = None,
) -> list[Gap]:
    """Every gap of the dataset's indexed videos (or of ``videos``), in video and frame order.

    ``clips``: the current clip rows, ``lengths``: :func:`video_lengths`, when the caller has them (else read).
    """
    ds = Dataset.coerce(dataset)
    rows = clips if clips is not None else ds.read("clips").select(["video_id", "start_frame", "end_frame"]).to_pylist()
    per: dict[str, list[tuple[int, int]]] = {}
    for r in rows:
        per.setdefault(r["video_id"], []).append((r["start_frame"], r["end_frame"]))
    lengths = video_lengths(ds) if lengths is None else lengths
    wanted = sorted(set(videos)) if videos is not None else sorted(lengths)
    out: list[Gap] = []
    for vid in wanted:
        if vid in lengths:
            out.extend(clip_gaps(per.get(vid, []), lengths[vid], vid, min_frames))
    return out


def unannotated_queue(
    dataset: Dataset | str | os.PathLike,
    *,
    min_frames: int = 1,
    limit: int | None = None,
    clips: list[dict[str, Any]] | None = None,
    lengths: dict[str, int | None] | None = None,
) -> list[dict[str, Any]]:
    """The ``unannotated`` queue: videos without clips and gaps, longest first (then by video, frame).

    ``clips`` and ``lengths``: as for :func:`find_gaps`.
    """
    items = [g.to_json() for g in find_gaps(dataset, min_frames=min_frames, clips=clips, lengths=lengths)]
    items.sort(key=lambda g: (-g["frames"], g["video_id"], g["start"]))
    return items[:limit] if limit is not None else items


def unannotated_summary(dataset: Dataset | str | os.PathLike) -> dict[str, int]:
    """Counts for ``info``: videos without clips, gaps between clips, frames in them."""
    gaps = find_gaps(dataset)
    return {
        "videos_without_clips": sum(g.whole_video for g in gaps),
        "gaps": sum(not g.whole_video for g in gaps),
        "unannotated_frames": sum(g.frames for g in gaps),
    }


__all__ = [
    "Gap",
    "clip_gaps",
    "find_gaps",
    "video_lengths",
    "unannotated_queue",
    "unannotated_summary",
    "create_in_gap",
]


def create_in_gap(
    dataset: Dataset | str | os.PathLike,
    *,
    video_id: str,
    start: int,
    end: int,
    command: str,
    base_version: int,
    actor: str | None = None,
    reason: str = "created on a gap",
    action: str | None = None,
    track: str | None = None,
) -> Any:
    """Add a clip ``[start, end)`` of ``video_id`` only where no clip is: one batch (``add_clip``).

    The check and the append hold the dataset lock together. A clip overlapping the range
    that was created or changed after ``base_version`` (another page created on the same
    gap meanwhile) raises :class:`~v2c_data.annotate.StaleEditError`, so two people never
    make overlapping clips; one that was there already raises ``EditRefused``. ``action``:
    the clip's action class when the command's verb implies none (as an edit's override).
    ``track``: the annotator's track the clip is made in (a gap of that track; None: the
    video's own clips).
    """
    ds = Dataset.coerce(dataset)
    with ds.lock():
        rows = ds.read("clips").select(["clip_id", "video_id", "start_frame", "end_frame", "track"]).to_pylist()
        hit = [
            r
            for r in rows
            if r["video_id"] == video_id and r["track"] == track and r["start_frame"] < end and start < r["end_frame"]
        ]
        for r in hit:
            later = history(ds, r["clip_id"], since=int(base_version))
            if later:
                raise StaleEditError(
                    r["clip_id"],
                    "start_frame",
                    base_version=int(base_version),
                    current_version=later[-1].version,
                    yours=start,
                    theirs=r["start_frame"],
                    changed_by=later[-1].actor,
                )
        if hit:
            raise EditRefused(
                f"frames {start}-{end} of video {video_id} overlap clip {hit[0]['clip_id']} "
                f"({hit[0]['start_frame']}-{hit[0]['end_frame']}); create on a gap",
                hit[0]["clip_id"],
            )
        return add_clip(
            ds,
            video_id=video_id,
            start=start,
            end=end,
            command=command,
            action=action,
            base_version=int(base_version),
            actor=actor,
            reason=reason,
            track=track,
        )
