"""``v2c-data segment``: index the source videos, check every clip, optionally cut clips.

Each source video is decoded **once**, front to back; all of its clips are served from
that pass (clips may share their boundary frame). Nothing seeks per clip and no frame is
written to an image file. Work is per video, in worker processes with ``jobs > 1``; each
finished video leaves a small state file, so an interrupted run resumes with the videos
not yet done and a finished run does nothing the second time.

>>> import tempfile, pathlib
>>> from v2c_data.synthetic.videos import make_synthetic
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> s = make_synthetic(d / "raw", n_videos=1, clips_per_video=2, layouts=("flat",))
>>> r = segment(d / "ds", d / "raw", annotations=s.annotation_files, fmt="iit-v2c")
>>> r.videos_done, r.failed_videos
(1, [])
"""

from __future__ import annotations

import hashlib
import json
import os
import queue
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import cv2
import numpy as np
import pyarrow as pa

from ..annotations.common import annotated_end
from ..annotations.importer import import_annotations
from ..dataset import Dataset
from ..journal import Change, live, merge_changes
from ..journal.commit import DERIVE
from ..journal.log import default_actor
from ..errors import ConfigError, DatasetError, VideoError
from ..fsutil import atomic_path, atomic_write_bytes
from ..hardware import usable_cores
from ..ids import id_problem
from ..notices import Notice
from ..progress import ProgressFn, reporter
from ..sampling import IMAGENET_MEAN_BGR, mean_frame, sample_frame_indices
from .cut import CutRequest, CutUnsupported, clip_suffix, cut_clips
from .layout import LAYOUTS, resolve_video
from .probe import probe_video
from .reader import iter_frames
from .workers import run_supervised

#: codec name -> (FourCC, extension). MJPG is read back by every OpenCV build; FFV1 is lossless.
CODECS = {"mjpg": ("MJPG", ".avi"), "ffv1": ("FFV1", ".avi"), "mp4v": ("mp4v", ".mp4")}
#: ``codec="copy"``: keep the source's codec, cutting by packet copy (video/cut.py); clips it
#: cannot cut exactly are decoded and encoded with ``FALLBACK_CODEC``.
COPY, FALLBACK_CODEC = "copy", "mjpg"
CODEC_CHOICES = (COPY, *CODECS)
STATE_DIR = Path(".v2c") / "segment"
RUNNERS = ("local", "ray")
#: What one video's file, decoder or disk can raise: recorded for that video (and retried
#: next run); anything else is a bug and stops the run.
VIDEO_IO_ERRORS = (VideoError, DatasetError, cv2.error, OSError)
STATE_VERSION = 1
#: the clip fields segment derives (from the clip's frames and its video)
SEGMENT_FIELDS = (
    "end_frame",
    "end_frame_original",
    "clip_path",
    "clip_frames",
    "clip_status",
    "clip_reason",
    "clip_write_mode",
)
#: passes over the videos: a video whose clips were edited while it was cut is done again
MAX_ROUNDS = 3


@dataclass(frozen=True)
class SegmentOptions:
    """What a segment pass produces; part of the key that decides whether a video is done."""

    write_clips: bool = False
    codec: str = COPY
    sample_frames: int | None = None
    mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR
    layout: str = "auto"
    stereo_channel: str = "ch0"


@dataclass(frozen=True)
class ClipSpec:
    clip_id: str
    start: int
    end: int  # as annotated (before clamping), exclusive


@dataclass(frozen=True)
class VideoJob:
    video_id: str
    path: str | None  # absolute; None when no file was found
    rel_path: str | None
    layout: str | None
    dataset_root: str
    clips: tuple[ClipSpec, ...]
    options: SegmentOptions

    def key(self, size: int | None, mtime_ns: int | None) -> str:
        h = hashlib.sha256(
            json.dumps(
                [STATE_VERSION, self.rel_path, size, mtime_ns, asdict(self.options), [asdict(c) for c in self.clips]]
            ).encode()
        )
        return h.hexdigest()


@dataclass
class SegmentResult:
    videos_total: int = 0
    videos_done: int = 0  # processed in this run
    videos_skipped: int = 0  # already done by an earlier run
    clips: int = 0
    frames_decoded: int = 0
    seconds: float = 0.0
    failed_videos: list[tuple[str, str]] = field(default_factory=list)  # (video id, reason)
    flagged_clips: dict[str, int] = field(default_factory=dict)  # clip_status -> count
    wrote_manifests: bool = False
    jobs: int = 1  # worker processes used (jobs="auto" resolved)
    notices: list[str] = field(default_factory=list)  # said once per run (e.g. clips encoded, not copied)
    clip_files: dict[str, int] = field(default_factory=dict)  # clip_write_mode -> clip files


def _state_path(root: Path, video_id: str) -> Path:
    return root / STATE_DIR / f"{video_id}.json"


def process_video(job: VideoJob) -> dict[str, Any]:
    """Decode one video once and produce its videos row and per-clip updates (worker entry)."""
    t0 = time.monotonic()
    base = {"video_id": job.video_id, "path": job.rel_path, "layout": job.layout}
    if job.path is None:
        video = {**base, "status": "missing", "reason": "no file found for this video id under the video root"}
        return _finish(job, video, {}, 0, t0)
    probe = probe_video(job.path)
    video = {**base, **probe}
    if probe["status"] != "ok":
        return _finish(job, video, {}, 0, t0)
    note = None
    try:
        if job.options.write_clips and job.options.codec == COPY:
            decodable, written, note = _copy_pass(job, probe)
        else:
            decodable, written = _decode_pass(job, probe)
    except VIDEO_IO_ERRORS as e:  # a decoder or disk error on one video must not stop the others
        video.update(status="unreadable", reason=f"decoding failed: {type(e).__name__}: {e}")
        res = _finish(job, video, {}, 0, t0)
        res["transient"] = True  # maybe the disk, not the video: try again next run
        return res
    video["frames_decodable"] = decodable
    if decodable == 0:
        video.update(status="unreadable", reason="no frame could be decoded")
    elif probe.get("frames_reported") and decodable < probe["frames_reported"]:
        video.update(
            status="truncated", reason=f"reports {probe['frames_reported']} frames but only {decodable} decode"
        )
    if video.get("fps"):
        video["duration_s"] = decodable / video["fps"]
    res = _finish(job, video, written, decodable, t0)
    if note:
        res["cut_fallback"] = note  # this video's clips were encoded, not copied: why
    return res


def _finish(
    job: VideoJob, video: dict[str, Any], written: dict[str, tuple[int, str, str]], decoded: int, t0: float
) -> dict[str, Any]:
    clips: dict[str, dict[str, Any]] = {}
    status = video["status"]
    limit = video.get("frames_decodable")
    for c in job.clips:
        upd: dict[str, Any] = {
            "end_frame": c.end,
            "end_frame_original": None,
            "clip_path": None,
            "clip_frames": None,
            "clip_write_mode": None,
        }
        if status == "missing":
            upd.update(clip_status="video_missing", clip_reason=f"video {job.video_id} not found")
        elif status == "unreadable" or limit is None:
            upd.update(clip_status="video_unreadable", clip_reason=f"video {job.video_id}: {video.get('reason')}")
        elif c.start >= limit:
            upd.update(
                clip_status="empty", clip_reason=f"starts at frame {c.start} but the video decodes only {limit} frames"
            )
        elif c.end > limit:
            upd.update(
                clip_status="clamped",
                end_frame=limit,
                end_frame_original=c.end,
                clip_reason=f"end frame {c.end} clamped to the {limit} decodable frames",
            )
        else:
            upd.update(clip_status="ok", clip_reason=None)
        if c.clip_id in written:
            upd["clip_frames"], upd["clip_write_mode"], upd["clip_path"] = written[c.clip_id]
        clips[c.clip_id] = upd
    return {"video": video, "clips": clips, "frames_decoded": decoded, "seconds": time.monotonic() - t0}


def _clip_rel_path(job: VideoJob, clip_id: str, codec: str | None = None) -> str:
    codec = codec or job.options.codec
    ext = clip_suffix(job.path or "") if codec == COPY else CODECS[codec][1]
    return f"clips/{job.video_id}/{clip_id}{ext}"


class _ClipWriter:
    """An OpenCV writer into a temporary file, renamed into place when the clip is complete."""

    def __init__(self, final: Path, fourcc: str, fps: float, size: tuple[int, int]):
        self.final = final
        final.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = final.with_name(f".{final.stem}.incomplete{final.suffix}")
        self.w = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*fourcc), fps or 15.0, size)
        if not self.w.isOpened():
            raise VideoError(f"OpenCV cannot write {fourcc} to {self.tmp}")
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        self.w.write(frame)
        self.frames += 1

    def abort(self) -> None:
        """Drop an unfinished clip: nothing half-written is renamed into place."""
        self.w.release()
        self.tmp.unlink(missing_ok=True)

    def close(self) -> int:
        self.w.release()
        if self.frames:
            os.replace(self.tmp, self.final)
        else:
            self.tmp.unlink(missing_ok=True)
        return self.frames


class _WriterThread:
    """Encodes clip frames on a second thread while the main thread decodes.

    OpenCV releases the GIL while encoding, so decoding the next frames overlaps with
    encoding the last ones. The queue is bounded: memory stays a few frames deep.
    """

    def __init__(self, depth: int = 32):
        self.q: queue.Queue = queue.Queue(maxsize=depth)
        self.counts: dict[str, int] = {}
        self.error: BaseException | None = None
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        writers: dict[str, _ClipWriter] = {}
        while True:
            op = self.q.get()
            if op is None:
                break
            if self.error is not None:
                continue  # drain after a failure
            try:
                kind, cid, arg = op
                if kind == "open":
                    writers[cid] = _ClipWriter(*arg)
                elif kind == "write":
                    writers[cid].write(arg)
                else:
                    self.counts[cid] = writers.pop(cid).close()
            except BaseException as e:  # reported to the decoding thread in close_all
                self.error = e
        for w in writers.values():  # interrupted
            w.abort()

    def put(self, kind: str, cid: str, arg: Any = None) -> None:
        if self.error is not None:
            raise self.error
        self.q.put((kind, cid, arg))

    def close_all(self) -> dict[str, int]:
        self.q.put(None)
        self.t.join()
        if self.error is not None:
            raise self.error
        return self.counts


def _decode_pass(job: VideoJob, probe: dict[str, Any]) -> tuple[int, dict[str, tuple[int, str, str]]]:
    """One sequential pass: count decodable frames, write clip files and sampled frames.

    Returns the decodable frames and, per clip file written, ``(frames, write mode, path)``.
    """
    opts = job.options
    root = Path(job.dataset_root)
    clips = sorted(job.clips, key=lambda c: (c.start, c.end, c.clip_id))
    reported = probe.get("frames_reported") or 0
    samples = _Samples(job, clips, reported) if opts.sample_frames else None
    wanted = None if opts.write_clips else (samples.wanted if samples else np.empty(0, np.int64))
    fourcc = CODECS[opts.codec][0] if opts.write_clips else None
    writer = _WriterThread() if opts.write_clips else None
    active: dict[str, ClipSpec] = {}
    nxt, n = 0, -1
    try:
        for n, frame in iter_frames(job.path, wanted=wanted):
            if writer is not None:
                while nxt < len(clips) and clips[nxt].start <= n:
                    c = clips[nxt]
                    nxt += 1
                    if c.end > n:
                        final = root / _clip_rel_path(job, c.clip_id)
                        writer.put(
                            "open",
                            c.clip_id,
                            (final, fourcc, probe.get("fps") or 15.0, (frame.shape[1], frame.shape[0])),
                        )
                        active[c.clip_id] = c
                for cid in list(active):
                    writer.put("write", cid, frame)
                    if n >= active[cid].end - 1:
                        writer.put("close", cid)
                        del active[cid]
            if samples is not None and frame is not None:
                samples.offer(n, frame)
        for cid in active:  # the video ended early: keep what was decoded
            writer.put("close", cid)  # type: ignore[union-attr]
    finally:
        written = writer.close_all() if writer is not None else {}
    decodable = n + 1
    if samples is not None:
        samples.finish(decodable)
    return decodable, {k: (v, "encode", _clip_rel_path(job, k)) for k, v in written.items() if v}


def _copy_pass(job: VideoJob, probe: dict[str, Any]) -> tuple[int, dict[str, tuple[int, str, str]], str | None]:
    """Cut the clips by packet copy (video/cut.py, on a second thread) while the OpenCV pass
    counts the decodable frames and takes the samples. A source that cannot be cut exactly
    is decoded and encoded instead; the third value then says why."""
    root = Path(job.dataset_root)
    reqs = [CutRequest(c.clip_id, c.start, c.end, root / _clip_rel_path(job, c.clip_id)) for c in job.clips]
    box: dict[str, Any] = {}

    def cut() -> None:
        try:
            box["res"] = cut_clips(job.path, reqs)
        except CutUnsupported as e:
            box["unsupported"] = e
        except BaseException as e:  # a disk error: raised on the decoding thread below
            box["error"] = e

    t = threading.Thread(target=cut, daemon=True)
    t.start()
    try:
        decodable, _ = _decode_pass(_with_options(job, write_clips=False), probe)
    finally:
        t.join()
    if "error" in box:
        raise box["error"]
    if "unsupported" in box:  # decode + encode instead, and say why (once per run: SegmentResult.notices)
        _, written = _decode_pass(_with_options(job, codec=FALLBACK_CODEC), probe)
        return decodable, written, str(box["unsupported"])
    res = box["res"]
    past = [r for r in reqs if r.clip_id in res and r.start + res[r.clip_id].frames > decodable]
    if past:  # packets beyond what OpenCV decodes (a truncated file): cut those clips again, to there
        res.update(cut_clips(job.path, past, stop=decodable))
    return (
        decodable,
        {
            r.clip_id: (res[r.clip_id].frames, res[r.clip_id].mode, _clip_rel_path(job, r.clip_id))
            for r in reqs
            if r.clip_id in res
        },
        None,
    )


def _with_options(job: VideoJob, **changes: Any) -> VideoJob:
    from dataclasses import replace

    return replace(job, options=replace(job.options, **changes))


class _Samples:
    """Collects each clip's n sampled frames during the pass and saves them as .npz."""

    def __init__(self, job: VideoJob, clips: list[ClipSpec], reported: int):
        self.job, self.n = job, int(job.options.sample_frames or 0)
        self.root = Path(job.dataset_root)
        self.clips = clips
        self.by_frame: dict[int, list[tuple[str, int]]] = {}
        self.arrays: dict[str, np.ndarray] = {}
        self.indices: dict[str, np.ndarray] = {}
        self.last: dict[str, int] = {}
        self._plan(clips, reported if reported > 0 else None)

    def _plan(self, clips: list[ClipSpec], limit: int | None) -> None:
        for c in clips:
            end = min(c.end, limit) if limit else c.end
            if end <= c.start:
                continue
            s = sample_frame_indices(c.start, end, self.n)
            self.indices[c.clip_id] = s.indices
            real = s.indices[s.indices >= 0]
            self.last[c.clip_id] = int(real.max())
            for pos, f in enumerate(s.indices):
                if f >= 0:
                    self.by_frame.setdefault(int(f), []).append((c.clip_id, pos))

    @property
    def wanted(self) -> np.ndarray:
        return np.fromiter(sorted(self.by_frame), dtype=np.int64)

    def offer(self, n: int, frame: np.ndarray) -> None:
        for cid, pos in self.by_frame.get(n, ()):
            arr = self.arrays.get(cid)
            if arr is None:
                arr = np.empty((self.n, *frame.shape), dtype=np.uint8)
                arr[:] = mean_frame(frame.shape[0], frame.shape[1], self.job.options.mean_bgr)
                self.arrays[cid] = arr
            arr[pos] = frame
            if n == self.last[cid]:
                self._save(cid)

    def _save(self, cid: str) -> None:
        arr = self.arrays.pop(cid)
        idx = self.indices[cid]
        final = self.root / "samples" / self.job.video_id / f"{cid}.npz"
        with atomic_path(final, suffix=".npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, frames=arr, indices=idx, mask=idx >= 0)

    def finish(self, decodable: int) -> None:
        """Clips that run past the real end (truncated file): sample their clamped range again."""
        redo = [c for c in self.clips if c.clip_id in self.last and c.end > decodable]
        self.arrays.clear()
        if not redo or decodable <= 0:
            return
        self.by_frame.clear()
        self._plan(redo, decodable)
        for n, frame in iter_frames(self.job.path, wanted=self.wanted, stop=decodable):
            if frame is not None:
                self.offer(n, frame)


def resolve_jobs(jobs: int | str, videos: int) -> int:
    """Worker processes for ``jobs``: an int as given, ``"auto"`` one per usable CPU core
    (the process's affinity, e.g. a container's share), never more than ``videos``, at least 1.

    >>> resolve_jobs(3, 10), resolve_jobs("auto", 1)
    (3, 1)
    """
    if jobs != "auto":
        return int(jobs)
    return max(1, min(usable_cores(), videos))


def segment(
    dataset: Dataset | str | os.PathLike,
    videos: str | os.PathLike,
    *,
    layout: str = "auto",
    stereo_channel: str = "ch0",
    write_clips: bool = False,
    codec: str = COPY,
    sample_frames: int | None = None,
    mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR,
    jobs: int | str = 1,
    video_timeout: float | None = None,
    annotations: Sequence[str | os.PathLike] | None = None,
    fmt: str | None = None,
    progress: ProgressFn | None = None,
    worker: Callable[[VideoJob], dict[str, Any]] = process_video,
    runner: str = "local",
    ray_address: str | None = None,
    decode_workers: int | None = None,
) -> SegmentResult:
    """Index the videos of ``dataset``'s clips under ``videos`` and check/cut every clip.

    Writes ``videos.parquet`` and updates ``clips.parquet`` (clip_status, clamped
    end_frame with end_frame_original, clip_path, clip_frames). See the module docs.
    The dataset is not locked while videos decode: each video's clip updates are committed
    as it finishes, against the version the run read (three-way; a clip whose frames were
    edited meanwhile keeps the edit and its video is done again in a further round).

    ``jobs`` videos run in parallel worker processes (``"auto"``: one per usable CPU core,
    at most one per video to do, see :func:`resolve_jobs`); with ``video_timeout`` a worker
    stuck on one video that long is killed and the video recorded as failed (a crashed
    worker likewise). ``worker`` is the per-video function (a custom decoder, or a test's).
    ``runner="ray"`` runs one Ray task per video instead (``decode_workers`` at once,
    default: the cluster's CPUs; ``ray_address`` as in
    :func:`v2c_data.features.extract.extract_features`); the outputs are the same. The
    dataset folder must then be on storage every Ray node sees at the same path.
    """
    opts = _options(layout, stereo_channel, codec, write_clips, sample_frames, mean_bgr, jobs, runner)
    root = Path(videos).resolve()
    if not root.is_dir():
        raise ConfigError(f"{videos}: video root is not a directory")
    if annotations:
        if not fmt:
            raise ConfigError("--annotations needs --format")
        import_annotations(dataset, annotations, fmt)
    ds = Dataset.coerce(dataset)
    t0 = time.monotonic()
    run = _SegmentRun(ds, progress)
    # Decoding runs without the dataset lock: each video's results are committed on their own
    # against the version the run read (edits made meanwhile are kept, see _SegmentRun.commit).
    for round_no in range(MAX_ROUNDS):
        clips_t, base_version = ds.read_versioned("clips")
        if clips_t.num_rows == 0:
            raise ConfigError(f"{ds.root}: no clips to segment; import annotations first (or pass --annotations)")
        jobs_list = _make_jobs(ds, clips_t, root, opts)
        run.plan(jobs_list, clips_t, base_version, first=round_no == 0)
        if round_no == 0:
            run.result.videos_total, run.result.clips = len(jobs_list), clips_t.num_rows
            run.result.jobs = int(resolve_jobs("auto", len(run.todo)) if jobs == "auto" else jobs)
        if not run.todo:
            break  # every video is done for the clips as they are now
        _run_videos(run, worker, run.result.jobs, video_timeout, runner, ray_address, decode_workers)
    # A run that resumes after a kill may have nothing left to commit, while the killed run's last
    # commit reached the log but not clips.parquet: an empty commit makes the file current.
    ds.commit([], command="segment", actor=default_actor())
    run.result.wrote_manifests = _write_manifests(ds, jobs_list, run, root, opts)
    run.report.finish(metrics={"frames_decoded": run.result.frames_decoded})
    run.summarise()
    run.result.seconds = time.monotonic() - t0
    return run.result


def _run_videos(
    run: "_SegmentRun",
    worker: Callable[[VideoJob], dict[str, Any]],
    jobs: int,
    video_timeout: float | None,
    runner: str,
    ray_address: str | None,
    decode_workers: int | None,
) -> None:
    """Process ``run.todo`` in this process, in worker processes or as Ray tasks."""
    if runner == "ray":
        from ..runners.ray_segment import run_ray_segment  # Ray is optional: imported only for --runner ray

        run_ray_segment(
            worker,
            [j for j, _ in run.todo],
            on_done=run.done,
            on_fail=run.failed,
            address=ray_address,
            workers=decode_workers,
            timeout=video_timeout,
            expected=VIDEO_IO_ERRORS,
        )
    elif jobs == 1 and video_timeout is None:
        for i, (job, _) in enumerate(run.todo):
            try:
                res = worker(job)
            except VIDEO_IO_ERRORS as e:  # this video's file or disk, not a bug: the others go on
                run.failed(i, f"{type(e).__name__}: {e}")
                continue
            run.done(i, res)
    else:
        run_supervised(
            worker,
            [j for j, _ in run.todo],
            jobs,
            timeout=video_timeout,
            on_done=run.done,
            on_fail=run.failed,
            expected=VIDEO_IO_ERRORS,
        )


def _options(
    layout: str,
    stereo_channel: str,
    codec: str,
    write_clips: bool,
    sample_frames: int | None,
    mean_bgr: tuple[int, int, int],
    jobs: int | str,
    runner: str,
) -> SegmentOptions:
    if layout not in LAYOUTS:
        raise ConfigError(f"layout must be one of {', '.join(LAYOUTS)}")
    if stereo_channel not in ("ch0", "ch1"):
        raise ConfigError("stereo channel must be ch0 or ch1")
    if codec not in CODEC_CHOICES:
        raise ConfigError(f"codec must be one of {', '.join(CODEC_CHOICES)}")
    if sample_frames is not None and sample_frames < 1:
        raise ConfigError("--sample-frames must be at least 1")
    if jobs != "auto" and (not isinstance(jobs, int) or jobs < 1):
        raise ConfigError("--jobs must be at least 1 (or auto)")
    if runner not in RUNNERS:
        raise ConfigError(f"runner must be one of {', '.join(RUNNERS)}")
    return SegmentOptions(write_clips, codec, sample_frames, tuple(mean_bgr), layout, stereo_channel)


class _SegmentRun:
    """The bookkeeping of one segment run: which videos to do, their results, their commits."""

    def __init__(self, ds: Dataset, progress: ProgressFn | None):
        self.ds = ds
        self.root = ds.root
        self.report = reporter("segment", progress, unit="videos")
        self.result = SegmentResult()
        self.states: dict[str, dict[str, Any]] = {}
        self.todo: list[tuple[VideoJob, str]] = []
        self.base: dict[str, dict[str, Any]] = {}
        self.base_version = 0

    def plan(self, jobs: list[VideoJob], clips: pa.Table, base_version: int, *, first: bool) -> None:
        """Skip the videos done (by an earlier run or round) with the same file, clips and settings."""
        self.base = {r["clip_id"]: r for r in clips.select(["clip_id", *SEGMENT_FIELDS]).to_pylist()}
        self.base_version = base_version
        self.todo, skipped = [], []
        for job in jobs:
            key = _job_key(job)
            st = self.states.get(job.video_id) or _load_state(self.root, job.video_id)
            if st is not None and st.get("key") == key:
                self.states[job.video_id] = st
                skipped.append(st)
            else:
                self.todo.append((job, key))
        if first:
            self.result.videos_skipped = len(skipped)
            self.commit(skipped)  # results of an earlier run not committed yet (it was killed)
            self.report.start(
                len(self.todo),
                message=(
                    f"{len(jobs) - len(self.todo)} video(s) already done; {len(self.todo)} to go"
                    if len(self.todo) != len(jobs)
                    else None
                ),
            )

    def commit(self, states: list[dict[str, Any]]) -> None:
        """Commit the clip updates of ``states`` against the run's base version (one batch).

        Three-way: a clip whose frames another writer moved since the base keeps theirs (the
        video is redone next round); a field another writer changed is left to them.
        """
        changes = [
            Change(cid, DERIVE, k, self.base[cid].get(k), v)
            for st in states
            for cid, upd in st["clips"].items()
            if cid in self.base
            for k, v in upd.items()
            if self.base[cid].get(k) != v
        ]
        if not changes:
            return
        with self.ds.lock():
            merged = merge_changes(
                live(self.root, "clips"),
                changes,
                self.base_version,
                derived=SEGMENT_FIELDS,
                inputs=("start_frame", "end_frame", "video_id"),
            )
            self.ds.commit(merged.changes, command="segment", actor=default_actor(), base_version=self.base_version)

    def done(self, i: int, res: dict[str, Any]) -> None:
        """Video ``todo[i]`` is finished: commit its clips, then remember it (unless it may succeed next time)."""
        job, key = self.todo[i]
        res["key"] = key
        self.commit([res])  # first: a kill before the state file is written redoes the video
        if not res.get("transient"):  # crashes, timeouts, write errors are retried next run
            atomic_write_bytes(_state_path(self.root, job.video_id), json.dumps(res, sort_keys=True).encode())
        self.states[job.video_id] = res
        self.result.videos_done += 1
        self.result.frames_decoded += res["frames_decoded"]
        self.report.advance(item=job.video_id, metrics={"frames_decoded": self.result.frames_decoded})

    def failed(self, i: int, reason: str) -> None:
        """Video ``todo[i]`` could not be processed (crash, timeout, I/O error): retried next run."""
        job, _ = self.todo[i]
        video = {
            "video_id": job.video_id,
            "path": job.rel_path,
            "layout": job.layout,
            "status": "unreadable",
            "reason": reason,
        }
        res = _finish(job, video, {}, 0, time.monotonic())
        res["transient"] = True
        self.done(i, res)

    def summarise(self) -> None:
        fallback = [(vid, st["cut_fallback"]) for vid, st in sorted(self.states.items()) if st.get("cut_fallback")]
        if fallback:
            self.result.notices.append(
                Notice(
                    f"{len(fallback)} video(s) could not be cut by copying packets, so their clips were decoded and "
                    f"encoded as {FALLBACK_CODEC} (clip_write_mode 'encode'); first: {fallback[0][1]}",
                    code="cut-encoded",
                )
            )
        for vid, st in sorted(self.states.items()):
            v = st["video"]
            if v["status"] in ("missing", "unreadable"):
                self.result.failed_videos.append((vid, v.get("reason") or v["status"]))
            for upd in st["clips"].values():
                if upd["clip_status"] != "ok":
                    self.result.flagged_clips[upd["clip_status"]] = (
                        self.result.flagged_clips.get(upd["clip_status"], 0) + 1
                    )
                mode = upd.get("clip_write_mode")
                if mode:
                    self.result.clip_files[mode] = self.result.clip_files.get(mode, 0) + 1


def _job_key(job: VideoJob) -> str:
    if job.path is None:
        return job.key(None, None)
    try:
        st = os.stat(job.path)
    except FileNotFoundError:
        return job.key(None, None)
    return job.key(st.st_size, st.st_mtime_ns)


def _load_state(root: Path, video_id: str) -> dict[str, Any] | None:
    p = _state_path(root, video_id)
    try:
        st = json.loads(p.read_text())
    except (OSError, ValueError):  # missing or damaged: the video is simply done again
        return None
    return st if isinstance(st, dict) else None


def _make_jobs(ds: Dataset, clips: pa.Table, root: Path, opts: SegmentOptions) -> list[VideoJob]:
    per_video: dict[str, list[ClipSpec]] = {}
    for r in clips.select(["clip_id", "video_id", "start_frame", "end_frame", "end_frame_original"]).to_pylist():
        cid, vid = r["clip_id"], r["video_id"]
        # Ids are checked at import; check again before they become file names.
        if id_problem(cid) or id_problem(vid):
            raise ConfigError(f"clip {cid!r} / video {vid!r}: unsafe id in clips.parquet; run v2c-data validate")
        per_video.setdefault(vid, []).append(ClipSpec(cid, r["start_frame"], annotated_end(r)))
    out = []
    added = _added_videos(ds, root)
    for vid in sorted(per_video):
        found = added.get(vid) or resolve_video(root, vid, opts.layout, opts.stereo_channel)
        lay, path = found if found else (None, None)
        rel = (path.relative_to(root).as_posix() if root in path.parents else str(path)) if path else None
        out.append(
            VideoJob(
                vid,
                str(path) if path else None,
                rel,
                lay,
                str(ds.root.resolve()),
                tuple(sorted(per_video[vid], key=lambda c: c.clip_id)),
                opts,
            )
        )
    return out


def _added_videos(ds: Dataset, root: Path) -> dict[str, tuple[str, Path]]:
    """Videos ``add-videos`` registered (layout ``added``) whose file is still there: id -> (layout, path)."""
    out: dict[str, tuple[str, Path]] = {}
    old_root = Path(ds.meta.get("video_root") or root)
    for r in ds.read("videos").select(["video_id", "path", "layout"]).to_pylist():
        if r["layout"] == "added" and r["path"] and (old_root / r["path"]).is_file():
            out[r["video_id"]] = ("added", (old_root / r["path"]).resolve())
    return out


def _kept_added(ds: Dataset, root: Path, indexed: set[str]) -> list[dict[str, Any]]:
    """Rows of videos registered without clips (add-videos), their paths rebased on ``root``."""
    old_root = Path(ds.meta.get("video_root") or root)
    out = []
    for r in ds.read("videos").to_pylist():
        if r["video_id"] in indexed or r["layout"] != "added":
            continue
        if r["path"]:
            a = (old_root / r["path"]).resolve()
            r["path"] = a.relative_to(root).as_posix() if root in a.parents else str(a)
        out.append(r)
    return out


def _write_manifests(ds: Dataset, jobs: list[VideoJob], run: _SegmentRun, root: Path, opts: SegmentOptions) -> bool:
    """Write videos.parquet and the run's settings (the clips were committed per video); False if unchanged."""
    videos = [run.states[j.video_id]["video"] for j in jobs if j.video_id in run.states]
    videos += _kept_added(ds, root, {v["video_id"] for v in videos})  # add-videos' videos without clips stay
    changed = run.result.videos_done > 0
    with ds.lock():
        changed = ds.write_table_if_changed("videos", videos) or changed
        meta_before = json.dumps(ds.meta, sort_keys=True)
        ds.meta["video_root"] = str(root)
        ds.meta["segment"] = {
            "layout": opts.layout,
            "stereo_channel": opts.stereo_channel,
            "write_clips": opts.write_clips,
            "codec": opts.codec,
            "sample_frames": opts.sample_frames,
        }
        if json.dumps(ds.meta, sort_keys=True) != meta_before:
            ds.save_meta()
            changed = True
    return changed
