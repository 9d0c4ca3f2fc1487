"""Where a video id's file lives under a video root, in either supported layout.

- ``breakfast``: ``[BreakfastII_15fps_qvga_sync/]<P>/<cam>/<P>_<activity>.avi``; the
  annotations' ``stereo01`` camera is the folder ``stereo`` with ``<P>_<activity>_ch0.avi``
  and ``_ch1.avi`` (which channel is meant is ambiguous: an option, default ch0).
- ``flat``: IIT-V2C's ``[avi_video/]<video_id>.avi``.

>>> import tempfile, pathlib
>>> root = pathlib.Path(tempfile.mkdtemp())
>>> p = root / "P38" / "stereo" / "P38_juice_ch0.avi"; p.parent.mkdir(parents=True); _ = p.write_bytes(b"x")
>>> resolve_video_path(root, "P38_stereo01_P38_juice").relative_to(root).as_posix()
'P38/stereo/P38_juice_ch0.avi'
"""

from __future__ import annotations

import os
from pathlib import Path

from ..ids import id_problem, parse_video_id

LAYOUTS = ("auto", "breakfast", "flat")
EXTENSIONS = (".avi", ".mp4", ".mkv", ".mov")
BREAKFAST_DIR = "BreakfastII_15fps_qvga_sync"
FLAT_DIR = "avi_video"


def candidate_paths(
    root: Path, video_id: str, layout: str = "auto", stereo_channel: str = "ch0"
) -> list[tuple[str, Path]]:
    """All ``(layout, path)`` places a video may be, in the order they are tried."""
    if id_problem(video_id, "video id"):  # never build a path from an unsafe id
        return []
    out: list[tuple[str, Path]] = []
    if layout in ("auto", "breakfast"):
        parts = parse_video_id(video_id)
        if parts is not None:
            cam = "stereo" if parts.camera.startswith("stereo") else parts.camera
            stem = f"{parts.person}_{parts.activity}" + (f"_{stereo_channel}" if cam == "stereo" else "")
            for base in (root, root / BREAKFAST_DIR):
                for ext in EXTENSIONS:
                    out.append(("breakfast", base / parts.person / cam / f"{stem}{ext}"))
    if layout in ("auto", "flat"):
        for base in (root, root / FLAT_DIR):
            for ext in EXTENSIONS:
                out.append(("flat", base / f"{video_id}{ext}"))
    return out


def resolve_video_path(
    root: str | os.PathLike, video_id: str, layout: str = "auto", stereo_channel: str = "ch0"
) -> Path | None:
    """The first existing file for ``video_id`` under ``root``, or None."""
    found = resolve_video(root, video_id, layout, stereo_channel)
    return found[1] if found else None


def resolve_video(
    root: str | os.PathLike, video_id: str, layout: str = "auto", stereo_channel: str = "ch0"
) -> tuple[str, Path] | None:
    """``(layout, path)`` of the first existing file for ``video_id``, or None."""
    root = Path(root)
    for lay, p in candidate_paths(root, video_id, layout, stereo_channel):
        if p.exists() and not p.is_dir():  # non-regular files are found, then refused by the probe
            return lay, p
    return None
