"""Probe a video file's container metadata (fast: no full decode)."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import cv2

from .reader import props_of


def probe_video(path: str | os.PathLike) -> dict[str, Any]:
    """Container facts of ``path`` as a videos.parquet row fragment.

    ``status`` is ``ok`` or ``unreadable`` here; ``truncated`` is decided after a full
    decode shows fewer frames than reported (see :mod:`v2c_data.video.segment`).

    >>> probe_video("/nonexistent.avi")["status"]
    'missing'
    """
    p = Path(path)
    row: dict[str, Any] = {"container": p.suffix.lstrip(".").lower() or None}
    try:
        st = p.stat()
    except FileNotFoundError:
        return {**row, "status": "missing", "reason": f"no file at {p}"}
    row.update(size_bytes=st.st_size, mtime_ns=st.st_mtime_ns)
    if not stat.S_ISREG(st.st_mode):  # a FIFO or device would block the decoder forever
        return {**row, "status": "unreadable", "reason": "not a regular file"}
    if st.st_size == 0:
        return {**row, "status": "unreadable", "reason": "file is empty (0 bytes)"}
    cap = cv2.VideoCapture(str(p))
    try:
        if not cap.isOpened():
            return {**row, "status": "unreadable", "reason": "OpenCV cannot open it as a video"}
        props = props_of(cap)
        row.update(
            codec=props.codec or None,
            fps=props.fps or None,
            width=props.width or None,
            height=props.height or None,
            frames_reported=props.frames_reported,
        )
        if not cap.grab():
            return {**row, "status": "unreadable", "reason": "no frame could be decoded"}
    finally:
        cap.release()
    return {**row, "status": "ok", "reason": None}
