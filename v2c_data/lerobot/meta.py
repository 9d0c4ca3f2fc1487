"""The metadata files of a LeRobotDataset v3.0, written as LeRobot 0.4 writes them.

``meta/info.json`` (fps, features, paths, totals), ``meta/tasks.parquet`` (the text as the
pandas index, ``task_index`` a column), ``meta/episodes/chunk-000/file-000.parquet`` (one
row per episode: where its frames and video are, its tasks, its stats), ``meta/stats.json``.
Stats are LeRobot's: min, max, mean, std, count and the quantiles 1/10/50/90/99 %.

>>> s = feature_stats(np.array([0.0, 1.0, 2.0, 3.0]))
>>> s["min"], s["max"], s["mean"], s["count"]
([0.0], [3.0], [1.5], [4])
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..fsutil import atomic_write_bytes, atomic_write_with
from ..annotations.segments import frame_labels
from ..records import ClipRecord

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
V2C_META = "meta/v2c.json"
V2C_CLIPS = "meta/v2c_clips.parquet"
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
#: The per-frame columns every LeRobot dataset has (LeRobot's DEFAULT_FEATURES).
FRAME_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


def feature_stats(values: np.ndarray, *, image: bool = False) -> dict[str, Any]:
    """LeRobot's stats of one feature: ``values`` of shape (N,) or (N, D); for an image, frames
    (N, C, H, W) scaled to [0, 1], reduced per channel to shape (C, 1, 1)."""
    axis: tuple[int, ...] = (0, 2, 3) if image else (0,)
    v = values.astype(np.float64)
    if v.ndim == 1 and not image:
        v = v[:, None]
    keep = image
    out: dict[str, Any] = {
        "min": np.min(v, axis=axis, keepdims=keep),
        "max": np.max(v, axis=axis, keepdims=keep),
        "mean": np.mean(v, axis=axis, keepdims=keep),
        "std": np.std(v, axis=axis, keepdims=keep),
    }
    for name, q in QUANTILES.items():
        out[name] = np.quantile(v, q, axis=axis, keepdims=keep)
    if image:
        out = {k: a[0] for k, a in out.items()}  # (1, C, 1, 1) -> (C, 1, 1)
    res = {k: a.tolist() for k, a in out.items()}
    res["count"] = [int(v.shape[0])]
    return res


def write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=4) + "\n").encode())


def write_texts(path: Path, texts: list[str], column: str) -> None:
    """A tasks / subtasks parquet as LeRobot reads it: ``pd.read_parquet(path).iloc[i].name`` is text ``i``."""
    import pandas as pd

    df = pd.DataFrame({column: list(range(len(texts)))}, index=texts)
    atomic_write_with(path, lambda p: df.to_parquet(p), suffix=".parquet")


def write_rows(path: Path, rows: list[dict[str, Any]], schema: Any = None) -> None:
    """Rows to a parquet file atomically (with ``schema``: the file's own, to keep its types)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows, schema=schema)
    atomic_write_with(path, lambda p: pq.write_table(table, p, compression="snappy"), suffix=".parquet")


def info_json(
    fps: int, features: dict[str, Any], episodes: int, frames: int, tasks: int, splits: dict[str, str]
) -> dict:
    """``meta/info.json`` for a dataset of one MP4 file per episode."""
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": None,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB,
        "fps": fps,
        "splits": splits,
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": {**features, **FRAME_FEATURES},
    }


def frame_texts(clips: Sequence[ClipRecord], frames: int) -> list[str]:
    """The command of each of a video's ``frames`` frames ("" where no clip is).

    >>> from v2c_data.records import ClipRecord
    >>> c = ClipRecord.from_annotation(clip_id="v_1", video_id="v", start=1, end=3, command="wait",
    ...                                split=None, fmt="csv", file="f", line=1)
    >>> frame_texts([c], 4)
    ['', 'wait', 'wait', '']
    """
    return frame_labels(((c.start_frame, c.end_frame, c.command) for c in clips), frames)


def read_v2c_meta(root: Path) -> dict[str, Any] | None:
    """``meta/v2c.json`` of a LeRobot folder this tool exported, or None."""
    p = root / V2C_META
    return json.loads(p.read_text()) if p.is_file() else None


def chunk_file(i: int) -> tuple[int, int]:
    """The (chunk, file) indices of the ``i``-th file of a kind (1,000 files per chunk)."""
    return divmod(i, CHUNKS_SIZE)


__all__ = [
    "frame_texts",
    "read_v2c_meta",
    "feature_stats",
    "info_json",
    "write_json",
    "write_texts",
    "write_rows",
    "chunk_file",
    "FRAME_FEATURES",
]
