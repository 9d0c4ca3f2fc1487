"""Failed logins, counted per typed user name and per client address, in the team database.

After ``per_user`` failures for one name (or ``per_address`` from one address) within
``window`` seconds, further attempts are refused without checking the password until the
oldest failure leaves the window. Names are counted as typed (normalised), whether or not
such a user exists, so the refusal says nothing about which names are real.

>>> import tempfile
>>> from .db import TeamDB
>>> t = LoginThrottle(TeamDB(tempfile.mkdtemp()), per_user=2, per_address=10, window=60)
>>> t.failed("ana", "10.0.0.7"); t.wait("ana", "10.0.0.7")
0.0
>>> t.failed("ana", "10.0.0.7"); t.wait("ANA", "10.0.0.9") > 0, t.wait("bob", "10.0.0.7")
(True, 0.0)
"""

from __future__ import annotations

import time

from .db import TeamDB
from .names import name_key

PER_USER, PER_ADDRESS, WINDOW = 5, 20, 15 * 60


def _key(name: object) -> str:
    return name_key(name)[:200] if isinstance(name, str) else ""


class LoginThrottle:
    """Counts failed logins and says how long a name or an address must wait."""

    def __init__(self, db: TeamDB, *, per_user: int = PER_USER, per_address: int = PER_ADDRESS, window: float = WINDOW):
        self.db, self.per_user, self.per_address, self.window = db, int(per_user), int(per_address), float(window)

    def wait(self, name: object, address: str | None) -> float:
        """Seconds until a login for ``name`` from ``address`` is tried again; 0 when it may be now."""
        now = time.time()
        out = 0.0
        with self.db.read() as c:
            for kind, key, limit in (("user", _key(name), self.per_user), ("address", address or "", self.per_address)):
                times = [
                    r[0]
                    for r in c.execute(
                        "SELECT at FROM login_failures WHERE kind = ? AND key = ? AND at > ? ORDER BY at DESC LIMIT ?",
                        (kind, key, now - self.window, limit),
                    )
                ]
                if len(times) >= limit:
                    out = max(out, times[-1] + self.window - now)
        return round(max(out, 0.0), 1)

    def failed(self, name: object, address: str | None) -> None:
        """Record one failed login (and forget failures older than the window)."""
        now = time.time()
        with self.db.write() as c:
            c.execute("DELETE FROM login_failures WHERE at < ?", (now - self.window,))
            c.executemany(
                "INSERT INTO login_failures (kind, key, at) VALUES (?, ?, ?)",
                [("user", _key(name), now), ("address", address or "", now)],
            )

    def succeeded(self, name: object) -> None:
        """A good login clears the failures counted against that name (not those of the address)."""
        with self.db.write() as c:
            c.execute("DELETE FROM login_failures WHERE kind = 'user' AND key = ?", (_key(name),))


__all__ = ["LoginThrottle", "PER_USER", "PER_ADDRESS", "WINDOW"]
