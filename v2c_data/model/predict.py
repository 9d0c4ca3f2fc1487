"""``v2c-data predict``: the command and the action of one clip, from a trained run.

The clip is either a clip of the run's dataset (its stored features are used) or a frame
range ``[start, end)`` of any video file: then the frames are sampled, padded and fed
through the same CNN, with the same preprocessing, as ``extract-features`` used for the
run's feature set (recorded in the store's ``meta.json``), so the model sees exactly the
kind of features it was trained on. The CNN's weights must be the same as the store's
(their sha256 is checked when the store recorded it).

>>> import tempfile
>>> from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features
>>> from v2c_data.model.train import TrainConfig, train_baseline
>>> ds = make_command_dataset(tempfile.mkdtemp() + "/d", n_train=30, n_test=5)
>>> _ = write_synthetic_features(ds, "synth", frames=6, dim=16)
>>> r = train_baseline(ds, TrainConfig("synth", epochs=1, hidden=16, tcn_channels=(8, 8, 8), fc=8, val="none"))
>>> p = predict(r.run_dir, clip=ds.read("clips")["clip_id"][0].as_py())
>>> isinstance(p.command, str), len(p.actions) > 0
(True, True)
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..constants import CHECKPOINT_DEFAULT
from ..dataset import Dataset
from ..errors import ConfigError, FeatureError
from ..features.store import open_features
from .data import check_store
from .evaluate import VerbExtractor, command_action_resolver
from .train import load_run_model


@dataclass
class Prediction:
    """One clip's result: the command, its log-probability, the actions."""

    source: str
    command: str
    log_prob: float
    real_frames: int
    command_action: str | None  # the action of the generated command's verb
    actions: list[tuple[str, float]] = field(default_factory=list)  # classifier's top-k (EDNet: empty)
    reference: str | None = None  # the clip's annotated command, for a dataset clip

    def to_json(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "command": self.command,
            "log_prob": self.log_prob,
            "real_frames": self.real_frames,
            "command_action": self.command_action,
            "reference": self.reference,
            "actions": [{"action": a, "probability": p} for a, p in self.actions],
        }


def _dataset_of_run(run_dir: Path) -> Dataset:
    # runs live in <dataset>/runs/<name>/: the dataset is found relative to the run, no stored path
    return Dataset.open(run_dir.resolve().parent.parent)


def store_backbone(meta: dict[str, Any], backbone: Any = None, weights: str | os.PathLike | None = None) -> Any:
    """The CNN a feature store was made with (its ``meta.json``), at the store's input size.

    ``backbone``: a :class:`v2c_data.features.backbones.Backbone` to use instead of
    rebuilding the store's CNN; ``weights`` overrides where its weights come from (needed
    when the store was made from a weights file: give its path).
    """
    from ..features.backbones import CNNS, load_backbone

    recorded = meta.get("weights") or {}
    if backbone is None:
        cnn = meta.get("model")
        if cnn not in CNNS:
            raise FeatureError(
                f"the run's features were made with {cnn!r}, which predict cannot rebuild; "
                "pass the backbone (library) or use --clip"
            )
        if weights is None:
            name = str(recorded.get("name", ""))
            if name == "none":
                weights = "none"
            elif "." in name and recorded.get("url"):
                weights = name.rsplit(".", 1)[-1]
            else:
                raise ConfigError(
                    f"the run's features were made with the weights file {recorded.get('file') or name!r}; "
                    "pass --weights PATH to that file"
                )
        backbone = load_backbone(cnn, weights, seed=int(recorded.get("seed") or 0), warn=lambda m: None)
        if (
            recorded.get("sha256")
            and backbone.weights.get("sha256")
            and backbone.weights["sha256"] != recorded["sha256"]
        ):
            raise FeatureError(
                "these CNN weights are not the ones the run's features were made with "
                f"(sha256 {backbone.weights['sha256'][:12]}… vs {recorded['sha256'][:12]}…)"
            )
    size = (meta.get("preprocessing") or {}).get("input_size")
    if size and tuple(int(v) for v in size) != tuple(backbone.input_size):  # e.g. the demo's smaller input
        backbone = dataclasses.replace(backbone, input_size=(int(size[0]), int(size[1])))
    return backbone


def embed(backbone: Any, x: torch.Tensor, meta: dict[str, Any], device: str | torch.device = "cpu") -> np.ndarray:
    """``(n, dim)`` float32 features of the preprocessed frames ``x`` in the store's precision."""
    dev = torch.device(device)
    dt = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(str(meta.get("precision", "fp32")))
    module = backbone.module.to(dev).eval()
    with torch.inference_mode():
        if dt is not None:
            with torch.autocast(dev.type, dtype=dt):
                y = module(x.to(dev))
        else:
            y = module(x.to(dev))
    return y.reshape(y.shape[0], -1).float().cpu().numpy()


def video_features(
    video: str | os.PathLike,
    start: int,
    end: int,
    meta: dict[str, Any],
    backbone: Any = None,
    weights: str | os.PathLike | None = None,
    device: str | torch.device = "cpu",
) -> tuple[np.ndarray, np.ndarray]:
    """``(frames, dim)`` features and mask of ``video[start:end)`` made as the store ``meta`` says.

    ``backbone`` and ``weights``: as for :func:`store_backbone`.
    """
    from ..features.extract import clip_input

    if end <= start or start < 0:
        raise ConfigError(f"frame range [{start}, {end}) is empty or negative")
    if not Path(video).is_file():
        raise ConfigError(f"{video}: no such video file")
    backbone = store_backbone(meta, backbone, weights)
    frames = int(meta["frames"])
    mean_bgr = tuple((meta.get("padding") or {}).get("mean_bgr", (104, 117, 124)))
    x, mask = clip_input(video, start, end, backbone, frames, mean_bgr)  # type: ignore[arg-type]
    feats = embed(backbone, x, meta, device)
    if feats.shape != (frames, int(meta["dim"])):
        raise FeatureError(f"the CNN gave features of shape {feats.shape}, the run expects ({frames}, {meta['dim']})")
    return feats, np.asarray(mask, dtype=bool)


@dataclass
class Predictor:
    """A loaded run, ready to turn a clip's features into a command and actions (see :func:`load_predictor`)."""

    model: Any
    conf: dict[str, Any]
    vocab: Any
    ds: Dataset
    store: Any
    resolve_action: Any
    device: torch.device

    def __call__(
        self, feats: np.ndarray, mask: np.ndarray, *, beam: int = 1, top: int = 5
    ) -> tuple[str, float, str | None, list[tuple[str, float]]]:
        """``(command, log_prob, command's action, classifier top-k)`` of one clip's features."""
        x = torch.from_numpy(np.array(feats, dtype=np.float32))[None].to(self.device)
        m = torch.from_numpy(np.asarray(mask, dtype=bool))[None].to(self.device)
        max_len = int(self.conf["max_len"])
        tokens, score = self.model.greedy(x, m, max_len) if beam == 1 else self.model.beam_search(x, m, max_len, beam)
        command = self.vocab.decode(tokens[0].tolist())
        action = list(self.resolve_action([command]))[0]
        actions: list[tuple[str, float]] = []
        probs = self.model.classify(x, m)
        if probs is not None:
            classes = self.conf.get("classes") or []
            p = probs[0].float().cpu()
            vals, idx = p.topk(min(top, p.numel()))
            actions = [(classes[i] if i < len(classes) else f"class-{i}", float(v)) for v, i in zip(vals, idx.tolist())]
        return command, float(score[0]), action, actions


def load_predictor(
    run_dir: str | os.PathLike,
    checkpoint: str = CHECKPOINT_DEFAULT,
    device: str = "auto",
    verb_extractor: VerbExtractor | None = None,
) -> Predictor:
    """The run of ``run_dir`` (in ``<dataset>/runs/``) loaded once, for many predictions."""
    run_dir = Path(run_dir)
    model, conf, vocab, _ = load_run_model(run_dir, checkpoint, device)
    ds = _dataset_of_run(run_dir)
    store = open_features(ds, conf["train"]["features"])
    return Predictor(
        model, conf, vocab, ds, store, command_action_resolver(ds, verb_extractor)[0], next(model.parameters()).device
    )


def predict(
    run_dir: str | os.PathLike,
    clip: str | None = None,
    *,
    video: str | os.PathLike | None = None,
    start: int | None = None,
    end: int | None = None,
    checkpoint: str = CHECKPOINT_DEFAULT,
    beam: int = 1,
    top: int = 5,
    device: str = "auto",
    backbone: Any = None,
    weights: str | os.PathLike | None = None,
    verb_extractor: VerbExtractor | None = None,
) -> Prediction:
    """Predict the command and action of a dataset ``clip`` or of ``video[start:end)``.

    ``checkpoint``: as for :func:`v2c_data.model.evaluate.evaluate_run` (default ``last``).
    """
    if (clip is None) == (video is None):
        raise ConfigError("give either a clip id or a video file (with start and end frames)")
    pr = load_predictor(run_dir, checkpoint, device, verb_extractor)
    reference = None
    if clip is not None:
        check_store(pr.store, pr.model.cfg.frames, pr.model.cfg.feature_dim)
        feats, mask = pr.store.get(clip)
        t = pr.ds.read("clips").select(["clip_id", "command"]).to_pydict()
        reference = dict(zip(t["clip_id"], t["command"])).get(clip)
        source = f"clip {clip}"
    else:
        if start is None or end is None:
            raise ConfigError("--video needs --start and --end (frames, end exclusive)")
        feats, mask = video_features(
            video,
            int(start),
            int(end),
            pr.store.meta,
            backbone,
            weights,  # type: ignore[arg-type]
            pr.device,
        )
        source = f"{video} frames [{start}, {end})"
    command, log_prob, action, actions = pr(feats, mask, beam=beam, top=top)
    return Prediction(source, command, log_prob, int(np.asarray(mask).sum()), action, actions, reference)
