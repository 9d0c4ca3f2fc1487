"""``v2c-data info``: what a dataset holds, as a :class:`DatasetInfo` (the CLI renders it).

>>> import tempfile
>>> from v2c_data import Dataset
>>> info = dataset_info(Dataset.create(tempfile.mkdtemp() + "/x"))
>>> info.clips, info.to_dict()["splits"]
(0, {})
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Any

from .dataset import Dataset
from .annotate import current_version, review_progress, tags
from .gaps import unannotated_summary
from .team.progress import team_progress
from .annotate.consensus import consensus_summary, track_agreement
from .annotations.tracks import tracked


@dataclass(frozen=True)
class DatasetInfo:
    """Counts of a dataset; :meth:`to_dict` is what ``info --json`` prints."""

    name: str | None
    path: str
    tool_version: str | None
    clips: int
    videos: int
    videos_indexed: int
    splits: dict[str, int]  # clips per split ("unsplit" for none), by name
    people: int
    cameras: dict[str, int]  # clips per camera
    activities: dict[str, int]  # clips per activity
    vocabulary_size: int
    distinct_commands: int
    action_classes: int
    features: list[str]  # feature sets under features/
    runs: list[str]  # training runs under runs/
    sources: int  # annotation files imported
    version: int = 0  # annotation log version (v2c_data.annotate)
    tags: list[str] = field(default_factory=list)  # named versions
    review: dict[str, Any] = field(default_factory=dict)  # clips per review status, reviewed share
    team: dict[str, Any] = field(default_factory=dict)  # per-person progress (v2c_data.team.progress)
    consensus: dict[str, Any] = field(default_factory=dict)  # tracks: agreement, adjudication (annotate.consensus)
    unannotated: dict[str, int] = field(default_factory=dict)  # videos without clips, gaps, their frames

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def dataset_info(dataset: Dataset | str | os.PathLike) -> DatasetInfo:
    """Counts of videos, clips, splits, people, cameras, activities, vocabulary; features and runs."""
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    clips = ds.read("clips")
    cols = {
        n: clips.column(n).to_pylist()
        for n in ("video_id", "split", "person", "camera", "activity", "command", "action")
    }
    vocab = Counter(w for c in cols["command"] for w in c.split())
    feats_dir, runs_dir = ds.root / "features", ds.root / "runs"
    return DatasetInfo(
        name=ds.meta.get("name"),
        path=str(ds.root),
        tool_version=ds.meta.get("tool_version"),
        clips=clips.num_rows,
        videos=len(set(cols["video_id"])),
        videos_indexed=ds.read("videos").num_rows if ds.has("videos") else 0,
        splits=dict(sorted(Counter(s or "unsplit" for s in cols["split"]).items())),
        people=len({p for p in cols["person"] if p}),
        cameras=dict(sorted(Counter(c for c in cols["camera"] if c).items())),
        activities=dict(sorted(Counter(a for a in cols["activity"] if a).items())),
        vocabulary_size=len(vocab),
        distinct_commands=len(set(cols["command"])),
        action_classes=len({a for a in cols["action"] if a}),
        features=sorted(p.name for p in feats_dir.iterdir() if p.is_dir()) if feats_dir.exists() else [],
        runs=sorted(p.name for p in runs_dir.iterdir() if p.is_dir()) if runs_dir.exists() else [],
        sources=len(ds.meta.get("sources", [])),
        **_annotation_info(ds),
        unannotated=unannotated_summary(ds),
    )


def _annotation_info(ds: Dataset) -> dict[str, Any]:
    """Version, tags and review progress from the annotation log (:mod:`v2c_data.annotate`)."""
    p = review_progress(ds)
    rep = track_agreement(ds) if tracked(ds.read("clips").select(["track"])) else None  # once, for both
    return {
        "version": current_version(ds),
        "tags": sorted(tags(ds)),
        "team": team_progress(ds, rep),
        "consensus": consensus_summary(ds, rep),  # several annotators per video: agreement, adjudication
        "review": {k: p[k] for k in ("unreviewed", "accepted", "rejected", "fixed", "proposed", "reviewed_share")},
    }
