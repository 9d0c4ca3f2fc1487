"""Proposals from a trained run: clip boundaries and commands for what is not annotated yet.

:func:`propose` (``v2c-data propose``) fills the gaps of videos with clips in review status
``proposed``; :func:`disagreement` compares the run with the clips that exist. Modules:
``frames.py`` (whole-video features every K frames), ``boundaries.py`` (change points and a
learnt boundary model, segment precision / recall / F1), ``run.py`` (the command),
``disagree.py`` (the ``disagreement`` queue).
"""

from __future__ import annotations

from .boundaries import METHODS, segment_scores
from .run import ProposeResult, propose

__all__ = ["propose", "ProposeResult", "METHODS", "segment_scores"]
