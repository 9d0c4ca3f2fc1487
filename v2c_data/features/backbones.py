"""The CNNs of V2CNet, cut at the paper's feature layers, and how their weights are found.

=============  ===================================  =====  ==========
``cnn``        feature layer                        dim    input
=============  ===================================  =====  ==========
resnet50       global average pool ("pool5")        2048   224 × 224
vgg16          ``fc2`` = classifier[3], after ReLU  4096   224 × 224
inception_v3   global average pool                  2048   299 × 299
=============  ===================================  =====  ==========

Weights (``weights=``):

- ``"imagenet"`` (default): torchvision's ImageNet weights ``IMAGENET1K_V1`` (the
  original ones, closest to the paper's). Another torchvision weight name of that model
  (``"IMAGENET1K_V2"``) picks that one. The checkpoint is looked up in torchvision's
  cache (``$TORCH_HOME/hub/checkpoints``, default ``~/.cache/torch/hub/checkpoints``) and
  downloaded there once when missing; offline, the error says which file to put where.
- a path: a local state dict (``torch.load(..., weights_only=True)``, never pickle code);
  the classifier head may be missing, every feature-layer tensor must be there.
- ``"none"``: seeded random initialisation, for tests and benchmarks only; the features
  mean nothing and a loud warning says so.

Whatever is used is recorded as ``{"name", "sha256", ...}`` with the features.

>>> spec = SPECS["resnet50"]; spec.dim, spec.input_size
(2048, (224, 224))
>>> b = load_backbone("resnet50", weights="none", warn=lambda msg: None)
>>> b.weights["name"], b.dim
('none', 2048)
"""

from __future__ import annotations

import hashlib
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable
from urllib.parse import urlparse

import torch
from torch import nn

from ..constants import CNNS
from ..errors import ConfigError, FeatureError
from ..fsutil import sha256_file
from ..notices import Notice

#: torchvision's ImageNet normalisation (RGB, on 0..1 pixel values).
IMAGENET_MEAN_RGB = (0.485, 0.456, 0.406)
IMAGENET_STD_RGB = (0.229, 0.224, 0.225)

#: A typed warning (see :mod:`v2c_data.notices`): front ends show it loudly by its severity.
RANDOM_WARNING = Notice(
    "--weights none: the CNN is RANDOMLY INITIALISED; these features mean nothing "
    "and are for tests and benchmarks only",
    code="random-weights",
    severity="danger",
)


@dataclass(frozen=True)
class BackboneSpec:
    """What a CNN needs and gives: feature layer, dimension, input size, normalisation."""

    cnn: str
    layer: str
    dim: int
    input_size: tuple[int, int]  # (height, width)
    mean: tuple[float, float, float] = IMAGENET_MEAN_RGB
    std: tuple[float, float, float] = IMAGENET_STD_RGB
    #: State-dict key prefixes that belong to the classifier head (may be absent from a file).
    head_prefixes: tuple[str, ...] = ()


SPECS: dict[str, BackboneSpec] = {
    "resnet50": BackboneSpec(
        "resnet50", "avgpool (pool5, after the last bottleneck), flattened", 2048, (224, 224), head_prefixes=("fc.",)
    ),
    "vgg16": BackboneSpec(
        "vgg16",
        "fc2 (classifier[3]) after its ReLU (classifier[4])",
        4096,
        (224, 224),
        head_prefixes=("classifier.6.",),
    ),
    "inception_v3": BackboneSpec(
        "inception_v3",
        "avgpool (global pool before fc), flattened",
        2048,
        (299, 299),
        head_prefixes=("fc.", "AuxLogits."),
    ),
}


@dataclass
class Backbone:
    """A feature extractor: ``module`` maps normalised ``(N, 3, H, W)`` float to ``(N, dim)``.

    ``mean``/``std`` are RGB on 0..1 pixel values; ``weights`` describes the weights used
    (``name``, ``sha256`` and where they came from). Any module can be wrapped this way,
    e.g. a tiny pooling network to look at what the pipeline feeds the CNN.
    """

    name: str
    module: nn.Module
    dim: int
    input_size: tuple[int, int]
    mean: tuple[float, float, float] = IMAGENET_MEAN_RGB
    std: tuple[float, float, float] = IMAGENET_STD_RGB
    layer: str = ""
    weights: dict[str, Any] = field(default_factory=lambda: {"name": "custom", "sha256": None})

    def settings(self) -> dict[str, Any]:
        """The parts of the feature-store settings that come from the backbone."""
        return {"model": self.name, "layer": self.layer, "dim": self.dim, "weights": dict(self.weights)}


@dataclass(frozen=True)
class WeightsChoice:
    """A resolved ``weights=`` argument: ``kind`` is torchvision, file or none."""

    kind: str
    name: str
    path: Path | None = None
    url: str | None = None
    sha256: str | None = None
    seed: int | None = None

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "sha256": self.sha256}
        if self.kind == "torchvision":
            d["url"] = self.url
            d["file"] = self.path.name if self.path else None
        elif self.kind == "file":
            d["file"] = self.path.name if self.path else None
        else:
            d["seed"] = self.seed
        return d

    @property
    def label(self) -> str:
        """Short tag for default feature-set names ('' for the default ImageNet weights)."""
        if self.kind == "none":
            return "random"
        if self.kind == "file":
            return f"w{(self.sha256 or '')[:8]}"
        return "" if self.name.endswith(".IMAGENET1K_V1") else self.name.rsplit(".", 1)[-1].lower()


def _spec(cnn: str) -> BackboneSpec:
    try:
        return SPECS[cnn]
    except KeyError:
        raise ConfigError(f"unknown CNN {cnn!r}; choose one of {', '.join(CNNS)}") from None


def checkpoint_dir() -> Path:
    """Where torchvision caches downloaded checkpoints (``$TORCH_HOME/hub/checkpoints``)."""
    return Path(torch.hub.get_dir()) / "checkpoints"


def resolve_weights(
    cnn: str, weights: str | os.PathLike = "imagenet", *, download: bool | None = None, seed: int = 0
) -> WeightsChoice:
    """Find (and, for torchvision weights, fetch once) the weights a run will use.

    ``download=None`` means: download unless the environment variable ``V2C_OFFLINE`` is
    set. Offline with no cached file, the FeatureError says what to copy where.
    """
    spec = _spec(cnn)
    import torchvision

    w = str(weights)
    if w.lower() in ("none", "random"):
        return WeightsChoice("none", "none", seed=seed)
    enum = torchvision.models.get_model_weights(spec.cnn)
    names = [m.name for m in enum]
    tv_name = "IMAGENET1K_V1" if w.lower() == "imagenet" else (w.upper() if w.upper() in names else None)
    if tv_name is None:
        p = Path(w).expanduser()
        if not p.is_file():
            raise ConfigError(
                f"weights {w!r}: no such file; use imagenet, none, one of torchvision's "
                f"{spec.cnn} weights ({', '.join(names)}), or the path of a state dict"
            )
        return WeightsChoice("file", p.name, path=p.resolve(), sha256=sha256_file(p))
    member = enum[tv_name]
    url = member.url
    dst = checkpoint_dir() / os.path.basename(urlparse(url).path)
    if not dst.is_file():
        if download is None:
            download = not os.environ.get("V2C_OFFLINE")
        if not download:
            raise FeatureError(
                _offline_message(
                    spec.cnn, f"{type(member).__name__}.{tv_name}", url, dst, "downloads are disabled (V2C_OFFLINE)"
                )
            )
        _download(spec.cnn, f"{type(member).__name__}.{tv_name}", url, dst)
    return WeightsChoice(
        "torchvision", f"{type(member).__name__}.{tv_name}", path=dst, url=url, sha256=sha256_file(dst)
    )


def _offline_message(cnn: str, name: str, url: str, dst: Path, why: str) -> str:
    return (
        f"{name} weights are not on this machine and cannot be downloaded ({why}).\n"
        f"  Either copy {dst.name} (from {url}, or from ~/.cache/torch/hub/checkpoints/ of a connected "
        f"machine after `python -c \"import torchvision; torchvision.models.{cnn}(weights='{name.rsplit('.', 1)[-1]}')\"`) "
        f"to {dst}\n"
        f"  or give the weights as a file, /path/to/{dst.name} (any state dict of torchvision's {cnn}),\n"
        f"  or weights 'none' for a smoke test (random features that mean nothing)."
    )


def _download(cnn: str, name: str, url: str, dst: Path) -> None:
    import socket

    m = re.search(r"-([a-f0-9]+)\.", dst.name)
    old_timeout = socket.getdefaulttimeout()
    socket.setdefaulttimeout(60)  # a network that drops packets must not hang the run forever
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
        torch.hub.download_url_to_file(url, str(dst), hash_prefix=m[1] if m else None, progress=True)
    except Exception as e:  # URLError, timeouts, HTTP errors, hash mismatch, unwritable cache: "no file"
        raise FeatureError(_offline_message(cnn, name, url, dst, f"{type(e).__name__}: {e}")) from None
    finally:
        socket.setdefaulttimeout(old_timeout)


def _load_state_dict(path: Path) -> dict[str, torch.Tensor]:
    try:
        sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle with code, truncated file, not a torch file
        raise FeatureError(f"{path}: not a loadable weights-only state dict ({type(e).__name__}: {e})") from None
    for key in ("state_dict", "model"):  # common checkpoint wrappers
        if isinstance(sd, dict) and isinstance(sd.get(key), dict):
            sd = sd[key]
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise FeatureError(f"{path}: expected a state dict (name -> tensor)")
    return {k.removeprefix("module."): v for k, v in sd.items()}


def _build_classifier(cnn: str) -> nn.Module:
    import torchvision

    if cnn == "resnet50":
        return torchvision.models.resnet50(weights=None)
    if cnn == "vgg16":
        return torchvision.models.vgg16(weights=None)
    # transform_input: the Google weights expect (x - 0.5) / 0.5; the model converts from
    # torchvision's ImageNet normalisation itself, exactly as torchvision does with weights.
    return torchvision.models.inception_v3(weights=None, aux_logits=True, transform_input=True, init_weights=True)


def _cut(cnn: str, model: nn.Module) -> nn.Module:
    if cnn == "resnet50":
        model.fc = nn.Identity()
    elif cnn == "vgg16":
        model.classifier = model.classifier[:5]  # fc1, ReLU, dropout, fc2, ReLU
    else:
        model.fc = nn.Identity()
        model.AuxLogits = None
        model.aux_logits = False
    return model.eval()


def build_backbone(cnn: str, choice: WeightsChoice) -> Backbone:
    """Build ``cnn`` with the resolved weights, cut at its feature layer, in eval mode."""
    spec = _spec(cnn)
    if choice.kind == "none":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(choice.seed or 0)
            model = _build_classifier(cnn)
    else:
        assert choice.path is not None
        model = _build_classifier(cnn)
        sd = _load_state_dict(choice.path)
        expected = model.state_dict()
        # Files saved before PyTorch 0.4.1 lack BatchNorm's num_batches_tracked; torchvision
        # loads them anyway (the buffer is not used in eval mode), so must we.
        missing = [
            k
            for k in expected
            if k not in sd and not k.startswith(spec.head_prefixes) and not k.endswith("num_batches_tracked")
        ]
        unexpected = [k for k in sd if k not in expected]
        wrong = [k for k in expected if k in sd and tuple(sd[k].shape) != tuple(expected[k].shape)]
        if missing or unexpected or wrong:
            parts = []
            for what, keys in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong)):
                if keys:
                    parts.append(f"{len(keys)} {what} ({', '.join(keys[:4])}{', ...' if len(keys) > 4 else ''})")
            raise FeatureError(f"{choice.path}: not a state dict of torchvision's {cnn}: " + "; ".join(parts))
        model.load_state_dict(sd, strict=False)
    return Backbone(
        name=cnn,
        module=_cut(cnn, model),
        dim=spec.dim,
        input_size=spec.input_size,
        mean=spec.mean,
        std=spec.std,
        layer=spec.layer,
        weights=choice.describe(),
    )


def _default_warn(msg: str) -> None:
    warnings.warn(msg, UserWarning, stacklevel=3)


def load_backbone(
    cnn: str = "resnet50",
    weights: str | os.PathLike = "imagenet",
    *,
    download: bool | None = None,
    seed: int = 0,
    warn: Callable[[str], None] | None = None,
) -> Backbone:
    """Resolve the weights and build the backbone in one call (see the module docs).

    With ``weights="none"`` a loud warning goes to ``warn`` (default: ``warnings.warn``).
    """
    choice = resolve_weights(cnn, weights, download=download, seed=seed)
    if choice.kind == "none":
        (warn or _default_warn)(RANDOM_WARNING)
    return build_backbone(cnn, choice)


def tensor_sha256(module: nn.Module) -> str:
    """sha256 over a module's state dict (names, shapes and bytes), for custom backbones."""
    h = hashlib.sha256()
    for k, v in sorted(module.state_dict().items()):
        h.update(k.encode())
        h.update(str(tuple(v.shape)).encode())
        h.update(v.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes() if v.numel() else b"")
    return h.hexdigest()
