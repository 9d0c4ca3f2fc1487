"""Per-person progress of a team, from the audit log, the review states and the assignments.

For every user of ``team.sqlite``:

- ``role``, ``assigned``: clips assigned now (directly, or by video);
- ``annotated``: distinct clips the user changed (edit, split, merge, create ...), and of
  those how many are now ``annotated_accepted`` / ``annotated_rejected`` (the second stage);
- ``reviewed``: distinct clips the user set a review status on, and how many stand
  ``accepted`` / ``rejected`` by them now;
- ``median_seconds_per_clip``: the median time between two successive batches of the user
  on different clips, leaving out pauses longer than ten minutes (None before two batches).

>>> from v2c_data.examples import example_dataset
>>> from v2c_data import annotate as an
>>> from .db import TeamDB
>>> from .users import add_user
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\nv_2\\n9 20\\nwait\\n\\n")
>>> _ = add_user(TeamDB(root), "ann", "annotator", "pa55word!")
>>> _ = an.edit_clip(root, "v_1", end=8, base_version=1, actor="ann", reason="r")
>>> _ = an.accept(root, "v_1", base_version=2, actor="rita")
>>> p = team_progress(root)["ann"]
>>> p["annotated"], p["annotated_accepted"], p["reviewed"]
(1, 1, 0)
"""

from __future__ import annotations

import os
import statistics
from datetime import datetime
from typing import Any

from .. import annotate as an
from ..annotate.consensus import TrackReport, annotator_figures, track_agreement
from ..dataset import Dataset
from .assignments import assigned_clips
from .db import TeamDB
from .users import list_users

PAUSE = 600.0  # seconds: a longer gap between two batches is a break, not time spent on a clip
NOT_WORK = ("import",)


def _median_gap(batches: list[tuple[float, str]]) -> float | None:
    """Median seconds between successive ``(time, clip)`` batches on different clips, breaks left out."""
    batches.sort()
    gaps = [b[0] - a[0] for a, b in zip(batches, batches[1:]) if b[1] != a[1] and 0 <= b[0] - a[0] <= PAUSE]
    return round(statistics.median(gaps), 2) if gaps else None


def team_progress(
    dataset: Dataset | str | os.PathLike, agreement: TrackReport | None = None
) -> dict[str, dict[str, Any]]:
    """``user name -> counts`` (see the module docs); empty when the dataset has no team database.
    ``agreement``: the dataset's :func:`~v2c_data.annotate.consensus.track_agreement`, when the
    caller has it (``info`` does), so it is computed once."""
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    db = TeamDB(ds.root)
    if not db.exists():
        return {}
    users = list_users(db)
    names = {u.name for u in users}
    clips = ds.read("clips").select(["clip_id", "video_id"]).to_pylist()
    video_of = {r["clip_id"]: r["video_id"] for r in clips}
    reviews = {r["clip_id"]: r for r in an.read_reviews(ds).to_pylist()}
    annotated: dict[str, set[str]] = {n: set() for n in names}
    reviewed: dict[str, set[str]] = {n: set() for n in names}
    batches: dict[str, dict[str, tuple[float, str]]] = {n: {} for n in names}
    for e in an.history(ds):
        if e.actor not in names or e.operation in NOT_WORK:
            continue
        (reviewed if e.is_review else annotated)[e.actor].add(e.clip_id)
        batches[e.actor].setdefault(e.batch_id, (datetime.fromisoformat(e.time).timestamp(), e.clip_id))
    out: dict[str, dict[str, Any]] = {}
    for u in users:
        mine = annotated[u.name] & set(video_of)
        status = [(reviews.get(c) or {}).get("status") for c in mine]
        by_me = [r for c, r in reviews.items() if c in video_of and r.get("reviewer") == u.name]
        out[u.name] = {
            "role": u.role,
            "assigned": len(assigned_clips(db, u.id, video_of)),
            "annotated": len(mine),
            "annotated_accepted": status.count("accepted"),
            "annotated_rejected": status.count("rejected"),
            "reviewed": len(reviewed[u.name]),
            "accepted": sum(r.get("status") == "accepted" for r in by_me),
            "rejected": sum(r.get("status") == "rejected" for r in by_me),
            "median_seconds_per_clip": _median_gap(list(batches[u.name].values())),
        }
    if clips and ds.read("clips").column("track").null_count < len(clips):
        # several annotators per video: each one's agreement with the others and with the result
        figures = annotator_figures(agreement or track_agreement(ds))
        for name, row in out.items():
            f = figures.get(name, {})
            row.update(tracks=f.get("tracks", 0), **{k: f.get(k) for k in AGREEMENT_COLUMNS})
    return out


#: The agreement figures a person's row gains when videos have tracks (annotate.consensus).
AGREEMENT_COLUMNS = ("f1@50_others", "edit_others", "f1@50_adjudicated", "edit_adjudicated")

__all__ = ["team_progress", "AGREEMENT_COLUMNS"]
