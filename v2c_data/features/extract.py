"""extract-features: n sampled frames per clip through a CNN into ``features/<name>/``.

How the work flows (one decode per video, the CNN kept busy), in three steps that both
runners share:

1. **Plan** (:mod:`v2c_data.features.plan`): clips are grouped by source video. For each
   video the frames its clips sample (:func:`v2c_data.sampling.sample_frame_indices`) are
   merged into one sorted set, so a frame two clips share is decoded, converted and run
   through the CNN once. Clips the store already holds are left out.
2. **Decode** (:mod:`v2c_data.features.decode`): each video is read once, front to back
   (:func:`v2c_data.video.reader.iter_frames`): frames nobody samples are only grabbed,
   sampled ones are converted to RGB and sent on, ``uint8``, in chunks.
3. **CNN** (:mod:`v2c_data.features.encode`): frames are packed into batches of
   ``batch_size``, resized to the CNN's input (bilinear with antialias, i.e.
   torchvision's ``Resize(antialias=True)`` of the whole frame), normalised and run under
   the chosen precision.
4. **Store** (:mod:`v2c_data.features.assemble`): when all frames of a clip are done its
   ``(n, dim)`` array is written: real frames first, then the padding feature (the
   ImageNet-mean frame through the same preprocessing and CNN, computed once). The store
   keeps the real-frame count, which is the mask.

``runner="local"`` (default, :mod:`v2c_data.features.local_runner`) decodes in threads and
runs the CNN in this process; ``runner="ray"`` (:mod:`v2c_data.runners.ray_features`) runs
decoding as Ray tasks and the CNN in a Ray actor pool, on one machine or a cluster, and
writes the same store.

Resumable at clip granularity (killed runs keep every flushed shard); rerunning a finished
extraction does nothing; other settings need another name. Clips that cannot be
extracted (missing or unreadable video, frames past the end) are recorded with a reason
and the rest goes on.

>>> import tempfile
>>> from v2c_data.synthetic.videos import make_synthetic
>>> from v2c_data.annotations.importer import import_annotations
>>> from v2c_data.features.backbones import Backbone
>>> d = tempfile.mkdtemp()
>>> s = make_synthetic(d + "/raw", n_videos=1, clips_per_video=2, layouts=("flat",))
>>> _ = import_annotations(d + "/ds", s.annotation_files, "iit-v2c")
>>> tiny = Backbone("pool2", torch.nn.Sequential(torch.nn.AdaptiveAvgPool2d(2), torch.nn.Flatten()), 12, (16, 16))
>>> r = extract_features(d + "/ds", cnn=tiny, frames=4, videos=s.flat_root)
>>> r.name, r.computed, r.failed
('pool2-f4', 2, {})
>>> extract_features(d + "/ds", cnn=tiny, frames=4, videos=s.flat_root).nothing_to_do
True
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from ..dataset import Dataset
from ..errors import ConfigError
from ..hardware import PRECISION_CHOICES, Capabilities, PrecisionChoice, choose_precision
from ..progress import ProgressFn
from ..sampling import IMAGENET_MEAN_BGR, sample_frame_indices
from ..video.layout import LAYOUTS
from ..video.reader import read_rgb_frames
from .assemble import ClipAssembler
from .decode import padding_frame
from .backbones import RANDOM_WARNING, Backbone, resolve_weights, tensor_sha256
from .encode import DEVICES, FrameEncoder, ModelSource, padding_feature, preprocess
from .encode import resolve_device as _resolve_device
from .local_runner import LocalPipeline
from .plan import ExtractPlan, plan_extraction
from .store import FeatureWriter, features_dir, store_lock

__all__ = [
    "extract_features",
    "ExtractResult",
    "clip_frames",
    "clip_input",
    "default_feature_name",
    "preprocess",
    "PRECISIONS",
    "DEVICES",
    "DTYPES",
    "RUNNERS",
]

PRECISIONS = PRECISION_CHOICES  # auto, fp32, bf16, fp16 (see v2c_data.hardware)
DTYPES = ("float32", "float16")
RUNNERS = ("local", "ray")


# -- public helpers: what the CNN is fed -------------------------------------------------


def clip_frames(
    path: str | os.PathLike, start: int, end: int, frames: int = 30, mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR
) -> tuple[np.ndarray, np.ndarray]:
    """The ``(frames, H, W, 3)`` uint8 RGB frames a clip feeds the CNN, and its mask.

    Sampled with the shared rule, padded at the end with the mean frame. Raises
    VideoError when a sampled frame does not decode.
    """
    sample = sample_frame_indices(start, end, frames)
    got = read_rgb_frames(path, sample.indices[: sample.real], f" of clip [{start}, {end})")
    h, w = next(iter(got.values())).shape[:2]
    pad = padding_frame((h, w), tuple(mean_bgr))[0]
    out = np.stack([got[int(i)] if i >= 0 else pad for i in sample.indices])
    return out, sample.mask


def clip_input(
    path: str | os.PathLike,
    start: int,
    end: int,
    backbone: Backbone,
    frames: int = 30,
    mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR,
) -> tuple[torch.Tensor, np.ndarray]:
    """The preprocessed ``(frames, 3, h, w)`` batch of one clip (what extraction feeds the CNN)."""
    rgb, mask = clip_frames(path, start, end, frames, mean_bgr)
    return preprocess(rgb, backbone.input_size, backbone.mean, backbone.std), mask


# -- results ------------------------------------------------------------------------------


@dataclass
class ExtractResult:
    """What a run did. ``ok`` is False when any clip of the store has no features."""

    name: str
    directory: Path
    clips_total: int = 0  # clips considered
    already_done: int = 0  # had features before this run
    computed: int = 0  # written by this run
    failed: dict[str, str] = field(default_factory=dict)  # failed in this run: clip id -> reason
    failed_earlier: int = 0  # failures kept from earlier runs (not retried)
    frames_computed: int = 0  # frames through the CNN (shared frames and padding count once)
    frames_decoded: int = 0
    seconds: float = 0.0  # pipeline time, after the model is built
    waited_s: float = 0.0  # of which the CNN side waited for decoded frames
    nothing_to_do: bool = False
    device: str = "cpu"
    precision: PrecisionChoice | None = None  # what ran, and why (auto or asked for)
    settings: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def clips_per_s(self) -> float:
        return (self.computed + len(self.failed)) / self.seconds if self.seconds > 0 else 0.0

    @property
    def frames_per_s(self) -> float:
        return self.frames_computed / self.seconds if self.seconds > 0 else 0.0

    @property
    def ok(self) -> bool:
        return not self.failed and not self.failed_earlier


def default_feature_name(
    cnn: str,
    weights_label: str = "",
    frames: int = 30,
    precision: str = "fp32",
    dtype: str = "float32",
    mean_bgr: Sequence[int] = IMAGENET_MEAN_BGR,
) -> str:
    """A store name that differs whenever a setting that changes the features differs.

    >>> default_feature_name("resnet50")
    'resnet50'
    >>> default_feature_name("resnet50", "random", frames=16, precision="bf16")
    'resnet50-f16-bf16-random'
    """
    parts = [cnn]
    if frames != 30:
        parts.append(f"f{frames}")
    if precision != "fp32":
        parts.append(precision)
    if weights_label:
        parts.append(weights_label)
    if dtype != "float32":
        parts.append(dtype)
    if tuple(mean_bgr) != tuple(IMAGENET_MEAN_BGR):
        parts.append("mean" + "-".join(str(int(v)) for v in mean_bgr))
    return "-".join(parts)


# -- the run --------------------------------------------------------------------------------


def extract_features(
    dataset: Dataset | str | os.PathLike,
    cnn: str | Backbone = "resnet50",
    *,
    weights: str | os.PathLike = "imagenet",
    frames: int = 30,
    batch_size: int | None = None,
    precision: str = "fp32",
    device: str = "auto",
    dtype: str = "float32",
    name: str | None = None,
    videos: str | os.PathLike | None = None,
    layout: str = "auto",
    stereo_channel: str = "ch0",
    workers: int | None = None,
    mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR,
    clips: Sequence[str] | None = None,
    retry_failed: bool = False,
    shard_size: int = 256,
    flush_seconds: float = 30.0,
    seed: int = 0,
    download: bool | None = None,
    runner: str = "local",
    ray_address: str | None = None,
    decode_workers: int | None = None,
    cnn_workers: int | None = None,
    progress: ProgressFn | None = None,
    warn: Callable[[str], None] | None = None,
    hardware: Capabilities | None = None,
) -> ExtractResult:
    """Extract ``frames`` CNN features per clip of ``dataset`` into ``features/<name>/``.

    ``cnn``: resnet50, vgg16, inception_v3 (see :mod:`v2c_data.features.backbones`), or a
    :class:`Backbone`. ``weights``: imagenet, none (random, tests only), a torchvision
    weight name or a state-dict path. ``precision``: fp32, bf16/fp16 autocast (faster,
    changes the features slightly; they are stored under another name), or auto (the
    command line's default: bf16 on a CPU with AMX/AVX512-BF16, else fp32; bf16 or fp16
    on CUDA, see :func:`v2c_data.hardware.choose_precision`; ``hardware`` overrides the
    probed facts). The default here stays fp32 so a script gives the same feature set on
    every machine. Videos come from
    ``videos.parquet`` and the video root ``segment`` recorded, or from ``videos`` (a root,
    resolved with ``layout`` and ``stereo_channel``). ``workers``: decode threads (default
    1 on CPU, up to 8 on CUDA). ``clips``: only these clip ids. ``warn`` receives warnings
    as they happen (default ``warnings.warn``); ``progress`` receives
    :class:`v2c_data.progress.ProgressEvent` values (unit: clips). Returns an
    :class:`ExtractResult`; failed clips are in the store's ``failures.jsonl`` and
    ``result.failed``.

    ``runner="ray"`` runs on Ray (``pip install 'v2c-data[ray]'``): ``ray_address`` is
    ``None`` (a Ray instance started for this call, or the one this process already
    joined), ``"auto"`` (the cluster this machine belongs to) or a cluster address;
    ``decode_workers`` decode tasks run at once and ``cnn_workers`` CNN actors (one GPU
    each where the cluster has GPUs). The store is the same as the local runner's.
    """
    from .backbones import _default_warn

    warn_fn = warn or _default_warn
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    mean_bgr = _check_options(frames=frames, dtype=dtype, layout=layout, mean_bgr=mean_bgr, runner=runner)
    dev = _resolve_device(device) if runner == "local" else _ray_device(device, ray_address)
    batch_size, workers = _batch_and_workers(dev.type, batch_size, workers)
    warnings_seen: list[str] = []
    say = _collecting(warnings_seen, warn_fn)
    # The precision the store is named and guarded by is the resolved one (auto -> fp32 or bf16 ...).
    pchoice = choose_precision(precision, dev.type, caps=hardware)
    precision = pchoice.precision
    if pchoice.warning:
        say(pchoice.warning)

    model = _model(cnn, weights, download=download, seed=seed, say=say)
    name = name or default_feature_name(model.cnn, model.label, frames, precision, dtype, mean_bgr)
    settings = _feature_settings(model, frames, precision, mean_bgr)
    settings["precision_choice"] = pchoice.to_json()  # provenance, not a guarded setting (store._STATE_KEYS)
    result = ExtractResult(
        name=name, directory=features_dir(ds, name), device=str(dev), precision=pchoice, warnings=warnings_seen
    )
    run = _RunSettings(
        dev, precision, frames, batch_size, workers, mean_bgr, runner, ray_address, decode_workers, cnn_workers
    )
    try:
        result.directory.mkdir(parents=True, exist_ok=True)
        with store_lock(result.directory):
            writer = FeatureWriter(ds, name, settings, dtype=dtype, shard_size=shard_size, flush_seconds=flush_seconds)
            result.settings = writer.meta
            plan = plan_extraction(
                ds,
                writer,
                frames,
                only=clips,
                retry_failed=retry_failed,
                videos=videos,
                layout=layout,
                stereo_channel=stereo_channel,
            )
            _run(writer, plan, model, run, result, progress)
    finally:
        if runner == "ray":
            _release_ray()
    return result


def _check_options(
    *, frames: int, dtype: str, layout: str, mean_bgr: Sequence[int], runner: str
) -> tuple[int, int, int]:
    """Refuse impossible options before any work; returns the mean colour as three ints."""
    if frames < 1:
        raise ConfigError("frames must be at least 1")
    if dtype not in DTYPES:
        raise ConfigError(f"dtype must be one of {', '.join(DTYPES)}")
    if layout not in LAYOUTS:
        raise ConfigError(f"layout must be one of {', '.join(LAYOUTS)}")
    if len(mean_bgr) != 3 or not all(0 <= int(c) <= 255 for c in mean_bgr):
        raise ConfigError("the mean colour must be three values 0..255 (B, G, R)")
    if runner not in RUNNERS:
        raise ConfigError(f"runner must be one of {', '.join(RUNNERS)}")
    return (int(mean_bgr[0]), int(mean_bgr[1]), int(mean_bgr[2]))


def _batch_and_workers(device_type: str, batch_size: int | None, workers: int | None) -> tuple[int, int]:
    """Defaults that suit the device (larger batches and more decode threads on CUDA), checked."""
    if batch_size is None:
        batch_size = 128 if device_type == "cuda" else 16
    if batch_size < 1:
        raise ConfigError("batch_size must be at least 1")
    if workers is None:
        workers = min(8, os.cpu_count() or 1) if device_type == "cuda" else 1
    if workers < 1:
        raise ConfigError("workers (decode threads) must be at least 1")
    return batch_size, workers


def _collecting(seen: list[str], warn: Callable[[str], None]) -> Callable[[str], None]:
    """A warn function that also keeps the warnings for the result."""

    def say(msg: str) -> None:
        seen.append(msg)
        warn(msg)

    return say


@dataclass(frozen=True)
class _Model:
    """The CNN of a run: how to build it and what it contributes to the store's settings."""

    source: ModelSource
    settings: dict[str, Any]
    label: str  # short weights tag for the default store name
    cnn: str
    input_size: tuple[int, int]
    mean: tuple[float, ...]
    std: tuple[float, ...]


def _model(
    cnn: str | Backbone, weights: str | os.PathLike, *, download: bool | None, seed: int, say: Callable[[str], None]
) -> _Model:
    """Resolve the weights first (cheap): they are part of the settings that name and guard the store."""
    if isinstance(cnn, Backbone):
        b_settings = cnn.settings()
        if not b_settings["weights"].get("sha256"):  # guard the store against other weights all the same
            b_settings["weights"]["sha256"] = tensor_sha256(cnn.module)
        return _Model(ModelSource(cnn.name, backbone=cnn), b_settings, "", cnn.name, cnn.input_size, cnn.mean, cnn.std)
    from .backbones import _spec

    spec = _spec(cnn)
    choice = resolve_weights(cnn, weights, download=download, seed=seed)
    b_settings = {"model": spec.cnn, "layer": spec.layer, "dim": spec.dim, "weights": choice.describe()}
    if choice.kind == "none":
        say(RANDOM_WARNING)
    return _Model(
        ModelSource(spec.cnn, choice=choice), b_settings, choice.label, spec.cnn, spec.input_size, spec.mean, spec.std
    )


def _feature_settings(model: _Model, frames: int, precision: str, mean_bgr: tuple[int, int, int]) -> dict[str, Any]:
    """Everything that changes the features: saved as meta.json, compared on every later run."""
    return {
        **model.settings,
        "frames": frames,
        "precision": precision,
        "preprocessing": {
            "input_size": list(model.input_size),
            "resize": "whole frame to input_size (aspect not kept, no crop), bilinear with antialias "
            "(torch interpolate = torchvision Resize(antialias=True))",
            "color": "RGB (converted from the decoder's BGR)",
            "scale": "1/255",
            "mean": list(model.mean),
            "std": list(model.std),
        },
        "sampling": "v2c_data.sampling: centres of n equal bins of [start, end), end exclusive; "
        "short clips keep every frame",
        "padding": {"mean_bgr": list(mean_bgr), "where": "end", "mask": "real_frames"},
    }


@dataclass(frozen=True)
class _RunSettings:
    """How to run (not what to compute: that is in the store's settings)."""

    device: torch.device
    precision: str
    frames: int
    batch_size: int
    workers: int
    mean_bgr: tuple[int, int, int]
    runner: str
    ray_address: str | None
    decode_workers: int | None
    cnn_workers: int | None


def _run(
    writer: FeatureWriter,
    plan: ExtractPlan,
    model: _Model,
    run: _RunSettings,
    result: ExtractResult,
    progress: ProgressFn | None,
) -> None:
    """Compute the planned clips into ``writer``'s store with the chosen runner."""
    result.clips_total, result.already_done, result.failed_earlier = (
        plan.clips_total,
        plan.already_done,
        plan.failed_earlier,
    )
    if not plan.todo:
        result.nothing_to_do = True
        if not writer.meta.get("complete"):
            writer.finalize()
        return
    with writer:
        asm = ClipAssembler(writer, plan.videos, frames=run.frames, dim=int(writer.meta["dim"]), progress=progress)
        asm.fail(plan.pre_failed)
        if run.runner == "ray":
            from ..runners.ray_features import RayExtraction

            t0 = time.monotonic()  # the actors build the CNN inside the run: counted
            asm.start(plan.todo)
            RayExtraction(
                plan,
                asm,
                model.source,
                device=run.device,
                precision=run.precision,
                batch_size=run.batch_size,
                mean_bgr=run.mean_bgr,
                decode_workers=run.decode_workers,
                cnn_workers=run.cnn_workers,
            ).run()
        else:
            encoder = FrameEncoder(model.source.build(), run.device, run.precision)
            t0 = time.monotonic()
            asm.start(plan.todo)
            if plan.needs_padding:
                asm.set_padding(padding_feature(encoder, run.mean_bgr))
            pipe = LocalPipeline(plan.videos, encoder, asm, batch_size=run.batch_size, workers=run.workers)
            pipe.run()
            result.waited_s = pipe.waited_s
        result.seconds = time.monotonic() - t0
        asm.finish()
        c = asm.counts
        result.computed, result.frames_computed, result.frames_decoded = c.computed, c.frames_computed, c.frames_decoded
        result.failed.update(c.failed)
    result.settings = writer.meta


def _ray_device(device: str, address: str | None) -> torch.device:
    from ..runners.ray_session import cluster_device  # Ray only when asked for

    return cluster_device(device, address)


def _release_ray() -> None:
    from ..runners.ray_session import release_ray

    release_ray()
