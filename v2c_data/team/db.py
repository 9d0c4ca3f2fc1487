"""The team database: users, sessions, failed logins and assignments in ``DS/team.sqlite``.

A real database (stdlib :mod:`sqlite3`, write-ahead log), not a JSON file: a login, a
session lookup and a user change are each one short transaction, safe from many server
threads and from a ``v2c-data users`` command run while the server is up. Every call opens
its own connection (they are cheap; sqlite3 connections are not shared across threads).
The schema's version is ``PRAGMA user_version``; a newer file than this code is refused.

>>> import tempfile
>>> db = TeamDB(tempfile.mkdtemp())
>>> with db.read() as c:
...     c.execute("PRAGMA journal_mode").fetchone()[0]
'wal'
"""

from __future__ import annotations

import os
import secrets
import sqlite3
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import TeamError

DB_FILE = "team.sqlite"
SCHEMA_VERSION = 2  # 2: tracks (videos given to several annotators, assign --overlap)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS users (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL,
  name_key TEXT NOT NULL UNIQUE,
  role TEXT NOT NULL CHECK (role IN ('annotator', 'reviewer', 'admin')),
  password_hash TEXT NOT NULL,
  created_at REAL NOT NULL,
  password_changed_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS sessions (
  id_hash TEXT PRIMARY KEY,
  user_id INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
  csrf TEXT NOT NULL,
  created_at REAL NOT NULL,
  last_seen REAL NOT NULL,
  address TEXT
);
CREATE INDEX IF NOT EXISTS sessions_user ON sessions(user_id);
CREATE TABLE IF NOT EXISTS login_failures (
  kind TEXT NOT NULL CHECK (kind IN ('user', 'address')),
  key TEXT NOT NULL,
  at REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS login_failures_key ON login_failures(kind, key, at);
CREATE TABLE IF NOT EXISTS assignments (
  kind TEXT NOT NULL CHECK (kind IN ('clip', 'video')),
  target TEXT NOT NULL,
  user_id INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
  assigned_at REAL NOT NULL,
  assigned_by TEXT NOT NULL,
  PRIMARY KEY (kind, target)
);
CREATE INDEX IF NOT EXISTS assignments_user ON assignments(user_id);
CREATE TABLE IF NOT EXISTS tracks (
  video_id TEXT NOT NULL,
  user_id INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
  assigned_at REAL NOT NULL,
  assigned_by TEXT NOT NULL,
  submitted_at REAL,
  PRIMARY KEY (video_id, user_id)
);
CREATE INDEX IF NOT EXISTS tracks_user ON tracks(user_id);
"""


class TeamDB:
    """``DS/team.sqlite``, created on first use (the dataset directory must exist)."""

    def __init__(self, dataset_root: str | os.PathLike):
        root = Path(dataset_root)
        if not root.is_dir():
            raise TeamError(f"{root}: no such dataset directory")
        self.path = root / DB_FILE
        self._ready = False
        self._local = threading.local()

    def _connect(self) -> sqlite3.Connection:
        c = sqlite3.connect(self.path, timeout=10, isolation_level=None)
        c.row_factory = sqlite3.Row
        c.execute("PRAGMA foreign_keys = ON")
        c.execute("PRAGMA busy_timeout = 10000")
        if not self._ready:
            self._init(c)
        return c

    def _init(self, c: sqlite3.Connection) -> None:
        version = c.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:
            c.close()
            raise TeamError(
                f"{self.path}: team database schema {version} is newer than this tool's "
                f"({SCHEMA_VERSION}); upgrade v2c-data"
            )
        c.execute("PRAGMA journal_mode = WAL")
        c.execute("PRAGMA synchronous = FULL")  # an acknowledged user change survives a power cut
        if version < SCHEMA_VERSION:
            c.executescript(f"BEGIN IMMEDIATE; {_SCHEMA} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;")
        self._ready = True

    @contextmanager
    def read(self) -> Iterator[sqlite3.Connection]:
        """A connection for reads (each statement sees a consistent snapshot: autocommit, no
        transaction left open). One per thread, kept: a server checks a request's session and
        assignment with several reads, and opening a connection for each cost more than the read."""
        c = getattr(self._local, "conn", None)
        if c is None:
            c = self._local.conn = self._connect()
        yield c

    @contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (``BEGIN IMMEDIATE``): committed on success, rolled back on error."""
        c = self._connect()
        try:
            c.execute("BEGIN IMMEDIATE")
            try:
                yield c
            except BaseException:
                c.execute("ROLLBACK")
                raise
            c.execute("COMMIT")
        finally:
            c.close()

    def secret(self) -> bytes:
        """The key that signs session cookies (made once, kept in the database)."""
        with self.write() as c:
            row = c.execute("SELECT value FROM meta WHERE key = 'cookie_secret'").fetchone()
            if row is None:
                value = secrets.token_hex(32)
                c.execute("INSERT INTO meta (key, value) VALUES ('cookie_secret', ?)", (value,))
                return bytes.fromhex(value)
            return bytes.fromhex(row[0])

    def exists(self) -> bool:
        """Whether the dataset has a team database yet."""
        return self.path.exists()


__all__ = ["TeamDB", "DB_FILE", "SCHEMA_VERSION"]
