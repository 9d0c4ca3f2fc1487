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

These are the local page's rules (:class:`~v2c_data.review.app.TokenAuth`); the team server
keeps the Host, Origin and header rules and puts logins in place of the token
(:class:`~v2c_data.team.auth.SessionAuth`). Both run in the one app of :mod:`.app`.

>>> hosts = allowed_hosts("127.0.0.1", 8000)
>>> transport_refusal("GET", {"host": "evil.example:8000"}, hosts=hosts)
(403, 'foreign Host header')
>>> token_ok(cookie_token("v2c_review=t0k"), "t0k"), token_ok(None, "t0k")
(True, False)
"""

from __future__ import annotations

import hmac
import secrets
from http.cookies import SimpleCookie
from typing import Mapping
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


def transport_refusal(
    method: str, headers: Mapping[str, str], *, hosts: set[str], https: bool = False
) -> tuple[int, str] | None:
    """The Host, Origin and same-site rules every request of both servers passes (the module
    docs): None, or ``(status, reason)``. ``hosts`` are the Host values allowed (lower case).

    >>> h = {"127.0.0.1:8000"}
    >>> transport_refusal("GET", {"host": "127.0.0.1:8000"}, hosts=h) is None
    True
    >>> transport_refusal("POST", {"host": "127.0.0.1:8000", "origin": "http://127.0.0.1:8000"}, hosts=h) is None
    True
    >>> transport_refusal("POST", {"host": "127.0.0.1:8000"}, hosts=h)
    (403, 'state-changing request without Origin')
    """
    host = headers.get("host", "").lower()
    if host not in hosts:
        return 403, "foreign Host header"
    return origin_refusal(method, headers, host=host, https=https)


def origin_refusal(
    method: str, headers: Mapping[str, str], *, host: str, https: bool = False
) -> tuple[int, str] | None:
    """The Origin and same-site half of :func:`transport_refusal` (``host``: the request's,
    already checked)."""
    origin = headers.get("origin")
    if origin is not None:
        u = urlsplit(origin)
        if u.scheme != ("https" if https else "http") or (u.netloc or "").lower() != host:
            return 403, "foreign Origin"
    if method not in SAFE_METHODS:
        site = headers.get("sec-fetch-site")
        if site is not None and site != "same-origin":
            return 403, "cross-site request"
        if origin is None and site != "same-origin":
            return 403, "state-changing request without Origin"
    return None


class HostGuard:
    """ASGI middleware: a request whose Host header is not one of ``hosts`` (with the port,
    as :func:`allowed_hosts` gives them; IPv6 in brackets) gets 403, nothing else is checked.
    For ``serve-media``, whose files another tool's page (a foreign Origin) loads."""

    def __init__(self, app: object, hosts: set[str]):
        self.app = app
        self.hosts = {h.lower() for h in hosts}

    async def __call__(self, scope: dict, receive: object, send: object) -> None:
        if scope["type"] == "http":
            host = next((v.decode("latin-1").lower() for k, v in scope["headers"] if k == b"host"), "")
            if host not in self.hosts:
                body = b'{"error": "foreign Host header"}'
                await send(  # type: ignore[operator]
                    {
                        "type": "http.response.start",
                        "status": 403,
                        "headers": [
                            (b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                        ],
                    }
                )
                await send({"type": "http.response.body", "body": body})  # type: ignore[operator]
                return
        await self.app(scope, receive, send)  # type: ignore[operator]


def security_headers(*, https: bool = False, referrer: bytes = b"no-referrer") -> list[tuple[bytes, bytes]]:
    """The headers every answer carries: :data:`SECURITY_HEADERS` with ``referrer`` as the
    Referrer-Policy, and HSTS over HTTPS."""
    out = [(k, v) for k, v in SECURITY_HEADERS if k != b"referrer-policy"] + [(b"referrer-policy", referrer)]
    return out + ([(b"strict-transport-security", b"max-age=31536000")] if https else [])


def cookie_header(name: str, value: str, *, https: bool = False, max_age: int | None = None) -> str:
    """A ``Set-Cookie`` value: ``HttpOnly; SameSite=Strict; Path=/``, ``Secure`` over HTTPS.

    >>> cookie_header("v2c_review", "t0k")
    'v2c_review=t0k; HttpOnly; SameSite=Strict; Path=/'
    """
    parts = [f"{name}={value}", "HttpOnly", "SameSite=Strict", "Path=/"]
    if https:
        parts.append("Secure")
    if max_age is not None:
        parts.append(f"Max-Age={max_age}")
    return "; ".join(parts)


def token_ok(candidate: str | None, token: str) -> bool:
    """``candidate`` is ``token`` (compared in constant time); an empty one never is."""
    return bool(candidate) and bool(token) and hmac.compare_digest(candidate.encode(), token.encode())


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


def login_location(path: str, query: str) -> str:
    """Where the token login redirects: always this server's page ``/`` (the browser keeps the
    page's own ``#hash``), never the request's path: ``//evil.example/?token=T`` must not
    become ``Location: //evil.example/`` (an open redirect). Other query fields are kept.

    >>> login_location("//evil.example/", "token=T"), login_location("/%2F%2Fevil.example", "token=T&q=1")
    ('/', '/?q=1')
    """
    rest = {k: v for k, v in parse_qs(query).items() if k != "token"}
    return "/" + (("?" + urlencode(rest, doseq=True)) if rest else "")


__all__ = [
    "transport_refusal",
    "origin_refusal",
    "HostGuard",
    "security_headers",
    "cookie_header",
    "token_ok",
    "cookie_token",
    "query_token",
    "login_location",
    "new_token",
    "allowed_hosts",
    "COOKIE",
    "CSP",
]
