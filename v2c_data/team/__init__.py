"""The team server: accounts, roles, sessions and assignment over the review page.

Layers (nothing imports upwards): ``names``, ``passwords``, ``roles``, ``errors`` →
``db`` (``DS/team.sqlite``) → ``users``, ``sessions``, ``throttle``, ``assignments`` →
``policy`` → ``service`` (the review service, actor = logged-in user) → ``app`` (ASGI:
login, cookies, CSRF, roles) → ``server`` (uvicorn, TLS). ``local``: who the local commands
write as on a team dataset (one of its admins). The review page itself
(:mod:`v2c_data.review`) knows nothing of teams beyond reading its permissions from
``/api/session``.
"""

from .errors import AccessDenied, TeamError

__all__ = ["AccessDenied", "TeamError"]
