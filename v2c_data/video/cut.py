"""Cut clips out of a source video by copying its packets (PyAV), re-encoding only what must be.

One front-to-back pass over the source's packets, grouped into GOPs (a keyframe and the
packets up to the next one). For every clip:

- a GOP whose displayed frames all lie inside the clip is **copied**: its packets go into
  the clip file unchanged (timestamps shifted), so those frames decode bit-identical to
  the source's. An intra-only source (MJPG, PNG, raw) is all one-frame GOPs: every clip
  is a pure copy, with no decode and no encode;
- a GOP the clip covers only in part (its first and last, for a GOP codec) is decoded once
  and the clip's frames of it are **re-encoded with the source's codec** ("smart cut"),
  at high quality, into the same stream; the codec's in-band headers are kept consistent
  (MPEG-4 part 2: its VOL header; H.264: SPS/PPS, length-prefixed as MP4 wants).

A clip written only by copying is ``copy``; one with re-encoded frames is ``smart``.
What this module cannot cut exactly (no encoder, open GOPs, an unknown codec's headers)
raises :class:`CutUnsupported` and leaves no clip file of that pass behind; the caller then
decodes and encodes the clips instead (``encode``). Memory: one GOP of packets plus, at a
clip boundary, that GOP's decoded frames; nothing grows with the video's length.

>>> import tempfile, pathlib, cv2
>>> from v2c_data.synthetic.indexed import index_frame
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> w = cv2.VideoWriter(str(d / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240))
>>> for i in range(20): _ = w.write(index_frame(i))
>>> w.release()
>>> r = cut_clips(d / "v.avi", [CutRequest("a", 5, 12, d / "a.avi")])
>>> r["a"].frames, r["a"].mode
(7, 'copy')
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Sequence

from ..errors import VideoError

#: How a clip file was written (the manifest's clip_write_mode).
WRITE_MODES = ("copy", "smart", "encode")
#: Source codec -> the encoder a smart cut re-encodes its partial GOPs with (first available).
ENCODERS: dict[str, tuple[str, ...]] = {
    "mpeg4": ("mpeg4",),
    "h264": ("libx264", "libopenh264"),
    "ffv1": ("ffv1",),
    "mjpeg": ("mjpeg",),
}
#: Codecs whose every frame stands alone and carries no stream header: copying never needs one.
INTRA_ONLY = ("mjpeg", "png", "rawvideo", "huffyuv", "utvideo")
#: Encoder options for the re-encoded ends: near-lossless, no B-frames (so DTS = PTS there).
ENCODER_OPTIONS = {
    "mpeg4": {"qmin": "1", "qmax": "2", "bf": "0"},
    "libx264": {"crf": "10", "preset": "veryfast", "bf": "0", "tune": "fastdecode"},
    "libopenh264": {"b": "20M"},
    "ffv1": {},
    "mjpeg": {"qmin": "1", "qmax": "2"},
}
CONTAINERS = (".avi", ".mp4", ".mov", ".mkv")


class CutUnsupported(VideoError):
    """This source cannot be cut by copying packets exactly; decode and encode it instead."""


@dataclass(frozen=True)
class CutRequest:
    """One clip to cut: frames ``[start, end)`` of the source into the file ``path``."""

    clip_id: str
    start: int
    end: int
    path: Path


@dataclass(frozen=True)
class CutResult:
    """What was written for a clip: its frame count and ``copy`` or ``smart``."""

    frames: int
    mode: str
    copied: int = 0
    encoded: int = 0


def clip_suffix(source: str | os.PathLike) -> str:
    """The clip file extension for a copied clip of ``source`` (its own container).

    >>> clip_suffix("/x/P03_cam01_P03_tea.AVI"), clip_suffix("a.webm")
    ('.avi', '.mkv')
    """
    s = Path(source).suffix.lower()
    return s if s in CONTAINERS else ".mkv"


def cut_support(source: str | os.PathLike, *, copy_only: bool = False) -> str | None:
    """Why ``source`` cannot be cut by packet copy (None when it can be tried).

    Checks what can be known without reading the file through: one video stream, a codec
    whose headers this module keeps consistent, and an encoder for its partial GOPs.
    ``copy_only``: the cut will copy whole GOPs only (no encoder needed, any codec).
    """
    import av

    try:
        with av.open(str(source)) as ct:
            if not ct.streams.video:
                return "no video stream"
            st = ct.streams.video[0]
            name = st.codec_context.name
            if name in INTRA_ONLY or (copy_only and name != "h264"):
                return None
            if name not in ENCODERS:
                return f"codec {name}: no smart-cut support"
            if _encoder_name(name) is None:
                return f"codec {name}: no encoder in this FFmpeg build"
            if name == "h264" and not _avcc_ok(bytes(st.codec_context.extradata or b"")):
                return "H.264 without 4-byte length-prefixed avcC extradata"
    except (av.FFmpegError, OSError) as e:
        return f"PyAV cannot open it: {e}"
    return None


def clip_file_frames(path: str | os.PathLike) -> int:
    """Frames a clip file holds: its video packets, counted without decoding.

    Raises :class:`VideoError` naming the file when it cannot be read as a video.
    """
    import av

    try:
        with av.open(str(path)) as ct:
            if not ct.streams.video:
                raise VideoError(f"{path}: no video stream")
            st = ct.streams.video[0]
            return sum(1 for p in ct.demux(st) if p.size and not p.is_discard)
    except (av.FFmpegError, OSError) as e:
        raise VideoError(f"{path}: cannot be read as a video: {e}") from None


#: (path, inode, size, mtime) -> frames counted: a server's checks count each file once
_COUNTED: dict[tuple[str, int, int, int], int] = {}
_COUNTED_MAX = 500_000


def clip_file_frames_once(path: str | os.PathLike) -> int:
    """:func:`clip_file_frames`, remembered in this process while the file is unchanged (same
    inode, size and mtime: a clip file is rewritten by a rename, a new inode). The review
    server checks every cut clip file each minute, and the videos a stage touches more often:
    at 11,000 clips, counting packets again took seconds of its interpreter."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise VideoError(f"{path}: cannot be read as a video: {e.strerror or e}") from None
    key = (os.fspath(path), st.st_ino, st.st_size, st.st_mtime_ns)
    n = _COUNTED.get(key)
    if n is None:
        n = clip_file_frames(path)
        if len(_COUNTED) >= _COUNTED_MAX:
            _COUNTED.clear()
        _COUNTED[key] = n
    return n


def _encoder_name(codec: str) -> str | None:
    import av

    for enc in ENCODERS.get(codec, ()):
        try:
            av.codec.Codec(enc, "w")
        except (av.codec.codec.UnknownCodecError, ValueError):
            continue
        return enc
    return None


def _avcc_ok(extradata: bytes) -> bool:
    """Whether H.264 extradata is avcC with 4-byte NAL lengths (what MP4/MKV carry)."""
    return len(extradata) > 6 and extradata[0] == 1 and (extradata[4] & 3) == 3


@dataclass
class _Gop:
    """A keyframe and the packets after it in decode order, up to the next keyframe."""

    packets: list[Any]
    first: int  # display index of its first shown frame
    pts: list[int] = field(default_factory=list)  # shown frames' pts, display order
    closed: bool = True  # no packet is shown before the keyframe
    frames: list[Any] | None = None  # decoded, when a clip needs part of it

    @property
    def shown(self) -> int:
        return len(self.pts)


def cut_clips(
    source: str | os.PathLike, requests: Sequence[CutRequest], stop: int | None = None, *, copy_only: bool = False
) -> dict[str, CutResult]:
    """Cut every request's frames ``[start, end)`` (at most ``stop`` frames of the source).

    ``copy_only``: copy whole GOPs only, of any codec (a clip that starts or ends inside a
    GOP raises :class:`CutUnsupported`): for spans that start at keyframes, such as the
    episodes of a LeRobot video file.

    Each clip goes to a temporary name beside its ``path`` and is renamed into place
    when complete; a clip with no frames in the source writes no file and is absent from
    the result. Raises :class:`CutUnsupported` (after removing the clip files this call
    wrote) when the source turns out not to be cuttable exactly.
    """
    import av

    why = cut_support(source, copy_only=copy_only)
    if why:
        raise CutUnsupported(f"{source}: {why}")
    todo = sorted(requests, key=lambda r: (r.start, r.end, r.clip_id))
    cutter = _Cutter(source, todo, stop)
    cutter.copy_only = copy_only
    try:
        with av.open(str(source)) as ct:
            cutter.run(ct)
    except av.FFmpegError as e:
        cutter.abort()
        raise CutUnsupported(f"{source}: {type(e).__name__}: {e}") from None
    except BaseException:
        cutter.abort()
        raise
    return cutter.results


def _remove(requests: Sequence[CutRequest], done: dict[str, CutResult]) -> None:
    for r in requests:
        if r.clip_id in done:
            r.path.unlink(missing_ok=True)


class _Cutter:
    """The pass over one source: GOPs in, clips out."""

    def __init__(self, source: str | os.PathLike, todo: list[CutRequest], stop: int | None):
        self.source, self.todo, self.stop = str(source), todo, stop
        self.nxt = 0
        self.open: dict[str, _ClipOut] = {}
        self.results: dict[str, CutResult] = {}
        self.shown = 0  # frames shown so far (display index of the next GOP's first frame)
        self.copy_only = False

    def run(self, ct: Any) -> None:
        st = ct.streams.video[0]
        self.st = st
        self.codec = st.codec_context.name
        rate = st.average_rate or st.guessed_rate
        self.frame_ticks = max(1, round(1 / (rate * st.time_base))) if rate and st.time_base else 1
        gop: list[Any] = []
        for p in ct.demux(st):
            if p.size == 0 or (p.pts is None and p.dts is None):
                continue  # the demuxer's end marker, or an empty (dropped) frame
            if p.is_keyframe and gop:
                if not self._gop(gop):
                    return
                gop = []
            gop.append(p)
        if gop:
            self._gop(gop)
        self._finish_all()

    def _gop(self, packets: list[Any]) -> bool:
        """Serve one GOP to the clips that need it; False once no clip needs more."""
        g = _make_gop(packets, self.shown)
        if not g.packets[0].is_keyframe or (self.codec == "h264" and not _has_idr(bytes(g.packets[0]))):
            g.closed = False  # a file that starts without a keyframe; an H.264 I-frame that is no IDR
        end = g.first + g.shown
        if self.stop is not None:
            end = min(end, self.stop)
        while self.nxt < len(self.todo) and self.todo[self.nxt].start < end:
            r = self.todo[self.nxt]
            self.nxt += 1
            if r.end > r.start:
                self.open[r.clip_id] = _ClipOut(r, self)
        for cid in list(self.open):
            out = self.open[cid]
            lo, hi = max(out.req.start, g.first), min(out.req.end, end)
            if lo < hi:
                covered = lo == g.first and hi == g.first + g.shown
                if covered and (g.closed or out.copied_last):
                    out.copy_gop(g)
                elif self.copy_only:
                    raise CutUnsupported(f"{self.source}: frames {lo}-{hi} are part of a GOP (copy only)")
                else:
                    out.encode(g, lo, hi, self)
            if out.req.end <= end or (self.stop is not None and end >= self.stop):
                self._finish(cid)
        self.shown = g.first + g.shown
        return not (self.nxt >= len(self.todo) and not self.open) and (self.stop is None or self.shown < self.stop)

    def decode(self, g: _Gop) -> list[Any]:
        """The GOP's shown frames in display order (decoded once, shared by its clips)."""
        if g.frames is None:
            if not g.closed:
                raise CutUnsupported(f"{self.source}: an open GOP at frame {g.first} cannot be decoded alone")
            dec = self.st.codec_context
            frames = []
            for p in g.packets:
                frames.extend(dec.decode(p))
            frames.extend(dec.decode(None))
            dec.flush_buffers()  # the next GOP decodes from its own keyframe
            frames.sort(key=lambda f: f.pts)
            if [f.pts for f in frames] != g.pts:
                raise CutUnsupported(
                    f"{self.source}: GOP at frame {g.first} decodes {len(frames)} frames, its packets show {g.shown}"
                )
            g.frames = frames
        return g.frames

    def _finish(self, cid: str) -> None:
        out = self.open.pop(cid)
        res = out.close()
        if res is not None:
            self.results[cid] = res

    def _finish_all(self) -> None:
        for cid in list(self.open):
            self._finish(cid)

    def abort(self) -> None:
        """Drop the clips being written and the ones finished: a failed pass leaves no clip file."""
        for out in self.open.values():
            out.abort()
        self.open.clear()
        _remove(self.todo, self.results)
        self.results.clear()


def _make_gop(packets: list[Any], first: int) -> _Gop:
    shown = sorted(p.pts if p.pts is not None else p.dts for p in packets if not p.is_discard)
    key = packets[0].pts if packets[0].pts is not None else packets[0].dts
    return _Gop(packets, first, shown, closed=all(t >= key for t in shown) and not any(p.is_discard for p in packets))


def _has_idr(data: bytes) -> bool:
    """Whether length-prefixed H.264 data holds an IDR slice (NAL type 5): a closed GOP's start.

    >>> _has_idr(bytes([0, 0, 0, 2, 0x06, 0, 0, 0, 0, 2, 0x65, 0x88])), _has_idr(bytes([0, 0, 0, 1, 0x41]))
    (True, False)
    """
    pos = 0
    while pos + 4 < len(data):
        n = int.from_bytes(data[pos : pos + 4], "big")
        if data[pos + 4] & 0x1F == 5:
            return True
        pos += 4 + n
    return False


def _clone(p: Any, pts: int | None, dts: int | None, data: bytes | None = None) -> Any:
    """A new packet with ``p``'s bytes (or ``data``) and flags and these timestamps (muxing
    consumes a packet, and one source packet may go into several clips)."""
    import av

    data = bytes(p) if data is None else data
    q = av.Packet(len(data))  # its own buffer, zero-padded as decoders require
    memoryview(q)[:] = data
    q.pts, q.dts = pts, dts
    q.time_base = p.time_base
    q.duration = p.duration
    q.is_keyframe = p.is_keyframe
    return q


class _ClipOut:
    """One clip file being written: copied GOPs and re-encoded runs in one stream."""

    def __init__(self, req: CutRequest, cutter: _Cutter):
        import av

        self.req, self.cutter = req, cutter
        req.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = req.path.with_name(f".{req.path.stem}.incomplete{req.path.suffix}")
        self.ct = av.open(str(self.tmp), "w")
        try:
            self.st = self.ct.add_stream_from_template(cutter.st)
        except av.codec.codec.UnknownCodecError:  # decoded by another library's name (AV1: libdav1d)
            self.st = self.ct.add_stream_from_template(cutter.st, opaque=True)
        self.offset: int | None = None  # source pts of the clip's first frame
        self.last_dts: int | None = None
        self.enc: Any = None
        self.copied = self.encoded = 0
        self.copied_last = False
        self.delay = 0
        self.headers = _Headers(cutter.codec, bytes(cutter.st.codec_context.extradata or b""))

    def copy_gop(self, g: _Gop) -> None:
        self._end_run()
        if self.offset is None:
            self.offset = g.pts[0]
        for i, p in enumerate(g.packets):
            data = self.headers.for_copied(bytes(p), first=i == 0, after_encode=self.encoded > 0)
            pts = None if p.pts is None else p.pts - self.offset  # AVI B-frames may carry only a DTS
            dts = None if p.dts is None else p.dts - self.offset
            self._mux(_clone(p, pts, dts, data))
        self.copied += g.shown
        self.copied_last = True

    def encode(self, g: _Gop, lo: int, hi: int, cutter: _Cutter) -> None:
        frames = cutter.decode(g)[lo - g.first : hi - g.first]
        if self.offset is None:
            self.offset = frames[0].pts
        key = g.packets[0]
        # Re-encoded frames have no reordering: their DTS runs the source keyframe's decode
        # delay behind their PTS, so they meet copied GOPs on the source's own DTS grid.
        self.delay = key.pts - key.dts if key.pts is not None and key.dts is not None else 0
        if self.enc is None:
            self.enc = _open_encoder(cutter.st, frames[0])
        for f in frames:
            f.pict_type = 0  # let the encoder choose (its first frame is a keyframe)
            for pkt in self.enc.encode(f):
                self._mux_encoded(pkt)
        self.encoded += len(frames)
        self.copied_last = False

    def _end_run(self) -> None:
        if self.enc is not None:
            for pkt in self.enc.encode(None):
                self._mux_encoded(pkt)
            self.enc = None

    def _mux_encoded(self, pkt: Any) -> None:
        pts = pkt.pts - self.offset
        dts = pts - self.delay
        if self.last_dts is not None and dts <= self.last_dts:
            dts = self.last_dts + 1
        if dts > pts:
            raise CutUnsupported(
                f"{self.cutter.source}: clip {self.req.clip_id}: no room for the re-encoded frames' decode timestamps"
            )
        data = self.headers.for_encoded(bytes(pkt))
        q = _clone(pkt, pts, dts, data)
        q.duration = pkt.duration or self.cutter.frame_ticks
        self._mux(q)

    def _mux(self, q: Any) -> None:
        if q.dts is not None:
            if self.last_dts is not None and q.dts <= self.last_dts:
                raise CutUnsupported(f"{self.cutter.source}: clip {self.req.clip_id}: decode timestamps go back")
            self.last_dts = q.dts
        q.stream = self.st
        self.ct.mux(q)

    def close(self) -> CutResult | None:
        self._end_run()
        self.ct.close()
        n = self.copied + self.encoded
        if n == 0:
            self.tmp.unlink(missing_ok=True)
            return None
        os.replace(self.tmp, self.req.path)
        return CutResult(n, "smart" if self.encoded else "copy", self.copied, self.encoded)

    def abort(self) -> None:
        """Drop an unfinished clip: nothing half-written is renamed into place."""
        try:
            self.ct.close()
        except Exception:  # noqa: BLE001 - the file is deleted either way
            pass
        self.tmp.unlink(missing_ok=True)


def _open_encoder(st: Any, frame: Any) -> Any:
    """An encoder of the source's codec for frames like ``frame``, timestamps in its time base."""
    import av

    name = _encoder_name(st.codec_context.name)
    if name is None:
        raise CutUnsupported(f"no encoder for {st.codec_context.name}")
    enc = av.CodecContext.create(name, "w")
    enc.width, enc.height = frame.width, frame.height
    enc.pix_fmt = frame.format.name
    enc.time_base = st.time_base
    rate = st.average_rate or st.guessed_rate
    if rate:
        enc.framerate = Fraction(rate)
    enc.options = dict(ENCODER_OPTIONS.get(name, {}))
    enc.open()
    src = bytes(st.codec_context.extradata or b"")
    if st.codec_context.name not in ("mpeg4", "h264") and bytes(enc.extradata or b"") != src:
        raise CutUnsupported(
            f"the {name} encoder's configuration differs from the source's: "
            "its frames would not decode in the copied stream"
        )
    return enc


class _Headers:
    """Keeps a codec's stream headers right where copied and re-encoded packets meet.

    MPEG-4 part 2: the re-encoder writes its own VOL header before each keyframe; a copied
    keyframe that follows re-encoded frames gets the source's VOL (its extradata) back in
    front, unless it carries one. H.264: the re-encoder's Annex B output (with its SPS/PPS)
    becomes 4-byte length-prefixed NAL units, and a copied keyframe after re-encoded frames
    gets the source's SPS/PPS from its avcC. FFV1 and MJPEG need nothing, provided the
    re-encoder's configuration equals the source's (FFV1 keeps it in the extradata).
    """

    def __init__(self, codec: str, extradata: bytes):
        self.codec, self.extradata = codec, extradata
        self.param_sets = _avcc_param_sets(extradata) if codec == "h264" else b""

    def for_copied(self, data: bytes, first: bool, after_encode: bool) -> bytes:
        if not (first and after_encode):
            return data
        if self.codec == "mpeg4" and self.extradata and not data.startswith((b"\x00\x00\x01\xb0", b"\x00\x00\x01\x20")):
            return self.extradata + data
        if self.codec == "h264":
            return self.param_sets + data
        return data

    def for_encoded(self, data: bytes) -> bytes:
        if self.codec == "h264" and self.param_sets:
            return _annexb_to_avcc(data)
        return data


def _avcc_param_sets(extradata: bytes) -> bytes:
    """The SPS and PPS NAL units of an avcC record, each with a 4-byte length in front."""
    if not _avcc_ok(extradata):
        return b""
    out, pos = [], 5
    for count_mask in (0x1F, 0xFF):
        n = extradata[pos] & count_mask
        pos += 1
        for _ in range(n):
            ln = int.from_bytes(extradata[pos : pos + 2], "big")
            out.append(len(extradata[pos + 2 : pos + 2 + ln]).to_bytes(4, "big") + extradata[pos + 2 : pos + 2 + ln])
            pos += 2 + ln
    return b"".join(out)


def _annexb_to_avcc(data: bytes) -> bytes:
    """Annex B (start codes) to 4-byte length-prefixed NAL units; other data is kept as is.

    >>> _annexb_to_avcc(b"\\x00\\x00\\x00\\x01\\x67AB\\x00\\x00\\x01\\x65C").hex()
    '00000003674142000000026543'
    """
    if not data.startswith((b"\x00\x00\x01", b"\x00\x00\x00\x01")):
        return data
    starts, i = [], data.find(b"\x00\x00\x01")
    while i >= 0:
        starts.append(i)
        i = data.find(b"\x00\x00\x01", i + 3)
    out = []
    for k, s in enumerate(starts):
        e = starts[k + 1] if k + 1 < len(starts) else len(data)
        nal = data[s + 3 : e]
        if k + 1 < len(starts):
            nal = nal.rstrip(b"\x00")  # the zero byte of a 4-byte start code (NAL units never end in 0)
        out.append(len(nal).to_bytes(4, "big") + nal)
    return b"".join(out)


__all__ = [
    "WRITE_MODES",
    "CutRequest",
    "CutResult",
    "CutUnsupported",
    "clip_file_frames",
    "clip_file_frames_once",
    "clip_suffix",
    "cut_clips",
    "cut_support",
]
