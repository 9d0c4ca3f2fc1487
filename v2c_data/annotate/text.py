"""Checks for free text that goes into the log (reasons, comments, actors, commands)."""

from __future__ import annotations

import unicodedata

from .errors import EditRefused

MAX_REASON = 2000
MAX_COMMAND = 500


def checked_text(
    value: str, what: str, *, max_len: int = MAX_REASON, clip_id: str | None = None, allow_empty: bool = False
) -> str:
    """``value`` stripped, or :class:`EditRefused` for control characters, newlines, huge text.

    >>> checked_text("  boundary late ", "reason")
    'boundary late'
    >>> checked_text("a\\nb", "reason")
    Traceback (most recent call last):
    ...
    v2c_data.annotate.errors.EditRefused: reason contains a control character (U+000A at position 2); use one line of plain text
    """
    if not isinstance(value, str):
        raise EditRefused(f"{what} must be text, not {type(value).__name__}", clip_id)
    if len(value) > max_len:
        raise EditRefused(f"{what} is {len(value)} characters long (at most {max_len})", clip_id)
    for i, ch in enumerate(value):
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Zl", "Zp"):
            raise EditRefused(
                f"{what} contains a control character (U+{ord(ch):04X} at position {i + 1}); "
                "use one line of plain text",
                clip_id,
            )
    value = value.strip()
    if not value and not allow_empty:
        raise EditRefused(f"{what} is empty", clip_id)
    return value
