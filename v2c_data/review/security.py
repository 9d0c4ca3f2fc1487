"""The review server's guard: a per-run token, Host/Origin checks, no cross-site writes.

The server is meant for one person on one machine, so the rules are strict and simple:

- **Token.** Every run makes a fresh random token. It travels once in the printed URL
  (``/?token=...``); the server answers with an ``HttpOnly; SameSite=Strict`` cookie and a
  redirect to ``/`` (never to the request's path: no open redirect) without it, so the
  token leaves the address bar and history.
  Any request without the right cookie (or ``?token=``) gets 403. Cookies are not
  port-scoped, so the cookie's name carries the port (two servers at once do not log
  each other out); for the same reason another server on 127.0.0.1 that the browser
  visits receives it: the model trusts the local machine, not the sites the browser opens.
- **Host.** Only the host names the server was started for are accepted (127.0.0.1,
  localhost, [::1] and the ``--host`` address, with the port). That defeats DNS
  rebinding: a foreign page that resolves its own name to 127.0.0.1 sends its own Host.
- **Origin.** A request that names an Origin must name this server. State-changing
  methods (anything but GET/HEAD) must come from this origin: an ``Origin`` or a
  ``Sec-Fetch-Site: same-origin`` header is required, and a JSON body.
- **Headers.** A Content-Security-Policy that allows only this server's own scripts and
  styles (no inline script, so injected markup cannot run even if it reached the DOM),
  ``nosniff``, no referrer, no framing.

>>> g = Guard(token="t0k", hosts=allowed_hosts("127.0.0.1", 8000))
>>> g.check("GET", "/api/x", {"host": "127.0.0.1:8000", "cookie": "v2c_review=t0k"}, "")
>>> g.check("GET", "/api/x", {"host": "127.0.0.1:8000"}, "")
(403, 'missing or wrong token')
>>> g.check("GET", "/", {"host": "evil.example:8000", "cookie": "v2c_review=t0k"}, "")
(403, 'foreign Host header')
"""

from __future__ import annotations

import hmac
import json
import secrets
from http.cookies import SimpleCookie
from typing import Awaitable, Callable, Mapping
from urllib.parse import parse_qs, urlencode, urlsplit

COOKIE = "v2c_review"
SAFE_METHODS = ("GET", "HEAD")
CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; media-src 'self'; "
    "connect-src 'self'; font-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
SECURITY_HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
]


def new_token() -> str:
    """A fresh 256-bit URL-safe secret for one server run."""
    return secrets.token_urlsafe(32)


def allowed_hosts(host: str, port: int) -> set[str]:
    """Host header values this server answers to (loopback names plus ``host``), with the port."""
    names = {"127.0.0.1", "localhost", "[::1]"}
    if host not in ("127.0.0.1", "localhost", "::1"):
        names.add(f"[{host}]" if ":" in host else host.lower())
    out = {f"{n}:{port}" for n in names}
    return out | names if port == 80 else out  # browsers leave out the default port


class Guard:
    """Decides whether one request may pass; see the module docs for the rules."""

    def __init__(self, *, token: str, hosts: set[str], cookie: str = COOKIE):
        self.token = token
        self.hosts = {h.lower() for h in hosts}
        self.cookie = cookie

    def token_ok(self, candidate: str | None) -> bool:
        return bool(candidate) and hmac.compare_digest(candidate.encode(), self.token.encode())

    def check(self, method: str, path: str, headers: Mapping[str, str], query: str) -> tuple[int, str] | None:
        """None when the request may pass, else ``(status, reason)``."""
        host = headers.get("host", "").lower()
        if host not in self.hosts:
            return 403, "foreign Host header"
        origin = headers.get("origin")
        if origin is not None and not self._same_origin(origin):
            return 403, "foreign Origin"
        if method not in SAFE_METHODS:
            site = headers.get("sec-fetch-site")
            if site is not None and site != "same-origin":
                return 403, "cross-site request"
            if origin is None and site != "same-origin":
                return 403, "state-changing request without Origin"
            if not headers.get("content-type", "").lower().startswith("application/json"):
                return 415, "state-changing requests take application/json"
        if not (
            self.token_ok(cookie_token(headers.get("cookie", ""), self.cookie)) or self.token_ok(query_token(query))
        ):
            return 403, "missing or wrong token"
        return None

    def _same_origin(self, origin: str) -> bool:
        u = urlsplit(origin)
        return u.scheme == "http" and (u.netloc or "").lower() in self.hosts


def cookie_token(cookie_header: str, name: str = COOKIE) -> str | None:
    try:
        c = SimpleCookie()
        c.load(cookie_header)
    except Exception:  # a malformed Cookie header is just no token
        return None
    m = c.get(name)
    return m.value if m else None


def query_token(query: str) -> str | None:
    vals = parse_qs(query).get("token")
    return vals[0] if vals else None


ASGIApp = Callable[[dict, Callable[[], Awaitable[dict]], Callable[[dict], Awaitable[None]]], Awaitable[None]]


class GuardMiddleware:
    """ASGI middleware applying :class:`Guard` to every HTTP request and adding security headers.

    A GET with a valid ``?token=`` sets the cookie and redirects to ``/`` without the token
    (:func:`login_location`).
    """

    def __init__(self, app: ASGIApp, guard: Guard):
        self.app = app
        self.guard = guard

    async def __call__(self, scope: dict, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        query = scope.get("query_string", b"").decode("latin-1")
        refused = self.guard.check(scope["method"], scope["path"], headers, query)
        if refused is not None:
            await _send_plain(send, refused[0], refused[1])
            return
        qt = query_token(query)
        if scope["method"] == "GET" and qt is not None and self.guard.token_ok(qt):
            await _send_login_redirect(send, scope["path"], query, qt, self.guard.cookie)
            return

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                message = dict(message)
                message["headers"] = list(message.get("headers", [])) + SECURITY_HEADERS
            await send(message)

        await self.app(scope, receive, send_with_headers)


async def _send_plain(send: Callable, status: int, text: str) -> None:
    body = json.dumps({"error": text}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *SECURITY_HEADERS,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


def login_location(path: str, query: str) -> str:
    """Where the token login redirects: always this server's page ``/`` (the browser keeps the
    page's own ``#hash``), never the request's path: ``//evil.example/?token=T`` must not
    become ``Location: //evil.example/`` (an open redirect). Other query fields are kept.

    >>> login_location("//evil.example/", "token=T"), login_location("/%2F%2Fevil.example", "token=T&q=1")
    ('/', '/?q=1')
    """
    rest = {k: v for k, v in parse_qs(query).items() if k != "token"}
    return "/" + (("?" + urlencode(rest, doseq=True)) if rest else "")


async def _send_login_redirect(send: Callable, path: str, query: str, token: str, name: str) -> None:
    location = login_location(path, query)
    cookie = f"{name}={token}; HttpOnly; SameSite=Strict; Path=/"
    await send(
        {
            "type": "http.response.start",
            "status": 303,
            "headers": [
                (b"location", location.encode()),
                (b"set-cookie", cookie.encode()),
                (b"cache-control", b"no-store"),
                (b"content-length", b"0"),
                *SECURITY_HEADERS,
            ],
        }
    )
    await send({"type": "http.response.body", "body": b""})


__all__ = ["Guard", "GuardMiddleware", "new_token", "allowed_hosts", "COOKIE", "CSP"]
