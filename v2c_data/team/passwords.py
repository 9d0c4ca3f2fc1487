"""Password hashing with Argon2id (argon2-cffi), and the password rules.

The default parameters are argon2-cffi's (RFC 9106's low-memory profile: 3 passes over
64 MiB, 4 lanes), about 50-100 ms a hash here. Hashes carry their own parameters, so a
stored hash is verified with the parameters it was made with and re-hashed with the
current ones at the next login when they differ.

Tests would spend minutes hashing at those settings; the environment variable
``V2C_TEAM_TEST_WEAK_HASH=1`` (a test-only setting, named to say so; the server prints a
warning when it is set) switches to one pass over 1 MiB. Nothing else weakens them.

>>> h = hasher()
>>> digest = h.hash("correct horse battery")
>>> verify(h, digest, "correct horse battery"), verify(h, digest, "wrong")
(True, False)
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ..extras import require
from .errors import TeamError

if TYPE_CHECKING:  # argon2-cffi is the team extra: imported when a password is hashed, so
    from argon2 import PasswordHasher  # reading team.sqlite (info, validate, users list) needs only sqlite3

TEST_ENV = "V2C_TEAM_TEST_WEAK_HASH"
MIN_PASSWORD, MAX_PASSWORD = 8, 1024


def weak_for_tests() -> bool:
    """Whether the test-only fast hashing is switched on (``$V2C_TEAM_TEST_WEAK_HASH=1``)."""
    return os.environ.get(TEST_ENV) == "1"


def hasher() -> PasswordHasher:
    """The Argon2id hasher: argon2-cffi's defaults, or the test-only fast parameters."""
    argon2 = require("argon2", "team")
    if weak_for_tests():
        return argon2.PasswordHasher(time_cost=1, memory_cost=1024, parallelism=1)
    return argon2.PasswordHasher()


def verify(h: PasswordHasher, digest: str, password: str) -> bool:
    """True when ``password`` matches ``digest``; False for a wrong password or a damaged hash."""
    exceptions = require("argon2.exceptions", "team")
    try:
        return h.verify(digest, password)
    except (exceptions.VerificationError, exceptions.InvalidHashError):
        return False


def check_password(password: object) -> str:
    """``password`` when it is acceptable (8 to 1024 characters), else :class:`TeamError`."""
    if not isinstance(password, str):
        raise TeamError("password must be text")
    if len(password) < MIN_PASSWORD:
        raise TeamError(f"password is too short ({len(password)} characters; at least {MIN_PASSWORD})")
    if len(password) > MAX_PASSWORD:
        raise TeamError(f"password is too long (at most {MAX_PASSWORD} characters)")
    return password


__all__ = ["hasher", "verify", "check_password", "weak_for_tests", "TEST_ENV"]
