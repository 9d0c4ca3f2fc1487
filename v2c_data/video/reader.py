"""Sequential video decoding: each video is decoded once, front to back.

Frames nobody asked for are only ``grab()``-ed (decoded, never converted), so serving the
sampled frames of many clips costs one pass over the file and no per-clip seeking.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np

from ..errors import VideoError


@dataclass(frozen=True)
class VideoProps:
    fps: float
    width: int
    height: int
    frames_reported: int
    codec: str


def open_capture(path: str | os.PathLike) -> cv2.VideoCapture:
    """Open a video with OpenCV or raise VideoError naming the file."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise VideoError(f"{path}: cannot be opened as a video")
    return cap


def props_of(cap: cv2.VideoCapture) -> VideoProps:
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC))
    codec = "".join(chr((fourcc >> (8 * i)) & 0xFF) for i in range(4)).strip("\x00 ") if fourcc > 0 else ""
    return VideoProps(
        fps=float(cap.get(cv2.CAP_PROP_FPS) or 0.0),
        width=int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
        height=int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        frames_reported=max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0),
        codec=codec,
    )


def iter_frames(
    path: str | os.PathLike, wanted: np.ndarray | None = None, stop: int | None = None
) -> Iterator[tuple[int, np.ndarray | None]]:
    """Decode ``path`` once, yielding ``(frame_index, frame)``.

    ``frame`` is the BGR image when ``wanted`` is None or contains the index, else None
    (the frame was decoded but not converted). Decoding stops after ``stop`` frames or at
    the first frame the decoder cannot produce (a truncated file ends early; the caller
    sees how many frames really decoded from the last index).

    >>> import tempfile, cv2, numpy as np
    >>> p = tempfile.mkdtemp() + "/v.avi"
    >>> w = cv2.VideoWriter(p, cv2.VideoWriter_fourcc(*"MJPG"), 15, (32, 24))
    >>> for i in range(5): _ = w.write(np.full((24, 32, 3), 40 * i, np.uint8))
    >>> w.release()
    >>> [(i, f is not None) for i, f in iter_frames(p, wanted=np.array([1, 3]))]
    [(0, False), (1, True), (2, False), (3, True), (4, False)]
    """
    cap = open_capture(path)
    want = None if wanted is None else set(int(x) for x in np.asarray(wanted).ravel() if x >= 0)
    try:
        i = 0
        while stop is None or i < stop:
            if not cap.grab():
                return
            if want is None or i in want:
                ok, frame = cap.retrieve()
                if not ok:
                    return
                yield i, frame
            else:
                yield i, None
            i += 1
    finally:
        cap.release()


def read_rgb_frames(path: str | os.PathLike, frames: np.ndarray, what: str = "") -> dict[int, np.ndarray]:
    """``frame index -> RGB image`` of the given frames of ``path`` (indices >= 0; one
    sequential decode up to the last one); VideoError names the first that does not decode
    (``what``: words after it, e.g. ``" of clip [0, 9)"``).

    >>> import tempfile, cv2, numpy as np
    >>> p = tempfile.mkdtemp() + "/v.avi"
    >>> w = cv2.VideoWriter(p, cv2.VideoWriter_fourcc(*"MJPG"), 15, (32, 24))
    >>> for i in range(3): _ = w.write(np.full((24, 32, 3), 40 * i, np.uint8))
    >>> w.release()
    >>> sorted(read_rgb_frames(p, np.array([0, 2])))
    [0, 2]
    >>> read_rgb_frames(p, np.array([1, 7]), " of clip [1, 8)")
    Traceback (most recent call last):
    ...
    v2c_data.errors.VideoError: ...: frame 7 of clip [1, 8) does not decode
    """
    real = [int(i) for i in np.asarray(frames).ravel() if i >= 0]
    got: dict[int, np.ndarray] = {}
    if not real:
        return got
    for i, f in iter_frames(path, wanted=np.asarray(real), stop=max(real) + 1):
        if f is not None:
            got[i] = cv2.cvtColor(f, cv2.COLOR_BGR2RGB)
    missing = [i for i in real if i not in got]
    if missing:
        raise VideoError(f"{path}: frame {missing[0]}{what} does not decode")
    return got


def count_decodable(path: str | os.PathLike) -> int:
    """Frames that really decode (one full pass of ``grab()``, nothing converted)."""
    n = 0
    for _ in iter_frames(path, wanted=np.empty(0, dtype=np.int64)):
        n += 1
    return n
