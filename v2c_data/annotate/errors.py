"""Errors of the annotation API: refused edits and stale writes."""

from __future__ import annotations

from ..errors import StaleEditError, V2CError

__all__ = ["EditRefused", "StaleEditError"]


class EditRefused(V2CError):
    """An edit that would break the dataset's rules (bad frames, unknown clip, hostile text…).

    Nothing was changed. ``clip_id`` names the clip when there is one. A server answers 422.
    """

    http_status = 422

    def __init__(self, message: str, clip_id: str | None = None):
        self.clip_id = clip_id
        super().__init__(message)
