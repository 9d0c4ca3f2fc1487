"""The page's queues that are not clip filters: ``unannotated``, ``disagreement:RUN`` and ``tracks``.

- ``unannotated``: videos without clips and the gaps between clips, longest first (the
  list ``review-queue --unannotated`` prints). Its items are gaps, not clips: each has an
  id ``gap:VIDEO:START`` (clip ids never hold a ``:``) and the page opens the gap's video
  at its first frame. Of the other terms only those a video has apply (``video``, and
  ``person`` / ``camera`` / ``activity`` read from its id); the clip terms are dropped.
- ``disagreement:RUN``: the clips that ``propose`` compared with run RUN, where model and
  annotation disagree most first (``review-queue --disagreement RUN``), with the other
  terms applied as to any clip queue.

- ``tracks``: videos several people annotated whose tracks wait for adjudication, lowest
  agreement (F1@50 of the worst pair) first; a reviewer opens one and presses T.

The first two are offered in the queue menu with their counts: ``unannotated`` always, one
``disagreement`` entry per run that has a comparison.

>>> gap_id({"video_id": "P03_cam01_P03_coffee", "start": 165})
'gap:P03_cam01_P03_coffee:165'
"""

from __future__ import annotations

from collections import Counter
from itertools import combinations
from pathlib import Path
from typing import Any, Mapping, Sequence

import pyarrow.parquet as pq

from ..gaps import unannotated_queue, video_lengths
from ..ids import parse_video_id, split_clip_id
from ..annotate.segmetrics import segment_scores
from ..annotate.consensus import lane_labels
from ..propose.disagree import comparison_path, compared_runs, disagreement_key
from .previews import video_rows
from .queues import FACETS, QueueSpec, facet_counts, matches

#: The terms of a queue that a gap (frames of a video) can meet.
GAP_FIELDS = ("video", "person", "camera", "activity")
_COMPARISONS: dict[str, tuple[tuple[int, int], list[str]]] = {}


def gap_id(gap: Mapping[str, Any]) -> str:
    """The queue id of a gap: ``gap:VIDEO:START``."""
    return f"gap:{gap['video_id']}:{gap['start']}"


def _gap_facets(video_id: str) -> dict[str, str]:
    parts = parse_video_id(video_id)
    out = {"video": video_id}
    if parts is not None:
        out.update(person=parts.person, camera=parts.camera, activity=parts.activity)
    return out


def gap_spec(q: QueueSpec) -> QueueSpec:
    """``q`` with only the terms a gap can meet (see :data:`GAP_FIELDS`)."""
    return QueueSpec(fields={k: v for k, v in q.fields.items() if k in GAP_FIELDS}, unannotated=True)


def unannotated(
    ds: Any, rows: Sequence[Mapping[str, Any]], q: QueueSpec, skip: frozenset[str] = frozenset()
) -> dict[str, Any]:
    """The ``unannotated`` queue for the page: ``ids``, ``gaps`` (id -> gap), ``facets``, ``count``.

    ``rows``: the page's current clip rows (nothing is read again but ``videos.parquet``, cached);
    ``skip``: videos whose gaps are not the viewer's to fill (given to several annotators).
    """
    lengths = video_lengths(ds, video_rows(ds).values())
    items = [g for g in unannotated_queue(ds, clips=list(rows), lengths=lengths) if g["video_id"] not in skip]
    keep = gap_spec(q).fields
    counts: dict[str, Counter] = {f: Counter() for f in (*FACETS, "status")}
    out = []
    for g in items:
        facets = _gap_facets(g["video_id"])
        fails = [k for k, v in keep.items() if facets.get(k) != v]
        for f in ("person", "camera", "activity"):  # each facet counted with its own term replaced
            if f in facets and (not fails or fails == [f]):
                counts[f][facets[f]] += 1
        if not fails:
            out.append(g)
            counts["status"][g["kind"]] += 1
    return {
        "ids": [gap_id(g) for g in out],
        "gaps": {gap_id(g): g for g in out},
        "facets": {f: sorted(c.items()) for f, c in counts.items()},
        "count": len(out),
    }


def _ranked(path: Path) -> list[str]:
    """The clip ids of a run's comparison file, most disagreement first; reread only when it changes."""
    st = path.stat()
    stamp = (st.st_mtime_ns, st.st_size)
    hit = _COMPARISONS.get(str(path))
    if hit is None or hit[0] != stamp:
        items = pq.read_table(path, columns=["clip_id", "action_differs", "bleu4", "confidence"]).to_pylist()
        hit = (stamp, [it["clip_id"] for it in sorted(items, key=disagreement_key)])
        _COMPARISONS[str(path)] = hit
    return hit[1]


def disagreement_rows(ds: Any, run: str, by_id: Mapping[str, Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The current rows (``by_id``: clip id -> row) of the clips run ``run`` was compared on, most disagreement first."""
    return [by_id[cid] for cid in _ranked(comparison_path(ds, run)) if cid in by_id]


def disagreement(ds: Any, st: Any, q: QueueSpec, sets: Mapping[str, Any]) -> dict[str, Any]:
    """The ``disagreement:RUN`` queue for the page: ``ids`` in disagreement order, ``facets``.

    ``st``: the page's state (rows by id); ``sets``: the uncertain / flagged / changed clip
    sets a clip queue is matched with.
    """
    ranked = disagreement_rows(ds, str(q.disagreement), st.by_id)
    return {
        "ids": [str(r["clip_id"]) for r in ranked if matches(r, q, **sets)],
        "facets": facet_counts(ranked, q, **sets),
    }


#: The queue of videos several people annotated that wait for adjudication, lowest agreement first.
TRACKS_QUEUE = "tracks"


def waiting_videos(rows: Sequence[Mapping[str, Any]], lengths: Mapping[str, int | None]) -> list[tuple[str, float]]:
    """Videos with two or more tracks whose tracks are newer than their own clips (none, or
    made before the newest track clip: clip ids are never reused, so a higher ``k`` is newer),
    as ``(video, lowest F1@50 of a pair of its tracks)``, lowest first. ``rows``: every clip."""
    per: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    newest: dict[str, list[int]] = {}
    for r in rows:
        tr = r.get("track")
        per.setdefault(r["video_id"], {}).setdefault(tr or "", []).append(r)
        p = split_clip_id(r["clip_id"])
        k = p[1] if p is not None and p[0] == r["video_id"] else -1
        slot = newest.setdefault(r["video_id"], [-1, -1])  # [own, tracks]
        slot[bool(tr)] = max(slot[bool(tr)], k)
    out = []
    for vid, lanes in per.items():
        names = sorted(t for t in lanes if t)
        if len(names) < 2 or newest[vid][0] > newest[vid][1]:
            continue
        n = max([lengths.get(vid) or 0] + [r["end_frame"] for cs in lanes.values() for r in cs])
        lab = lane_labels({t: lanes[t] for t in names}, n)
        low = min(segment_scores(lab[a], lab[b]).f1(0.5) or 0.0 for a, b in combinations(names, 2))
        out.append((vid, low))
    return sorted(out, key=lambda x: (x[1], x[0]))


def tracks_queue(waiting: list[tuple[str, float]], st: Any, lengths: Mapping[str, int | None]) -> dict[str, Any]:
    """The ``tracks`` queue for the page: an item per waiting video (its first clip in the
    viewer's state, else the whole video as a gap), ``gaps`` for those, ``agreement`` per video."""
    ids, gaps = [], {}
    for vid, _ in waiting:
        mine = st.by_video.get(vid)
        if mine:
            ids.append(mine[0]["clip_id"])
            continue
        n = max([lengths.get(vid) or 0] + [0])
        g = {"video_id": vid, "start": 0, "end": n, "whole_video": True, "frames": n, "kind": "video"}
        ids.append(gap_id(g))
        gaps[gap_id(g)] = g
    return {"ids": ids, "gaps": gaps, "agreement": {v: round(f, 4) for v, f in waiting}}


def menu(
    ds: Any,
    st: Any,
    q: QueueSpec,
    changed: set[str] | None,
    gaps: Mapping[str, Any] | None = None,
    skip: frozenset[str] = frozenset(),
) -> tuple[list[list[str]], dict[str, int]]:
    """The extra queue-menu entries (``unannotated``, a ``disagreement:RUN`` per compared run)
    and their counts, with ``q``'s other terms kept as the clip queues' counts keep them.
    ``st``: the page's state; ``gaps``: :func:`unannotated` of ``q`` when the caller has it."""
    entries = [["unannotated", "unannotated videos and gaps"]]
    counts = {"unannotated": (gaps or unannotated(ds, st.rows, q, skip))["count"]}
    rest = QueueSpec(fields=q.fields, since=q.since)
    plain = not rest.fields and rest.since is None  # every compared clip that still exists counts
    for run in compared_runs(ds):
        key = f"disagreement:{run}"
        entries.append([key, f"disagreement with run {run}"])
        rows = disagreement_rows(ds, run, st.by_id)
        counts[key] = len(rows) if plain else sum(matches(r, rest, changed=changed) for r in rows)
    return entries, counts


__all__ = [
    "gap_id",
    "gap_spec",
    "unannotated",
    "disagreement",
    "disagreement_rows",
    "menu",
    "GAP_FIELDS",
    "TRACKS_QUEUE",
    "waiting_videos",
    "tracks_queue",
]
