"""Which run folder a run's name means, for the proposal commands (light: no model code, so
the review server's worklists can name a run's comparison without importing torch)."""

from __future__ import annotations

import os
from pathlib import Path

from ..dataset import Dataset
from ..errors import ConfigError


def run_dir_for(ds: Dataset, run: str | os.PathLike) -> Path:
    """``DS/runs/<run>`` (or a run folder given as a path); it must belong to ``ds``."""
    d = ds.run_dir(run)
    if d.resolve().parent.parent != ds.root.resolve():
        raise ConfigError(f"run {d} belongs to another dataset ({d.resolve().parent.parent}); train one on {ds.root}")
    return d


__all__ = ["run_dir_for"]
