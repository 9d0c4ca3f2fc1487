"""The page's two queues that are not clip filters: ``unannotated`` and ``disagreement:RUN``.

- ``unannotated``: videos without clips and the gaps between clips, longest first (the
  list ``review-queue --unannotated`` prints). Its items are gaps, not clips: each has an
  id ``gap:VIDEO:START`` (clip ids never hold a ``:``) and the page opens the gap's video
  at its first frame. Of the other terms only those a video has apply (``video``, and
  ``person`` / ``camera`` / ``activity`` read from its id); the clip terms are dropped.
- ``disagreement:RUN``: the clips that ``propose`` compared with run RUN, where model and
  annotation disagree most first (``review-queue --disagreement RUN``), with the other
  terms applied as to any clip queue.

Both are offered in the queue menu with their counts: ``unannotated`` always, one
``disagreement`` entry per run that has a comparison.

>>> gap_id({"video_id": "P03_cam01_P03_coffee", "start": 165})
'gap:P03_cam01_P03_coffee:165'
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Mapping, Sequence

import pyarrow.parquet as pq

from ..gaps import unannotated_queue, video_lengths
from ..ids import parse_video_id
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


def unannotated(ds: Any, rows: Sequence[Mapping[str, Any]], q: QueueSpec) -> dict[str, Any]:
    """The ``unannotated`` queue for the page: ``ids``, ``gaps`` (id -> gap), ``facets``, ``count``.

    ``rows``: the page's current clip rows (nothing is read again but ``videos.parquet``, cached).
    """
    lengths = video_lengths(ds, video_rows(ds).values())
    items = unannotated_queue(ds, clips=list(rows), lengths=lengths)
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


def menu(
    ds: Any, st: Any, q: QueueSpec, changed: set[str] | None, gaps: Mapping[str, Any] | None = None
) -> tuple[list[list[str]], dict[str, int]]:
    """The extra queue-menu entries (``unannotated``, a ``disagreement:RUN`` per compared run)
    and their counts, with ``q``'s other terms kept as the clip queues' counts keep them.
    ``st``: the page's state; ``gaps``: :func:`unannotated` of ``q`` when the caller has it."""
    entries = [["unannotated", "unannotated videos and gaps"]]
    counts = {"unannotated": (gaps or unannotated(ds, st.rows, q))["count"]}
    rest = QueueSpec(fields=q.fields, since=q.since)
    plain = not rest.fields and rest.since is None  # every compared clip that still exists counts
    for run in compared_runs(ds):
        key = f"disagreement:{run}"
        entries.append([key, f"disagreement with run {run}"])
        rows = disagreement_rows(ds, run, st.by_id)
        counts[key] = len(rows) if plain else sum(matches(r, rest, changed=changed) for r in rows)
    return entries, counts


__all__ = ["gap_id", "gap_spec", "unannotated", "disagreement", "disagreement_rows", "menu", "GAP_FIELDS"]
