"""Browser-playable previews of clips, made on demand and cached under ``DS/previews/``.

A preview is a VP8 WebM (Chromium plays it; this OpenCV build opens VP80/VP90 writers but
not H.264, and VP8 encodes 3-4x faster than VP9 here) of a clip's frames plus some context
before and after, cut from the source video (or, when that is gone, from the clip file
``segment --write-clips`` made). Next to it a JSON sidecar records, for every frame of the
preview, the **source frame number** and the frame's own presentation time in the WebM as
the container stores it (read back from the written file, not computed as ``i / fps``).
The page maps the video element's time to a frame through those timestamps, so the frame
number it shows is exactly the source frame on screen.

>>> import tempfile, json
>>> from v2c_data.synthetic.videos import make_synthetic
>>> from v2c_data.annotations.importer import import_annotations
>>> from v2c_data.video.segment import segment
>>> d = tempfile.mkdtemp()
>>> s = make_synthetic(d, n_videos=1, clips_per_video=2, seed=0, layouts=("flat",))
>>> _ = import_annotations(d + "/ds", s.annotation_files, "iit-v2c")
>>> _ = segment(d + "/ds", videos=s.root)
>>> c = s.clips[0]
>>> p = ensure_preview(d + "/ds", c.clip_id, context=3)
>>> p.frames[0] == max(0, c.start - 3) and len(p.frames) == len(p.pts)
True
>>> ensure_preview(d + "/ds", c.clip_id, context=3).cached
True
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from ..dataset import Dataset
from ..errors import DatasetError, VideoError
from ..fsutil import atomic_path, atomic_write_bytes
from ..ids import id_problem
from ..quiet import quiet_stderr
from ..video.layout import resolve_video_path
from ..video.reader import open_capture, props_of

PREVIEW_DIR = "previews"
SIDECAR_VERSION = 1
DEFAULT_CONTEXT = 15  # one second of context at IIT-V2C's 15 fps
MAX_HEIGHT = 360  # bigger sources are scaled down: the page needs to see, not to measure pixels
FOURCC = "VP80"
# Codecs whose every frame is a key frame: OpenCV's frame seek lands exactly on them.
# Anything else is decoded from frame 0, which is slow but never off by a frame.
INTRA_ONLY = {"MJPG", "MJPEG", "FFV1", "HFYU", "PNG", "MPNG", "RAW", "I420", "IYUV", "DIB", "Y800", "UYVY", "YUY2"}


@dataclass
class Preview:
    """A cached preview: the WebM, and per preview frame its source frame and its time."""

    clip_id: str
    path: Path
    frames: list[int]
    pts: list[float]
    fps: float
    source: str  # "video" or "clip"
    meta: dict[str, Any] = field(default_factory=dict)
    cached: bool = False
    build_s: float = 0.0

    def to_json(self, url: str) -> dict[str, Any]:
        return {
            "clip_id": self.clip_id,
            "url": url,
            "frames": self.frames,
            "pts": self.pts,
            "fps": self.fps,
            "source": self.source,
            "cached": self.cached,
            "build_s": round(self.build_s, 4),
            "width": self.meta.get("width"),
            "height": self.meta.get("height"),
            "note": self.meta.get("note"),
        }


@dataclass(frozen=True)
class _Source:
    kind: str  # "video" or "clip"
    path: Path
    offset: int  # source frame number of the file's frame 0
    length: int | None  # frames the file holds, when known
    note: str | None = None


def preview_paths(ds_root: Path, video_id: str, first: int, stop: int, source: str) -> tuple[Path, Path]:
    """``(webm, sidecar)`` for source frames ``first`` .. ``stop`` (exclusive) of a video."""
    base = ds_root / PREVIEW_DIR / video_id / f"{first:07d}-{stop:07d}-{source}"
    return base.with_suffix(".webm"), base.with_suffix(".json")


_LOCKS: dict[str, threading.Lock] = {}
_LOCKS_GUARD = threading.Lock()


@contextlib.contextmanager
def _key_lock(key: str) -> Iterator[None]:
    # Two requests for the same preview (the page and a prefetch) must not both encode it.
    with _LOCKS_GUARD:
        lock = _LOCKS.setdefault(key, threading.Lock())
    with lock:
        yield


def ensure_preview(
    dataset: Dataset | str | os.PathLike,
    clip_id: str,
    *,
    context: int = DEFAULT_CONTEXT,
    clip: dict[str, Any] | None = None,
) -> Preview:
    """The preview of ``clip_id`` (its frames plus ``context`` frames each side), made when missing.

    ``clip`` may pass the clip's current row (``video_id``, ``start_frame``, ``end_frame``,
    ``clip_path``) when the caller already has it, e.g. after an edit not yet compacted.
    A preview whose source file changed (size or mtime) is made again.
    """
    ds = Dataset.coerce(dataset)
    row = clip if clip is not None else _clip_row(ds, clip_id)
    start, end = int(row["start_frame"]), int(row["end_frame"])
    src = _source_for(ds, row)
    first = max(src.offset, start - context)
    stop = end + context if src.length is None else min(src.offset + src.length, end + context)
    if stop <= first:
        raise VideoError(f"clip {clip_id}: no frames to preview ({src.path} holds none of {start}..{end})")
    webm, sidecar = preview_paths(ds.root, str(row["video_id"]), first, stop, src.kind)
    stat = src.path.stat()
    with _key_lock(str(webm)):
        meta = _read_sidecar(sidecar)
        if (
            meta
            and meta.get("source_size") == stat.st_size
            and meta.get("source_mtime_ns") == stat.st_mtime_ns
            and webm.is_file()
        ):
            with contextlib.suppress(OSError):
                os.utime(webm)  # last use: eviction (:func:`evict_previews`) drops the least recently used
            return _preview_from(clip_id, webm, meta, cached=True)
        t0 = time.perf_counter()
        meta = _build(src, first, stop, webm)
        meta.update(
            {
                "version": SIDECAR_VERSION,
                "clip_id": clip_id,
                "video_id": str(row["video_id"]),
                "source_size": stat.st_size,
                "source_mtime_ns": stat.st_mtime_ns,
                "note": src.note,
            }
        )
        atomic_write_bytes(sidecar, (json.dumps(meta) + "\n").encode())
        p = _preview_from(clip_id, webm, meta, cached=False)
        p.build_s = time.perf_counter() - t0
    evict_previews(ds.root, keep={webm})
    return p


def preview_budget() -> int:
    """Bytes the previews of a dataset may take on disk: ``$V2C_PREVIEW_BUDGET_MB`` (default
    2048 MB); past it the least recently used are deleted (they are made again on demand)."""
    raw = os.environ.get("V2C_PREVIEW_BUDGET_MB", "2048")
    try:
        mb = float(raw)
    except ValueError:
        raise DatasetError(f"V2C_PREVIEW_BUDGET_MB={raw!r}: give the budget in megabytes (a number)") from None
    return max(0, int(mb * 1024 * 1024))


def evict_previews(ds_root: Path, *, budget: int | None = None, keep: set[Path] = frozenset()) -> list[Path]:
    """Delete the least recently used previews (WebM and sidecar) of ``ds_root`` until they
    take at most 80% of ``budget`` bytes (default :func:`preview_budget`), once they are over
    it; ``keep`` (the preview just made) stays. Returns the WebM files deleted.

    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> for i in range(3):
    ...     f = d / PREVIEW_DIR / "v" / f"{i:07d}-0000010-video.webm"
    ...     f.parent.mkdir(parents=True, exist_ok=True)
    ...     _ = f.write_bytes(b"x" * 1000)
    ...     os.utime(f, (i, i))
    >>> [p.name[:7] for p in evict_previews(d, budget=2500)]  # 3000 bytes: down to 80% (2000)
    ['0000000']
    >>> [p.name[:7] for p in evict_previews(d, budget=1500)]  # 2000 bytes: down to 1200
    ['0000001']
    """
    budget = preview_budget() if budget is None else budget
    root = Path(ds_root) / PREVIEW_DIR
    files = []
    for f in root.glob("*/*.webm"):
        with contextlib.suppress(OSError):
            st = f.stat()
            files.append((st.st_mtime, st.st_size, f))
    total = sum(size for _, size, _ in files)
    if total <= budget:
        return []
    gone = []
    for _, size, f in sorted(files):
        if total <= budget * 0.8:
            break
        if f in keep:
            continue
        with _key_lock(str(f)):  # not while the same preview is being made or read
            with contextlib.suppress(OSError):
                f.unlink()
                f.with_suffix(".json").unlink(missing_ok=True)
                total -= size
                gone.append(f)
    return gone


def playable_copy(dataset: Dataset | str | os.PathLike, video_id: str, webm: Path) -> dict[str, Any]:
    """The whole source video of ``video_id`` as a browser-playable VP8 WebM at ``webm`` (the
    preview encoder), with a JSON sidecar beside it: ``frames`` (the source frame number of
    each frame of the copy, so the frame offset is ``frames[0]``), ``pts``, ``fps``. A copy
    whose source is unchanged (size, mtime) is kept: rerunning an export does not encode again.
    """
    ds = Dataset.coerce(dataset)
    src = _source_for(ds, {"video_id": video_id, "clip_id": video_id})
    if src.kind != "video":
        raise VideoError(f"video {video_id}: no source video to copy ({src.note})")
    sidecar, stat = webm.with_suffix(".json"), src.path.stat()
    meta = _read_sidecar(sidecar)
    if (
        meta
        and meta.get("source_size") == stat.st_size
        and meta.get("source_mtime_ns") == stat.st_mtime_ns
        and webm.is_file()
    ):
        return meta
    row = video_rows(ds).get(video_id) or {}
    stop = int(src.length or row.get("frames_reported") or 10**9)
    webm.parent.mkdir(parents=True, exist_ok=True)
    meta = _build(src, 0, stop, webm)
    meta.update(
        {
            "version": SIDECAR_VERSION,
            "video_id": video_id,
            "first_frame": meta["frames"][0],
            "source_size": stat.st_size,
            "source_mtime_ns": stat.st_mtime_ns,
        }
    )
    atomic_write_bytes(sidecar, (json.dumps(meta) + "\n").encode())
    return meta


def _clip_row(ds: Dataset, clip_id: str) -> dict[str, Any]:
    import pyarrow.compute as pc

    clips = ds.read("clips")
    rows = clips.filter(pc.equal(clips.column("clip_id"), clip_id)).to_pylist()
    if not rows:
        raise DatasetError(f"{ds.root}: no clip {clip_id!r}")
    return rows[0]


def _source_for(ds: Dataset, row: dict[str, Any]) -> _Source:
    """The source video when it is there, else the clip file; VideoError when neither is."""
    vid = str(row["video_id"])
    if id_problem(vid, "video id"):
        raise VideoError(f"clip {row.get('clip_id')}: unsafe video id {vid!r}")
    root_s = ds.meta.get("video_root")
    if root_s:
        path = _indexed_path(ds, vid, Path(root_s))
        if path is not None:
            return _Source("video", path, 0, _decodable(ds, vid))
    cp = row.get("clip_path")
    if cp:
        p = (ds.root / cp).resolve()
        if p.is_file() and ds.root.resolve() in p.parents:
            return _Source(
                "clip",
                p,
                int(row["start_frame"]),
                row.get("clip_frames"),
                note="source video not found: the clip file has no context frames",
            )
    where = f"under {root_s}" if root_s else "(no video root; run segment --videos ROOT)"
    raise VideoError(f"clip {row.get('clip_id')}: no source video for {vid} {where} and no clip file")


_VIDEOS: dict[str, tuple[tuple[int, int], dict[str, dict[str, Any]]]] = {}


def video_rows(ds: Dataset) -> dict[str, dict[str, Any]]:
    """``videos.parquet`` as ``video id -> row``, reread only when the file changes."""
    path = ds.path("videos")
    try:
        st = path.stat()
    except FileNotFoundError:
        return {}
    key, stamp = str(path), (st.st_mtime_ns, st.st_size)
    hit = _VIDEOS.get(key)
    if hit is None or hit[0] != stamp:
        hit = (stamp, {r["video_id"]: r for r in ds.read("videos").to_pylist()})
        _VIDEOS[key] = hit
    return hit[1]


def _indexed_path(ds: Dataset, vid: str, root: Path) -> Path | None:
    row = video_rows(ds).get(vid)
    if row is not None and row["path"]:
        p = root / row["path"]
        return p if p.is_file() else None
    seg = ds.meta.get("segment") or {}
    return resolve_video_path(root, vid, seg.get("layout", "auto"), seg.get("stereo_channel", "ch0"))


def _decodable(ds: Dataset, vid: str) -> int | None:
    row = video_rows(ds).get(vid)
    return row["frames_decodable"] if row else None


def _read_sidecar(path: Path) -> dict[str, Any] | None:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # missing or torn by a crash: make it again
    ok = (
        isinstance(meta, dict)
        and meta.get("version") == SIDECAR_VERSION
        and isinstance(meta.get("frames"), list)
        and isinstance(meta.get("pts"), list)
        and len(meta["frames"]) == len(meta["pts"]) > 0
    )
    return meta if ok else None


def _preview_from(clip_id: str, webm: Path, meta: dict[str, Any], *, cached: bool) -> Preview:
    return Preview(
        clip_id,
        webm,
        [int(x) for x in meta["frames"]],
        [float(x) for x in meta["pts"]],
        float(meta["fps"]),
        str(meta["source"]),
        meta,
        cached=cached,
    )


def _build(src: _Source, first: int, stop: int, webm: Path) -> dict[str, Any]:
    """Encode source frames ``first`` .. ``stop`` into ``webm``; the sidecar's fields."""
    cap = open_capture(src.path)
    try:
        props = props_of(cap)
        fps = props.fps if props.fps > 0 else 15.0
        size = _out_size(props.width, props.height)
        frames: list[int] = []
        with atomic_path(webm, suffix=".webm") as tmp:
            with quiet_stderr():  # OpenCV prints a bogus FourCC warning for WebM
                writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*FOURCC), fps, size)
            if not writer.isOpened():
                raise VideoError(f"{webm}: this OpenCV build cannot write {FOURCC} WebM")
            try:
                for n, img in _read_range(cap, props.codec, first - src.offset, stop - src.offset):
                    if (img.shape[1], img.shape[0]) != size:
                        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
                    writer.write(img)
                    frames.append(n + src.offset)
            finally:
                writer.release()
            if not frames:
                raise VideoError(f"{src.path}: no frame of {first}..{stop} decodes")
            pts = _read_pts(tmp, len(frames))
    finally:
        cap.release()
    return {
        "frames": frames,
        "pts": pts,
        "fps": fps,
        "source": src.kind,
        "source_path": str(src.path),
        "width": size[0],
        "height": size[1],
        "codec": FOURCC,
    }


def _out_size(w: int, h: int) -> tuple[int, int]:
    if h <= MAX_HEIGHT:
        return w - w % 2, h - h % 2
    nw = int(round(w * MAX_HEIGHT / h))
    return nw - nw % 2, MAX_HEIGHT


def _read_range(cap: cv2.VideoCapture, codec: str, first: int, stop: int) -> Iterator[tuple[int, np.ndarray]]:
    """File frames ``first`` .. ``stop`` (exclusive) with their numbers, stopping where decoding does."""
    i = 0
    if first > 0 and codec.upper() in INTRA_ONLY:
        cap.set(cv2.CAP_PROP_POS_FRAMES, first)
        i = first
    while i < stop:
        if i < first:
            if not cap.grab():
                return
        else:
            ok, img = cap.read()
            if not ok:
                return
            yield i, img
        i += 1


def _read_pts(path: Path, expected: int) -> list[float]:
    """The presentation time (s) of every frame of a written file, as the container says."""
    cap = open_capture(path)
    out: list[float] = []
    try:
        while cap.grab():
            out.append(round(cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0, 6))
    finally:
        cap.release()
    if len(out) != expected:
        raise VideoError(f"{path}: wrote {expected} frames, {len(out)} read back")
    return out


__all__ = [
    "Preview",
    "ensure_preview",
    "playable_copy",
    "preview_paths",
    "video_rows",
    "PREVIEW_DIR",
    "evict_previews",
    "preview_budget",
    "DEFAULT_CONTEXT",
]
