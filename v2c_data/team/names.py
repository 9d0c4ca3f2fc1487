"""User names: what a name may hold, and the key two names collide on.

A name is shown on every page and written to the audit log as the actor, so it is one
line of printable text: no control or format characters (no bidi overrides that make
``evil`` read as ``live``), no line breaks, no leading or trailing space, at most 64
characters. Anything else, markup included, is allowed and is always shown as text.
Names are unique case- and width-insensitively (``Alice`` and ``ａｌｉｃｅ`` are one user).

>>> check_username("  Ana María ")
'Ana María'
>>> name_key("ANA") == name_key("ana")
True
>>> check_username("bob\\u202e")
Traceback (most recent call last):
...
v2c_data.team.errors.TeamError: user name 'bob\\u202e' contains a control or format character (U+202E at position 4)
"""

from __future__ import annotations

import unicodedata

from .errors import TeamError

MAX_NAME = 64


def check_username(name: object) -> str:
    """``name`` normalised (NFC, outer spaces dropped), or :class:`TeamError` saying what is wrong."""
    if not isinstance(name, str):
        raise TeamError(f"user name must be text, not {type(name).__name__}")
    for i, ch in enumerate(name):
        cat = unicodedata.category(ch)
        if cat[0] == "C" or cat in ("Zl", "Zp") or (cat == "Zs" and ch != " "):
            raise TeamError(
                f"user name {name!r} contains a control or format character (U+{ord(ch):04X} at position {i + 1})"
            )
    out = unicodedata.normalize("NFC", name).strip()
    if not out:
        raise TeamError("user name is empty")
    if len(out) > MAX_NAME:
        raise TeamError(f"user name is {len(out)} characters long (at most {MAX_NAME})")
    return out


def name_key(name: str) -> str:
    """The form two names are compared in (NFKC, case-folded): one user per key."""
    return unicodedata.normalize("NFKC", name).casefold()


__all__ = ["check_username", "name_key", "MAX_NAME"]
