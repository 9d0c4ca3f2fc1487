"""Features of a whole video, every K frames, for finding clip boundaries.

The frames ``0, K, 2K, …`` of a video go through the CNN the run's feature set was made
with, with that set's preprocessing and precision (its ``meta.json``), so they are the
same kind of features the run learnt from. They are kept like every other feature set,
in ``features/<run's set>.every<K>/`` (:class:`v2c_data.features.store.FeatureWriter`):
one entry per :data:`CHUNK` grid frames, id ``<video id>.c<n>``, its frame range recorded,
so a rerun computes only what is missing and a store made with another CNN, weights or
preprocessing is refused (the writer compares the settings).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..dataset import Dataset
from ..features.encode import preprocess
from ..features.store import FeatureWriter, open_features
from ..model.predict import embed
from ..video.reader import read_rgb_frames

CHUNK = 64  # grid frames per store entry
#: meta.json keys of the run's set that do not describe how one frame's features are made
_NOT_COPIED = (
    "name",
    "dtype",
    "frames",
    "tool_version",
    "complete",
    "clips",
    "failed",
    "precision_choice",
    "sampling",
    "padding",
)


def frame_set_name(features: str, every: int) -> str:
    """``<features>.every<K>``: the frame-feature set of the run's feature set ``features``.

    >>> frame_set_name("resnet50-imagenet", 4)
    'resnet50-imagenet.every4'
    """
    return f"{features}.every{int(every)}"


def frame_settings(meta: dict[str, Any], every: int) -> dict[str, Any]:
    """The settings of a frame-feature set made like the feature set described by ``meta``."""
    out = {k: v for k, v in meta.items() if k not in _NOT_COPIED}
    return {
        **out,
        "frames": CHUNK,
        "every": int(every),
        "kind": "video-frames",
        "source_features": meta.get("name"),
        "sampling": f"frames 0, {every}, {2 * every}, ... of the whole video",
    }


def _chunk_id(video_id: str, i: int) -> str:
    return f"{video_id}.c{i:05d}"


def grid(length: int, every: int) -> np.ndarray:
    """The grid frames of a video of ``length`` frames.

    >>> grid(10, 4).tolist()
    [0, 4, 8]
    """
    return np.arange(0, max(int(length), 0), int(every), dtype=np.int64)


def _compute(
    path: Path, frames: np.ndarray, backbone: Any, meta: dict[str, Any], device: Any, batch: int = 32
) -> np.ndarray:
    """``(len(frames), dim)`` features of the given frames of ``path`` (one sequential decode)."""
    got = read_rgb_frames(path, frames)
    out = []
    for s in range(0, len(frames), batch):
        rgb = np.stack([got[int(i)] for i in frames[s : s + batch]])
        out.append(embed(backbone, preprocess(rgb, backbone.input_size, backbone.mean, backbone.std), meta, device))
    return np.concatenate(out)


def ensure_frame_features(
    ds: Dataset,
    name: str,
    settings: dict[str, Any],
    videos: Sequence[tuple[str, Path, int]],
    *,
    backbone: Any,
    device: Any,
    advance: Any = None,
) -> None:
    """Compute the missing chunks of ``videos`` (``(video id, file, length)``) into the set ``name``."""
    every = int(settings["every"])
    with FeatureWriter(ds, name, settings, shard_size=64) as w:
        for vid, path, length in videos:
            g = grid(length, every)
            for i, s in enumerate(range(0, len(g), CHUNK)):
                part = g[s : s + CHUNK]
                rng = (int(part[0]), int(part[-1]) + 1)
                if w.has(_chunk_id(vid, i), rng):
                    continue
                feats = _compute(path, part, backbone, settings, device)
                arr = np.zeros((CHUNK, feats.shape[1]), np.float32)
                arr[: len(part)] = feats
                w.add(_chunk_id(vid, i), arr, len(part), rng)
            if advance is not None:
                advance(vid)


def read_frame_features(
    dataset: Dataset | str | os.PathLike, name: str, video_id: str, length: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(grid frames, (n, dim) features)`` of one video from the set ``name``."""
    store = open_features(dataset, name)
    every = int(store.meta["every"])
    g = grid(length, every)
    parts = []
    for i, _ in enumerate(range(0, len(g), CHUNK)):
        arr, mask = store.get(_chunk_id(video_id, i))
        parts.append(np.asarray(arr, np.float32)[: int(mask.sum())])
    feats = np.concatenate(parts) if parts else np.zeros((0, store.dim), np.float32)
    return g[: len(feats)], feats


__all__ = ["CHUNK", "frame_set_name", "frame_settings", "grid", "ensure_frame_features", "read_frame_features"]
