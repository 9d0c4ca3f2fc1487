"""One progress event type for every long command.

Library functions that run for a while (segment, tag-actions, extract-features,
import-features, train-baseline, evaluate, ...) take ``progress: ProgressFn | None`` and call
it with :class:`ProgressEvent` values; they never print. The CLI renders the events as a
rich progress bar, or as JSON lines with ``--json`` (:meth:`ProgressEvent.to_json`), and a
notebook can collect them in a list.

Example:

>>> events = []
>>> report = reporter("segment", events.append, unit="videos")
>>> report.start(total=2)
>>> report.advance(item="P03_cam01_P03_coffee")
>>> report.finish()
>>> [(e.kind, e.done, e.total) for e in events]
[('start', 0, 2), ('advance', 1, 2), ('finish', 1, 2)]
>>> events[1].to_json()
'{"stage": "segment", "kind": "advance", "done": 1, "total": 2, "unit": "videos", "item": "P03_cam01_P03_coffee"}'
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping

Kind = Literal["start", "advance", "finish", "note"]


@dataclass(frozen=True)
class ProgressEvent:
    """What a long job reports: where it is, of how much, and optional figures.

    ``kind`` is ``start`` (``total`` known), ``advance`` (``done`` grew; ``item`` names what just
    finished), ``finish`` (the job is over) or ``note`` (a message, no change in counts).
    ``metrics`` carries live figures such as ``{"loss": 0.41}`` or ``{"frames_per_s": 38.0}``.
    """

    stage: str
    kind: Kind
    done: int = 0
    total: int | None = None
    unit: str = "items"
    item: str | None = None
    message: str | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The event as a plain dict, leaving out fields that are unset."""
        d: dict[str, Any] = {
            "stage": self.stage,
            "kind": self.kind,
            "done": self.done,
            "total": self.total,
            "unit": self.unit,
        }
        if self.item is not None:
            d["item"] = self.item
        if self.message is not None:
            d["message"] = self.message
        if self.metrics:
            d["metrics"] = {k: float(v) for k, v in self.metrics.items()}
        return d

    def to_json(self) -> str:
        """One JSON line (what ``--json`` prints)."""
        return json.dumps(self.to_dict())


ProgressFn = Callable[[ProgressEvent], None]


class reporter:  # noqa: N801 - used like a function: ``report = reporter("segment", progress)``
    """Keeps the counts of one job and sends events to ``progress`` (``None``: nowhere)."""

    def __init__(self, stage: str, progress: ProgressFn | None, *, unit: str = "items") -> None:
        self.stage, self.unit, self._fn = stage, unit, progress
        self.done, self.total = 0, None

    def _send(self, kind: Kind, **kw: Any) -> None:
        if self._fn is not None:
            self._fn(ProgressEvent(self.stage, kind, self.done, self.total, self.unit, **kw))

    def start(
        self,
        total: int | None,
        *,
        done: int = 0,
        message: str | None = None,
        metrics: Mapping[str, float] | None = None,
    ) -> None:
        """The job begins; ``total`` items are to do (``None`` when unknown), ``done`` of them
        already (a resumed job)."""
        self.total, self.done = total, done
        self._send("start", message=message, metrics=dict(metrics or {}))

    def advance(
        self,
        n: int = 1,
        *,
        item: str | None = None,
        message: str | None = None,
        metrics: Mapping[str, float] | None = None,
    ) -> None:
        """``n`` more items are done."""
        self.done += n
        self._send("advance", item=item, message=message, metrics=dict(metrics or {}))

    def note(self, message: str) -> None:
        """A message that changes no count (a warning, a phase change)."""
        self._send("note", message=message)

    def finish(self, *, message: str | None = None, metrics: Mapping[str, float] | None = None) -> None:
        """The job is over."""
        self._send("finish", message=message, metrics=dict(metrics or {}))
