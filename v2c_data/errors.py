"""The project's exception hierarchy.

Every error meant for a user derives from :class:`V2CError`; the CLI turns it into one
clear message and a non-zero exit code instead of a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


class V2CError(Exception):
    """Base class of every error the tool reports to a user."""

    exit_code = 1


class DatasetError(V2CError):
    """The dataset directory is missing, locked, or not a v2c-data dataset."""


class ClipNotFound(DatasetError):
    """No clip of that id in the dataset now (a server answers 404)."""

    http_status = 404


class SchemaError(V2CError):
    """A manifest does not match its schema (wrong columns, types, foreign or newer version)."""


class VideoError(V2CError):
    """A video could not be found, opened or decoded."""


class FeatureError(V2CError):
    """A feature store or feature file is missing or inconsistent."""


class ConfigError(V2CError):
    """An option or a combination of options cannot be honoured."""


@dataclass(frozen=True)
class Location:
    """Where a problem was found: a file and, when known, a 1-based line."""

    file: str
    line: int | None = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}" if self.line is not None else self.file


class AnnotationError(V2CError):
    """One or more records of an annotation file are malformed.

    ``problems`` holds ``(Location, message)`` pairs; ``str()`` lists the first few.
    """

    def __init__(self, problems: list[tuple[Location, str]]):
        self.problems = list(problems)
        shown = "\n".join(f"  {loc}: {msg}" for loc, msg in self.problems[:20])
        more = len(self.problems) - 20
        tail = f"\n  ... and {more} more" if more > 0 else ""
        n = len(self.problems)
        super().__init__(f"{n} bad record{'s' if n != 1 else ''}:\n{shown}{tail}")

    @property
    def location(self) -> Location:
        return self.problems[0][0]


class StaleEditError(V2CError):
    """The clip changed since the version the edit was based on (no last-writer-wins).

    A server answers it with HTTP 409 (``http_status``); the page shows the conflicting fields.

    ``yours`` is the value the edit wanted, ``theirs`` the value another writer committed
    in ``current_version`` (after ``base_version``, which the edit read).

    >>> str(StaleEditError("v_1", "end_frame", base_version=3, current_version=5, yours=12, theirs=14))
    'clip v_1 changed since version 3 (now version 5): end_frame is 14 there, your edit has 12; reload and retry'
    """

    http_status = 409

    def __init__(
        self,
        clip_id: str,
        field: str | None,
        *,
        base_version: int,
        current_version: int,
        yours: Any,
        theirs: Any,
        changed_by: str | None = None,
    ):
        self.clip_id = clip_id
        self.field = field
        self.base_version = base_version
        self.current_version = current_version
        self.yours = yours
        self.theirs = theirs
        self.changed_by = changed_by
        what = f"{field} is {theirs!r} there, your edit has {yours!r}" if field else "it was changed"
        by = f" by {changed_by}" if changed_by else ""
        super().__init__(
            f"clip {clip_id} changed since version {base_version} (now version {current_version}"
            f"{by}): {what}; reload and retry"
        )
