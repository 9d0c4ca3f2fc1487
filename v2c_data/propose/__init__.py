"""Proposals from a trained run: clip boundaries and commands for what is not annotated yet.

:func:`propose` (``v2c-data propose``) fills the gaps of videos with clips in review status
``proposed``; :func:`disagreement` compares the run with the clips that exist. Modules:
``frames.py`` (whole-video features every K frames), ``boundaries.py`` (change points and a
learnt boundary model, segment precision / recall / F1), ``run.py`` (the command),
``disagree.py`` (the ``disagreement`` queue), ``runs.py`` (which folder a run means).
"""

from __future__ import annotations

from typing import Any

from .boundaries import METHODS, segment_scores

__all__ = ["propose", "ProposeResult", "METHODS", "segment_scores"]


def __getattr__(name: str) -> Any:
    # the command (and the model code, torch, under it) loads when asked for: the review
    # server imports this package's light parts, and its restart should not wait for torch
    if name in ("propose", "ProposeResult"):
        from . import run

        return getattr(run, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
