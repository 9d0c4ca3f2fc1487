"""The dataset's users: add, list, remove, change role, reset password, authenticate.

Passwords are stored only as Argon2id hashes (:mod:`.passwords`). Removing a user, or
resetting their password, ends their sessions at once; a role change applies to their
next request (the server reads the role on every request).

>>> import tempfile
>>> from .db import TeamDB
>>> db = TeamDB(tempfile.mkdtemp())
>>> add_user(db, "ana", "annotator", "pa55word!").role
'annotator'
>>> authenticate(db, "ANA", "pa55word!").name, authenticate(db, "ana", "nope"), authenticate(db, "zoe", "x")
('ana', None, None)
>>> [u.name for u in list_users(db)]
['ana']
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

from .db import TeamDB
from .errors import TeamError
from .names import check_username, name_key
from .passwords import check_password, hasher, verify, weak_for_tests
from .roles import check_role


@dataclass(frozen=True)
class User:
    """One account (never its password hash)."""

    id: int
    name: str
    role: str
    created_at: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _user(row: Any) -> User:
    return User(int(row["id"]), row["name"], row["role"], float(row["created_at"]))


def add_user(db: TeamDB, name: str, role: str, password: str) -> User:
    """Create a user; :class:`TeamError` when the name (case-insensitively) is taken or invalid."""
    name, role, password = check_username(name), check_role(role), check_password(password)
    digest = hasher().hash(password)
    now = time.time()
    with db.write() as c:
        if c.execute("SELECT 1 FROM users WHERE name_key = ?", (name_key(name),)).fetchone():
            raise TeamError(f"user {name!r} already exists")
        cur = c.execute(
            "INSERT INTO users (name, name_key, role, password_hash, created_at, password_changed_at) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (name, name_key(name), role, digest, now, now),
        )
        return User(int(cur.lastrowid), name, role, now)


def get_user(db: TeamDB, name: str) -> User:
    """The user called ``name`` (case-insensitively); :class:`TeamError` when there is none."""
    with db.read() as c:
        row = c.execute("SELECT * FROM users WHERE name_key = ?", (name_key(check_username(name)),)).fetchone()
    if row is None:
        raise TeamError(f"no user {name!r}")
    return _user(row)


def list_users(db: TeamDB) -> list[User]:
    """Every user, by name."""
    with db.read() as c:
        return [_user(r) for r in c.execute("SELECT * FROM users ORDER BY name_key")]


def remove_user(db: TeamDB, name: str) -> User:
    """Delete a user, their sessions and their assignments (the audit log keeps their name)."""
    u = get_user(db, name)
    with db.write() as c:
        c.execute("DELETE FROM users WHERE id = ?", (u.id,))
    return u


def set_role(db: TeamDB, name: str, role: str) -> User:
    """Change a user's role (effective on their next request)."""
    u, role = get_user(db, name), check_role(role)
    with db.write() as c:
        c.execute("UPDATE users SET role = ? WHERE id = ?", (role, u.id))
    return User(u.id, u.name, role, u.created_at)


def reset_password(db: TeamDB, name: str, password: str) -> User:
    """Set a new password and end every session of the user."""
    u, password = get_user(db, name), check_password(password)
    digest = hasher().hash(password)
    with db.write() as c:
        c.execute(
            "UPDATE users SET password_hash = ?, password_changed_at = ? WHERE id = ?", (digest, time.time(), u.id)
        )
        c.execute("DELETE FROM sessions WHERE user_id = ?", (u.id,))
    return u


@lru_cache(maxsize=2)
def _dummy_hash(weak: bool) -> str:
    return hasher().hash("not a password: equalises the time of an unknown name")


def authenticate(db: TeamDB, name: str, password: str) -> User | None:
    """The user when ``name`` and ``password`` match, else None.

    An unknown (or invalid) name costs one hash verification like a wrong password, so the
    answer's time does not tell whether the name exists.
    """
    h = hasher()
    password = password if isinstance(password, str) else ""
    try:
        key = name_key(check_username(name))
    except TeamError:
        key = None
    with db.read() as c:
        row = c.execute("SELECT * FROM users WHERE name_key = ?", (key,)).fetchone() if key else None
    if row is None:
        verify(h, _dummy_hash(weak_for_tests()), password)
        return None
    if not verify(h, row["password_hash"], password):
        return None
    if h.check_needs_rehash(row["password_hash"]):  # made with other parameters: bring it up to date
        with db.write() as c:
            c.execute("UPDATE users SET password_hash = ? WHERE id = ?", (h.hash(password), row["id"]))
    return _user(row)


__all__ = ["User", "add_user", "get_user", "list_users", "remove_user", "set_role", "reset_password", "authenticate"]
