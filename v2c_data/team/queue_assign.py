"""Assign a review queue's clips, or whole videos, to a team member (``v2c-data assign``).

Apart from the team server (:mod:`.service`): it reads the dataset through the review
service's queues and writes ``team.sqlite``, and needs no server stack, so ``assign`` runs in
the base install.
"""

from __future__ import annotations

import os

from .. import annotate as an
from ..dataset import Dataset
from ..review.service import ReviewService
from .assignments import assign
from .db import TeamDB
from .errors import TeamError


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
    svc = ReviewService(ds, actor=by)
    videos = list(videos or [])
    try:
        q = svc.queue(spec) if spec is not None else {"ids": []}
        gaps = q.get("gaps") or {}
        ids = [i for i in q["ids"] if i not in gaps]
        videos += [gaps[i]["video_id"] for i in q["ids"] if i in gaps]
        known = set(svc.state().by_video)
        if ds.has("videos"):
            known |= set(ds.read("videos").column("video_id").to_pylist())
    finally:
        svc.close()
    unknown = [v for v in videos if v not in known]
    if unknown:
        raise TeamError(
            f"{ds.root}: no video {unknown[0]!r}" + (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else "")
        )
    assign(db, name, clips=ids, videos=videos, by=an.resolve_actor(by))
    return {"clips": len(ids), "videos": len(set(videos))}


__all__ = ["assign_queue"]
