"""``export --format lerobot``: a LeRobotDataset v3.0 of the dataset's clips.

One episode per video with clips (sorted by split, then video id), one camera key
(``--camera``, default ``observation.images.camera``; a dataset imported from LeRobot keeps
its own). Each episode's video is one MP4 file (``videos/KEY/chunk-000/file-007.mp4`` for
episode 7, ``from_timestamp`` 0), its packets copied from the source where the codec allows
(:func:`v2c_data.video.mp4.write_mp4`). Frames: ``timestamp = frame_index / fps``.

**Commands are the tasks of their frames**: every frame of a clip has ``task_index`` of the
clip's command in ``meta/tasks.parquet``; a frame in no clip has the empty task ``""``.
LeRobot 0.4.4 reads ``subtask_index`` / ``meta/subtasks.parquet`` too; a dataset imported
from LeRobot with subtasks gets its commands back there (:mod:`v2c_data.lerobot.update`).
``meta/v2c.json`` records which video each episode is and which column carries the
commands, and ``meta/v2c_clips.parquet`` each clip (id, frames, command, verb, action), so an
import of the export keeps the clip ids. ``info.json``'s ``splits`` gives each split's
episode range when every video's clips share one split. An interrupted export resumes: the
videos it wrote (listed in ``OUT/.v2c-export-progress.json`` with their source's size and
time) are kept when run again, the rest written; the metadata is written last.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..annotations.lerobot import INFO, TASKS
from ..dataset import Dataset
from ..errors import ConfigError, VideoError
from ..features.plan import video_paths
from ..progress import ProgressFn, reporter
from ..records import ClipRecord
from ..video.mp4 import Mp4Written, mp4_video_info, on_grid, write_mp4
from .episodes import CAMERA_MODES, per_recording, per_video
from ..fsutil import atomic_write_with
from .meta import (
    DATA_PATH,
    EPISODES_FILE,
    V2C_CLIPS,
    V2C_META,
    VIDEO_PATH,
    chunk_file,
    feature_stats,
    frame_texts,
    info_json,
    write_json,
    write_rows,
    write_texts,
)

DEFAULT_CAMERA = "observation.images.camera"
#: The videos an export has written so far (removed when it completes): a rerun of an
#: interrupted export keeps them instead of copying them again.
PROGRESS = ".v2c-export-progress.json"
#: Frames sampled per episode for its image stats (evenly spaced, as LeRobot samples them).
IMAGE_SAMPLES = 20
#: Rows per data file: LeRobot's 100 MB a file, at the ~40 bytes a row of these five columns.
ROWS_PER_DATA_FILE = 2_000_000


def export_lerobot(
    ds: Dataset,
    rows: list[ClipRecord],
    out: Path,
    *,
    camera: str | None = None,
    cameras: str = "video",
    progress: ProgressFn | None = None,
) -> list[Path]:
    """Write ``rows`` (the clips to export) as a LeRobotDataset v3.0 in ``out`` (module docs);
    ``cameras``: ``video`` (an episode per video, its camera key ``camera``) or ``recording``
    (an episode per recording, a key per camera: :mod:`v2c_data.lerobot.episodes`). Returns
    the files written. ``export --format lerobot --update`` is
    :func:`v2c_data.lerobot.update.update_lerobot` instead.
    """
    if (out / INFO).exists():
        raise ConfigError(
            f"{out} already holds a LeRobot dataset: pass --update to rewrite its commands, or export to an empty folder"
        )
    if cameras not in CAMERA_MODES:
        raise ConfigError(f"--cameras {cameras}: choose one of {', '.join(CAMERA_MODES)}")
    if camera and cameras == "recording":
        raise ConfigError("--camera names the one camera of --cameras video; --cameras recording names them by camera")
    by_video: dict[str, list[ClipRecord]] = {}
    for r in rows:
        by_video.setdefault(r.video_id, []).append(r)
    if not by_video:
        raise ConfigError(f"{ds.root}: no clips to export")
    videos = {v["video_id"]: v for v in ds.read("videos").to_pylist()} if ds.has("videos") else {}
    order = sorted(by_video, key=lambda v: (_one_split(by_video[v]) or "\uffff", v))
    if cameras == "recording":
        plans = per_recording(order, by_video, videos)
    else:
        plans = per_video(order, camera or (ds.meta.get("lerobot") or {}).get("camera") or DEFAULT_CAMERA)
    all_videos = [v for p in plans for v in p.cameras.values()]
    fps = _common_fps(all_videos, videos)
    sources = video_paths(ds, all_videos, None, "auto", "ch0")
    missing = [f"{v}: {why}" for v, (p, why) in sources.items() if p is None]
    if missing:
        raise VideoError(f"{len(missing)} video(s) cannot be read for a LeRobot export: " + "; ".join(missing[:5]))
    rep = reporter("export lerobot", progress, unit="videos")
    rep.start(len(all_videos))
    episodes, written, infos = [], [], {}
    progress_file = out / PROGRESS
    done = _progress(progress_file)
    for e, plan in enumerate(plans):
        chunk, file = chunk_file(e)
        paths, frames, images = {}, set(), {}
        for key, vid in plan.cameras.items():
            path = out / VIDEO_PATH.format(video_key=key, chunk_index=chunk, file_index=file)
            w = _kept(done, out, path, sources[vid][0], fps, plan.frames)
            if w is None:  # not written by an interrupted run of this export: write it
                w = write_mp4(sources[vid][0], path, fps=fps, end=plan.frames)
                done[str(path.relative_to(out))] = {**_stamp(sources[vid][0], plan.frames), "frames": w.frames}
                write_json(progress_file, done)
            infos.setdefault(key, w.info)
            images[key] = _image_sample(path, w.frames)  # here, so the progress bar covers it
            paths[key] = path
            frames.add(w.frames)
            written.append(path)
            rep.advance(item=vid)
        if len(frames) > 1:
            raise VideoError(f"episode of {plan.video_id}: its cameras hold {sorted(frames)} frames; they must agree")
        episodes.append(
            {"video_id": plan.video_id, "frames": frames.pop(), "video_chunk": chunk, "video_file": file,
             "paths": paths, "cameras": plan.cameras, "images": images}
        )  # fmt: skip
    rep.finish()
    texts = _texts(episodes, by_video)
    written += _write_frames_and_meta(out, fps, infos, episodes, by_video, texts)
    progress_file.unlink(missing_ok=True)  # complete: info.json now says so
    return written


def _progress(path: Path) -> dict[str, Any]:
    import json

    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except ValueError:
        return {}


def _stamp(source: Path, end: int | None) -> dict[str, Any]:
    st = source.stat()
    return {"source": str(source.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns, "end": end}


def _kept(done: dict[str, Any], out: Path, path: Path, source: Path, fps: int, end: int | None) -> Mp4Written | None:
    """The video an interrupted run of this export already wrote to ``path`` from this very
    source file (same size and time), complete; None when it must be written."""
    rec = done.get(str(path.relative_to(out)))
    if (
        not rec
        or not path.is_file()
        or {k: rec.get(k) for k in ("source", "size", "mtime_ns", "end")} != _stamp(source, end)
    ):
        return None
    if not on_grid(path, fps, rec["frames"]):
        return None
    return Mp4Written(rec["frames"], "kept", mp4_video_info(path))


def _one_split(clips: list[ClipRecord]) -> str | None:
    splits = {c.split for c in clips}
    return splits.pop() if len(splits) == 1 else None


def _common_fps(order: list[str], videos: dict[str, dict[str, Any]]) -> int:
    rates = {}
    for v in order:
        fps = (videos.get(v) or {}).get("fps")
        if not fps:
            raise ConfigError(f"video {v}: frame rate unknown (run `v2c-data segment` or `add-videos` first)")
        if abs(fps - round(fps)) > 1e-3:
            raise ConfigError(f"video {v}: {fps:g} fps; a LeRobot dataset has one whole-number frame rate")
        rates.setdefault(int(round(fps)), v)
    if len(rates) > 1:
        shown = ", ".join(f"{r} fps ({v})" for r, v in rates.items())
        raise ConfigError(f"the videos have different frame rates ({shown}); a LeRobot dataset has one")
    return next(iter(rates))


def _texts(episodes: list[dict[str, Any]], by_video: dict[str, list[ClipRecord]]) -> list[str]:
    seen: dict[str, None] = {}
    for ep in episodes:
        ep["texts"] = frame_texts(by_video[ep["video_id"]], ep["frames"])
        for t in ep["texts"]:
            seen.setdefault(t, None)
    return list(seen)


def _write_frames_and_meta(
    out: Path,
    fps: int,
    infos: dict[str, dict[str, Any]],
    episodes: list[dict[str, Any]],
    by_video: dict[str, list[ClipRecord]],
    texts: list[str],
) -> list[Path]:
    index_of = {t: i for i, t in enumerate(texts)}
    cols: dict[str, list[np.ndarray]] = {
        c: [] for c in ("timestamp", "frame_index", "episode_index", "index", "task_index")
    }
    ep_rows, clip_rows, start, file_rows, file_no = [], [], 0, 0, 0
    for e, ep in enumerate(episodes):
        n = ep["frames"]
        if file_rows and file_rows + n > ROWS_PER_DATA_FILE:
            file_no, file_rows = file_no + 1, 0
        frame = np.arange(n, dtype=np.int64)
        ep_cols = {
            "timestamp": (frame / fps).astype(np.float32),
            "frame_index": frame,
            "episode_index": np.full(n, e, dtype=np.int64),
            "index": frame + start,
            "task_index": np.array([index_of[t] for t in ep["texts"]], dtype=np.int64),
        }
        for c, a in ep_cols.items():
            cols[c].append(a)
        dchunk, dfile = chunk_file(file_no)
        ep_rows.append(
            {
                "episode_index": e,
                "tasks": list(dict.fromkeys(ep["texts"])),
                "length": n,
                "data/chunk_index": dchunk,
                "data/file_index": dfile,
                "dataset_from_index": start,
                "dataset_to_index": start + n,
                **{
                    f"videos/{key}/{k}": v
                    for key in ep["paths"]
                    for k, v in (
                        ("chunk_index", ep["video_chunk"]),
                        ("file_index", ep["video_file"]),
                        ("from_timestamp", 0.0),
                        ("to_timestamp", n / fps),
                    )
                },
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                **_stats_columns(ep_cols, ep["images"]),
            }
        )
        ep["data_file"] = file_no
        for c in by_video[ep["video_id"]]:
            clip_rows.append(
                {
                    "clip_id": c.clip_id,
                    "video_id": c.video_id,
                    "episode_index": e,
                    "start_frame": c.start_frame,
                    "end_frame": min(c.end_frame, n),
                    "command": c.command,
                    "split": c.split,
                    "verb": c.verb,
                    "action": c.action,
                }
            )
        start, file_rows = start + n, file_rows + n
    written = _write_data(out, episodes, cols)
    features = {key: {"dtype": "video", "shape": [vi.get("video.height"), vi.get("video.width"), 3],
                      "names": ["height", "width", "channels"], "info": vi} for key, vi in infos.items()}  # fmt: skip
    splits = _splits(episodes, by_video)
    write_json(out / INFO, info_json(fps, features, len(episodes), start, len(texts), splits))
    write_texts(out / TASKS, texts, "task_index")
    write_rows(out / EPISODES_FILE, ep_rows)
    write_json(out / "meta/stats.json", _dataset_stats(cols, episodes))
    write_rows(out / V2C_CLIPS, clip_rows)
    meta = {
        "language": "task_index",
        "episodes": {ep["video_id"]: e for e, ep in enumerate(episodes)},
        "cameras": {str(e): ep["cameras"] for e, ep in enumerate(episodes)},
    }
    write_json(out / V2C_META, meta)
    return written + [out / p for p in (INFO, TASKS, EPISODES_FILE, "meta/stats.json", V2C_CLIPS, V2C_META)]


def _write_data(out: Path, episodes: list[dict[str, Any]], cols: dict[str, list[np.ndarray]]) -> list[Path]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    written = []
    for file_no in sorted({ep["data_file"] for ep in episodes}):
        picks = [i for i, ep in enumerate(episodes) if ep["data_file"] == file_no]
        table = pa.table({c: np.concatenate([parts[i] for i in picks]) for c, parts in cols.items()})
        chunk, file = chunk_file(file_no)
        path = out / DATA_PATH.format(chunk_index=chunk, file_index=file)
        atomic_write_with(path, lambda p, t=table: pq.write_table(t, p, compression="snappy"), suffix=".parquet")
        written.append(path)
    return written


def _image_sample(path: Path, frames: int) -> np.ndarray:
    """Up to :data:`IMAGE_SAMPLES` frames of ``path``, evenly spaced, as (N, 3, H, W) in [0, 1].

    Each is reached by a seek to the keyframe before it (the file's frames lie on the
    ``k / fps`` grid), so the cost is a GOP a sample, not the whole video; frames of 300 px
    and more are subsampled to ~150 px a side, as LeRobot's own stats do."""
    import av

    want = sorted(set(np.linspace(0, frames - 1, min(IMAGE_SAMPLES, frames)).round().astype(int).tolist()))
    got = []
    with av.open(str(path)) as ct:
        st = ct.streams.video[0]
        tick = 1 / (float(st.time_base) * float(st.average_rate or st.base_rate))  # time-base units a frame
        for k in want:
            target = round(k * tick)
            ct.seek(target, stream=st, backward=True, any_frame=False)
            for f in ct.decode(st):
                if f.pts is not None and f.pts >= target - tick / 2:
                    got.append(_downsampled(f.to_ndarray(format="rgb24").transpose(2, 0, 1)))
                    break
    return np.stack(got).astype(np.float32) / 255.0


def _downsampled(img: np.ndarray) -> np.ndarray:
    """A frame (C, H, W) as LeRobot's stats see it: from 300 px on, every k-th pixel, ~150 px a side."""
    _, h, w = img.shape
    if max(h, w) < 300:
        return img
    k = int(max(h, w) / 150)
    return img[:, ::k, ::k]


def _stats_columns(ep_cols: dict[str, np.ndarray], images: dict[str, np.ndarray]) -> dict[str, Any]:
    out = {}
    for name, a, image in [*((c, a, False) for c, a in ep_cols.items()), *((k, a, True) for k, a in images.items())]:
        for stat, v in feature_stats(a, image=image).items():
            out[f"stats/{name}/{stat}"] = v
    return out


def _dataset_stats(cols: dict[str, list[np.ndarray]], episodes: list[dict[str, Any]]) -> dict[str, Any]:
    stats = {c: feature_stats(np.concatenate(parts)) for c, parts in cols.items()}
    for key in episodes[0]["images"]:
        stats[key] = feature_stats(np.concatenate([ep["images"][key] for ep in episodes]), image=True)
    for ep in episodes:
        del ep["images"]
    return stats


def _splits(episodes: list[dict[str, Any]], by_video: dict[str, list[ClipRecord]]) -> dict[str, str]:
    names = [_one_split(by_video[ep["video_id"]]) for ep in episodes]
    if any(n is None for n in names):
        return {"train": f"0:{len(episodes)}"}
    out: dict[str, str] = {}
    for n in dict.fromkeys(names):
        idx = [i for i, m in enumerate(names) if m == n]
        out[str(n)] = f"{idx[0]}:{idx[-1] + 1}"
    return out


__all__ = ["export_lerobot", "DEFAULT_CAMERA"]
