"""The team server: accounts, roles, sessions and assignment over the review page.

Layers (nothing imports upwards): ``names``, ``passwords``, ``roles``, ``errors`` →
``db`` (``DS/team.sqlite``) → ``users``, ``sessions``, ``throttle``, ``assignments`` →
``policy`` (the one permission table, :mod:`v2c_data.review.permissions`, against roles and
assignments) → ``service`` (the review service, actor = logged-in user) → ``auth`` (the web
app's authentication strategy: login, cookies, CSRF, roles; the app is
:mod:`v2c_data.review.app`, the same as the local page's) → ``server`` (uvicorn, TLS). ``local``: who the local commands
write as on a team dataset (one of its admins). The review page itself
(:mod:`v2c_data.review`) knows nothing of teams beyond the authentication strategy it is
given and the permissions it reads from ``/api/session``.
"""

from .errors import AccessDenied, TeamError

__all__ = ["AccessDenied", "TeamError"]
