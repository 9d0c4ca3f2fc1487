"""Log events and batch results.

An :class:`Event` is one field change of one clip (or a whole-row create / delete). Its
meaning for replay comes from ``field``/``old``/``new``: a field name means "set field to
``new``"; no field and a ``new`` row means "create the clip"; no field and no ``new`` means
"delete the clip" (``old`` holds the row as it was). ``operation`` says why (create, update,
delete, split, merge, review, import, tag, revert …); review events change the clip's review
state instead of its clips.parquet row.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

#: Fields of a review state (reviews.parquet) set by ``review`` events.
REVIEW_OPERATION = "review"

EVENT_FIELDS = (
    "event_id",
    "seq",
    "time",
    "actor",
    "tool_version",
    "batch_id",
    "version",
    "command",
    "clip_id",
    "operation",
    "field",
    "old",
    "new",
    "base_version",
    "reason",
)


@dataclass(slots=True)  # not frozen: replaying 10,000s of events must be cheap (treat as read-only)
class Event:
    """One logged change (see ``schemas/log.json`` for every field)."""

    event_id: str
    seq: int
    time: str
    actor: str
    tool_version: str
    batch_id: str
    version: int
    command: str
    clip_id: str
    operation: str
    field: str | None
    old: Any
    new: Any
    base_version: int | None
    reason: str | None

    @property
    def kind(self) -> str:
        """``set``, ``create`` or ``delete``: what replaying the event does."""
        if self.field is not None:
            return "set"
        return "create" if self.new is not None else "delete"

    @property
    def is_review(self) -> bool:
        return self.operation == REVIEW_OPERATION

    def to_json(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in EVENT_FIELDS}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "Event":
        try:
            return cls(**d)
        except TypeError:  # a line with missing or extra keys: take the known ones
            return cls(**{k: d.get(k) for k in EVENT_FIELDS})


@dataclass(frozen=True)
class Change:
    """An event before it is numbered and stamped: what a batch wants to record."""

    clip_id: str
    operation: str
    field: str | None
    old: Any
    new: Any


@dataclass
class EditResult:
    """What a committed batch did: the new ``version``, its ``batch_id``, events and clips.

    ``version`` equals the version before when nothing changed (``events == 0``).
    """

    version: int
    batch_id: str | None
    events: int
    clip_ids: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)
