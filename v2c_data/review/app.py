"""The one web application of ``v2c-data review`` and ``v2c-data serve``.

:func:`create_app` puts the page's routes (:mod:`.routes`) and the authentication's own
routes (the team's ``/login``, ``/logout``, ``/api/events``, ``/api/team/progress``) in one
Starlette router, behind one front door (:class:`FrontDoor`). Every HTTP request passes, in
order:

1. **Host, Origin, same-site** (:func:`.security.transport_refusal`): a foreign Host (DNS
   rebinding), a foreign Origin, or a write without proof of this origin gets 403.
2. **The route, by name**: a public one (the page's static files, the login form) skips 3-5.
3. **Authentication**, a strategy (:class:`Auth`) that returns the :class:`.principal.Principal`
   (the actor) or an answer: :class:`TokenAuth` (the local page's per-run token) or the team's
   sessions (:class:`v2c_data.team.auth.SessionAuth`: 401 or a redirect to ``/login``).
4. **A write** needs a JSON body (415) and whatever the strategy asks of writes (CSRF).
5. **The permission** of the route (:mod:`.permissions`, the one table) as the strategy
   judges it for the principal: 403 with the reason. A route missing from the table is
   refused to everyone.

Every answer carries the security headers (:func:`.security.security_headers`). The
service's background work (coalesced snapshot writes, the warm-up) starts in the app's
lifespan; when it ends the strategy's work stops (the team's live streams end, so the pages
reconnect) and the service closes.

>>> from v2c_data.examples import example_dataset
>>> from starlette.testclient import TestClient
>>> from .service import ReviewService
>>> svc = ReviewService(example_dataset("v_1\\n0 9\\nwait\\n\\n"), actor="rev")
>>> app = create_app(svc, TokenAuth("s3cret", actor="rev"), hosts={"testserver"})
>>> c = TestClient(app, base_url="http://testserver")
>>> c.get("/api/session").status_code
403
>>> c.get("/?token=s3cret", follow_redirects=False).headers["set-cookie"].split(";")[0]
'v2c_review=s3cret'
>>> c.get("/api/queue", params={"spec": "all"}).json()["ids"]
['v_1']
"""

from __future__ import annotations

import contextlib
from typing import Any, AsyncIterator, Callable, Protocol

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import BaseRoute, Match

from .permissions import PUBLIC, ROUTES
from .principal import Principal
from .routes import PRINCIPAL_KEY, json_response, page_routes
from .security import (
    COOKIE,
    SAFE_METHODS,
    cookie_header,
    cookie_token,
    login_location,
    query_token,
    security_headers,
    token_ok,
    transport_refusal,
)


class Auth(Protocol):
    """How the app finds who a request acts for, and what they may do (step 3-5 of the module docs)."""

    #: the Referrer-Policy of every answer
    referrer: bytes

    def routes(self, svc: Any) -> list[BaseRoute]:
        """The strategy's own routes (named, and in the permission table)."""
        ...

    async def authenticate(self, request: Request) -> Principal | Response:
        """The request's principal, or the answer to give instead (401, 403, a redirect)."""
        ...

    async def write_refusal(self, request: Request, principal: Principal) -> tuple[int, str] | None:
        """What a write must carry beyond JSON (the team's CSRF token): None, or ``(status, reason)``."""
        ...

    async def authorize(self, route: str, params: dict[str, str], principal: Principal) -> str | None:
        """None when ``principal`` may use the route named ``route`` (one in the table: the front
        door refuses the others), else the reason for a 403."""
        ...

    async def shutdown(self) -> None:
        """Stop the strategy's background work (the team's live feed) as the app stops."""
        ...


class TokenAuth:
    """The local page's authentication: one random token per run, carried once in the printed
    URL (``/?token=…``), then in an ``HttpOnly; SameSite=Strict`` cookie named ``cookie``;
    whoever holds it acts as ``actor`` (the reviewer the command was started for) and may do
    everything."""

    referrer = b"no-referrer"

    def __init__(self, token: str, *, actor: str, cookie: str = COOKIE):
        self.token = token
        self.actor = actor
        self.cookie = cookie

    def routes(self, svc: Any) -> list[BaseRoute]:
        return []

    async def authenticate(self, request: Request) -> Principal | Response:
        query = request.scope.get("query_string", b"").decode("latin-1")
        qt = query_token(query)
        if request.method == "GET" and token_ok(qt, self.token):
            # the token leaves the address bar: a cookie, and a redirect to this server's page
            return Response(
                status_code=303,
                headers={
                    "location": login_location(request.url.path, query),
                    "set-cookie": cookie_header(self.cookie, self.token),
                    "cache-control": "no-store",
                },
            )
        if token_ok(cookie_token(request.headers.get("cookie", ""), self.cookie), self.token) or token_ok(
            qt, self.token
        ):
            return Principal(self.actor)
        return json_response({"error": "missing or wrong token"}, 403)

    async def write_refusal(self, request: Request, principal: Principal) -> tuple[int, str] | None:
        return None

    async def authorize(self, route: str, params: dict[str, str], principal: Principal) -> str | None:
        return None  # the token's holder may use every route in the table

    async def shutdown(self) -> None:
        return None


def route_of(routes: list[BaseRoute], scope: dict) -> tuple[str | None, dict[str, str]]:
    """The name and path parameters of the route ``scope`` goes to (None: no route; the router
    answers 404). A path whose route takes other methods counts as that route (405 follows)."""
    partial: tuple[str | None, dict[str, str]] | None = None
    for r in routes:
        match, child = r.matches(scope)
        if match == Match.FULL:
            return getattr(r, "name", None), dict(child.get("path_params", {}))
        if match == Match.PARTIAL and partial is None:
            partial = getattr(r, "name", None), dict(child.get("path_params", {}))
    return partial or (None, {})


class FrontDoor:
    """ASGI middleware: the checks of the module docs in front of the router ``app``."""

    def __init__(self, app: Starlette, auth: Auth, hosts: set[str]):
        self.app = app
        self.auth = auth
        self.hosts = {h.lower() for h in hosts}

    async def __call__(self, scope: dict, receive: Callable, send: Callable) -> None:
        if scope["type"] == "lifespan":
            await self.app(scope, receive, send)
            return
        if scope["type"] != "http":
            await send({"type": "websocket.close", "code": 1008})
            return
        https = scope.get("scheme") == "https"
        extra = security_headers(https=https, referrer=self.auth.referrer)

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                message = dict(message)
                message["headers"] = list(message.get("headers", [])) + extra
            await send(message)

        answer = await self._check(scope, https)
        if answer is not None:
            await answer(scope, receive, send_with_headers)
            return
        await self.app(scope, receive, send_with_headers)

    async def _check(self, scope: dict, https: bool) -> Response | None:
        """None when the request goes on to its route (with its principal in the scope), else the answer."""
        method = scope["method"]
        headers = Headers(scope=scope)
        refused = transport_refusal(method, headers, hosts=self.hosts, https=https)
        if refused is not None:
            return json_response({"error": refused[1]}, refused[0])
        name, params = route_of(self.app.routes, scope)
        if name is not None and name not in ROUTES:  # whatever the authentication: closed to everyone
            return json_response(
                {"error": f"route {name!r} has no entry in the permission table", "forbidden": True}, 403
            )
        if name is not None and ROUTES[name].permission == PUBLIC:
            return None
        request = Request(scope)
        principal = await self.auth.authenticate(request)
        if not isinstance(principal, Principal):
            return principal
        if method not in SAFE_METHODS:
            if not headers.get("content-type", "").lower().startswith("application/json"):
                return json_response({"error": "state-changing requests take application/json"}, 415)
            refused = await self.auth.write_refusal(request, principal)
            if refused is not None:
                return json_response({"error": refused[1]}, refused[0])
        if name is not None:
            why = await self.auth.authorize(name, params, principal)
            if why is not None:
                return json_response({"error": why, "forbidden": True}, 403)
        scope[PRINCIPAL_KEY] = principal
        return None


def create_app(
    svc: Any,
    auth: Auth | None = None,
    *,
    hosts: set[str],
    token: str = "",
    cookie: str = COOKIE,
    on_ready: Callable[[], None] | None = None,
) -> Any:
    """The ASGI app over ``svc`` (a :class:`~v2c_data.review.service.ReviewService`): the page's
    routes and ``auth``'s behind the :class:`FrontDoor` (Host one of ``hosts``). Without
    ``auth``: :class:`TokenAuth` with ``token`` and ``cookie``. The lifespan starts the
    service (``svc.start()``), then calls ``on_ready``; it closes the service at the end."""
    auth = auth if auth is not None else TokenAuth(token, actor=svc.actor, cookie=cookie)

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        await run_in_threadpool(svc.start)
        if on_ready is not None:
            on_ready()
        try:
            yield
        finally:
            await auth.shutdown()
            await run_in_threadpool(svc.close)

    router = Starlette(routes=[*page_routes(svc), *auth.routes(svc)], lifespan=lifespan)
    return FrontDoor(router, auth, hosts)


__all__ = ["create_app", "Auth", "TokenAuth", "FrontDoor", "route_of"]
