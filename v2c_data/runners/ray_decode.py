"""The decode step as Ray Data rows (no torch here: decode workers stay small and start fast).

:func:`decode_rows` is the ``flat_map`` of :mod:`v2c_data.runners.ray_features`: one
planned video in, its :class:`~v2c_data.features.decode.Frames` chunks and its
:class:`~v2c_data.features.decode.VideoEnd` out, as rows with the same columns. The extra
row numbered :data:`PAD_VIDEO` yields the padding frame instead, so the padding feature is
computed by the same actors, device and precision as every other frame.

>>> row = _end_row(VideoEnd(3, decoded=10, delivered=4, error=None))
>>> row["video"], row["end"], row["frames"].shape, row["error"]
(3, True, (0, 1, 1, 3), '')
"""

from __future__ import annotations

from typing import Any, Iterator

import numpy as np

from ..features.decode import Frames, VideoEnd, decode_video, padding_frame

#: Video number of the one extra work row that yields the padding frame.
PAD_VIDEO = -1


def _frames_row(m: Frames) -> dict[str, Any]:
    return {
        "video": m.video,
        "start": m.start,
        "frames": m.frames,
        "end": False,
        "decoded": 0,
        "delivered": 0,
        "error": "",
    }


def _end_row(m: VideoEnd) -> dict[str, Any]:
    return {
        "video": m.video,
        "start": m.delivered,
        "frames": np.zeros((0, 1, 1, 3), np.uint8),
        "end": True,
        "decoded": m.decoded,
        "delivered": m.delivered,
        "error": m.error or "",
    }


def decode_rows(
    row: dict[str, Any], *, chunk: int, input_size: tuple[int, int], mean_bgr: tuple[int, int, int]
) -> Iterator[dict[str, Any]]:
    """The decode step as a Ray Data flat_map: one planned video in, its frame chunks out."""
    video = int(row["video"])
    if video == PAD_VIDEO:
        yield _frames_row(Frames(PAD_VIDEO, 0, padding_frame(input_size, mean_bgr)))
        return
    for msg in decode_video(video, row["path"], np.asarray(row["unique"], dtype=np.int64), chunk=chunk):
        yield _frames_row(msg) if isinstance(msg, Frames) else _end_row(msg)
