"""The CNN step of extract-features: preprocessing, precision and batches through the backbone.

Both runners feed :class:`FrameEncoder` the same way: ``uint8`` RGB frames, grouped by
frame size, at most ``batch_size`` per batch; the padding feature is the mean frame at the
CNN's input size through the same encoder (:func:`padding_feature`). :class:`ModelSource`
says how to build the backbone where the encoder runs (a Ray actor builds its own).
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import ConfigError, FeatureError
from .backbones import Backbone, WeightsChoice, build_backbone
from .decode import padding_frame

DEVICES = ("auto", "cpu", "cuda")


def preprocess(
    frames_rgb: np.ndarray | torch.Tensor,
    input_size: tuple[int, int],
    mean: Sequence[float],
    std: Sequence[float],
    device: str | torch.device = "cpu",
) -> torch.Tensor:
    """``(N, H, W, 3)`` uint8 RGB frames → ``(N, 3, h, w)`` float32 CNN input.

    The whole frame is resized to ``input_size`` (aspect ratio not kept, nothing cropped)
    with bilinear interpolation and antialias, as torchvision's
    ``Resize(input_size, antialias=True)`` on uint8; then ``/255`` and ``(x - mean) / std``.
    The result is channels-last in memory (what the CNNs run fastest on). On CUDA the
    resize runs in float and is rounded back to 0..255 (equal to the CPU's uint8 path up to
    ±1 in a few pixels).

    >>> x = preprocess(np.zeros((2, 24, 32, 3), np.uint8), (8, 8), (0.5, 0.5, 0.5), (0.25, 0.25, 0.25))
    >>> tuple(x.shape), float(x[0, 0, 0, 0])
    ((2, 3, 8, 8), -2.0)
    """
    dev = torch.device(device)
    t = frames_rgb if isinstance(frames_rgb, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(frames_rgb))
    if t.dtype != torch.uint8 or t.ndim != 4 or t.shape[-1] != 3:
        raise ValueError(f"expected (N, H, W, 3) uint8 frames, got {tuple(t.shape)} {t.dtype}")
    if dev.type == "cuda" and t.device.type == "cpu":
        t = t.pin_memory().to(dev, non_blocking=True)
    else:
        t = t.to(dev)
    x = t.permute(0, 3, 1, 2)  # NCHW view of NHWC memory = channels-last
    size = (int(input_size[0]), int(input_size[1]))
    if tuple(x.shape[2:]) != size:
        if dev.type == "cpu":
            x = F.interpolate(x, size=size, mode="bilinear", antialias=True, align_corners=False)
        else:
            x = F.interpolate(x.float(), size=size, mode="bilinear", antialias=True, align_corners=False)
            x = x.round_().clamp_(0, 255)
    scale, shift = _norm_tensors(tuple(float(v) for v in mean), tuple(float(v) for v in std), str(dev))
    # (x/255 - mean)/std as x*scale + shift, in NHWC (channel innermost: the fastest broadcast)
    y = x.permute(0, 2, 3, 1).contiguous().float()
    return y.mul_(scale).add_(shift).permute(0, 3, 1, 2)


@functools.lru_cache(maxsize=16)
def _norm_tensors(mean: tuple[float, ...], std: tuple[float, ...], device: str) -> tuple[torch.Tensor, torch.Tensor]:
    # Made once per device: a fresh host-to-GPU copy per batch would synchronise the stream.
    m = torch.tensor(mean, dtype=torch.float64)
    s = torch.tensor(std, dtype=torch.float64)
    scale = (1.0 / (255.0 * s)).to(torch.float32).to(device)
    shift = (-m / s).to(torch.float32).to(device)
    return scale, shift


@contextlib.contextmanager
def _ieee_fp32() -> Iterator[None]:
    """cuDNN convolutions in true fp32 (PyTorch lets them use TF32 by default)."""
    conv = getattr(torch.backends.cudnn, "conv", None)
    if conv is not None and hasattr(conv, "fp32_precision"):
        old = conv.fp32_precision
        conv.fp32_precision = "ieee"
        try:
            yield
        finally:
            conv.fp32_precision = old
    else:  # older PyTorch
        old_flag = torch.backends.cudnn.allow_tf32
        torch.backends.cudnn.allow_tf32 = False
        try:
            yield
        finally:
            torch.backends.cudnn.allow_tf32 = old_flag


class FrameEncoder:
    """The CNN step: runs batches of uint8 frames on the device, gives ``(N, dim)`` float32 features.

    Preprocessing (:func:`preprocess`), precision (fp32, or bf16/fp16 autocast; true fp32 on
    CUDA, no TF32) and the check of the output size are here, so every runner computes
    features the same way. :meth:`submit` starts a batch; on CUDA its result is fetched
    later (the next batch is prepared meanwhile).

    >>> from torch import nn
    >>> b = Backbone("pool", nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten()), 3, (4, 4))
    >>> enc = FrameEncoder(b, torch.device("cpu"), "fp32")
    >>> enc.encode([np.zeros((2, 8, 8, 3), np.uint8)]).shape
    (2, 3)
    """

    def __init__(self, backbone: Backbone, device: torch.device, precision: str):
        self.b = backbone
        self.device = device
        self.module = backbone.module.to(device).eval()
        self.module = self.module.to(memory_format=torch.channels_last)
        dt = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(precision)
        # a fresh context manager per batch
        self.precision: Callable[[], contextlib.AbstractContextManager[Any]]
        if dt is not None:
            self.precision = lambda: torch.autocast(device.type, dtype=dt)
        elif device.type == "cuda":
            self.precision = _ieee_fp32  # fp32 means fp32: no TF32 convolutions
        else:
            self.precision = contextlib.nullcontext

    def submit(self, groups: list[np.ndarray]) -> Callable[[], np.ndarray]:
        """Start a batch (frames grouped by size); the returned callable gives ``(N, dim)`` float32."""
        with torch.inference_mode():
            xs = [preprocess(g, self.b.input_size, self.b.mean, self.b.std, self.device) for g in groups]
            x = xs[0] if len(xs) == 1 else torch.cat(xs)
            with self.precision():
                y = self.module(x)
            y = y.reshape(y.shape[0], -1).float()
            if y.shape[1] != self.b.dim:
                raise FeatureError(f"{self.b.name}: gives {y.shape[1]} features per frame, expected {self.b.dim}")
            if self.device.type == "cuda":
                out = torch.empty(y.shape, dtype=torch.float32, pin_memory=True)
                out.copy_(y, non_blocking=True)
                ev = torch.cuda.Event()
                ev.record()

                def result() -> np.ndarray:
                    ev.synchronize()
                    return out.numpy()

                return result
            arr = y.numpy()
            return lambda: arr

    def encode(self, groups: list[np.ndarray]) -> np.ndarray:
        """Run one batch and wait for it."""
        return self.submit(groups)()


def resolve_device(device: str) -> torch.device:
    """``auto`` → cuda when available; cuda without a GPU is a ConfigError."""
    if device not in DEVICES:
        raise ConfigError(f"device must be one of {', '.join(DEVICES)}")
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda: no CUDA device is available here (use --device cpu or auto)")
    return torch.device(device)


@dataclass(frozen=True)
class ModelSource:
    """How to get the backbone: a ready :class:`Backbone`, or a CNN name and resolved weights.

    Cheap to send to another process: a named CNN is rebuilt there from ``choice`` (the
    weights file must be readable there too).
    """

    cnn: str
    choice: WeightsChoice | None = None
    backbone: Backbone | None = None

    def build(self) -> Backbone:
        if self.backbone is not None:
            return self.backbone
        assert self.choice is not None
        return build_backbone(self.cnn, self.choice)


def padding_feature(encoder: "FrameEncoder", mean_bgr: tuple[int, int, int]) -> np.ndarray:
    """The ``(1, dim)`` feature of the padding frame."""
    return encoder.encode([padding_frame(encoder.b.input_size, mean_bgr)])


def group_by_size(pieces: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Concatenate consecutive pieces of one frame size (order kept), to preprocess them together.

    >>> [g.shape for g in group_by_size([np.zeros((2, 4, 4, 3)), np.zeros((1, 4, 4, 3)), np.zeros((1, 2, 2, 3))])]
    [(3, 4, 4, 3), (1, 2, 2, 3)]
    """
    packed: list[np.ndarray] = []
    run = [pieces[0]]
    for g in pieces[1:]:
        if g.shape[1:] == run[-1].shape[1:]:
            run.append(g)
        else:
            packed.append(np.concatenate(run) if len(run) > 1 else run[0])
            run = [g]
    packed.append(np.concatenate(run) if len(run) > 1 else run[0])
    return packed
