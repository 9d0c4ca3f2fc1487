"""V2CNet / EDNet: model, vocabulary, training, evaluation, prediction.

>>> from v2c_data.model import TrainConfig, train_baseline, evaluate_run, predict
>>> TrainConfig("resnet50").epochs
300

Submodules: :mod:`.v2cnet` (the model), :mod:`.vocab`, :mod:`.data` (clips, features,
batches), :mod:`.train`, :mod:`.evaluate` (coco-caption metrics, action success),
:mod:`.predict`, :mod:`.reference` (the slow public-style reference for the benchmark).
Names are imported on first use, so ``import v2c_data.model.vocab`` does not load torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ModelConfig": "v2cnet",
    "V2CNet": "v2cnet",
    "v2c_loss": "v2cnet",
    "Vocab": "vocab",
    "TrainConfig": "train",
    "TrainResult": "train",
    "train_baseline": "train",
    "load_run_model": "train",
    "load_checkpoint": "train",
    "evaluate_run": "evaluate",
    "caption_scores": "evaluate",
    "EvalResult": "evaluate",
    "predict": "predict",
    "Prediction": "predict",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
