"""``v2c-data train-baseline``: train V2CNet (or EDNet) on a dataset's features.

A run lives in ``<dataset>/runs/<name>/``::

    config.json          training + model settings, classes, feature-set meta, clip counts
    vocab.json           the vocabulary (training split only; distinct pad/bos/eos/unk)
    holdout.json         the held-out training clips used for validation (--val holdout)
    train_clips.json     the clips trained on (evaluate warns when a scored split overlaps them)
    metrics.jsonl        one line per epoch: losses, validation loss/accuracies, seconds
    checkpoints/last.pt  after every epoch (what --resume continues from)
    checkpoints/best.pt  lowest validation loss so far
    checkpoints/epoch-0010.pt ...   every ``checkpoint_every`` epochs

Checkpoints are plain dicts of tensors and numbers (model and optimizer state dicts,
RNG states, epoch, model settings, vocabulary hash) read with
``torch.load(weights_only=True)``. One from another model configuration or vocabulary is
refused with a message naming the difference.

On the CPU, training is deterministic for a seed on a given machine: the model is initialised from
the seed, each epoch's batch order depends only on (seed, epoch), and the torch RNG
state (dropout) is saved in every checkpoint, so resuming gives the same weights as an
uninterrupted run. On CUDA, cuDNN and atomic-add kernels (embedding backward) are not
bit-deterministic, so runs agree only to floating-point noise there.

>>> import tempfile
>>> from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features
>>> ds = make_command_dataset(tempfile.mkdtemp() + "/d", n_train=40, n_test=10)
>>> _ = write_synthetic_features(ds, "synth", frames=6, dim=16)
>>> cfg = TrainConfig("synth", epochs=1, hidden=16, tcn_channels=(16, 16, 8), fc=8, val="none")
>>> r = train_baseline(ds, cfg)
>>> r.epochs_done, sorted(p.name for p in (r.run_dir / "checkpoints").iterdir())
(1, ['last.pt'])
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from .. import __version__
from ..annotations.proposed import left_out_note, tracks_left_out
from ..annotations.tracks import tracks_note
from ..dataset import Dataset
from ..constants import AMP_CHOICES, CHECKPOINT_DEFAULT, INIT_STATE_CHOICES, VAL_CHOICES, WORD_INPUT_CHOICES
from ..errors import ConfigError, DatasetError
from ..features.store import open_features, resolve_feature_set
from ..fsutil import atomic_path, atomic_write_bytes, dataset_lock
from ..hardware import Capabilities, PrecisionChoice, choose_precision, probe_capabilities
from ..ids import id_problem
from ..progress import ProgressFn, reporter
from ..torch import ClipDataset
from .data import ClipList, epoch_batches, holdout_split, load_clips
from .v2cnet import IGNORE_ACTION, ModelConfig, V2CNet, config_from_json, config_to_json, v2c_loss
from .vocab import PAD_ID, Vocab

CHECKPOINT_FORMAT = "v2c-checkpoint"
# settings that may change between a run and its --resume (they do not change the model)
RESUMABLE = ("epochs", "checkpoint_every", "device", "amp", "in_memory", "run", "threads")


#: The paper's training recipe (V2CNet, section "Implementation"): what the defaults are,
#: and what every run is compared with (``config.json`` → ``recipe``). ``val: none`` means
#: all of the training split is trained on; ``evaluate_checkpoint``: the last epoch is scored.
PAPER_RECIPE: dict[str, Any] = {
    "train_split": "train",
    "val": "none",
    "epochs": 300,
    "optimizer": "adam",
    "lr": 1e-4,
    "batch_size": 16,
    "evaluate_checkpoint": "last",
    "rnn": "lstm",
    "hidden": 512,
    "init_state": "uniform",
    "init_range": 0.1,
    "max_words": 30,
    "tcn_channels": [2048, 1024, 512],
    "fc": 256,
}


@dataclass(frozen=True)
class TrainConfig:
    """Options of ``train-baseline``; the defaults are the paper's recipe (:data:`PAPER_RECIPE`).

    ``val``: ``none`` (the paper: all of the training split is trained on, no model
    selection), ``holdout`` (``val_fraction`` of the training clips, not trained on; selects
    ``best.pt``) or ``test`` (the test split, for monitoring; selecting ``best.pt`` on it
    leaks the test set, so report ``--checkpoint last`` then). ``init_state``, ``word_input``
    and ``pool_last`` pick the other readings of the paper (see ``docs/reproduce.md``);
    ``max_words`` caps the training commands (the paper: 30 words).
    """

    features: str
    run: str | None = None
    rnn: str = "lstm"
    classifier: bool = True
    epochs: int = 300
    batch_size: int = 16
    lr: float = 1e-4
    seed: int = 0
    hidden: int = 512
    embed: int | None = None  # None: = hidden
    tcn_channels: tuple[int, ...] = (2048, 1024, 512)
    tcn_kernel: int = 3
    fc: int = 256
    dropout: float = 0.0
    mask_frames: bool = False
    normalize: bool = False
    min_count: int = 1
    val: str = "none"
    val_fraction: float = 0.1
    train_split: str = "train"
    test_split: str = "test"
    checkpoint_every: int = 10
    device: str = "auto"
    amp: str = "auto"  # auto: by the hardware (amp_choice); on: also bf16 on any CPU; off: fp32
    in_memory: str = "auto"
    threads: int | None = None  # CPU threads for torch (None: torch's default)
    init_state: str = "uniform"  # the paper: U[-0.1, 0.1]; "zeros": torch's default
    word_input: str = "embedding"  # or "onehot"
    pool_last: bool = True
    max_words: int = 30

    def __post_init__(self) -> None:
        object.__setattr__(self, "tcn_channels", tuple(int(c) for c in self.tcn_channels))
        if self.val not in VAL_CHOICES:
            raise ConfigError(f"--val must be holdout, test or none, not {self.val!r}")
        for k in ("epochs", "batch_size", "checkpoint_every", "min_count", "max_words"):
            if getattr(self, k) < 1:
                raise ConfigError(f"{k.replace('_', '-')} must be at least 1")
        if self.amp not in AMP_CHOICES:
            raise ConfigError(f"--amp must be auto, on or off, not {self.amp!r}")
        if self.init_state not in INIT_STATE_CHOICES:
            raise ConfigError(f"init_state must be one of {', '.join(INIT_STATE_CHOICES)}, not {self.init_state!r}")
        if self.word_input not in WORD_INPUT_CHOICES:
            raise ConfigError(f"word_input must be one of {', '.join(WORD_INPUT_CHOICES)}, not {self.word_input!r}")
        if not self.lr > 0:
            raise ConfigError("learning rate must be positive")

    @property
    def run_name(self) -> str:
        if self.run:
            return self.run
        return f"{'v2cnet' if self.classifier else 'ednet'}-{self.features}-{self.rnn}-s{self.seed}"

    def to_json(self) -> dict[str, Any]:
        return config_to_json(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "TrainConfig":
        """The options of ``to_json``; one missing from an older run takes what that run did."""
        return config_from_json(cls, d, BEFORE_OPTION)


#: What runs made before an option existed did (their val was always recorded).
BEFORE_OPTION: dict[str, Any] = {"init_state": "zeros", "word_input": "embedding", "pool_last": True}


def recipe_of(config: TrainConfig, init_range: float = 0.1) -> dict[str, Any]:
    """How a run's recipe compares with the paper's: ``{"name": "paper"|"custom", "values",
    "differs": {option: {"run": ..., "paper": ...}}}``. Recorded in every run's ``config.json``.

    >>> recipe_of(TrainConfig("resnet50"))["name"]
    'paper'
    >>> recipe_of(TrainConfig("resnet50", epochs=5, val="holdout"))["differs"]
    {'epochs': {'paper': 300, 'run': 5}, 'val': {'paper': 'none', 'run': 'holdout'}}
    """
    ours = config.to_json()
    values = {k: ours.get(k) for k in PAPER_RECIPE}
    values.update(optimizer="adam", evaluate_checkpoint=CHECKPOINT_DEFAULT, init_range=init_range)
    if config.init_state != "uniform":
        values["init_range"] = None
    differs = {
        k: {"paper": PAPER_RECIPE[k], "run": values[k]} for k in sorted(PAPER_RECIPE) if values[k] != PAPER_RECIPE[k]
    }
    return {"name": "custom" if differs else "paper", "values": values, "differs": differs}


@dataclass
class TrainResult:
    run_dir: Path
    epochs_done: int
    best_epoch: int | None
    best_val_loss: float | None
    history: list[dict[str, Any]] = field(default_factory=list)
    note: str = ""


# -- devices ---------------------------------------------------------------------------
def resolve_device(device: str = "auto") -> torch.device:
    """``auto`` → the first CUDA GPU when there is one, else the CPU."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ConfigError(f"unknown device {device!r} (use auto, cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {device} requested but no CUDA GPU is available")
    return dev


#: the refusal of bf16 training on a CPU without native bf16 units (one line).
CPU_CANNOT_TRAIN_BF16 = (
    "this CPU cannot train in bf16: it has no native bf16 units (AMX-BF16 or AVX512-BF16), "
    "so oneDNN's bf16 LSTM is missing or emulated (slower than fp32); train with amp auto or "
    "off (fp32 on this CPU)"
)


def amp_choice(device: torch.device, amp: str = "auto", *, caps: Capabilities | None = None) -> PrecisionChoice:
    """The training precision and why (:func:`v2c_data.hardware.choose_precision`).

    ``auto``: on CPU bf16 only with native bf16 units (AMX-BF16/AVX512-BF16), else fp32; on
    GPU bf16 where supported, else fp16. ``on``: as auto on GPU, bf16 on a CPU; a CPU
    without native bf16 units (AMX-BF16, AVX512-BF16) is refused before training, in one
    line (:data:`CPU_CANNOT_TRAIN_BF16`): oneDNN has no (or only an emulated) bf16 LSTM there; the run would
    end in a traceback. ``off``: fp32. ``caps``: the machine's facts (default: probed, which
    ``$V2C_NO_BF16`` turns into "no units").

    >>> from v2c_data.hardware import Capabilities
    >>> amp_choice(torch.device("cpu"), "on", caps=Capabilities(cpu_bf16_units=("AMX-BF16",))).precision
    'bf16'
    >>> amp_choice(torch.device("cpu"), "on", caps=Capabilities())
    Traceback (most recent call last):
    ...
    v2c_data.errors.ConfigError: this CPU cannot train in bf16: ...
    """
    if amp not in ("auto", "on", "off"):
        raise ConfigError(f"amp must be auto, on or off, not {amp!r}")
    if amp == "off":
        return choose_precision("fp32", device.type, caps=caps)
    if amp == "on" and device.type == "cpu":
        if caps is None:
            caps = probe_capabilities(cuda=False)
        if not caps.cpu_bf16_units:
            raise ConfigError(CPU_CANNOT_TRAIN_BF16)
        return choose_precision("bf16", "cpu", caps=caps)
    return choose_precision("auto", device.type, caps=caps)


def amp_dtype(device: torch.device, amp: str = "auto", *, caps: Capabilities | None = None) -> torch.dtype | None:
    """The autocast dtype :func:`amp_choice` picks (None = float32)."""
    return {"bf16": torch.bfloat16, "fp16": torch.float16}.get(amp_choice(device, amp, caps=caps).precision)


def make_optimizer(model: torch.nn.Module, lr: float) -> torch.optim.Adam:
    """Adam (the paper's optimiser) with torch's fused kernel where it exists (CPU and CUDA):
    the same update rule, about 4× faster than the per-tensor loop on CPU at paper size.
    Fixed weights (the one-hot word vectors) are not optimised."""
    params = [p for p in model.parameters() if p.requires_grad]
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr)


def autocast(device: torch.device, dtype: torch.dtype | None) -> Any:
    """``torch.autocast`` for ``dtype``, or a no-op context when ``dtype`` is None."""
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


# -- runs and checkpoints --------------------------------------------------------------
def run_dir_of(ds: Dataset, name: str) -> Path:
    bad = id_problem(name, "run name")
    if bad:
        raise ConfigError(bad)
    return ds.root / "runs" / name


def _dump(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def save_checkpoint(path: Path, ckpt: dict[str, Any]) -> None:
    """Write a checkpoint atomically (a killed writer never leaves half a file)."""
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(ckpt, tmp)


def load_checkpoint(
    path: str | os.PathLike, model_cfg: ModelConfig | None = None, vocab: Vocab | None = None
) -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True`` and refuse one that does not match.

    ``model_cfg`` / ``vocab``: what the caller's run says; a checkpoint made for other
    settings or another vocabulary raises ConfigError naming the difference.
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such checkpoint")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for a bad file
        raise ConfigError(f"{p}: not a loadable checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"{p}: not a v2c-data checkpoint")
    if model_cfg is not None:
        try:  # settings an older checkpoint lacks take the values it was trained with
            theirs = ModelConfig.from_json(ckpt.get("model_config", {})).to_json()
        except (ConfigError, TypeError):
            theirs = ckpt.get("model_config", {})
        ours = model_cfg.to_json()
        diff = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
        if diff:
            shown = ", ".join(f"{k} {theirs.get(k)!r} vs {ours.get(k)!r}" for k in diff)
            raise ConfigError(
                f"{p}: checkpoint is for another model configuration ({shown}); "
                "use the run it belongs to, or start a new --run"
            )
    if vocab is not None and ckpt.get("vocab_sha256") != vocab.fingerprint:
        raise ConfigError(f"{p}: checkpoint was trained with another vocabulary than this run's vocab.json")
    return ckpt


def _rng_state(device: torch.device) -> dict[str, Any]:
    st: dict[str, Any] = {"torch": torch.get_rng_state()}
    if device.type == "cuda":
        st["cuda"] = torch.cuda.get_rng_state(device)
    return st


def _set_rng_state(st: dict[str, Any], device: torch.device) -> None:
    torch.set_rng_state(st["torch"])
    if device.type == "cuda" and "cuda" in st:
        torch.cuda.set_rng_state(st["cuda"], device)


def read_run(run_dir: str | os.PathLike) -> tuple[dict[str, Any], TrainConfig, ModelConfig, Vocab]:
    """``(config.json, TrainConfig, ModelConfig, Vocab)`` of a run directory."""
    d = Path(run_dir)
    p = d / "config.json"
    if not p.exists():
        raise ConfigError(f"{d}: not a training run (no config.json); train one with 'v2c-data train-baseline'")
    try:
        conf = json.loads(p.read_text())
        tc, mc = TrainConfig.from_json(conf["train"]), ModelConfig.from_json(conf["model"])
    except (ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"{p}: unreadable run configuration ({e})") from None
    vocab = Vocab.load(d / "vocab.json")
    if conf.get("vocab_sha256") and conf["vocab_sha256"] != vocab.fingerprint:
        raise ConfigError(f"{d}/vocab.json does not match the vocabulary the run was trained with")
    return conf, tc, mc, vocab


def _read_metrics(path: Path, upto: int) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            m = json.loads(line)
        except ValueError:  # a line cut short by a kill or a full disk: the epoch is redone anyway
            continue
        if isinstance(m, dict):
            out.append(m)
    return [m for m in out if m.get("epoch", 0) <= upto]


# -- one epoch ---------------------------------------------------------------------------
# The trainer's batches come from the public ClipDataset: one data path (v2c_data.torch).
Batches = ClipDataset


def feature_stats(store: Any, clip_ids: list[str], chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std of the real (unpadded) frames of ``clip_ids``."""
    total = np.zeros(store.dim, np.float64)
    sq = np.zeros(store.dim, np.float64)
    n = 0
    for i in range(0, len(clip_ids), chunk):
        feats, mask = store.batch(clip_ids[i : i + chunk])
        real = feats[mask].astype(np.float64)
        total += real.sum(0)
        sq += (real**2).sum(0)
        n += len(real)
    mean = total / max(n, 1)
    std = np.sqrt(np.maximum(sq / max(n, 1) - mean**2, 0.0))
    return mean.astype(np.float32), np.maximum(std, 1e-6).astype(np.float32)


def train_epoch(
    model: V2CNet,
    opt: torch.optim.Optimizer,
    data: Batches,
    batch_size: int,
    seed: int,
    epoch: int,
    *,
    autocast_dtype: torch.dtype | None = None,
    scaler: Any = None,
    max_batches: int | None = None,
    on_batch: Callable[[int, int, float | None], None] | None = None,
    report_every: int = 1,
) -> dict[str, float]:
    """One epoch of teacher-forced training; returns mean losses (weighted by clips)."""
    model.train()
    batches = epoch_batches(len(data.clips), batch_size, seed, epoch)
    if max_batches is not None:
        batches = batches[:max_batches]
    dev = next(model.parameters()).device
    sums = torch.zeros(3, device=dev, dtype=torch.float64)
    seen = 0
    for bi, idx in enumerate(batches):
        x, m, w, t, a = data.get(idx)
        with autocast(dev, autocast_dtype):
            out = model(x, m, w)
        loss, trans, cls = v2c_loss(out, t, a)
        opt.zero_grad(set_to_none=True)
        if scaler is not None:
            scaler.scale(loss).backward()
            scaler.step(opt)
            scaler.update()
        else:
            loss.backward()
            opt.step()
        sums += torch.stack([loss.detach(), trans.detach(), cls.detach()]).double() * len(idx)
        seen += len(idx)
        if on_batch is not None:
            show = (bi + 1) % report_every == 0 or bi + 1 == len(batches)
            on_batch(bi + 1, len(batches), float(loss.detach()) if show else None)
    s = (sums / max(seen, 1)).tolist()
    return {"loss": s[0], "trans": s[1], "cls": s[2]}


@torch.no_grad()
def validate(
    model: V2CNet, data: Batches, batch_size: int = 64, autocast_dtype: torch.dtype | None = None
) -> dict[str, float]:
    """Teacher-forced validation: losses, word accuracy, classifier action accuracy."""
    model.eval()
    dev = next(model.parameters()).device
    tot = torch.zeros(7, device=dev, dtype=torch.float64)
    for idx in epoch_batches(len(data.clips), batch_size, 0, 0, shuffle=False):
        x, m, w, t, a = data.get(idx)
        with autocast(dev, autocast_dtype):
            out = model(x, m, w)
        loss, trans, cls = v2c_loss(out, t, a)
        real = t != PAD_ID
        correct = (out.word_logits.argmax(-1) == t) & real
        lab = a != IGNORE_ACTION
        act_ok = (out.action_logits.argmax(-1) == a) & lab if out.action_logits is not None else lab & False
        n = len(idx)
        tot += torch.stack([loss * n, trans * n, cls * n, correct.sum(), real.sum(), act_ok.sum(), lab.sum()]).double()
    v = tot.tolist()
    n = max(len(data.clips), 1)
    res = {"val_loss": v[0] / n, "val_trans": v[1] / n, "val_cls": v[2] / n, "val_word_acc": v[3] / max(v[4], 1)}
    if model.classifier is not None:
        res["val_action_acc"] = v[5] / max(v[6], 1)
    return res


# -- the command ---------------------------------------------------------------------------
def _classes(ds: Dataset) -> list[str]:
    t = ds.read("actions").select(["action_id", "name"]).to_pydict()
    if not t["action_id"]:
        return []
    n = max(t["action_id"]) + 1
    names = [f"class-{i}" for i in range(n)]
    for i, name in zip(t["action_id"], t["name"]):
        names[i] = name
    return names


def train_baseline(
    dataset: Dataset | str | os.PathLike, config: TrainConfig, resume: bool = False, progress: ProgressFn | None = None
) -> TrainResult:
    """Train (or, with ``resume``, continue) the run ``config.run_name`` of ``dataset``.

    ``progress`` receives :class:`~v2c_data.progress.ProgressEvent` values: stage
    ``train-baseline`` counts epochs (each ``advance`` carries the epoch's metrics), stage
    ``train-epoch`` the batches of the current epoch (``loss`` in its metrics).
    Rerunning a finished run with the same settings does nothing.
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    amp_choice(resolve_device(config.device), config.amp)  # a precision this machine cannot train: before any file
    config = replace(config, features=resolve_feature_set(ds, config.features))  # a bare CNN name: its one set
    store = open_features(ds, config.features)
    run_dir = run_dir_of(ds, config.run_name)
    run_dir.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(dataset_lock(run_dir))
        except DatasetError:
            raise ConfigError(f"{run_dir}: another train-baseline is running this run") from None
        return _train(ds, store, run_dir, config, resume, progress)


@dataclass
class _Data:
    """What a run trains on: clips, classes, vocabulary, model settings and ``config.json``."""

    train: ClipList
    val: ClipList | None
    classes: list[str]
    vocab: Vocab
    model_cfg: ModelConfig
    conf: dict[str, Any]


def cap_words(clips: ClipList, max_words: int) -> ClipList:
    """``clips`` with each command cut to its first ``max_words`` words (the paper: 30)."""
    return replace(clips, commands=[" ".join(c.split()[:max_words]) for c in clips.commands])


def _load_data(ds: Dataset, store: Any, config: TrainConfig) -> _Data:
    """Section 1: the clips, classes and vocabulary of the run, and its ``config.json``."""
    train_clips, missing = load_clips(ds, config.train_split, store)
    if not len(train_clips):
        raise ConfigError(
            f"{ds.root}: no '{config.train_split}' clips with features in features/{config.features}"
            + (f" ({len(missing)} clips lack features)" if missing else "")
            + "; run split and extract-features first"
        )
    classes = _classes(ds) if config.classifier else []
    if config.classifier:
        if not classes:
            raise ConfigError(
                f"{ds.root}: no action classes (actions.parquet is empty); run 'v2c-data tag-actions' "
                "first, or train EDNet with --no-classifier"
            )
        if not (train_clips.actions != IGNORE_ACTION).any():
            raise ConfigError("no training clip has an action label; run 'v2c-data tag-actions' first")
    left_out = train_clips.proposed_left_out  # a run's proposals nobody accepted: no training data
    val_clips: ClipList | None = None
    if config.val == "holdout":
        train_clips, val_clips = holdout_split(train_clips, config.val_fraction, config.seed)
    elif config.val == "test":
        val_clips, _ = load_clips(ds, config.test_split, store)
        left_out += val_clips.proposed_left_out
        if not len(val_clips):
            raise ConfigError(f"--val test: no '{config.test_split}' clips with features")
    train_clips = cap_words(train_clips, config.max_words)
    vocab = Vocab.build(train_clips.commands, config.min_count)
    model_cfg = ModelConfig(
        feature_dim=store.dim,
        frames=store.frames,
        vocab_size=len(vocab),
        num_classes=len(classes),
        classifier=config.classifier,
        rnn=config.rnn,
        hidden=config.hidden,
        embed=config.embed or config.hidden,
        tcn_channels=config.tcn_channels,
        tcn_kernel=config.tcn_kernel,
        fc=config.fc,
        dropout=config.dropout,
        mask_frames=config.mask_frames,
        normalize=config.normalize,
        init_state=config.init_state,
        word_input=config.word_input,
        pool_last=config.pool_last,
    )
    # words + <eos> + slack, never past the cap
    max_len = min(int(max(len(c.split()) for c in train_clips.commands)) + 3, config.max_words + 1)
    conf = {
        "format": "v2c-run",
        "version": 1,
        "tool_version": __version__,
        "train": config.to_json(),
        "model": model_cfg.to_json(),
        "recipe": recipe_of(config, model_cfg.init_range),
        "vocab_sha256": vocab.fingerprint,
        "classes": classes,
        "max_len": max_len,
        "features": {k: v for k, v in store.meta.items() if k != "complete"},
        "clips": {
            "train": len(train_clips),
            "val": len(val_clips) if val_clips is not None else 0,
            "train_without_features": len(missing),
        },
    }
    if left_out:  # only then: the clips of a run made before proposals existed compare equal
        conf["clips"]["proposed_left_out"] = left_out
    return _Data(train_clips, val_clips, classes, vocab, model_cfg, conf)


def _existing_run(
    run_dir: Path, config: TrainConfig, data: _Data, resume: bool
) -> tuple[dict[str, Any], dict[str, Any] | None, TrainResult | None]:
    """Section 2: ``(old config.json, checkpoint to resume, result when there is nothing to do)``."""
    last = run_dir / "checkpoints" / "last.pt"
    if not (run_dir / "config.json").exists():
        return {}, None, None
    old_conf, old_tc, _, old_vocab = read_run(run_dir)
    a = {k: v for k, v in old_tc.to_json().items() if k not in RESUMABLE}
    b = {k: v for k, v in config.to_json().items() if k not in RESUMABLE}
    diff = sorted(k for k in a if a[k] != b.get(k))
    same_data = old_conf.get("clips") == data.conf["clips"] and old_vocab.fingerprint == data.vocab.fingerprint
    same_model = ModelConfig.from_json(old_conf.get("model", {})).to_json() == data.model_cfg.to_json()
    if diff or not same_data or not same_model:
        what = ", ".join(f"{k} {a[k]!r} → {b.get(k)!r}" for k in diff) or "the data or vocabulary changed"
        raise ConfigError(
            f"{run_dir}: a run with other settings exists ({what}); choose another --run or delete that folder"
        )
    if not last.exists():
        return old_conf, None, None
    ckpt = load_checkpoint(last, data.model_cfg, data.vocab)
    if ckpt["epoch"] >= config.epochs:
        _dump(run_dir / "config.json", {**old_conf, "train": config.to_json()})
        hist = _read_metrics(run_dir / "metrics.jsonl", ckpt["epoch"])
        return (
            old_conf,
            ckpt,
            TrainResult(
                run_dir,
                ckpt["epoch"],
                ckpt.get("best_epoch"),
                ckpt.get("best_val_loss"),
                hist,
                note=f"run already trained for {ckpt['epoch']} epoch(s); nothing to do",
            ),
        )
    if not resume:
        raise ConfigError(
            f"{run_dir}: run exists with {ckpt['epoch']} of {config.epochs} epoch(s) done; "
            "pass --resume to continue it, or choose another --run"
        )
    return old_conf, ckpt, None


@dataclass
class _State:
    """The model, optimiser and counters of a run, new or resumed."""

    model: V2CNet
    opt: torch.optim.Optimizer
    scaler: Any
    adt: torch.dtype | None
    start_epoch: int = 1
    best_epoch: int | None = None
    best_val: float | None = None
    history: list[dict[str, Any]] = field(default_factory=list)
    precision: PrecisionChoice | None = None  # what amp resolved to here, and why


def _build(
    store: Any, config: TrainConfig, data: _Data, ckpt: dict[str, Any] | None, device: torch.device, run_dir: Path
) -> _State:
    """Section 3: the model from the seed (the first hidden state too), or from the checkpoint."""
    torch.manual_seed(config.seed)
    model = V2CNet(data.model_cfg).to(device)
    if data.model_cfg.normalize and ckpt is None:
        mean, std = feature_stats(store, data.train.clip_ids)
        model.feat_mean.copy_(torch.from_numpy(mean))
        model.feat_std.copy_(torch.from_numpy(std))
    opt = make_optimizer(model, config.lr)
    achoice = amp_choice(device, config.amp)
    adt = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(achoice.precision)
    scaler = torch.amp.GradScaler("cuda") if adt == torch.float16 else None
    st = _State(model, opt, scaler, adt, precision=achoice)
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        if scaler is not None and ckpt.get("scaler"):
            scaler.load_state_dict(ckpt["scaler"])
        _set_rng_state(ckpt["rng"], device)
        st.start_epoch = int(ckpt["epoch"]) + 1
        st.best_epoch, st.best_val = ckpt.get("best_epoch"), ckpt.get("best_val_loss")
        st.history = _read_metrics(run_dir / "metrics.jsonl", int(ckpt["epoch"]))
    return st


def _write_run_files(
    run_dir: Path, config: TrainConfig, data: _Data, st: _State, old_conf: dict[str, Any], resumed: bool
) -> None:
    """Section 4: vocab.json, config.json (with the recipe), holdout.json, train_clips.json, metrics.jsonl."""
    data.vocab.save(run_dir / "vocab.json")
    conf = dict(data.conf)
    if st.precision is not None:  # what ran and why (auto on another machine may pick otherwise)
        conf["precision"] = st.precision.to_json()
    conf["created"] = (old_conf.get("created") if resumed else None) or _dt.datetime.now(_dt.timezone.utc).replace(
        microsecond=0
    ).isoformat()
    _dump(run_dir / "config.json", conf)
    if data.val is not None and config.val == "holdout":
        _dump(run_dir / "holdout.json", {"clip_ids": data.val.clip_ids})
    # evaluate warns when it is asked to score clips the model trained on
    _dump(run_dir / "train_clips.json", {"clip_ids": sorted(data.train.clip_ids)})
    metrics_text = "".join(json.dumps(m, sort_keys=True) + "\n" for m in st.history)
    atomic_write_bytes(run_dir / "metrics.jsonl", metrics_text.encode())


def _checkpoint_state(st: _State, data: _Data, epoch: int, device: torch.device) -> dict[str, Any]:
    return {
        "format": CHECKPOINT_FORMAT,
        "version": 1,
        "epoch": epoch,
        "model": st.model.state_dict(),
        "optimizer": st.opt.state_dict(),
        "scaler": st.scaler.state_dict() if st.scaler is not None else {},
        "rng": _rng_state(device),
        "model_config": data.model_cfg.to_json(),
        "vocab_sha256": data.vocab.fingerprint,
        "classes": data.classes,
        "best_epoch": st.best_epoch,
        "best_val_loss": st.best_val,
        "tool_version": __version__,
    }


def _epochs(
    run_dir: Path,
    config: TrainConfig,
    data: _Data,
    st: _State,
    *,
    train_data: Batches,
    val_data: Batches | None,
    device: torch.device,
    emit: ProgressFn | None,
    epochs: reporter,
) -> None:
    """Section 5: the epochs; metrics first, then the checkpoints (a resume trims metrics to them)."""
    ckpt_dir = run_dir / "checkpoints"
    report_every = 1 if device.type == "cpu" else 20
    n_batches = math.ceil(len(data.train) / config.batch_size)
    for epoch in range(st.start_epoch, config.epochs + 1):
        t_ep = time.perf_counter()
        batches = reporter("train-epoch", emit, unit="batches")
        batches.start(n_batches)

        def on_batch(b: int, nb: int, loss: float | None, _bar=batches) -> None:
            _bar.advance(b - _bar.done, metrics={"loss": loss} if loss is not None else None)

        tr = train_epoch(
            st.model,
            st.opt,
            train_data,
            config.batch_size,
            config.seed,
            epoch,
            autocast_dtype=st.adt,
            scaler=st.scaler,
            on_batch=on_batch,
            report_every=report_every,
        )
        rec: dict[str, Any] = {
            "epoch": epoch,
            "train_loss": tr["loss"],
            "train_trans": tr["trans"],
            "train_cls": tr["cls"],
        }
        if val_data is not None:
            rec.update(validate(st.model, val_data, autocast_dtype=st.adt))
        rec["seconds"] = round(time.perf_counter() - t_ep, 3)
        improved = val_data is not None and (st.best_val is None or rec["val_loss"] < st.best_val)
        if improved:
            st.best_epoch, st.best_val = epoch, rec["val_loss"]
        rec["best_epoch"] = st.best_epoch
        st.history.append(rec)
        with open(run_dir / "metrics.jsonl", "a") as f:
            f.write(json.dumps(rec, sort_keys=True) + "\n")
        state = _checkpoint_state(st, data, epoch, device)
        ckpt_dir.mkdir(exist_ok=True)
        if improved:
            save_checkpoint(ckpt_dir / "best.pt", state)
        if epoch % config.checkpoint_every == 0:
            save_checkpoint(ckpt_dir / f"epoch-{epoch:04d}.pt", state)
        save_checkpoint(ckpt_dir / "last.pt", state)
        batches.finish()
        epochs.advance(item=f"epoch {epoch}", metrics={k: v for k, v in rec.items() if isinstance(v, (int, float))})


def _train(
    ds: Dataset, store, run_dir: Path, config: TrainConfig, resume: bool, emit: ProgressFn | None
) -> TrainResult:
    device = resolve_device(config.device)
    if config.threads:
        torch.set_num_threads(int(config.threads))
    data = _load_data(ds, store, config)
    old_conf, ckpt, done = _existing_run(run_dir, config, data, resume)
    if done is not None:
        return done
    if resume and not old_conf:
        reporter("train-baseline", emit).note(f"no run {config.run_name} yet: starting it")
    notes = [left_out_note(data.conf["clips"].get("proposed_left_out", 0)), tracks_note(tracks_left_out(ds))]
    left_out = "; ".join(n for n in notes if n)
    for n in notes:
        if n:
            reporter("train-baseline", emit).note(n)
    st = _build(store, config, data, ckpt, device, run_dir)
    if st.precision is not None and st.precision.warning:
        reporter("train-baseline", emit).note(f"warning: {st.precision.warning}")
    _write_run_files(run_dir, config, data, st, old_conf, ckpt is not None)

    t0 = time.perf_counter()
    train_clips, val_clips, vocab = data.train, data.val, data.vocab
    train_data = ClipDataset.from_clips(train_clips, store, vocab, device, config.in_memory)
    val_data = (
        ClipDataset.from_clips(val_clips, store, vocab, device, config.in_memory) if val_clips is not None else None
    )
    facts = {
        "load_seconds": time.perf_counter() - t0,
        "train_clips": len(train_clips),
        "val_clips": len(val_clips) if val_clips is not None else 0,
        "vocab": len(vocab),
        "classes": len(data.classes),
        "parameters": sum(p.numel() for p in st.model.parameters()),
    }
    recipe = data.conf["recipe"]
    differs = f" (differs: {', '.join(recipe['differs'])})" if recipe["differs"] else ""
    epochs = reporter("train-baseline", emit, unit="epochs")
    epochs.start(
        config.epochs,
        done=st.start_epoch - 1,
        message=(
            f"{data.model_cfg.name} on {device} (amp {str(st.adt).replace('torch.', '') if st.adt else 'off'}), "
            f"{facts['parameters']:,} parameters; {facts['train_clips']} train / {facts['val_clips']} val clips, "
            f"vocabulary {facts['vocab']}, {facts['classes']} classes; features {train_data.table.mode} "
            f"(loaded in {facts['load_seconds']:.1f}s); recipe {recipe['name']}{differs}\nrun: {run_dir}"
            + (f"\nprecision: {st.precision.reason}" if st.precision is not None else "")
        ),
        metrics=facts,
    )
    _epochs(
        run_dir, config, data, st, train_data=train_data, val_data=val_data, device=device, emit=emit, epochs=epochs
    )
    epochs.finish()
    return TrainResult(run_dir, config.epochs, st.best_epoch, st.best_val, st.history, note=left_out)


def load_run_model(
    run_dir: str | os.PathLike, checkpoint: str = "auto", device: str | torch.device = "cpu"
) -> tuple[V2CNet, dict[str, Any], Vocab, dict[str, Any]]:
    """``(model in eval mode, config.json, vocab, checkpoint)`` of a run.

    ``checkpoint``: ``auto`` (best.pt when there is one and it was not selected on the
    test split, else last.pt), ``best``,
    ``last``, ``epoch-N`` or a path to a ``.pt`` file.
    """
    d = Path(run_dir)
    conf, _, mc, vocab = read_run(d)
    if checkpoint == "auto":  # best.pt, unless it was selected on the test split (--val test)
        use_best = (d / "checkpoints" / "best.pt").exists() and conf["train"].get("val") != "test"
        path = d / "checkpoints" / ("best.pt" if use_best else "last.pt")
    elif checkpoint in ("best", "last"):
        path = d / "checkpoints" / f"{checkpoint}.pt"
    elif checkpoint.startswith("epoch-") and checkpoint[6:].isdigit():
        path = d / "checkpoints" / f"epoch-{int(checkpoint[6:]):04d}.pt"
    else:
        path = Path(checkpoint)
    ckpt = load_checkpoint(path, mc, vocab)
    dev = resolve_device(device) if isinstance(device, str) else device
    model = V2CNet(mc)
    model.load_state_dict(ckpt["model"])
    ckpt["path"] = str(path)
    return model.to(dev).eval(), conf, vocab, ckpt


__all__ = [
    "TrainConfig",
    "TrainResult",
    "PAPER_RECIPE",
    "recipe_of",
    "cap_words",
    "train_baseline",
    "train_epoch",
    "validate",
    "load_checkpoint",
    "save_checkpoint",
    "load_run_model",
    "read_run",
    "resolve_device",
    "autocast",
    "make_optimizer",
    "amp_dtype",
    "amp_choice",
]
