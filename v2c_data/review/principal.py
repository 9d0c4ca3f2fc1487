"""Who a request of the web app acts for: the :class:`Principal` authentication returns.

The app's front door (:mod:`.app`) authenticates a request, then runs its handler inside
:func:`acting` with the principal it found; the service's writes record
``principal.actor`` as the audit log's actor (``ReviewService.actor``), and the team's
service reads the logged-in session from it. Outside of a request (the CLI, a notebook)
there is none and the service's own actor applies.

>>> p = Principal("rita")
>>> with acting(p):
...     current_principal().actor
'rita'
>>> current_principal() is None
True
"""

from __future__ import annotations

import contextvars
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator


@dataclass(frozen=True)
class Principal:
    """The authenticated party: ``actor`` for the log; ``session`` for a team login (else None)."""

    actor: str
    session: Any = None


_CURRENT: contextvars.ContextVar[Principal | None] = contextvars.ContextVar("v2c_principal", default=None)


@contextmanager
def acting(principal: Principal) -> Iterator[Principal]:
    """Run what happens inside (in this context, and threads started from it with its
    context, as Starlette's thread pool does) for ``principal``."""
    token = _CURRENT.set(principal)
    try:
        yield principal
    finally:
        _CURRENT.reset(token)


def current_principal() -> Principal | None:
    """The principal of the request being served, or None outside of one."""
    return _CURRENT.get()


__all__ = ["Principal", "acting", "current_principal"]
