"""A JSON cache of verb-extraction results, keyed by tagger, model version and command.

The file lives inside the dataset (``cache/tag-actions.json``), is plain JSON (never
pickle), and is written atomically. Results are grouped under a key naming the backend,
its model and model version, and the extraction rules
(:func:`v2c_data.actions.rules.extractor_signature`); a new model version or new rules
simply start a new group, so a stale result is never reused. A damaged or foreign file
is ignored (and replaced on save), never trusted.

>>> import tempfile, pathlib
>>> c = TagCache(pathlib.Path(tempfile.mkdtemp()) / "cache.json")
>>> len(c)
0
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterable

from ..fsutil import atomic_write_bytes
from .rules import VerbResult, extractor_signature
from .taggers import Tagger

CACHE_FORMAT = "v2c-data tag cache"
CACHE_VERSION = 1
#: Groups kept in the file; the least recently written beyond this are dropped.
MAX_GROUPS = 8


def cache_key(tagger: Tagger) -> str:
    """``backend|model|model version|extraction rules``."""
    return f"{tagger.name}|{tagger.model}|{tagger.model_version}|{extractor_signature()}"


class TagCache:
    """Verb results per (tagger key, command). Load with the constructor, :meth:`save` when done."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.groups: dict[str, dict[str, dict]] = {}
        self.dirty = False
        self.ignored_reason: str | None = None
        self.hits = 0
        self.misses = 0
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            self.ignored_reason = f"{self.path}: unreadable cache ignored ({e})"
            return
        if not isinstance(data, dict) or data.get("format") != CACHE_FORMAT or data.get("version") != CACHE_VERSION:
            self.ignored_reason = f"{self.path}: not a v2c-data tag cache of version {CACHE_VERSION}; ignored"
            return
        groups = data.get("groups")
        if isinstance(groups, dict):
            self.groups = {k: v for k, v in groups.items() if isinstance(v, dict)}

    def __len__(self) -> int:
        return sum(len(g) for g in self.groups.values())

    def lookup(self, tagger: Tagger, commands: Iterable[str]) -> dict[str, VerbResult]:
        """Cached :class:`~v2c_data.actions.rules.VerbResult` of each command that has one."""
        group = self.groups.get(cache_key(tagger), {})
        out = {}
        for c in commands:
            d = group.get(c)
            if d is None:
                self.misses += 1
                continue
            try:
                r = VerbResult.from_dict(d)
                if r.command != c:
                    raise ValueError(f"cache entry for {c!r} is for {r.command!r}")
            except (TypeError, ValueError, KeyError):  # an entry of another shape: tag again
                self.misses += 1
                continue
            out[c] = r
            self.hits += 1
        return out

    def store(self, tagger: Tagger, results: Iterable[VerbResult]) -> None:
        key = cache_key(tagger)
        group = self.groups.pop(key, {})
        for r in results:
            group[r.command] = r.to_dict()
            self.dirty = True
        self.groups[key] = group  # most recently written last
        while len(self.groups) > MAX_GROUPS:
            self.groups.pop(next(iter(self.groups)))

    def save(self) -> bool:
        """Write the file atomically when something changed; True when written."""
        if not self.dirty:
            return False
        data = {
            "format": CACHE_FORMAT,
            "version": CACHE_VERSION,
            "groups": {k: dict(sorted(v.items())) for k, v in self.groups.items()},
        }
        atomic_write_bytes(self.path, (json.dumps(data, indent=0, sort_keys=False) + "\n").encode())
        self.dirty = False
        return True
