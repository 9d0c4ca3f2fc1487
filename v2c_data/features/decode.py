"""The decode step of extract-features: one sequential decode per video, sampled frames out.

Both runners call :func:`decode_video`: the local runner in decode threads, the Ray runner
in one CPU task per video. It reads the video once, front to back
(:func:`v2c_data.video.reader.iter_frames`): frames nobody samples are only grabbed, the
sampled ones (the video's merged, sorted frame list, see
:class:`v2c_data.features.plan.VideoPlan`) are converted to RGB and sent on in chunks as
:class:`Frames` messages, then one :class:`VideoEnd`. Frames stay ``uint8`` until the CNN.

A video that cannot be opened or stops decoding is not an exception here: the
:class:`VideoEnd` says how far decoding got and why, and the store step turns that into
the clips' failure reasons. Anything else (a bug) propagates.

>>> import tempfile, cv2, numpy as np
>>> from pathlib import Path
>>> p = Path(tempfile.mkdtemp()) / "v.avi"
>>> w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 15, (32, 24))
>>> for i in range(6): _ = w.write(np.full((24, 32, 3), 40 * i, np.uint8))
>>> w.release()
>>> msgs = list(decode_video(0, p, np.array([1, 2, 4]), chunk=2))
>>> [(type(m).__name__, m.start, len(m.frames)) for m in msgs[:-1]], msgs[-1]
([('Frames', 0, 2), ('Frames', 2, 1)], VideoEnd(video=0, decoded=5, delivered=3, error=None))
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np

from ..errors import VideoError
from ..sampling import mean_frame
from ..video.reader import iter_frames

#: Frames per :class:`Frames` message of the local runner's decode threads.
CHUNK = 16
#: What a broken or truncated file raises while decoding (a video's fault, not a bug).
DECODE_ERRORS = (VideoError, cv2.error, OSError)


@dataclass(frozen=True)
class Frames:
    """Sampled frames ``start .. start + len(frames) - 1`` of a video's frame list.

    ``frames`` is ``(k, H, W, 3)`` uint8 RGB; ``video`` is the video's number in the plan.
    """

    video: int
    start: int
    frames: np.ndarray


@dataclass(frozen=True)
class VideoEnd:
    """A video's decode is over: ``decoded`` frames read, ``delivered`` sampled frames sent."""

    video: int
    decoded: int
    delivered: int
    error: str | None


@dataclass(frozen=True)
class DecodeCrash:
    """A decode thread hit an unexpected exception (a bug): the pipeline re-raises it."""

    video: int
    error: BaseException


def decode_video(
    video: int, path: str | os.PathLike, unique: np.ndarray, *, chunk: int = CHUNK, stop: threading.Event | None = None
) -> Iterator[Frames | VideoEnd]:
    """Decode ``path`` once and yield its sampled frames ``unique`` (sorted) in order.

    Chunks hold at most ``chunk`` frames of one size; the last message is a
    :class:`VideoEnd`. ``stop`` (set by an interrupted pipeline) ends the generator early,
    without a :class:`VideoEnd`.
    """
    buf: list[np.ndarray] = []
    last, delivered, error = -1, 0, None
    try:
        for i, frame in iter_frames(path, wanted=unique, stop=int(unique[-1]) + 1):
            last = i
            if stop is not None and stop.is_set():
                return
            if frame is None:
                continue
            rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            if buf and buf[0].shape != rgb.shape:
                yield Frames(video, delivered, np.stack(buf))
                delivered += len(buf)
                buf = []
            buf.append(rgb)
            if len(buf) == chunk:
                yield Frames(video, delivered, np.stack(buf))
                delivered += len(buf)
                buf = []
    except DECODE_ERRORS as e:
        error = str(e)
    if buf:
        yield Frames(video, delivered, np.stack(buf))
        delivered += len(buf)
    yield VideoEnd(video, last + 1, delivered, error)


def padding_frame(input_size: tuple[int, int], mean_bgr: tuple[int, int, int]) -> np.ndarray:
    """The ``(1, h, w, 3)`` uint8 RGB mean frame at the CNN's input size (padded positions)."""
    h, w = input_size
    return cv2.cvtColor(mean_frame(h, w, mean_bgr), cv2.COLOR_BGR2RGB)[None]
