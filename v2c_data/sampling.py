"""The one frame-sampling rule shared by ``segment`` and ``extract-features``.

V2CNet takes n = 30 frames per clip, uniformly between the start frame (inclusive) and
the end frame (exclusive). A clip shorter than n frames keeps every frame and is padded
at the end; padded positions are filled with the ImageNet-mean frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Caffe ImageNet means in OpenCV's BGR order (the paper's "(104, 117, 124)").
IMAGENET_MEAN_BGR = (104, 117, 124)


@dataclass(frozen=True)
class FrameSample:
    """``indices`` has n entries: source frame numbers, then -1 for each padded position."""

    indices: np.ndarray
    real: int

    @property
    def mask(self) -> np.ndarray:
        """True for real frames, False for padding."""
        return self.indices >= 0


def sample_frame_indices(start: int, end: int, n: int = 30) -> FrameSample:
    """Indices of the n frames of clip ``[start, end)``.

    Long clips: the frame at the centre of each of n equal bins (integer arithmetic, so
    identical on every machine; the end frame is never taken). Short clips: every frame,
    then ``n - length`` padding positions marked -1.

    >>> sample_frame_indices(0, 60, 4).indices.tolist()
    [7, 22, 37, 52]
    >>> s = sample_frame_indices(10, 13, 5); s.indices.tolist(), s.real
    ([10, 11, 12, -1, -1], 3)
    """
    if n < 1:
        raise ValueError("n must be at least 1")
    if end <= start:
        raise ValueError(f"empty clip [{start}, {end})")
    length = end - start
    if length >= n:
        idx = start + ((2 * np.arange(n, dtype=np.int64) + 1) * length) // (2 * n)
        return FrameSample(idx, n)
    idx = np.full(n, -1, dtype=np.int64)
    idx[:length] = np.arange(start, end, dtype=np.int64)
    return FrameSample(idx, length)


def mean_frame(height: int, width: int, mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR) -> np.ndarray:
    """A ``(height, width, 3)`` uint8 BGR frame of the ImageNet mean colour, for padding."""
    f = np.empty((height, width, 3), dtype=np.uint8)
    f[:] = np.asarray(mean_bgr, dtype=np.uint8)
    return f
