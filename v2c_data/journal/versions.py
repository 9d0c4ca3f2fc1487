"""Versions of the logged manifests: the state at any version, named versions, diffs.

The version is the number of batches in the log: every change advances it by one. The
state at version ``v`` comes from the snapshot at version ``s``: events ``s < e <= v``
replayed forwards when ``v > s``, or events ``v < e <= s`` undone backwards when
``v < s`` (events keep old values, so no older snapshot is needed). A **version name**
(``v-fixed``; the CLI calls it a tag) names one version for good.
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa

from ..errors import ConfigError, DatasetError
from ..fsutil import atomic_write_bytes
from ..ids import id_problem
from .events import Event
from .log import log_dir, read_events, read_head
from .replay import apply_events, inverse
from .snapshot import read_snapshot


def head_version(root: Path) -> int:
    """The number of batches committed (0 before the first)."""
    return read_head(root).version


def state_at(root: Path, name: str, version: int) -> pa.Table:
    """The ``clips`` or ``reviews`` table as it was at ``version`` (from the snapshot and the log)."""
    table, snap = read_snapshot(root, name)
    if version == snap:
        return table
    if version > snap:
        return apply_events(table, read_events(root, after=snap, upto=version), name)
    return apply_events(table, inverse(read_events(root, after=version, upto=snap)), name)


# -- version names (tags) ---------------------------------------------------------------------
def _names_path(root: Path) -> Path:
    return log_dir(root) / "tags.json"


def version_names(root: Path) -> dict[str, dict[str, Any]]:
    """Named versions: ``{name: {"version", "actor", "time"}}``."""
    p = _names_path(root)
    if not p.exists():
        return {}
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"{p}: not valid JSON ({e})") from None


def name_version(root: Path, name: str, version: int, *, actor: str) -> int:
    """Record ``name`` for ``version`` (the caller holds the lock); a name is never moved."""
    bad = id_problem(name, "tag name")
    if bad:
        raise ConfigError(bad)
    if name.isdigit():
        raise ConfigError(f"tag name {name!r} is a number; use a name such as v1-fixed")
    names = version_names(root)
    old = names.get(name)
    if old is not None:
        if old["version"] == version:
            return version
        raise ConfigError(f"tag {name} already names version {old['version']}; tags are never moved")
    names[name] = {
        "version": version,
        "actor": actor,
        "time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    log_dir(root).mkdir(exist_ok=True)
    atomic_write_bytes(_names_path(root), (json.dumps(names, indent=1, sort_keys=True) + "\n").encode())
    return version


def resolve_version(root: Path, ref: int | str) -> int:
    """A version number from a number, ``"12"``, ``"v12"`` or a version name."""
    head = head_version(root)
    if isinstance(ref, str):
        t = version_names(root).get(ref)
        if t is not None:
            return int(t["version"])
        s = ref[1:] if ref[:1] in ("v", "V") and ref[1:].isdigit() else ref
        if not s.isdigit():
            known = ", ".join(sorted(version_names(root))) or "none"
            raise ConfigError(f"{root}: no tag or version {ref!r} (tags: {known})")
        ref = int(s)
    if not 0 <= ref <= head:
        raise ConfigError(f"{root}: version {ref} does not exist (versions 0..{head})")
    return ref


# -- diff -----------------------------------------------------------------------------------
@dataclass
class VersionDiff:
    """Clips added, removed and changed (field -> (old, new)) between versions ``a`` and ``b``."""

    a: int
    b: int
    added: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    changed: dict[str, dict[str, tuple[Any, Any]]] = field(default_factory=dict)
    reviews: dict[str, dict[str, tuple[Any, Any]]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "a": self.a,
            "b": self.b,
            "added": self.added,
            "removed": self.removed,
            "changed": {c: {f: list(v) for f, v in fs.items()} for c, fs in self.changed.items()},
            "reviews": {c: {f: list(v) for f, v in fs.items()} for c, fs in self.reviews.items()},
        }


def _net(events: list[Event]) -> tuple[dict[str, Any], dict[str, dict[str, list[Any]]]]:
    """Per clip: whether it existed before / after, and first-old / last-new per field."""
    exist: dict[str, list[bool]] = {}
    vals: dict[str, dict[str, list[Any]]] = {}
    for e in events:
        ex = exist.setdefault(e.clip_id, [e.kind != "create", e.kind != "delete"])
        ex[1] = e.kind != "delete"
        fs = vals.setdefault(e.clip_id, {})
        if e.kind == "set":
            fs.setdefault(e.field, [e.old, e.new])[1] = e.new
        else:
            row_old = e.old if e.kind == "delete" else None
            row_new = e.new if e.kind == "create" else None
            for k in set(row_old or {}) | set(row_new or {}):
                if k == "clip_id":
                    continue
                pair = fs.setdefault(k, [(row_old or {}).get(k), None])
                pair[1] = (row_new or {}).get(k)
    return exist, vals


def diff(root: Path, a: int | str, b: int | str) -> VersionDiff:
    """What changed from version ``a`` to ``b`` (numbers or names), from the log alone.

    Reads only the events between the two versions, never the whole dataset.
    """
    va, vb = resolve_version(root, a), resolve_version(root, b)
    lo, hi = min(va, vb), max(va, vb)
    events = read_events(root, after=lo, upto=hi)
    if va > vb:
        events = inverse(events)
    out = VersionDiff(va, vb)
    clip_ev = [e for e in events if not e.is_review]
    exist, vals = _net(clip_ev)
    for cid in sorted(exist):
        before, after = exist[cid]
        if not before and after:
            out.added.append(cid)
        elif before and not after:
            out.removed.append(cid)
        elif before and after:
            ch = {f: (o, n) for f, (o, n) in sorted(vals[cid].items()) if o != n}
            if ch:
                out.changed[cid] = ch
    _, rvals = _net([e for e in events if e.is_review])
    for cid in sorted(rvals):
        ch = {f: (o, n) for f, (o, n) in sorted(rvals[cid].items()) if o != n}
        if ch:
            out.reviews[cid] = ch
    return out
