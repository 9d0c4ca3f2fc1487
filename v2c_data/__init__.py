"""v2c-data: dataset toolkit and annotation manager for video-to-command learning.

Follows V2CNet (Nguyen, Do, Reid, Caldwell, Tsagarakis, "V2CNet: A Deep Learning Framework
to Translate Videos to Commands for Robotic Manipulation", the journal paper; trained by
``train-baseline``) and its predecessor EDNet (Nguyen, Kanoulas, Muratore, Caldwell,
Tsagarakis, "Translating Videos to Commands for Robotic Manipulation with Deep Recurrent
Neural Networks", ICRA 2018; trained by ``train-baseline --no-classifier``), and their
IIT-V2C dataset. ``docs/reproduce.md`` lists the paper's recipe and every reading of it.

Every command is a function here (imported on first use, so ``import v2c_data`` stays
light): ``import_annotations``, ``export_dataset``, ``validate_dataset``, ``dataset_info``,
``segment``, ``tag_actions``, ``split_dataset``, ``write_report``, ``extract_features``,
``import_npy_features``, ``train_baseline`` (with ``TrainConfig``), ``evaluate_run``,
``predict``, ``write_card``, ``run_demo``; the annotation commands are in
``v2c_data.annotate`` and ``query`` in ``v2c_data.query``.

>>> from v2c_data import import_annotations, extract_features
>>> extract_features.__module__
'v2c_data.features.extract'
"""

__version__ = "0.1.0"

from .dataset import Dataset  # noqa: E402
from .features.store import open_features  # noqa: E402
from .errors import (  # noqa: E402
    AnnotationError,
    ConfigError,
    DatasetError,
    FeatureError,
    SchemaError,
    V2CError,
    VideoError,
)

#: the command functions, by the module that defines them (loaded on first access)
_COMMANDS = {
    "import_annotations": "annotations.importer",
    "export_dataset": "annotations.export",
    "validate_dataset": "annotations.validate",
    "dataset_info": "info",
    "segment": "video.segment",
    "tag_actions": "actions.tag",
    "split_dataset": "split",
    "write_report": "report",
    "extract_features": "features.extract",
    "import_npy_features": "features.import_npy",
    "resolve_feature_set": "features.store",
    "list_feature_sets": "features.store",
    "train_baseline": "model.train",
    "TrainConfig": "model.train",
    "evaluate_run": "model.evaluate",
    "predict": "model.predict",
    "write_card": "card",
    "run_demo": "synthetic.demo",
}

__all__ = [
    "Dataset",
    "open_features",
    "V2CError",
    "AnnotationError",
    "DatasetError",
    "SchemaError",
    "VideoError",
    "FeatureError",
    "ConfigError",
    "__version__",
    *_COMMANDS,
]


def __getattr__(name: str) -> object:
    """``from v2c_data import extract_features``: a command function, imported when first asked for."""
    if name in _COMMANDS:
        import importlib

        value = getattr(importlib.import_module(f".{_COMMANDS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'v2c_data' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_COMMANDS))
