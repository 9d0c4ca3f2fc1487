"""Who makes a change: ``actor`` argument, else ``$V2C_ACTOR``, else the login name."""

from __future__ import annotations

from ..journal.log import default_actor
from .text import checked_text


def resolve_actor(actor: str | None = None) -> str:
    """The actor recorded in the log, checked as one line of plain text.

    >>> resolve_actor("alice")
    'alice'
    """
    return checked_text(default_actor(actor), "actor", max_len=200)
