"""The team server's front door: an ASGI layer over the review page's routes.

Every HTTP request passes these checks, in order:

1. **Host** must be one the server was started for (loopback names, ``--host``, the
   ``--public-url`` names): DNS rebinding gets 403.
2. **Origin**, when sent, must be this server (scheme included). A state-changing request
   must carry ``Origin`` or ``Sec-Fetch-Site: same-origin``; a cross-site one is refused.
3. ``/login`` (GET: the form; POST: ``username`` and ``password``, form-encoded) and
   ``/static/`` (the page's own code) need no session. Failed logins are throttled per
   typed name and per client address (:mod:`.throttle`); an unknown name and a wrong
   password get the same answer after the same work (one Argon2 verification).
4. Anything else needs a **session**: the signed cookie (``HttpOnly``, ``SameSite=Strict``,
   ``Secure`` and the ``__Host-`` prefix over HTTPS) naming a live server-side session.
   Without one, pages redirect to ``/login`` and the API answers 401.
5. A **write** needs JSON and the session's CSRF token in ``X-CSRF-Token``.
6. The user's **role** (and, for annotators, the assignment) must allow the request
   (:mod:`.policy`); otherwise 403 with the reason.
7. ``/api/events?video=ID`` is answered here: a server-sent event stream of the batches
   that touch that video (:mod:`.live`); so is ``/api/team/progress`` (admins: per-person
   progress, :mod:`.progress`).

The request then runs as that user (:func:`.service.as_user`): the audit log's actor is the
logged-in name. Responses carry the review server's security headers (CSP without inline
script, no framing, no sniffing; referrers only to this origin) and, over HTTPS, HSTS.
"""

from __future__ import annotations

import html
import json
from typing import Any, Awaitable, Callable
from urllib.parse import parse_qs, urlsplit

from starlette.concurrency import run_in_threadpool

from ..review.security import SECURITY_HEADERS, cookie_token
from .live import LiveFeed, stream
from .policy import SAFE, check_request
from .sessions import SessionStore, csrf_ok
from .service import TeamService, as_user
from .throttle import LoginThrottle
from .users import authenticate
from .progress import team_progress

COOKIE = "v2c_team"
MAX_LOGIN_BODY = 16 * 1024
ASGIApp = Callable[[dict, Callable[[], Awaitable[dict]], Callable[[dict], Awaitable[None]]], Awaitable[None]]
FAILED = "Wrong user name or password."


class Request:
    """What the checks need from an ASGI HTTP scope."""

    def __init__(self, scope: dict):
        self.scope = scope
        self.method: str = scope["method"]
        self.path: str = scope["path"]
        self.headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        self.host = self.headers.get("host", "").lower()
        self.https = scope.get("scheme") == "https"
        self.address = (scope.get("client") or ("", 0))[0] or None

    def cookie_name(self, base: str) -> str:
        return f"__Host-{base}" if self.https else base


def transport_refusal(req: Request, hosts: set[str]) -> tuple[int, str] | None:
    """Host and Origin rules (1 and 2 of the module docs): None, or ``(status, reason)``."""
    if req.host not in hosts:
        return 403, "foreign Host header"
    origin = req.headers.get("origin")
    if origin is not None:
        u = urlsplit(origin)
        if u.scheme != ("https" if req.https else "http") or (u.netloc or "").lower() != req.host:
            return 403, "foreign Origin"
    if req.method not in SAFE:
        site = req.headers.get("sec-fetch-site")
        if site is not None and site != "same-origin":
            return 403, "cross-site request"
        if origin is None and site != "same-origin":
            return 403, "state-changing request without Origin"
    return None


def login_page(message: str | None = None) -> bytes:
    """The login form (no script; the message is one of the server's own, escaped anyway)."""
    note = f'<p id="login-error" role="alert">{html.escape(message)}</p>' if message else ""
    return (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1"><title>v2c-data: log in</title>'
        '<link rel="icon" href="data:,"><link rel="stylesheet" href="/static/style.css"></head>'
        '<body class="login"><main id="login-box"><h1>v2c-data review</h1>'
        + note
        + '<form method="post" action="/login">'
        '<label>user name <input name="username" autocomplete="username" required autofocus></label>'
        '<label>password <input name="password" type="password" autocomplete="current-password" required></label>'
        '<button type="submit">Log in</button></form></main></body></html>'
    ).encode()


class TeamApp:
    """ASGI middleware: the checks of the module docs in front of the review routes ``app``."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        svc: TeamService,
        store: SessionStore,
        throttle: LoginThrottle,
        hosts: set[str],
        cookie: str = COOKIE,
    ):
        self.app, self.svc, self.store, self.throttle = app, svc, store, throttle
        self.hosts = {h.lower() for h in hosts}
        self.cookie = cookie
        self.feed = LiveFeed(svc)

    async def __call__(self, scope: dict, receive: Callable, send: Callable) -> None:
        if scope["type"] == "lifespan":
            await self.app(scope, receive, send)
            return
        if scope["type"] != "http":
            await send({"type": "websocket.close", "code": 1008})
            return
        req = Request(scope)
        refused = transport_refusal(req, self.hosts)
        if refused is not None:
            await send_json(send, req, refused[0], {"error": refused[1]})
        elif req.path == "/login":
            await self._login(req, receive, send)
        elif req.path.startswith("/static/") and req.method in SAFE:
            await self.app(scope, receive, _with_headers(send, req))
        else:
            await self._authenticated(req, receive, send)

    def _session_cookie(self, req: Request) -> str | None:
        return cookie_token(req.headers.get("cookie", ""), req.cookie_name(self.cookie))

    async def _authenticated(self, req: Request, receive: Callable, send: Callable) -> None:
        session = await run_in_threadpool(self.store.lookup, self._session_cookie(req))
        if session is None:
            if req.path.startswith("/api/") or req.method not in SAFE:
                await send_json(send, req, 401, {"error": "not logged in (or the session expired)", "login": "/login"})
            else:
                await send_redirect(send, req, "/login")
            return
        if req.method not in SAFE:
            if not req.headers.get("content-type", "").lower().startswith("application/json"):
                await send_json(send, req, 415, {"error": "state-changing requests take application/json"})
                return
            if not csrf_ok(session, req.headers.get("x-csrf-token")):
                await send_json(send, req, 403, {"error": "missing or wrong CSRF token (reload the page)"})
                return
        if req.path == "/logout" and req.method == "POST":
            await run_in_threadpool(self.store.end, self._session_cookie(req))
            await send_json(
                send, req, 200, {"logged_out": True, "login": "/login"}, cookie=self._cookie_header(req, "", max_age=0)
            )
            return
        reason = await run_in_threadpool(
            check_request, self.svc.db, session, req.method, req.path, self.svc.video_of, self.svc.next_of
        )
        if reason is not None:
            await send_json(send, req, 403, {"error": reason, "forbidden": True})
            return
        if req.path == "/api/events" and req.method == "GET":
            await self._events(req, receive, send)
            return
        if req.path == "/api/team/progress" and req.method == "GET":
            await send_json(send, req, 200, await run_in_threadpool(team_progress, self.svc.ds))
            return
        with as_user(session):
            await self.app(req.scope, receive, _with_headers(send, req))

    async def _events(self, req: Request, receive: Callable, send: Callable) -> None:
        """Live updates for one video (``?video=ID``): see :mod:`.live`. An open stream does not
        keep its session alive; it ends when the session does."""
        video = (parse_qs(req.scope.get("query_string", b"").decode("latin-1")).get("video") or [None])[0]
        cookie = self._session_cookie(req)
        await stream(
            self.feed,
            send,
            receive,
            video=video,
            headers=_security(req),
            alive=lambda: self.store.lookup(cookie, touch=False) is not None,
        )

    def _cookie_header(self, req: Request, value: str, *, max_age: int | None = None) -> str:
        parts = [f"{req.cookie_name(self.cookie)}={value}", "HttpOnly", "SameSite=Strict", "Path=/"]
        if req.https:
            parts.append("Secure")
        if max_age is not None:
            parts.append(f"Max-Age={max_age}")
        return "; ".join(parts)

    async def _login(self, req: Request, receive: Callable, send: Callable) -> None:
        if req.method in SAFE:
            s = await run_in_threadpool(self.store.lookup, self._session_cookie(req))
            if s is not None:
                await send_redirect(send, req, "/")
            else:
                await send_html(send, req, 200, login_page())
            return
        if req.method != "POST":
            await send_json(send, req, 405, {"error": "use GET or POST"})
            return
        if not req.headers.get("content-type", "").lower().startswith("application/x-www-form-urlencoded"):
            await send_json(send, req, 415, {"error": "the login form is sent form-encoded"})
            return
        raw = await read_body(receive, MAX_LOGIN_BODY)
        if raw is None:
            await send_json(send, req, 413, {"error": "request body too large"})
            return
        form = parse_qs(raw.decode("utf-8", "replace"), keep_blank_values=True)
        name, password = (form.get("username") or [""])[0], (form.get("password") or [""])[0]
        outcome = await run_in_threadpool(self._attempt, name, password, req.address)
        if isinstance(outcome, str):
            await run_in_threadpool(self.store.end, self._session_cookie(req))  # a session this browser had
            await send_redirect(send, req, "/", cookie=self._cookie_header(req, outcome))
        elif outcome > 0:
            await send_html(
                send,
                req,
                429,
                login_page(f"Too many failed logins. Try again in {int(outcome) + 1} s."),
                extra=[(b"retry-after", str(int(outcome) + 1).encode())],
            )
        else:
            await send_html(send, req, 401, login_page(FAILED))

    def _attempt(self, name: str, password: str, address: str | None) -> str | float:
        """The new session's cookie value; or the seconds to wait (throttled); or 0.0 (failed)."""
        wait = self.throttle.wait(name, address)
        if wait > 0:
            return wait
        user = authenticate(self.svc.db, name, password)
        if user is None:
            self.throttle.failed(name, address)
            return 0.0
        self.throttle.succeeded(name)
        return self.store.create(user, address=address)[0]


async def read_body(receive: Callable, limit: int) -> bytes | None:
    """The whole request body, or None once it passes ``limit`` bytes (the rest is not read)."""
    chunks, size = [], 0
    while True:
        msg = await receive()
        if msg["type"] == "http.disconnect":
            return b"".join(chunks)
        size += len(msg.get("body", b""))
        if size > limit:
            return None
        chunks.append(msg.get("body", b""))
        if not msg.get("more_body"):
            return b"".join(chunks)


def _security(req: Request) -> list[tuple[bytes, bytes]]:
    # ``same-origin`` instead of the review server's ``no-referrer``: under no-referrer a
    # browser sends ``Origin: null`` with a form POST, and the login form must prove its origin.
    out = [(k, v) for k, v in SECURITY_HEADERS if k != b"referrer-policy"] + [(b"referrer-policy", b"same-origin")]
    return out + ([(b"strict-transport-security", b"max-age=31536000")] if req.https else [])


def _with_headers(send: Callable, req: Request) -> Callable:
    async def wrapped(message: dict) -> None:
        if message["type"] == "http.response.start":
            message = dict(message)
            message["headers"] = list(message.get("headers", [])) + _security(req)
        await send(message)

    return wrapped


async def _send(send: Callable, req: Request, status: int, body: bytes, headers: list[tuple[bytes, bytes]]) -> None:
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-length", str(len(body)).encode()),
                (b"cache-control", b"no-store"),
                *headers,
                *_security(req),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


async def send_json(send: Callable, req: Request, status: int, data: Any, *, cookie: str | None = None) -> None:
    """A JSON answer (with a Set-Cookie when ``cookie`` is given)."""
    headers = [(b"content-type", b"application/json")] + ([(b"set-cookie", cookie.encode())] if cookie else [])
    await _send(send, req, status, json.dumps(data).encode(), headers)


async def send_html(
    send: Callable, req: Request, status: int, body: bytes, *, extra: list[tuple[bytes, bytes]] | None = None
) -> None:
    """An HTML answer."""
    await _send(send, req, status, body, [(b"content-type", b"text/html; charset=utf-8"), *(extra or [])])


async def send_redirect(send: Callable, req: Request, location: str, *, cookie: str | None = None) -> None:
    """A 303 to ``location`` (always a path of this server: no open redirect)."""
    headers = [(b"location", location.encode())] + ([(b"set-cookie", cookie.encode())] if cookie else [])
    await _send(send, req, 303, b"", headers)


__all__ = ["TeamApp", "login_page", "transport_refusal", "COOKIE"]
