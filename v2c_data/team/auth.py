"""The team server's authentication: logins, sessions, CSRF and roles, as the web app's
strategy (:class:`~v2c_data.review.app.Auth`; the Host / Origin checks and the security
headers are the app's, the same for both servers).

- ``/login`` (GET: the form; POST: ``username`` and ``password``, form-encoded) and
  ``/static/`` (the page's own code) need no session. Failed logins are throttled per typed
  name and per client address (:mod:`.throttle`); an unknown name and a wrong password get
  the same answer after the same work (one Argon2 verification).
- Anything else needs a **session**: the signed cookie (``HttpOnly``, ``SameSite=Strict``,
  ``Secure`` and the ``__Host-`` prefix over HTTPS) naming a live server-side session.
  Without one, pages redirect to ``/login`` and the API answers 401.
- A **write** needs the session's CSRF token in ``X-CSRF-Token`` (and JSON, as every write).
- The user's **role** (and, for annotators, the assignment) must allow the route
  (:mod:`.policy` over the one permission table); otherwise 403 with the reason.
- ``/logout``, ``/api/events?video=ID`` (a server-sent event stream of the batches that touch
  that video, :mod:`.live`) and ``/api/team/progress`` (admins: per-person progress) are
  ordinary routes of the app.

The request then runs as that user (the principal's ``session``): the audit log's actor is
the logged-in name. Answers use ``Referrer-Policy: same-origin`` instead of the local page's
``no-referrer``: under no-referrer a browser sends ``Origin: null`` with a form POST, and the
login form must prove its origin.
"""

from __future__ import annotations

import html
from typing import Any
from urllib.parse import parse_qs

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import HTMLResponse, RedirectResponse, Response
from starlette.routing import BaseRoute, Route

from ..review.principal import Principal
from ..review.routes import PRINCIPAL_KEY, json_response, read_body
from ..review.security import SAFE_METHODS, cookie_header, cookie_token
from .live import LiveFeed, resume_version, stream
from .policy import check_request
from .tracks import user_tracks
from ..ids import split_clip_id
from .progress import team_progress
from .service import TeamService
from .sessions import SessionStore, csrf_ok
from .throttle import LoginThrottle
from .users import authenticate

COOKIE = "v2c_team"
MAX_LOGIN_BODY = 16 * 1024
FAILED = "Wrong user name or password."


def login_page(message: str | None = None) -> bytes:
    """The login form (no script; the message is one of the server's own, escaped anyway).

    >>> b"Wrong" in login_page(FAILED), b"<script" in login_page("<script>")
    (True, False)
    """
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


def _https(request: Request) -> bool:
    return request.url.scheme == "https"


class SessionAuth:
    """Sessions over ``svc``'s team database (see the module docs)."""

    referrer = b"same-origin"

    def __init__(self, svc: TeamService, store: SessionStore, throttle: LoginThrottle, *, cookie: str = COOKIE):
        self.svc, self.store, self.throttle, self.cookie = svc, store, throttle, cookie
        self.feed = LiveFeed(svc)

    # -- the strategy ---------------------------------------------------------------------
    def routes(self, svc: Any) -> list[BaseRoute]:
        return [
            Route("/login", self._login, methods=["GET", "HEAD", "POST"], name="login"),
            Route("/logout", self._logout, methods=["POST"], name="logout"),
            Route("/api/events", _Events(self), methods=["GET"], name="events"),
            Route("/api/team/progress", self._progress, methods=["GET"], name="team.progress"),
        ]

    async def authenticate(self, request: Request) -> Principal | Response:
        cookie = self._cookie_value(request)
        session, write = self.store.peek(cookie)  # on the loop: a worker thread's hand-over cost more
        if write:
            session = await run_in_threadpool(self.store.lookup, cookie)
        if session is None:
            if request.url.path.startswith("/api/") or request.method not in SAFE_METHODS:
                return json_response({"error": "not logged in (or the session expired)", "login": "/login"}, 401)
            return RedirectResponse("/login", status_code=303, headers={"cache-control": "no-store"})
        return Principal(session.user.name, session)

    async def write_refusal(self, request: Request, principal: Principal) -> tuple[int, str] | None:
        if not csrf_ok(principal.session, request.headers.get("x-csrf-token")):
            return 403, "missing or wrong CSRF token (reload the page)"
        return None

    async def authorize(self, route: str, params: dict[str, str], principal: Principal) -> str | None:
        return await run_in_threadpool(self._check, route, params, principal)

    def _check(self, route: str, params: dict[str, str], principal: Principal) -> str | None:
        svc = self.svc
        st = svc.full_state()  # one state for the check's questions (each used to look at the log)
        return check_request(svc.db, principal.session, route, params, st.video_of, svc.next_of, st.track_of)

    async def shutdown(self) -> None:
        await self.feed.close()

    # -- cookies ---------------------------------------------------------------------------
    def cookie_name(self, request: Request) -> str:
        return f"__Host-{self.cookie}" if _https(request) else self.cookie

    def _cookie_value(self, request: Request) -> str | None:
        return cookie_token(request.headers.get("cookie", ""), self.cookie_name(request))

    def _set_cookie(self, request: Request, value: str, *, max_age: int | None = None) -> str:
        return cookie_header(self.cookie_name(request), value, https=_https(request), max_age=max_age)

    # -- routes ----------------------------------------------------------------------------
    async def _login(self, request: Request) -> Response:
        if request.method in SAFE_METHODS:
            s = await run_in_threadpool(self.store.lookup, self._cookie_value(request))
            if s is not None:
                return RedirectResponse("/", status_code=303, headers={"cache-control": "no-store"})
            return _html(200, login_page())
        if not request.headers.get("content-type", "").lower().startswith("application/x-www-form-urlencoded"):
            return json_response({"error": "the login form is sent form-encoded"}, 415)
        raw = await read_body(request, MAX_LOGIN_BODY)
        if raw is None:
            return json_response({"error": "request body too large"}, 413)
        form = parse_qs(raw.decode("utf-8", "replace"), keep_blank_values=True)
        name, password = (form.get("username") or [""])[0], (form.get("password") or [""])[0]
        address = request.client.host if request.client else None
        outcome = await run_in_threadpool(self._attempt, name, password, address)
        if isinstance(outcome, str):
            await run_in_threadpool(self.store.end, self._cookie_value(request))  # a session this browser had
            return RedirectResponse(
                "/",
                status_code=303,
                headers={"set-cookie": self._set_cookie(request, outcome), "cache-control": "no-store"},
            )
        if outcome > 0:
            wait = str(int(outcome) + 1)
            return _html(429, login_page(f"Too many failed logins. Try again in {wait} s."), {"retry-after": wait})
        return _html(401, login_page(FAILED))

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

    async def _logout(self, request: Request) -> Response:
        await run_in_threadpool(self.store.end, self._cookie_value(request))
        r = json_response({"logged_out": True, "login": "/login"})
        r.headers["set-cookie"] = self._set_cookie(request, "", max_age=0)
        return r

    async def _progress(self, request: Request) -> Response:
        return json_response(await run_in_threadpool(team_progress, self.svc.ds))


class _Events:
    """``/api/events?video=ID`` as an ASGI endpoint (a stream, not one answer): see :mod:`.live`.
    An open stream does not keep its session alive; it ends when the session does."""

    def __init__(self, auth: SessionAuth):
        self.auth = auth

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        request = Request(scope)
        principal = scope.get(PRINCIPAL_KEY)
        if not isinstance(principal, Principal):  # only ever reached through the front door
            await json_response({"error": "not logged in"}, 401)(scope, receive, send)
            return
        cookie = self.auth._cookie_value(request)
        store = self.auth.store
        await stream(
            self.auth.feed,
            send,
            receive,
            video=request.query_params.get("video"),
            since=resume_version(request.headers.get("last-event-id"), request.query_params.get("since")),
            headers=[],  # the front door adds the security headers to every answer
            alive=lambda: store.lookup(cookie, touch=False) is not None,
            visible=self._visible(principal),
        )

    def _visible(self, principal: Principal) -> Any:
        """Whether a batch may be told to this person: not when every clip it touched is another
        annotator's track of a video they hold a track of (they work blind to the others)."""
        svc, user = self.auth.svc, principal.session.user

        def visible(m: dict[str, Any]) -> bool:
            held = user_tracks(svc.db, user.id)  # one indexed query; the message itself names the tracks
            if not held or not set(m["videos"]) & set(held):
                return True
            tracks = m.get("tracks") or {}
            return any(tracks.get(c) == user.name for c in m["clips"]) or any(
                c not in tracks and (split_clip_id(c) or ("",))[0] not in held for c in m["clips"]
            )

        return visible


def _html(status: int, body: bytes, headers: dict[str, str] | None = None) -> Response:
    return HTMLResponse(body, status_code=status, headers={"cache-control": "no-store", **(headers or {})})


__all__ = ["SessionAuth", "login_page", "COOKIE"]
