"""What an extract-features run has to do: clips to compute, grouped by source video.

:func:`plan_extraction` reads ``clips.parquet``, leaves out the clips the store already
holds (same frame range) and those that failed before (unless retried), fails at once the
clips that cannot be computed (empty, no video), and groups the rest by video. For each
video the frames its clips sample (:func:`v2c_data.sampling.sample_frame_indices`) are
merged into one sorted list, so a frame two clips share is decoded and run through the
CNN once. Both runners work from this plan; only clip ids and frame numbers identify work,
never the order in which it is done.

>>> v = plan_video(0, "v", "v.avi", [("v_1", 0, 8), ("v_2", 4, 6)], n=4)
>>> v.unique.tolist(), [(c.clip_id, c.pos.tolist()) for c in v.clips]
([1, 3, 4, 5, 7], [('v_2', [2, 3]), ('v_1', [0, 1, 3, 4])])
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..dataset import Dataset
from ..errors import ConfigError
from ..ids import id_problem
from ..sampling import FrameSample, sample_frame_indices
from ..video.layout import resolve_video_path
from .store import FeatureWriter


@dataclass(frozen=True)
class ClipPlan:
    """One clip: its frame range, its sample, and where its frames are in the video's list."""

    clip_id: str
    start: int
    end: int
    sample: FrameSample
    pos: np.ndarray  # positions of the real frames in the video's unique frame list
    need: int  # 1 + the last of those positions


@dataclass(frozen=True)
class VideoPlan:
    """One video to decode: ``no`` (its number in the plan), the sorted frames to decode, its clips."""

    no: int
    video_id: str
    path: Path
    unique: np.ndarray
    clips: tuple[ClipPlan, ...]  # sorted by ``need``


@dataclass
class ExtractPlan:
    """The work of a run; ``pre_failed`` clips are failed before anything is decoded."""

    clips_total: int = 0
    already_done: int = 0
    failed_earlier: int = 0
    todo: int = 0
    pre_failed: dict[str, str] = field(default_factory=dict)
    videos: list[VideoPlan] = field(default_factory=list)

    @property
    def needs_padding(self) -> bool:
        return any(c.sample.real < len(c.sample.indices) for v in self.videos for c in v.clips)


def plan_video(
    no: int, video_id: str, path: str | os.PathLike, clips: Sequence[tuple[str, int, int]], n: int
) -> VideoPlan:
    """The decode plan of one video's clips ``(clip_id, start, end)`` with ``n`` frames each."""
    samples = [(cid, s, e, sample_frame_indices(s, e, n)) for cid, s, e in clips]
    unique = np.unique(np.concatenate([smp.indices[: smp.real] for *_, smp in samples]))
    out = []
    for cid, s, e, smp in samples:
        pos = np.searchsorted(unique, smp.indices[: smp.real])
        out.append(ClipPlan(cid, s, e, smp, pos, int(pos.max()) + 1))
    out.sort(key=lambda c: (c.need, c.clip_id))
    return VideoPlan(no, video_id, Path(path), unique, tuple(out))


def plan_extraction(
    ds: Dataset,
    writer: FeatureWriter,
    n: int,
    *,
    only: Sequence[str] | None = None,
    retry_failed: bool = False,
    videos: str | os.PathLike | None = None,
    layout: str = "auto",
    stereo_channel: str = "ch0",
) -> ExtractPlan:
    """Plan extracting ``n`` frames per clip of ``ds`` into ``writer``'s store (see the module docs)."""
    cols = (
        ds.read("clips")
        .select(["clip_id", "video_id", "start_frame", "end_frame", "clip_status", "clip_reason"])
        .to_pydict()
    )
    rows = list(zip(*cols.values())) if cols["clip_id"] else []
    if only is not None:
        wanted = set(only)
        unknown = sorted(wanted - set(cols["clip_id"]))
        if unknown:
            raise ConfigError(f"{len(unknown)} clip id(s) not in clips.parquet: {', '.join(unknown[:5])}")
        rows = [r for r in rows if r[0] in wanted]
    plan = ExtractPlan(clips_total=len(rows))
    todo = []
    for r in rows:
        if writer.has(r[0], (r[2], r[3])):
            plan.already_done += 1
        elif r[0] in writer.failed and not retry_failed:
            plan.failed_earlier += 1
        else:
            todo.append(r)
    plan.todo = len(todo)
    by_video: dict[str, list[tuple[str, int, int]]] = {}
    for cid, vid, s, e, status, reason in todo:
        if id_problem(cid) or id_problem(vid):
            raise ConfigError(f"clip {cid!r} / video {vid!r}: unsafe id in clips.parquet; run v2c-data validate")
        if e <= s:
            plan.pre_failed[cid] = f"empty clip [{s}, {e})"
        elif status == "empty":
            plan.pre_failed[cid] = f"segment: {reason or 'no decodable frame in the clip'}"
        else:
            by_video.setdefault(vid, []).append((cid, int(s), int(e)))
    paths = video_paths(ds, sorted(by_video), videos, layout, stereo_channel)
    for vid in sorted(by_video):
        p, why = paths[vid]
        if p is None:
            plan.pre_failed.update({cid: why or "video missing" for cid, _, _ in by_video[vid]})
        else:
            plan.videos.append(plan_video(len(plan.videos), vid, p, by_video[vid], n))
    return plan


def video_paths(
    ds: Dataset, video_ids: Sequence[str], videos: str | os.PathLike | None, layout: str, stereo_channel: str
) -> dict[str, tuple[Path | None, str | None]]:
    """``video id -> (path, None)`` or ``(None, reason)``: from ``videos`` or from what segment recorded."""
    out: dict[str, tuple[Path | None, str | None]] = {}
    if videos is not None:
        root = Path(videos)
        if not root.is_dir():
            raise ConfigError(f"--videos {videos}: not a directory")
        for vid in video_ids:
            p = resolve_video_path(root, vid, layout, stereo_channel)
            out[vid] = (p, None) if p else (None, f"video missing: no file for {vid} under {root} (layout {layout})")
        return out
    root_s = ds.meta.get("video_root")
    if not root_s:
        raise ConfigError(
            f"{ds.root}: no video root known; run `v2c-data segment {ds.root} --videos ROOT` first "
            "or pass --videos ROOT"
        )
    root = Path(root_s)
    rows: dict[str, dict[str, Any]] = {}
    if ds.has("videos"):
        rows = {
            r["video_id"]: r for r in ds.read("videos").select(["video_id", "path", "status", "reason"]).to_pylist()
        }
    seg = ds.meta.get("segment") or {}
    for vid in video_ids:
        r = rows.get(vid)
        if r is None:
            p = resolve_video_path(root, vid, seg.get("layout", "auto"), seg.get("stereo_channel", "ch0"))
            out[vid] = (p, None) if p else (None, f"video missing: no file for {vid} under {root}")
        elif r["status"] in ("missing", "unreadable") or not r["path"]:
            out[vid] = (None, f"video {r['status']}: {r['reason'] or vid} (videos.parquet)")
        else:
            p = root / r["path"]
            out[vid] = (p, None) if p.is_file() else (None, f"video missing: {p} (listed in videos.parquet) is gone")
    return out
