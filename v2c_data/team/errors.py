"""The team server's errors, in library terms (the CLI prints them; the server answers with a status)."""

from __future__ import annotations

from ..errors import V2CError


class TeamError(V2CError):
    """A user, session or assignment request that cannot be honoured (bad name, unknown user ...)."""


class AccessDenied(TeamError):
    """The logged-in user's role (or assignment) does not allow the action; the server answers 403."""

    http_status = 403


__all__ = ["TeamError", "AccessDenied"]
