"""Run the team server: the one web app (:mod:`v2c_data.review.app`) with logins (:mod:`.auth`), on uvicorn.

Unlike the one-person ``review`` server it may listen beyond loopback. TLS either comes
from uvicorn itself (``tls_cert`` / ``tls_key``: PEM files) or from a reverse proxy in
front (nginx, Caddy) that sets ``X-Forwarded-Proto`` / ``X-Forwarded-For``; uvicorn
trusts those headers only from the proxies named in ``forwarded_allow_ips`` (default: none,
so no local client can pose as another address to the login throttle). The names the page is reached by behind a proxy are given as
``public_urls`` (the Host check needs them).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from typing import Any, Callable
from urllib.parse import urlsplit

from ..errors import ConfigError
from ..review.app import create_app
from ..review.server import ListenAddress, bind, listen_address, run_server
from .auth import COOKIE, SessionAuth
from .passwords import TEST_ENV, weak_for_tests
from .service import TeamService
from .sessions import DEFAULT_IDLE, SessionStore
from .throttle import LoginThrottle
from .users import list_users


@dataclass
class ServeOptions:
    """How the team server listens (see the module docs); ``idle`` in seconds."""

    host: str = "127.0.0.1"
    port: int = 0
    public_urls: list[str] = field(default_factory=list)
    tls_cert: str | None = None
    tls_key: str | None = None
    idle: float = DEFAULT_IDLE
    forwarded_allow_ips: str | None = None  # proxies whose X-Forwarded-* headers count; None: no one's


def public_hosts(urls: list[str]) -> set[str]:
    """Host header values of the ``public_urls`` (``https://team.example.org`` -> ``team.example.org``).

    >>> sorted(public_hosts(["https://team.example.org", "http://10.0.0.5:8080/"]))
    ['10.0.0.5:8080', 'team.example.org']
    """
    out = set()
    for u in urls:
        p = urlsplit(u)
        if p.scheme not in ("http", "https") or not p.netloc:
            raise ConfigError(f"public URL {u!r}: give it as https://NAME[:PORT]")
        out.add(p.netloc.lower())
    return out


def _checked(opts: ServeOptions) -> ListenAddress:
    """The address to listen on (every spelling of a wildcard is one: ``::0``, ``0``, ``0x0``,
    ``[::]`` …, allowed only with the public URLs the page is reached by); TLS files checked."""
    where = listen_address(opts.host, allow_wildcard=True)
    if where.wildcard and not opts.public_urls:
        raise ConfigError(
            f"host {opts.host!r} is a wildcard address (every interface): give the public URL(s) the "
            "page is reached by (--public-url; the Host check needs the names), or listen on one "
            "address (127.0.0.1, or this machine's LAN address)"
        )
    if (
        not opts.tls_cert
        and not opts.forwarded_allow_ips
        and any(urlsplit(u).scheme == "https" for u in opts.public_urls)
    ):
        # behind a TLS proxy the page's https Origin must meet the scheme the proxy forwards
        raise ConfigError(
            "an https public URL without --tls-cert means a proxy terminates TLS: name it with "
            "--forwarded-allow-ips (e.g. 127.0.0.1 for a proxy on this machine) so its "
            "X-Forwarded-Proto/-For are trusted, and only its"
        )
    if bool(opts.tls_cert) != bool(opts.tls_key):
        raise ConfigError("TLS needs both a certificate and its key (PEM files)")
    for p in (opts.tls_cert, opts.tls_key):
        if p and not os.path.isfile(p):
            raise ConfigError(f"{p}: no such file (TLS certificate or key)")
    return where


def build_app(
    svc: TeamService,
    *,
    hosts: set[str],
    idle: float = DEFAULT_IDLE,
    cookie: str = COOKIE,
    on_ready: Callable[[], None] | None = None,
) -> Any:
    """The team server's ASGI app over ``svc`` (Host one of ``hosts``; sessions end after ``idle`` s;
    ``on_ready`` is called once the app has started)."""
    auth = SessionAuth(svc, SessionStore(svc.db, idle=idle), LoginThrottle(svc.db), cookie=cookie)
    return create_app(svc, auth, hosts=hosts, on_ready=on_ready)


def serve_team(svc: TeamService, opts: ServeOptions, *, on_ready: Callable[[str], None] | None = None) -> None:
    """Serve until interrupted; ``on_ready`` gets the login URL once the socket listens."""
    where = _checked(opts)
    if not list_users(svc.db):
        raise ConfigError(f"{svc.db.path}: no users yet; add one first (an admin, to manage the rest)")
    if weak_for_tests():
        print(f"warning: {TEST_ENV}=1: passwords are hashed with test-only weak parameters", file=sys.stderr)
    sock = bind(where.address, opts.port)
    port = sock.getsockname()[1]
    hosts = public_hosts(opts.public_urls) | where.host_headers(port)
    scheme = "https" if opts.tls_cert else "http"
    url = opts.public_urls[0].rstrip("/") + "/login" if opts.public_urls else f"{scheme}://{where.shown}:{port}/login"
    say = on_ready or (lambda u: print(u, flush=True))
    app = build_app(svc, hosts=hosts, idle=opts.idle, cookie=f"{COOKIE}_{port}", on_ready=lambda: say(url))
    run_server(
        app,
        sock,
        proxy_headers=bool(opts.forwarded_allow_ips),
        forwarded_allow_ips=opts.forwarded_allow_ips or "",
        ssl_certfile=opts.tls_cert,
        ssl_keyfile=opts.tls_key,
        timeout_graceful_shutdown=5,
    )


__all__ = ["ServeOptions", "serve_team", "build_app", "public_hosts"]
