"""Assign a review queue's clips, or whole videos, to a team member (``v2c-data assign``).

Apart from the team server (:mod:`.service`): it reads the dataset through the review
service's queues and writes ``team.sqlite``, and needs no server stack, so ``assign`` runs in
the base install.
"""

from __future__ import annotations

import os
from typing import Any

from .. import annotate as an
from ..annotations.tracks import OVERLAP_KEY, overlap_videos
from ..dataset import Dataset
from ..review.service import ReviewService
from .assignments import assign
from .db import TeamDB
from .errors import TeamError
from .tracks import assign_overlap


def _read_queue(ds: Dataset, spec: str | None, by: str | None = None) -> tuple[dict[str, Any], Any, set[str]]:
    """Queue ``spec`` as the review service gives it (``{"ids": []}`` for none), every clip's
    state, and the video ids the dataset knows (its clips' and videos.parquet's)."""
    svc = ReviewService(ds, actor=by)
    try:
        q = svc.queue(spec) if spec is not None else {"ids": []}
        st = svc.full_state()
    finally:
        svc.close()
    known = set(st.by_video)
    if ds.has("videos"):
        known |= set(ds.read("videos").column("video_id").to_pylist())
    return q, st, known


def _refuse_unknown(ds: Dataset, videos: list[str], known: set[str]) -> None:
    unknown = [v for v in videos if v not in known]
    if unknown:
        raise TeamError(
            f"{ds.root}: no video {unknown[0]!r}" + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else "")
        )


def assign_queue(
    dataset: Dataset | str | os.PathLike,
    db: TeamDB,
    name: str,
    *,
    spec: str | None = None,
    videos: list[str] | None = None,
    by: str | None = None,
) -> dict[str, int]:
    """Assign the clips of queue ``spec`` (review's queue specs) and whole ``videos`` to user ``name``.

    A queue of gaps (``unannotated``) assigns the videos the gaps are in: creating a clip in a
    gap needs its video assigned. Returns ``{"clips": n, "videos": m}``; an unknown video is
    refused before anything is written.
    """
    ds = Dataset.coerce(dataset)
    q, _, known = _read_queue(ds, spec, by)
    gaps = q.get("gaps") or {}
    ids = [i for i in q["ids"] if i not in gaps]
    videos = list(videos or []) + [gaps[i]["video_id"] for i in q["ids"] if i in gaps]
    _refuse_unknown(ds, videos, known)
    assign(db, name, clips=ids, videos=videos, by=an.resolve_actor(by))
    return {"clips": len(ids), "videos": len(set(videos))}


def queue_videos(ds: Dataset, spec: str | None, videos: list[str]) -> list[str]:
    """The videos of queue ``spec`` (its clips' and its gaps' videos, in queue order) and ``videos``;
    an unknown video is refused."""
    q, st, known = _read_queue(ds, spec)
    gaps = q.get("gaps") or {}
    out = [gaps[i]["video_id"] if i in gaps else st.by_id[i]["video_id"] for i in q["ids"]]
    _refuse_unknown(ds, videos, known)
    return list(dict.fromkeys(out + list(videos)))


def assign_overlap_queue(
    dataset: Dataset | str | os.PathLike,
    db: TeamDB,
    names: list[str],
    k: int,
    *,
    spec: str | None = None,
    videos: list[str] | None = None,
    by: str | None = None,
) -> dict[str, Any]:
    """Give every video of queue ``spec`` (and ``videos``) to ``k`` of ``names``, balanced
    (:func:`.tracks.assign_overlap`): each works on their own track of it. Returns
    ``{"videos": n, "tracks": {name: new tracks}}``."""
    ds = Dataset.coerce(dataset)
    vids = queue_videos(ds, spec, list(videos or []))
    if not vids:
        raise TeamError(f"{ds.root}: the queue {spec!r} holds no video; nothing to assign")
    new = assign_overlap(db, vids, names, k, by=an.resolve_actor(by))
    with ds.lock():  # the stages read it here: one track of such a video is work in progress, no data
        ds.meta[OVERLAP_KEY] = sorted(overlap_videos(ds.meta) | set(vids))
        ds.save_meta()
    return {"videos": len(vids), "tracks": new}


__all__ = ["assign_queue", "assign_overlap_queue", "queue_videos"]
