"""Synthetic videos whose every frame shows its own index, for frame-exactness tests.

Each frame carries its index twice: as big digits (for a person looking at a screenshot)
and as a bar code of 12 black/white cells across the top of the frame, most significant
bit first, which survives lossy codecs (VP8, MJPG) and is read back by
:func:`decode_index`. Clips tile each video with shared boundaries; the annotation files
are IIT-V2C ``train.txt`` / ``test.txt``.

>>> import numpy as np
>>> decode_index(index_frame(1234))
1234
>>> import tempfile
>>> s = make_indexed(tempfile.mkdtemp(), n_videos=1, clips=[20, 30])
>>> [(c.start, c.end) for c in s.clips]
[(0, 20), (20, 50)]
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .videos import FPS, HEIGHT, WIDTH, SynthClip, SyntheticData

BITS = 12
CELL_W = WIDTH // BITS  # 26 px wide cells: far larger than any codec block
BAR_H = 40
COMMANDS = (
    "righthand carry spatula",
    "lefthand take cup",
    "bothhand pour milk to bowl",
    "righthand stir egg",
    "lefthand open bowl",
    "garbage",
)


def index_frame(i: int) -> np.ndarray:
    """A 320x240 BGR frame that encodes ``i`` (0 <= i < 4096)."""
    if not 0 <= i < 1 << BITS:
        raise ValueError(f"frame index {i} does not fit in {BITS} bits")
    img = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
    for b in range(BITS):
        on = (i >> (BITS - 1 - b)) & 1
        img[:BAR_H, b * CELL_W : (b + 1) * CELL_W] = 255 if on else 0
    cv2.putText(img, str(i), (20, 190), cv2.FONT_HERSHEY_SIMPLEX, 3.2, (255, 255, 255), 8)
    return img


def decode_index(img: np.ndarray, *, rgb: bool = False) -> int:
    """Read back the index :func:`index_frame` drew (any size: cells are found by proportion).

    ``img`` is BGR (OpenCV) or RGB/RGBA (``rgb=True``, e.g. a canvas readback); only the
    grey level matters, so the channel order only changes which channels are averaged.
    """
    h, w = img.shape[:2]
    grey = img[..., :3].mean(axis=2) if img.ndim == 3 else img
    bar = grey[: max(1, int(h * BAR_H / HEIGHT * 0.8))]
    value = 0
    for b in range(BITS):
        x0, x1 = int(w * (b + 0.25) / BITS), int(w * (b + 0.75) / BITS)
        value = (value << 1) | int(bar[:, x0:x1].mean() > 127)
    return value


def make_indexed(
    out: str | os.PathLike, n_videos: int = 1, clips: Sequence[int] = (20, 30, 25), tail: int = 10, split_every: int = 3
) -> SyntheticData:
    """Write ``n_videos`` flat-layout MJPG videos of index frames and IIT-V2C annotation files.

    ``clips`` are the clip lengths of each video (shared boundaries from frame 0); ``tail``
    frames follow the last clip; every ``split_every``-th clip goes to the test file.
    """
    data = SyntheticData(Path(out))
    flat = data.flat_root
    flat.mkdir(parents=True, exist_ok=True)
    k_all = 0
    for v in range(n_videos):
        video_id = f"P{3 + v:02d}_cam01_P{3 + v:02d}_coffee"
        pos = 0
        for k, length in enumerate(clips, start=1):
            cmd = COMMANDS[k_all % len(COMMANDS)]
            split = "test" if k % split_every == 0 else "train"
            data.clips.append(SynthClip(f"{video_id}_{k}", video_id, pos, pos + int(length), cmd, split))
            pos += int(length)
            k_all += 1
        path = flat / f"{video_id}.avi"
        w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (WIDTH, HEIGHT))
        for i in range(pos + tail):
            w.write(index_frame(i))
        w.release()
        data.videos[video_id] = path
    ann = data.root / "annotations"
    ann.mkdir(exist_ok=True)
    for split in ("train", "test"):
        recs = [c for c in data.clips if c.split == split]
        if recs:  # an empty annotation file is refused by the importer
            p = ann / f"{split}.txt"
            p.write_text("".join(f"{c.clip_id}\n{c.start} {c.end}\n{c.command}\n\n" for c in recs))
            data.annotation_files.append(p)
    return data


__all__ = ["index_frame", "decode_index", "make_indexed"]
