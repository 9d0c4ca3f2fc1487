"""Login sessions: kept in the team database, named by a signed cookie, ended by idle time.

The cookie holds a random session id and its HMAC (keyed by the database's secret), so a
forged or altered cookie is refused before the database is asked. The database stores only
a hash of the id: a copy of ``team.sqlite`` does not let anyone take over a session. Each
session carries its own CSRF token (sent back by the page in ``X-CSRF-Token`` on every
write). A session ends at logout, after ``idle`` seconds without a request, after
``max_age`` seconds in any case, and when its user is removed or their password reset.

>>> import tempfile
>>> from .db import TeamDB
>>> from .users import add_user
>>> db = TeamDB(tempfile.mkdtemp())
>>> u = add_user(db, "rev", "reviewer", "pa55word!")
>>> store = SessionStore(db, idle=60)
>>> cookie, s = store.create(u, address="10.0.0.7")
>>> store.lookup(cookie).user.name, store.lookup(cookie + "x")
('rev', None)
>>> store.end(cookie); store.lookup(cookie) is None
True
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from dataclasses import dataclass

from .db import TeamDB
from .users import User

DEFAULT_IDLE = 30 * 60  # seconds without a request before a session ends
DEFAULT_MAX_AGE = 12 * 60 * 60  # a working day: log in again after that
TOUCH_EVERY = 15.0  # seconds: last_seen is written at most this often per session


@dataclass(frozen=True)
class Session:
    """A live session: who, and the CSRF token the page must echo on writes."""

    id_hash: str
    user: User
    csrf: str
    created_at: float


def _id_hash(sid: str) -> str:
    return hashlib.sha256(sid.encode()).hexdigest()


class SessionStore:
    """Create, find and end sessions in ``db`` (``idle`` and ``max_age`` in seconds)."""

    def __init__(self, db: TeamDB, *, idle: float = DEFAULT_IDLE, max_age: float = DEFAULT_MAX_AGE):
        self.db = db
        self.idle = float(idle)
        self.max_age = float(max_age)
        self._key = db.secret()

    def _sign(self, sid: str) -> str:
        return hmac.new(self._key, sid.encode(), hashlib.sha256).hexdigest()

    def _unsign(self, cookie: str | None) -> str | None:
        if not cookie or cookie.count(".") != 1:
            return None
        sid, sig = cookie.split(".")
        return sid if sid and hmac.compare_digest(sig.encode(), self._sign(sid).encode()) else None

    def create(self, user: User, *, address: str | None = None) -> tuple[str, Session]:
        """A new session for ``user``: the cookie value to set, and the session."""
        sid, csrf, now = secrets.token_urlsafe(32), secrets.token_urlsafe(32), time.time()
        with self.db.write() as c:
            c.execute(
                "DELETE FROM sessions WHERE last_seen < ? OR created_at < ?", (now - self.idle, now - self.max_age)
            )  # expired ones go as new ones come
            c.execute(
                "INSERT INTO sessions (id_hash, user_id, csrf, created_at, last_seen, address) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (_id_hash(sid), user.id, csrf, now, now, address),
            )
        return f"{sid}.{self._sign(sid)}", Session(_id_hash(sid), user, csrf, now)

    def lookup(self, cookie: str | None, *, touch: bool = True) -> Session | None:
        """The live session a cookie names (its idle clock restarted unless ``touch`` is False), or None."""
        found, write = self._read(cookie, touch)
        if write == "end":
            with self.db.write() as c:
                c.execute("DELETE FROM sessions WHERE id_hash = ?", (found.id_hash,))
            return None
        if write == "touch":
            with self.db.write() as c:
                c.execute("UPDATE sessions SET last_seen = ? WHERE id_hash = ?", (time.time(), found.id_hash))
        return found

    def peek(self, cookie: str | None) -> tuple[Session | None, bool]:
        """The session a cookie names, read without writing: ``(session or None, write)``, where
        ``write`` says :meth:`lookup` must run instead (the session is to be touched, or it
        expired and is to be deleted). One indexed read of the database (WAL: it never waits
        for a writer): a server answers most requests with it on its event loop, without
        handing each to a worker thread first."""
        found, write = self._read(cookie, True)
        return (found if write is None else None), write is not None

    def _read(self, cookie: str | None, touch: bool) -> tuple[Session | None, str | None]:
        """The session a cookie names and the write its lookup owes: None, "touch" or "end"."""
        sid = self._unsign(cookie)
        if sid is None:
            return None, None
        h, now = _id_hash(sid), time.time()
        with self.db.read() as c:
            row = c.execute(
                "SELECT s.csrf, s.created_at, s.last_seen, u.id, u.name, u.role, u.created_at AS uc "
                "FROM sessions s JOIN users u ON u.id = s.user_id WHERE s.id_hash = ?",
                (h,),
            ).fetchone()
        if row is None:
            return None, None
        user = User(int(row["id"]), row["name"], row["role"], float(row["uc"]))
        session = Session(h, user, row["csrf"], float(row["created_at"]))
        if row["last_seen"] < now - self.idle or row["created_at"] < now - self.max_age:
            return session, "end"
        if touch and now - row["last_seen"] > min(TOUCH_EVERY, self.idle / 4):
            return session, "touch"
        return session, None

    def end(self, cookie: str | None) -> None:
        """Log out: the session a cookie names is deleted (nothing happens for an unknown one)."""
        sid = self._unsign(cookie)
        if sid is not None:
            with self.db.write() as c:
                c.execute("DELETE FROM sessions WHERE id_hash = ?", (_id_hash(sid),))


def csrf_ok(session: Session, token: str | None) -> bool:
    """Whether ``token`` is the session's CSRF token (constant-time comparison)."""
    return bool(token) and hmac.compare_digest(token.encode(), session.csrf.encode())


__all__ = ["Session", "SessionStore", "csrf_ok", "DEFAULT_IDLE", "DEFAULT_MAX_AGE"]
