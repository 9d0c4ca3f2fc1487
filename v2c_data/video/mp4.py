"""A video (or a stretch of one) as an MP4 file whose frame ``k`` shows at exactly ``k / fps``.

What a LeRobot dataset needs of its videos: MP4, constant frame rate, frame timestamps on
the ``k / fps`` grid (LeRobot finds a frame by its timestamp, within 0.1 ms). The packets are
copied where the source allows it (:func:`v2c_data.video.cut.cut_clips`: whole GOPs
copied, for a stretch that starts inside a GOP its ends re-encoded with the source's codec),
so the copied frames decode bit-identical to the source's; only a source the MP4 container
or the cut code cannot carry (H.264 in AVI, raw video, FFV1, a variable frame rate) is
re-encoded, with H.264 (``libx264``, CRF 17) or else MPEG-4 part 2.

>>> import tempfile
>>> from v2c_data.synthetic.indexed import make_indexed
>>> src = next(iter(make_indexed(tempfile.mkdtemp(), clips=(20,), tail=0).videos.values()))  # MJPG, 15 fps
>>> r = write_mp4(src, src.with_suffix(".mp4"), fps=15)
>>> r.frames, r.mode, r.info["video.codec"]
(20, 'copy', 'mjpeg')
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from ..errors import VideoError
from .cut import CutRequest, CutUnsupported, cut_clips

#: Largest distance (s) between a written frame's timestamp and ``k / fps``: LeRobot's own
#: tolerance is 1e-4 s; a copy keeps the source's timestamps, which must be on the grid.
GRID_TOLERANCE_S = 2e-5
#: Encoders a re-encode uses, first available.
REENCODERS = (("libx264", {"crf": "17", "preset": "veryfast"}), ("mpeg4", {"qmin": "1", "qmax": "3"}))


@dataclass(frozen=True)
class Mp4Written:
    """What :func:`write_mp4` wrote: frames, ``copy`` / ``smart`` / ``encode``, and the video's
    properties in LeRobot's ``info.json`` terms (:func:`mp4_video_info`)."""

    frames: int
    mode: str
    info: dict[str, Any] = field(default_factory=dict)


def write_mp4(
    source: str | os.PathLike, out: str | os.PathLike, *, fps: int, start: int = 0, end: int | None = None
) -> Mp4Written:
    """Write frames ``[start, end)`` of ``source`` (all from ``start`` when ``end`` is None) to the
    MP4 file ``out``, timestamps ``k / fps`` from 0, by packet copy where possible (module docs).

    Raises :class:`~v2c_data.errors.VideoError` naming the file when it cannot be read.
    """
    source, out = Path(source), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stop = end if end is not None else 1 << 62
    for copy_only in (True, False):
        try:
            done = cut_clips(source, [CutRequest("v", start, stop, out)], copy_only=copy_only)
        except CutUnsupported:
            continue
        if "v" in done and on_grid(out, fps, done["v"].frames):
            return Mp4Written(done["v"].frames, done["v"].mode, mp4_video_info(out))
        out.unlink(missing_ok=True)
    n = _reencode(source, out, fps, start, end)
    return Mp4Written(n, "encode", mp4_video_info(out))


def frame_times(path: str | os.PathLike) -> list[float]:
    """The presentation times (s) of ``path``'s video frames, in display order, from its packets."""
    import av

    with av.open(str(path)) as ct:
        st = ct.streams.video[0]
        pts = sorted(p.pts for p in ct.demux(st) if p.size and p.pts is not None)
        return [float(t * st.time_base) for t in pts]


def on_grid(path: str | os.PathLike, fps: int, frames: int) -> bool:
    """Whether ``path`` holds ``frames`` frames, frame ``k`` at ``k / fps`` (within
    :data:`GRID_TOLERANCE_S`)."""
    ts = frame_times(path)
    return len(ts) == frames and all(abs(t - k / fps) <= GRID_TOLERANCE_S for k, t in enumerate(ts))


def mp4_video_info(path: str | os.PathLike) -> dict[str, Any]:
    """The video's properties as LeRobot's ``info.json`` records them for a video feature."""
    import av

    with av.open(str(path)) as ct:
        st = ct.streams.video[0]
        pix = st.codec_context.pix_fmt or ""
        return {
            "video.height": st.height,
            "video.width": st.width,
            "video.codec": st.codec_context.codec.canonical_name,
            "video.pix_fmt": pix,
            "video.is_depth_map": False,
            "video.fps": int(st.base_rate or st.average_rate or 0),
            "video.channels": 1 if "gray" in pix else (4 if "a" in pix.replace("yuvj", "yuv")[3:4] else 3),
            "has_audio": bool(ct.streams.audio),
        }


def _reencode(source: Path, out: Path, fps: int, start: int, end: int | None) -> int:
    import av

    tmp = out.with_name(f".{out.stem}.incomplete.mp4")
    out.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    try:
        with av.open(str(source)) as src, av.open(str(tmp), "w") as dst:
            st_out = None
            for i, frame in enumerate(src.decode(video=0)):
                if i < start:
                    continue
                if end is not None and i >= end:
                    break
                if st_out is None:
                    st_out = _stream(dst, fps, frame.width, frame.height)
                img = frame.reformat(width=st_out.width, height=st_out.height, format="yuv420p")
                img.pts, img.time_base = n, Fraction(1, fps)
                dst.mux(st_out.encode(img))
                n += 1
            if st_out is not None:
                dst.mux(st_out.encode(None))
    except (av.FFmpegError, OSError) as e:
        tmp.unlink(missing_ok=True)
        raise VideoError(f"{source}: cannot be re-encoded to MP4 ({type(e).__name__}: {e})") from None
    if n == 0:
        tmp.unlink(missing_ok=True)
        raise VideoError(f"{source}: no frames from frame {start} on")
    os.replace(tmp, out)
    return n


def _stream(dst: Any, fps: int, width: int, height: int) -> Any:
    import av

    for name, options in REENCODERS:
        if name in av.codecs_available:
            st = dst.add_stream(name, rate=fps, options=dict(options))
            st.width, st.height = width - width % 2, height - height % 2  # 4:2:0 wants even sizes
            st.pix_fmt = "yuv420p"
            st.time_base = Fraction(1, fps)
            return st
    raise VideoError("this FFmpeg build has neither libx264 nor mpeg4: no MP4 can be encoded")


__all__ = ["write_mp4", "Mp4Written", "mp4_video_info", "frame_times", "on_grid"]
