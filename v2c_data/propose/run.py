"""``v2c-data propose``: clips for what is not annotated yet, proposed by a trained run.

For every gap of the chosen videos (:mod:`v2c_data.gaps`: whole videos without clips, and
the frames between clips) the run's CNN computes features every ``every`` frames
(:mod:`.frames`), a boundary detector cuts the gap into clips (:mod:`.boundaries`: change
points or a learnt boundary model, fitted on the dataset's annotated videos; ``auto``
measures both on held-out annotated videos and keeps the better), and each clip gets the
command and action ``predict`` gives for it (the clip's frames sampled and fed through the
same CNN as the run's feature set). Each video's proposals are one logged batch: clips with
review status ``proposed``, reviewer and actor ``model:<run>``.

Resumable and idempotent: a video is committed as soon as it is done, and a proposal covers
its gap, so a rerun proposes only for gaps still open (no duplicates). Refused, before any
work: a run whose action classes are not the dataset's, whose vocabulary misses most of
the dataset's words (a run of another dataset), or whose feature set changed since it was
trained.
"""

from __future__ import annotations

import json
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..annotations.proposed import proposed_ids
from ..annotate.consequences import retag
from ..annotate.rules import normalise_command
from ..annotations.common import make_record
from ..constants import CHECKPOINT_DEFAULT
from ..dataset import Dataset
from ..errors import ConfigError, V2CError
from ..features.plan import video_paths
from ..fsutil import atomic_write_bytes
from ..gaps import Gap, clip_gaps, find_gaps, video_lengths
from ..journal.events import REVIEW_OPERATION, Change
from ..journal.live import live
from ..journal.log import default_actor
from ..model.predict import Predictor, load_predictor, store_backbone, video_features
from ..progress import ProgressFn, reporter
from ..records import PROPOSED_FORMAT
from .boundaries import METHODS, Detector, Track, choose_detector
from .runs import run_dir_for
from .frames import ensure_frame_features, frame_set_name, frame_settings, read_frame_features

#: share of the dataset's command words the run must know (below: a run of another dataset)
MIN_VOCAB_COVERAGE = 0.5
_STATE_KEYS = ("tool_version", "complete", "clips", "failed", "precision_choice")


@dataclass
class ProposeResult:
    """What :func:`propose` did."""

    run: str
    actor: str
    frame_set: str
    detector: dict[str, Any] = field(default_factory=dict)
    videos_done: int = 0
    gaps: int = 0
    proposed: list[str] = field(default_factory=list)  # new clip ids
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (video id, why)
    seconds: float = 0.0


def check_run(ds: Dataset, pr: Predictor, run: str) -> None:
    """Refuse a run that does not fit the dataset (classes, vocabulary, feature set); see the module docs."""
    classes = pr.conf.get("classes") or []
    names = sorted(ds.read("actions").column("name").to_pylist())
    if classes and sorted(c for c in classes if not c.startswith("class-")) != names:
        extra = sorted(set(classes) - set(names))[:5]
        raise ConfigError(
            f"run {run}: its {len(classes)} action classes are not the dataset's {len(names)} "
            f"({', '.join(extra) or 'other names'} ...): the actions changed since it was trained; "
            "train the run again"
        )
    words = Counter(w for c in ds.read("clips").column("command").to_pylist() for w in c.split())
    known = sum(n for w, n in words.items() if w in pr.vocab.index)
    if words and known / sum(words.values()) < MIN_VOCAB_COVERAGE:
        missing = [w for w, _ in words.most_common() if w not in pr.vocab.index][:5]
        raise ConfigError(
            f"run {run}: its vocabulary knows {known / sum(words.values()):.0%} of the dataset's words "
            f"(not: {', '.join(missing)}): it was trained on other data; train one on this dataset"
        )
    then = {k: v for k, v in (pr.conf.get("features") or {}).items() if k not in _STATE_KEYS}
    now = {k: v for k, v in pr.store.meta.items() if k not in _STATE_KEYS}
    if then != now:
        diff = sorted(k for k in set(then) | set(now) if then.get(k) != now.get(k))
        raise ConfigError(
            f"run {run}: feature set {pr.store.meta.get('name')} changed since the run was trained "
            f"({', '.join(diff)}); train the run again"
        )


def _proposal_rows(
    ds: Dataset,
    video_id: str,
    segs: list[tuple[int, int]],
    commands: list[tuple[str, str | None]],
    new_ids: Sequence[str],
) -> list[dict[str, Any]]:
    """Clip rows of the proposals, named ``new_ids`` (fresh ids of the video: past every k it ever
    had); the action is tag-actions' for the command when the dataset was tagged so, else the run's."""
    tags = retag(ds, sorted({c for c, _ in commands}))
    ids = {r["name"]: r["action_id"] for r in ds.read("actions").select(["name", "action_id"]).to_pylist()}
    rows = []
    for i, ((s, e), (cmd, action)) in enumerate(zip(segs, commands)):
        cid = new_ids[i]
        row = make_record(
            clip_id=cid,
            video_id=video_id,
            start=s,
            end=e,
            command=cmd,
            split=None,
            fmt=PROPOSED_FORMAT,
            file=PROPOSED_FORMAT,
            line=0,
        ).to_row()
        row["released_split"] = None
        row.update(tags.get(cmd) or {"action": action, "action_id": ids.get(action) if action else None})
        rows.append(row)
    return rows


def _commit_video(
    ds: Dataset,
    video_id: str,
    length: int,
    proposals: list[tuple[tuple[int, int], tuple[str, str | None]]],
    actor: str,
    run: str,
) -> list[str]:
    """One batch: the proposals of one video that still lie in a gap (someone may have annotated meanwhile)."""
    with ds.lock():
        clips = ds.read("clips").select(["clip_id", "video_id", "start_frame", "end_frame"]).to_pylist()
        mine = [r for r in clips if r["video_id"] == video_id]
        free = clip_gaps([(r["start_frame"], r["end_frame"]) for r in mine], length, video_id)
        ok = [(seg, c) for seg, c in proposals if any(g.start <= seg[0] and seg[1] <= g.end for g in free)]
        if not ok:
            return []
        rows = _proposal_rows(
            ds, video_id, [s for s, _ in ok], [c for _, c in ok], live(ds.root).fresh_clip_ids(video_id, len(ok))
        )
        changes = [Change(r["clip_id"], "create", None, None, r) for r in rows]
        for r in rows:
            changes += [
                Change(r["clip_id"], REVIEW_OPERATION, "status", "unreviewed", "proposed"),
                Change(r["clip_id"], REVIEW_OPERATION, "reviewer", None, actor),
            ]
        ds.commit(changes, command="propose", actor=default_actor(actor), reason=f"proposed by run {run}")
        return [r["clip_id"] for r in rows]


def _command(text: str) -> str:
    try:
        return normalise_command(text)
    except V2CError:  # an empty or odd generation: still a clip to look at
        return "garbage"


@dataclass
class _Job:
    ds: Dataset
    pr: Predictor
    backbone: Any
    device: Any
    paths: dict[str, tuple[Path | None, str | None]]
    lengths: dict[str, int | None]
    frame_set: str


def _fit_tracks(job: _Job, fit_videos: int, proposed: set[str]) -> list[Track]:
    """The annotated videos the detectors learn from (clips a run proposed are not truth)."""
    per: dict[str, list[tuple[int, int]]] = {}
    for r in job.ds.read("clips").select(["clip_id", "video_id", "start_frame", "end_frame", "track"]).to_pylist():
        if r["clip_id"] not in proposed and r["track"] is None:  # an annotator's track overlaps the others
            per.setdefault(r["video_id"], []).append((r["start_frame"], r["end_frame"]))
    vids = [v for v in sorted(per) if len(per[v]) >= 2 and job.lengths.get(v) and job.paths.get(v, (None,))[0]]
    return [Track(v, np.zeros(0), np.zeros((0, 1)), sorted(per[v])) for v in vids[:fit_videos]]


def propose(
    dataset: Dataset | str | os.PathLike,
    run: str | os.PathLike,
    *,
    videos: Sequence[str] | None = None,
    every: int = 4,
    method: str = "auto",
    checkpoint: str = CHECKPOINT_DEFAULT,
    device: str = "cpu",
    backbone: Any = None,
    weights: str | os.PathLike | None = None,
    fit_videos: int = 20,
    min_frames: int | None = None,
    progress: ProgressFn | None = None,
) -> ProposeResult:
    """Propose clips for the gaps of ``videos`` (default: every indexed video) with the run ``run``.

    See the module docs. ``every``: the frame step of the boundary features; ``method``:
    ``auto``, ``changepoint`` or ``model``; ``fit_videos``: at most this many annotated
    videos fit the detector; ``min_frames``: smaller gaps are left alone (default
    ``2 * every``); ``backbone``/``weights``: as for :func:`v2c_data.model.predict.predict`.
    """
    t0 = time.monotonic()
    ds = Dataset.coerce(dataset)
    if method not in ("auto", *METHODS):
        raise ConfigError(f"method must be auto, {', '.join(METHODS)}")
    if every < 1:
        raise ConfigError("every must be at least 1 frame")
    rdir = run_dir_for(ds, run)
    name = rdir.name
    pr = load_predictor(rdir, checkpoint, device)
    check_run(ds, pr, name)
    bb = store_backbone(pr.store.meta, backbone, weights)
    lengths = video_lengths(ds)
    if videos is not None:
        unknown = sorted(set(videos) - set(lengths))
        if unknown:
            raise ConfigError(
                f"{ds.root}: no indexed, readable video {', '.join(unknown[:5])} (add-videos registers one)"
            )
    gaps = find_gaps(ds, videos=videos, min_frames=min_frames or 2 * every)
    # a video several people annotate is theirs: a proposal in it would stand in for their tracks
    tracked = {r["video_id"] for r in ds.read("clips").select(["video_id", "track"]).to_pylist() if r["track"]}
    gaps = [g for g in gaps if g.video_id not in tracked]
    res = ProposeResult(name, f"model:{name}", frame_set_name(pr.conf["train"]["features"], every))
    res.gaps = len(gaps)
    proposed = proposed_ids(ds)
    all_vids = sorted({g.video_id for g in gaps} | set(lengths))
    job = _Job(ds, pr, bb, pr.device, video_paths(ds, all_vids, None, "auto", "ch0"), lengths, res.frame_set)
    tracks = _fit_tracks(job, fit_videos, proposed)
    targets = sorted({g.video_id for g in gaps if job.paths[g.video_id][0] is not None})
    res.skipped += [(v, job.paths[v][1] or "no file") for v in sorted({g.video_id for g in gaps}) if v not in targets]
    if not targets:
        res.seconds = time.monotonic() - t0
        return res
    settings = frame_settings({**pr.store.meta, "name": pr.conf["train"]["features"]}, every)
    rep = reporter("propose", progress, unit="videos")
    rep.start(
        len(tracks) + 2 * len(targets),
        message=f"{len(targets)} video(s) with gaps; {len(tracks)} annotated video(s) to fit the boundary detector",
    )
    todo = [(t.video_id, job.paths[t.video_id][0], int(lengths[t.video_id])) for t in tracks] + [
        (v, job.paths[v][0], int(lengths[v])) for v in targets
    ]
    ensure_frame_features(
        ds,
        res.frame_set,
        settings,
        todo,
        backbone=bb,
        device=pr.device,  # type: ignore[arg-type]
        advance=lambda v: rep.advance(item=f"features {v}"),
    )
    for t in tracks:
        t.frames, t.feats = read_frame_features(ds, res.frame_set, t.video_id, int(lengths[t.video_id]))
    det = _detector(tracks, method, every)
    res.detector = det.to_json()
    _save_choice(rdir, det)
    for v in targets:
        vg = [g for g in gaps if g.video_id == v]
        new = _propose_video(job, det, v, vg, res.actor, name)
        res.proposed += new
        res.videos_done += 1
        rep.advance(item=v, metrics={"proposed": len(res.proposed)})
    rep.finish(metrics={"proposed": len(res.proposed)})
    res.seconds = time.monotonic() - t0
    return res


def _detector(tracks: list[Track], method: str, every: int) -> Detector:
    if not tracks:  # nothing annotated to learn from: change points with a middle penalty
        return Detector("changepoint", penalty=1.0, min_len=every, scores={"note": "no annotated video to fit on"})
    lens = sorted(e - s for t in tracks for s, e in t.clips)
    min_len = max(1, int(lens[len(lens) // 20]) if lens else every)
    return choose_detector(tracks, method, min_len)


def _save_choice(rdir: Path, det: Detector) -> None:
    d = det.to_json()
    atomic_write_bytes(rdir / "propose-detector.json", (json.dumps(d, indent=2, sort_keys=True) + "\n").encode())


def _propose_video(job: _Job, det: Detector, video_id: str, gaps: list[Gap], actor: str, run: str) -> list[str]:
    path, length = job.paths[video_id][0], int(job.lengths[video_id] or 0)
    frames, feats = read_frame_features(job.ds, job.frame_set, video_id, length)
    proposals = []
    for g in gaps:
        for s, e in det.segments(frames, feats, g.start, g.end):
            x, mask = video_features(path, s, e, job.pr.store.meta, job.backbone, device=job.device)  # type: ignore[arg-type]
            command, _, action, _ = job.pr(x, mask)
            cmd = _command(command)
            proposals.append(((s, e), (cmd, action if cmd == command else list(job.pr.resolve_action([cmd]))[0])))
    return _commit_video(job.ds, video_id, length, proposals, actor, run)


__all__ = ["propose", "ProposeResult", "check_run", "run_dir_for", "MIN_VOCAB_COVERAGE"]
