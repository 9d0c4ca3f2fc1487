"""Review queues: which clips to look at, in which order, and how many of each kind there are.

A queue is written as comma-separated terms, all of which a clip must meet:

- a review status: ``unreviewed``, ``accepted``, ``rejected``, ``fixed``, ``proposed`` (or ``status:S``);
  ``all`` (or nothing) means every clip;
- ``uncertain``: tag-actions flags the clip's current command for review;
- ``flagged``: ``validate`` reports a problem for the clip (overlap, past the end, ...);
- ``action:NAME``, ``verb:V``, ``person:P``, ``camera:C``, ``activity:A``, ``video:ID``,
  ``split:S``: that column has that value;
- ``since:TAG|VERSION``: the clip changed after that tag or version.

Clips come in video order (video id, start frame), so a reviewer sees neighbours one after
the other. Two queues are not clip filters (:mod:`.worklists` fills them):
``unannotated`` lists videos without clips and gaps between clips, longest first, and
``disagreement:RUN`` the clips a run (``propose``) disagrees with most, most first.

>>> q = parse_queue("unreviewed,action:carry,person:P03")
>>> q.status, q.fields
('unreviewed', {'action': 'carry', 'person': 'P03'})
>>> parse_queue("colour:red")
Traceback (most recent call last):
...
v2c_data.errors.ConfigError: queue term 'colour:red': unknown key 'colour' (use status, action, verb, person, camera, activity, video, split, since, disagreement, or uncertain / flagged / unannotated)
>>> rows = [{"clip_id": "v_1", "video_id": "v", "start_frame": 0, "action": "carry", "status": "unreviewed"},
...         {"clip_id": "v_2", "video_id": "v", "start_frame": 9, "action": "take", "status": "accepted"}]
>>> select(rows, parse_queue("unreviewed"))
['v_1']
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

from ..errors import ConfigError

STATUSES = ("unreviewed", "accepted", "rejected", "fixed", "proposed")
FIELDS = ("action", "verb", "person", "camera", "activity", "video", "split")
FACETS = ("action", "verb", "person", "camera", "activity")
#: The queues the page offers in its first menu, with their labels.
QUEUES = (
    ("all", "all clips"),
    ("unreviewed", "unreviewed"),
    ("uncertain", "uncertain tag-actions"),
    ("flagged", "flagged by validate"),
    ("accepted", "accepted"),
    ("rejected", "rejected"),
    ("fixed", "fixed"),
    ("proposed", "proposed by a run"),
)
_COLUMN = {"video": "video_id"}


@dataclass(frozen=True)
class QueueSpec:
    """A parsed queue; :meth:`text` gives its canonical spelling."""

    status: str | None = None
    uncertain: bool = False
    flagged: bool = False
    fields: dict[str, str] = field(default_factory=dict)
    since: str | None = None
    unannotated: bool = False  # the gaps, not clips
    disagreement: str | None = None  # the run whose disagreement orders the clips

    def text(self) -> str:
        parts = ["unannotated"] * self.unannotated + (
            [f"disagreement:{self.disagreement}"] if self.disagreement else []
        )
        parts += [self.status] if self.status else []
        parts += ["uncertain"] * self.uncertain + ["flagged"] * self.flagged
        parts += [f"{k}:{v}" for k, v in self.fields.items()]
        parts += [f"since:{self.since}"] if self.since else []
        return ",".join(parts)

    @property
    def menu(self) -> str:
        """Which entry of the page's queue menu this queue starts from.

        >>> parse_queue("disagreement:r1,person:P03").menu
        'disagreement:r1'
        """
        if self.unannotated:
            return "unannotated"
        if self.disagreement:
            return f"disagreement:{self.disagreement}"
        return "uncertain" if self.uncertain else "flagged" if self.flagged else self.status or "all"

    def without(self, key: str) -> "QueueSpec":
        return QueueSpec(
            self.status,
            self.uncertain,
            self.flagged,
            {k: v for k, v in self.fields.items() if k != key},
            self.since,
            self.unannotated,
            self.disagreement,
        )


def parse_queue(spec: str | None) -> QueueSpec:
    """Parse a queue spec (see the module docs); ConfigError names a bad term."""
    status, uncertain, flagged, since, unannotated, disagreement = None, False, False, None, False, None
    fields: dict[str, str] = {}
    for raw in (spec or "").split(","):
        term = raw.strip()
        if not term or term == "all":
            continue
        key, sep, value = term.partition(":")
        if not sep:
            if term in STATUSES:
                status = term
            elif term == "unannotated":
                unannotated = True
            elif term in ("uncertain", "flagged"):
                uncertain, flagged = uncertain or term == "uncertain", flagged or term == "flagged"
            else:
                raise ConfigError(
                    f"queue term {term!r}: not a status ({', '.join(STATUSES)}), 'uncertain', "
                    "'flagged', 'unannotated' or KEY:VALUE"
                )
            continue
        if not value:
            raise ConfigError(f"queue term {term!r}: no value after ':'")
        if key == "status":
            if value not in STATUSES:
                raise ConfigError(f"queue term {term!r}: status must be one of {', '.join(STATUSES)}")
            status = value
        elif key == "since":
            since = value
        elif key == "disagreement":
            disagreement = value
        elif key in FIELDS:
            fields[key] = value
        else:
            raise ConfigError(
                f"queue term {term!r}: unknown key {key!r} (use status, {', '.join(FIELDS)}, since, "
                "disagreement, or uncertain / flagged / unannotated)"
            )
    if unannotated and disagreement:
        raise ConfigError("queue: 'unannotated' lists frames without clips, 'disagreement' lists clips: choose one")
    return QueueSpec(status, uncertain, flagged, fields, since, unannotated, disagreement)


def matches(
    row: Mapping[str, Any],
    q: QueueSpec,
    *,
    uncertain: set[str] | None = None,
    flagged: set[str] | None = None,
    changed: set[str] | None = None,
) -> bool:
    """Does one clip row (with its review ``status``) meet every term of ``q``?"""
    if q.status and row.get("status", "unreviewed") != q.status:
        return False
    cid = row["clip_id"]
    if q.uncertain and cid not in (uncertain or set()):
        return False
    if q.flagged and cid not in (flagged or set()):
        return False
    if q.since is not None and cid not in (changed or set()):
        return False
    return all(str(row.get(_COLUMN.get(k, k))) == v for k, v in q.fields.items())


def select(rows: Sequence[Mapping[str, Any]], q: QueueSpec, **sets: set[str] | None) -> list[str]:
    """Clip ids of ``rows`` in ``q``, in video order."""
    hit = [r for r in rows if matches(r, q, **sets)]
    hit.sort(key=lambda r: (str(r["video_id"]), int(r["start_frame"]), str(r["clip_id"])))
    return [str(r["clip_id"]) for r in hit]


def _failing(row: Mapping[str, Any], q: QueueSpec, unc: set[str], flg: set[str], changed: set[str] | None) -> list[str]:
    """The terms of ``q`` that ``row`` does not meet (facet terms by their key)."""
    out = [k for k, v in q.fields.items() if str(row.get(_COLUMN.get(k, k))) != v]
    if q.status and row.get("status", "unreviewed") != q.status:
        out.append("status")
    cid = row["clip_id"]
    if (
        (q.uncertain and cid not in unc)
        or (q.flagged and cid not in flg)
        or (q.since is not None and cid not in (changed or set()))
    ):
        out.append("other")
    return out


def facet_counts(
    rows: Iterable[Mapping[str, Any]],
    q: QueueSpec,
    *,
    uncertain: set[str] | None = None,
    flagged: set[str] | None = None,
    changed: set[str] | None = None,
) -> dict[str, list[tuple[str, int]]]:
    """Per facet, its values and how many clips each would give with that facet's term replaced (one pass)."""
    counts: dict[str, Counter] = {f: Counter() for f in (*FACETS, "status")}
    unc, flg = uncertain or set(), flagged or set()
    for r in rows:
        fails = _failing(r, q, unc, flg, changed)
        if len(fails) > 1:
            continue
        for f in counts:
            if (not fails or fails == [f]) and (f == "status" or r.get(f) is not None):
                counts[f][str(r.get(f, "unreviewed") if f == "status" else r.get(f))] += 1
    return {f: sorted(c.items()) for f, c in counts.items()}


def queue_counts(
    rows: Sequence[Mapping[str, Any]],
    q: QueueSpec,
    *,
    uncertain: set[str] | None = None,
    flagged: set[str] | None = None,
    changed: set[str] | None = None,
) -> dict[str, int]:
    """How many clips each entry of :data:`QUEUES` would hold with the other terms of ``q`` kept (one pass)."""
    rest = QueueSpec(None, False, False, q.fields, q.since)
    unc, flg = uncertain or set(), flagged or set()
    out = Counter({name: 0 for name, _ in QUEUES})
    for r in rows:
        if not matches(r, rest, changed=changed):
            continue
        out["all"] += 1
        out[str(r.get("status", "unreviewed"))] += 1
        out["uncertain"] += r["clip_id"] in unc
        out["flagged"] += r["clip_id"] in flg
    return {name: out[name] for name, _ in QUEUES}


__all__ = ["QueueSpec", "parse_queue", "matches", "select", "facet_counts", "queue_counts", "QUEUES", "STATUSES"]
