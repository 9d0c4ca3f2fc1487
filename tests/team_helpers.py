"""Shared pieces of the team-server tests: users, a real uvicorn server in a thread, logins.

The tests hash passwords with the test-only weak Argon2 parameters
(``V2C_TEAM_TEST_WEAK_HASH=1``, set by :func:`weak_hashing`); the timing test switches
back to the real defaults.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import httpx

from v2c_data.team.passwords import TEST_ENV

PASSWORD = "correct horse 1"


def weak_hashing() -> None:
    """Switch this process (and subprocesses started after) to the test-only fast hashing."""
    os.environ[TEST_ENV] = "1"


@dataclass
class TeamServer:
    """A team server running in a thread of this process (real uvicorn, real sockets)."""

    server: object
    thread: threading.Thread
    base: str
    svc: object

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(15)
        self.svc.close()


def start_team(
    ds: Path, *, idle: float = 600.0, public: set[str] = frozenset(), forwarded: str | None = None
) -> TeamServer:
    """``build_app`` over ``ds`` on uvicorn, on a free loopback port (also answering to ``public`` hosts;
    trusting X-Forwarded-* from the ``forwarded`` proxies only, as ``serve --forwarded-allow-ips``)."""
    import uvicorn

    from v2c_data.review.security import allowed_hosts
    from v2c_data.review.server import bind
    from v2c_data.team.db import TeamDB
    from v2c_data.team.server import build_app
    from v2c_data.team.service import TeamService

    svc = TeamService(ds, TeamDB(ds), default_queue="all")
    sock = bind("127.0.0.1", 0)
    port = sock.getsockname()[1]
    app = build_app(svc, hosts=allowed_hosts("127.0.0.1", port) | set(public), idle=idle)
    server = uvicorn.Server(
        uvicorn.Config(
            app,
            lifespan="on",  # as serve runs it: the service starts (and warms up) before the first request
            log_level="warning",
            access_log=False,
            proxy_headers=bool(forwarded),
            forwarded_allow_ips=forwarded or "",
            timeout_graceful_shutdown=1,
        )
    )
    t = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True, name="team-server")
    t.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not t.is_alive():
            raise AssertionError("team server did not start")
        time.sleep(0.02)
    return TeamServer(server, t, f"http://127.0.0.1:{port}", svc)


def client(base: str, **kw) -> httpx.Client:
    """An HTTP client that sends this server's Origin (as a browser does on writes)."""
    return httpx.Client(base_url=base, headers={"origin": base}, timeout=30, **kw)


def login(base: str, name: str, password: str = PASSWORD, **kw) -> tuple[httpx.Client, dict]:
    """A client logged in as ``name`` and its ``/api/session`` (CSRF token included)."""
    c = client(base, **kw)
    r = c.post("/login", data={"username": name, "password": password})
    assert r.status_code == 303, (r.status_code, r.text)
    s = c.get("/api/session")
    assert s.status_code == 200, s.text
    return c, s.json()


def post(c: httpx.Client, sess: dict, path: str, body: dict) -> httpx.Response:
    """A JSON write with the session's CSRF token."""
    return c.post(path, json=body, headers={"x-csrf-token": sess["csrf"]})
