"""Roles and what each may do; the server checks these on every request, the page only mirrors them.

- **annotator**: create (on a gap of an assigned video), edit, split, merge and delete clips
  assigned to them (a clip, or a whole video); undo their own batches. Cannot accept, reject or comment.
- **reviewer**: accept, reject and comment on any clip, and edit any clip (an edit by a
  reviewer marks the clip ``fixed``: changed at review); undo their own batches.
- annotators **submit** their track of a video given to several people (``assign --overlap``);
  reviewers **adjudicate** between the tracks.
- **admin**: everything, including managing users and assignment, and undoing anyone's batch.

>>> allowed("annotator", "review"), allowed("reviewer", "review"), needs_assignment("annotator", "edit")
(False, True, True)
>>> sorted(PERMISSIONS["reviewer"])
['adjudicate', 'comment', 'edit', 'review', 'undo', 'view']
"""

from __future__ import annotations

from .errors import TeamError

ROLES = ("annotator", "reviewer", "admin")
#: Every permission a request can need (the page gets the user's subset from /api/session).
ALL = (
    "view",
    "edit",
    "create",
    "split",
    "merge",
    "delete",
    "review",
    "comment",
    "undo",
    "undo_any",
    "users",
    "assign",
    "submit",
    "adjudicate",
)
PERMISSIONS: dict[str, frozenset[str]] = {
    "annotator": frozenset({"view", "edit", "create", "split", "merge", "delete", "undo", "submit"}),
    "reviewer": frozenset({"view", "edit", "review", "comment", "undo", "adjudicate"}),
    "admin": frozenset(ALL),
}
#: Permissions an annotator holds only for the clips (and videos) assigned to them.
_ASSIGNED_ONLY = {"annotator": frozenset({"edit", "create", "split", "merge", "delete", "undo", "submit"})}
#: Why a role lacks a permission, in the words a 403 answer gives.
REASONS = {
    "review": "only reviewers and admins accept or reject clips",
    "comment": "only reviewers and admins comment on clips",
    "delete": "only annotators (the clips assigned to them) and admins delete clips",
    "create": "only annotators (on the videos assigned to them) and admins create clips",
    "split": "only annotators (the clips assigned to them) and admins split clips",
    "merge": "only annotators (the clips assigned to them) and admins merge clips",
    "users": "only admins manage users",
    "assign": "only admins assign work",
    "undo_any": "only admins undo someone else's change",
    "submit": "only annotators submit their track of a video given to several people",
    "adjudicate": "only reviewers and admins adjudicate between annotators' tracks",
}


def check_role(role: object) -> str:
    """``role`` when it is one of :data:`ROLES`, else :class:`TeamError`."""
    if role not in ROLES:
        raise TeamError(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    return str(role)


def allowed(role: str, permission: str) -> bool:
    """Whether ``role`` holds ``permission`` at all (maybe only for assigned clips)."""
    return permission in PERMISSIONS.get(role, frozenset())


def needs_assignment(role: str, permission: str) -> bool:
    """Whether ``role`` holds ``permission`` only for what is assigned to the user."""
    return permission in _ASSIGNED_ONLY.get(role, frozenset())


def refusal(role: str, permission: str) -> str:
    """The reason a 403 gives when ``role`` lacks ``permission``."""
    return f"{role}s may not do this: {REASONS.get(permission, f'the {permission} permission is needed')}"


__all__ = ["ROLES", "PERMISSIONS", "allowed", "needs_assignment", "refusal", "check_role"]
