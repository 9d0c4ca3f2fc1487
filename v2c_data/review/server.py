"""Run the review page: the one web app (:mod:`.app`) with the local token, on uvicorn.

Static page files come from package data (``v2c_data/review/static/``), previews from
``DS/previews/``; the routes are :mod:`.routes`, the checks every request passes (Host,
Origin, the token, the permission table) :mod:`.app`. :func:`serve` binds 127.0.0.1 unless
told otherwise and prints the one URL that carries the token. :func:`listen_address` is the
one host rule of ``review``, ``serve`` and ``serve-media``; :func:`run_server` the one
uvicorn set-up of ``review`` and ``serve``.
"""

from __future__ import annotations

import errno
import ipaddress
import os
import socket
import sys
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import ConfigError
from .app import TokenAuth, create_app
from .routes import static_dir
from .security import COOKIE, allowed_hosts, new_token
from .service import ReviewService


@dataclass(frozen=True)
class ListenAddress:
    """Where the server listens: the ``host`` as given, the numeric ``address`` it resolved
    to, and whether that is a loopback address (only this machine can connect)."""

    host: str
    address: str
    loopback: bool
    wildcard: bool = False  # every interface (only with ``allow_wildcard``)

    @property
    def shown(self) -> str:
        """The address as a URL's host: IPv6 in brackets, a wildcard as 127.0.0.1 (this machine).

        >>> listen_address("::1").shown, listen_address("0", allow_wildcard=True).shown
        ('[::1]', '127.0.0.1')
        """
        if self.wildcard:
            return "127.0.0.1"
        return f"[{self.address}]" if ":" in self.address else self.address

    def host_headers(self, port: int) -> set[str]:
        """The Host header values a server listening here on ``port`` answers to: the loopback
        names, and the address and name it was given (a wildcard: loopback only; its public
        names come from ``serve --public-url``)."""
        if self.wildcard:
            return allowed_hosts("127.0.0.1", port)
        return allowed_hosts(self.address, port) | allowed_hosts(self.host.strip().strip("[]"), port)


def listen_address(host: str, *, allow_wildcard: bool = False) -> ListenAddress:
    """Resolve ``host`` first, then decide: loopback is fine, a wildcard (every interface,
    however it is spelled: ``0``, ``0.0.0.0``, ``::0``, ``[::]``, ``0x0`` …) is refused unless
    ``allow_wildcard`` (then ``wildcard`` is set), and any other address is allowed (the caller
    warns that other machines can reach it). The one host rule of ``review``, ``serve`` and
    ``serve-media``.

    >>> listen_address("127.1")
    ListenAddress(host='127.1', address='127.0.0.1', loopback=True, wildcard=False)
    >>> listen_address("0x0", allow_wildcard=True).wildcard
    True
    >>> listen_address("::0")
    Traceback (most recent call last):
    ...
    v2c_data.errors.ConfigError: host '::0' is a wildcard address (::, every interface): ...
    """
    name = host.strip()
    name = name[1:-1] if name.startswith("[") and name.endswith("]") else name
    if not name:
        if allow_wildcard:
            return ListenAddress(host, "0.0.0.0", False, True)
        raise ConfigError(
            f"host {host!r} is a wildcard address (every interface): give the one address to listen "
            "on (127.0.0.1, or this machine's LAN address)"
        )
    try:
        infos = socket.getaddrinfo(name, None, 0, socket.SOCK_STREAM)
    except (OSError, UnicodeError) as e:
        raise ConfigError(f"host {host!r} is not an address this machine can listen on ({e})") from None
    addrs = []
    for info in infos:
        ip = ipaddress.ip_address(str(info[4][0]).split("%")[0])
        mapped = getattr(ip, "ipv4_mapped", None)
        addrs.append((str(info[4][0]), mapped or ip))
    for raw, ip in addrs:
        if ip.is_unspecified:
            if allow_wildcard:
                return ListenAddress(host, raw, False, True)
            raise ConfigError(
                f"host {host!r} is a wildcard address ({raw}, every interface): the page checks the one "
                "name it is reached by, so give that address (127.0.0.1, or this machine's LAN "
                "address)"
            )
    return ListenAddress(host, addrs[0][0], all(ip.is_loopback for _, ip in addrs))


def bind(host: str = "127.0.0.1", port: int = 0) -> socket.socket:
    """A listening TCP socket on ``host:port`` (port 0: any free one); ConfigError when taken."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    s = socket.socket(family, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # accepted sockets inherit it: no 40 ms Nagle stalls
    try:
        s.bind((host, port))
    except OSError as e:
        s.close()
        hint = "; choose another port" if e.errno == errno.EADDRINUSE else ""
        raise ConfigError(f"cannot listen on {host}:{port} ({e.strerror or e}){hint}") from None
    s.listen(64)
    s.set_inheritable(True)
    return s


def serve(
    svc: ReviewService,
    *,
    host: str = "127.0.0.1",
    port: int = 0,
    token: str | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Run the server until interrupted; ``on_ready`` gets the URL (with the token) once it listens."""
    where = listen_address(host)  # a wildcard is refused here (the Host check needs the page's one name)
    sock = bind(where.address, port)
    real_port = sock.getsockname()[1]
    token = token or new_token()
    url = f"http://{where.shown}:{real_port}/?token={token}"
    auth = TokenAuth(token, actor=svc.actor, cookie=f"{COOKIE}_{real_port}")
    app = create_app(svc, auth, hosts=where.host_headers(real_port), on_ready=lambda: (on_ready or _print_url)(url))
    run_server(app, sock)


def _print_url(url: str) -> None:
    print(url, flush=True)


def run_server(app: Any, sock: socket.socket, **uvicorn_options: Any) -> None:
    """Serve ``app`` (from :func:`~.app.create_app`) on the bound ``sock`` until stopped: the
    review page's and the team server's one uvicorn set-up. The app's lifespan warms the
    service up, then says the URL (so the first page finds it ready), and closes it at the
    end. ``uvicorn_options``: TLS, proxy headers ..."""
    import uvicorn

    config = uvicorn.Config(
        app,
        log_level=os.environ.get("V2C_REVIEW_LOG", "warning"),
        access_log=False,
        server_header=False,
        date_header=False,
        lifespan="on",
        **uvicorn_options,
    )
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
        sys.stdout.flush()


__all__ = ["create_app", "serve", "run_server", "bind", "static_dir", "listen_address", "ListenAddress"]
