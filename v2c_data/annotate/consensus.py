"""Several annotators on one video: their agreement, and the adjudicated result.

Each annotator's clips of a video are a **track** (``track`` column = their name; see
:mod:`v2c_data.annotations.tracks` for which clips are the data). :func:`track_agreement`
measures every pair of tracks of each video with the field's metrics (segmental F1@10/25/50,
Edit, frame accuracy: :mod:`.segmetrics`) and the commands of matched segments (exact,
verb, BLEU), per video, per pair, per annotator (against the others and against the
adjudicated clips). :func:`adjudicate` commits a reviewer's choice as the video's own clips
(track null), in one audited batch that names the tracks it took from; the tracks stay.

>>> from v2c_data.examples import example_dataset
>>> from v2c_data import annotate as an
>>> root = example_dataset("v_1\\n0 30\\nwait\\n\\n")
>>> for who, cuts in (("ana", [(0, 10), (10, 30)]), ("ben", [(0, 12), (12, 30)])):
...     for s, e in cuts:
...         _ = an.add_clip(root, video_id="v", start=s, end=e, command="wait", track=who, actor=who, reason="r")
>>> rep = track_agreement(root)
>>> rep.pairs[("v", "ana", "ben")].segmental.to_json()["f1@50"], rep.disagreement()[0][0]
(100.0, 'v')
>>> r = adjudicate(root, "v", [{"start_frame": 0, "end_frame": 10, "command": "wait", "track": "ana"},
...                            {"start_frame": 10, "end_frame": 30, "command": "wait", "track": "ben"}],
...                base_version=an.current_version(root), actor="rita")
>>> [(c["clip_id"], c["track"]) for c in an.read_clips(root).to_pylist() if c["track"] is None]
[('v_6', None), ('v_7', None)]
"""

from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any, Iterable

from ..annotations.common import make_record
from ..annotations.segments import frame_labels
from ..dataset import Dataset
from ..errors import ConfigError
from ..ids import split_clip_id
from ..journal import Change, EditResult, live
from ..records import ADDED_FORMAT
from ..journal.group import queued
from .actor import resolve_actor
from .agree import Agreement, _measure, _video_frames, match_clips
from .errors import EditRefused, StaleEditError
from .conflicts import STAGE_FIELDS, _checked_base
from .consequences import checked_action
from .ops import _apply_command
from .review import _review_change
from .rules import check_clip, frame
from .segmetrics import SegmentScores, segment_scores
from .text import checked_text
from .versions import read_clips

#: The key of an adjudicated (or annotated-once) clip's track in the reports: the video's own clips.
ADJUDICATED = ""


@dataclass
class Pair:
    """Two tracks of one video: ``a`` measured against ``b`` (the reference of F1)."""

    agreement: Agreement
    segmental: SegmentScores
    verb_match: float | None = None

    def to_json(self) -> dict[str, Any]:
        out = self.agreement.to_json()
        out.update(self.segmental.to_json(), verb_match=None if self.verb_match is None else round(self.verb_match, 6))
        return out


@dataclass
class TrackReport:
    """:func:`track_agreement`'s result. ``pairs``: ``(video, a, b) -> Pair`` for each pair of
    tracks of a video (names in order); ``annotators``: each one's figures summed over their
    pairs (``"others"``) and against the adjudicated clips (``"adjudicated"``), where there are."""

    label: str = "command"
    min_iou: float = 0.5
    pairs: dict[tuple[str, str, str], Pair] = field(default_factory=dict)
    annotators: dict[str, dict[str, SegmentScores]] = field(default_factory=dict)
    videos: dict[str, dict[str, Any]] = field(default_factory=dict)  # tracks, adjudicated or not
    overall: SegmentScores = field(default_factory=SegmentScores)

    def disagreement(self) -> list[tuple[str, float | None]]:
        """Videos with two or more tracks, lowest agreement first: ``(video, lowest F1@50 of its pairs)``."""
        low: dict[str, float | None] = {}
        for (vid, _, _), p in self.pairs.items():
            f = p.segmental.f1(0.5)
            f = 0.0 if f is None else f
            low[vid] = f if low.get(vid) is None else min(low[vid], f)
        return sorted(low.items(), key=lambda kv: (kv[1], kv[0]))

    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "min_iou": self.min_iou,
            "overall": self.overall.to_json(),
            "videos": self.videos,
            "pairs": [{"video_id": v, "a": a, "b": b, **p.to_json()} for (v, a, b), p in sorted(self.pairs.items())],
            "annotators": {
                name: {k: s.to_json() for k, s in parts.items()} for name, parts in sorted(self.annotators.items())
            },
            "disagreement": [{"video_id": v, "lowest_f1@50": f} for v, f in self.disagreement()],
        }


def _tracks(rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    out: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        out[r["video_id"]][r.get("track") or ADJUDICATED].append(r)
    for per in out.values():
        for lst in per.values():
            lst.sort(key=lambda r: (r["start_frame"], r["end_frame"], r["clip_id"]))
    return out


def _verb_match(pairs: list[tuple[dict, dict, float]]) -> float | None:
    both = [(a.get("verb"), b.get("verb")) for a, b, _ in pairs if a.get("verb") and b.get("verb")]
    return sum(x == y for x, y in both) / len(both) if both else None


def lane_labels(lanes: dict[str, list[dict[str, Any]]], frames: int, label: str = "command") -> dict[str, list]:
    """Each track's frame-wise labels over ``frames`` frames (``label``: command or action),
    what the segment metrics compare (:func:`.segmetrics.segment_scores`)."""
    return {
        t: frame_labels(((c["start_frame"], c["end_frame"], c.get(label)) for c in cs), frames)
        for t, cs in lanes.items()
    }


def track_agreement(
    dataset: Dataset | str | os.PathLike, *, min_iou: float = 0.5, label: str = "command", version: Any = None
) -> TrackReport:
    """The agreement between the tracks of every video several people annotated.

    ``label``: what the segmental metrics compare frame by frame (``command`` or ``action``);
    ``min_iou``: the IoU at which two segments are matched for the command figures (exact
    command, verb, BLEU). Pairs are named in sorted order and the second is F1's reference;
    the figures of F1, Edit and accuracy are symmetric up to ties.
    """
    if label not in ("action", "command"):
        raise ConfigError(f"label must be action or command, not {label!r}")
    ds = Dataset.coerce(dataset)
    rep = TrackReport(label=label, min_iou=min_iou)
    frames = _video_frames(ds)
    for vid, per in sorted(_tracks(read_clips(ds, version).to_pylist()).items()):
        names = sorted(t for t in per if t != ADJUDICATED)
        if not names:
            continue
        rep.videos[vid] = {"tracks": names, "adjudicated": ADJUDICATED in per}
        n = max([frames.get(vid, 0)] + [c["end_frame"] for cs in per.values() for c in cs])
        lab = lane_labels(per, n, label)
        for a, b in combinations(names, 2):
            pairs = [(per[a][i], per[b][j], iou) for i, j, iou in match_clips(per[a], per[b], min_iou)]
            seg = segment_scores(lab[a], lab[b])
            rep.pairs[(vid, a, b)] = Pair(_measure(pairs, len(per[a]), len(per[b])), seg, _verb_match(pairs))
            rep.overall.add(seg)
            for who, scores in ((a, seg), (b, segment_scores(lab[b], lab[a]))):  # a against b is the pair's own
                rep.annotators.setdefault(who, {}).setdefault("others", SegmentScores()).add(scores)
        if ADJUDICATED in per:
            for who in names:
                rep.annotators.setdefault(who, {}).setdefault("adjudicated", SegmentScores()).add(
                    segment_scores(lab[who], lab[ADJUDICATED])
                )
    return rep


def consensus_summary(dataset: Dataset | str | os.PathLike, rep: TrackReport | None = None) -> dict[str, Any]:
    """What ``info`` says of the tracks: videos with tracks, adjudicated, waiting (two or more
    tracks, none adjudicated), the overall figures, and per annotator F1@50 and Edit against
    the others and against the adjudicated clips. Empty when no clip has a track."""
    ds = Dataset.coerce(dataset)
    clips = ds.read("clips").select(["track"])
    if clips.column("track").null_count == clips.num_rows:
        return {}
    rep = rep or track_agreement(ds)
    waiting = [v for v, d in rep.videos.items() if len(d["tracks"]) > 1 and not d["adjudicated"]]
    return {
        "videos_with_tracks": len(rep.videos),
        "adjudicated": sum(d["adjudicated"] for d in rep.videos.values()),
        "waiting": len(waiting),
        "overall": rep.overall.to_json(),
        "annotators": annotator_figures(rep),
        "lowest_agreement": [v for v, _ in rep.disagreement() if v in waiting][:10],
    }


def annotator_figures(rep: TrackReport) -> dict[str, dict[str, Any]]:
    """``name -> {tracks, f1@50_others, edit_others, f1@50_adjudicated, edit_adjudicated}`` of a report."""
    out: dict[str, dict[str, Any]] = {}
    held: dict[str, int] = defaultdict(int)
    for d in rep.videos.values():
        for t in d["tracks"]:
            held[t] += 1
    for name in sorted(held):
        parts = rep.annotators.get(name, {})
        row: dict[str, Any] = {"tracks": held[name]}
        for part in ("others", "adjudicated"):
            j = parts[part].to_json() if part in parts else {}
            row[f"f1@50_{part}"], row[f"edit_{part}"] = j.get("f1@50"), j.get("edit")
        out[name] = row
    return out


@queued
def adjudicate(
    dataset: Dataset | str | os.PathLike,
    video_id: str,
    segments: list[dict[str, Any]],
    *,
    base_version: int,
    actor: str | None = None,
    reason: str | None = None,
) -> EditResult:
    """Commit ``segments`` as ``video_id``'s own clips (track null) in one batch; returns its result.

    Each segment is ``{"start_frame", "end_frame", "command"}`` with, optionally, ``"track"``
    (the annotator it was taken from) and ``"action"``. The video's own clips before (an
    earlier adjudication, or clips imported before the video was given to several people) are
    replaced; every track stays as it is. The new clips are accepted by ``actor``, and the
    batch's reason names the tracks. Refused as stale (:class:`StaleEditError`) when a clip of
    the video changed after ``base_version``; refused (:class:`EditRefused`) when segments
    overlap or break a clip rule, with nothing written.
    """
    ds = Dataset.coerce(dataset)
    who = resolve_actor(actor)
    if not segments:
        raise EditRefused(f"video {video_id}: no segments to adjudicate", None)
    with ds.lock():
        lv = live(ds.root)
        t = lv.table()
        rows = [r for r in t.to_pylist() if r["video_id"] == video_id]
        if not rows:
            raise EditRefused(f"video {video_id!r} has no clips and no tracks to adjudicate", None)
        tracks = sorted({r["track"] for r in rows if r.get("track")})
        own = [r for r in rows if r.get("track") is None]
        split = next((r.get("split") for r in rows if r.get("split") is not None), None)
        # the video's released split stays (split --keep-released): from its own clips, else a track's
        released = next((r["released_split"] for r in own + rows if r.get("released_split") is not None), None)
        taken = [s.get("track") for s in segments if s.get("track")]
        unknown = sorted(set(taken) - set(tracks))
        if unknown:
            raise EditRefused(f"video {video_id}: no track {unknown[0]!r} (its tracks: {', '.join(tracks)})", None)
        why = reason or f"adjudicated from tracks {', '.join(tracks) or 'none'}"
        why = checked_text(why, "reason")
        ids = lv.fresh_clip_ids(video_id, len(segments))
        checked = []
        for i, seg in enumerate(segments):
            missing = [k for k in ("start_frame", "end_frame", "command") if k not in seg]
            if missing:
                raise EditRefused(f"video {video_id}: segment {i + 1} has no {', '.join(missing)}", None)
            checked.append(
                (frame(seg["start_frame"], "start frame", None), frame(seg["end_frame"], "end frame", None), seg)
            )
        checked.sort(key=lambda x: (x[0], x[1]))
        changes = [Change(r["clip_id"], "delete", None, r, None) for r in own]
        made: list[dict[str, Any]] = []
        for cid, (start, end, seg) in zip(ids, checked):
            row = make_record(
                clip_id=cid,
                video_id=video_id,
                start=start,
                end=end,
                command=seg["command"],
                split=split,
                fmt=ADDED_FORMAT,
                file=f"{ADDED_FORMAT}:{who}",
                line=lv.version + 1,
            ).to_row()
            row.update(released_split=released, track=None)
            _apply_command(ds, row, row["command"], seg.get("action"))
            if seg.get("action"):
                row["action"], row["action_id"] = checked_action(ds, seg["action"], cid)
            check_clip(lv, ds.root, row, ignore=[r["clip_id"] for r in own])
            for m in made:
                if m["start_frame"] < row["end_frame"] and row["start_frame"] < m["end_frame"]:
                    raise EditRefused(
                        f"video {video_id}: segments [{m['start_frame']}, {m['end_frame']}) and "
                        f"[{row['start_frame']}, {row['end_frame']}) overlap",
                        cid,
                    )
            made.append(row)
            changes.append(Change(cid, "create", None, None, row))
            changes += _review_change(cid, None, "accepted", who, None)
        base = _checked_base(lv, None, base_version)
        mine = {r["clip_id"] for r in rows}

        def of_video(cid: str) -> bool:  # a clip of the video now, or one deleted since (its id says)
            return cid in mine or (split_clip_id(cid) or ("",))[0] == video_id

        # what the reviewer looked at changed: a clip of the video made, removed or moved, a command
        # (a stage's derived fields and reviews do not count, as for any edit: see .conflicts)
        later = [
            e
            for e in lv.events_since(base)
            if of_video(e.clip_id) and not e.is_review and (e.field is None or e.field not in STAGE_FIELDS)
        ]
        if later:
            e = later[-1]
            raise StaleEditError(  # no field: the adjudication is of the whole video
                e.clip_id,
                None,
                base_version=base,
                current_version=e.version,
                yours=None,
                theirs=e.new,
                changed_by=e.actor,
            )
        return ds.commit(changes, command="adjudicate", actor=who, reason=why, base_version=base_version)


__all__ = [
    "ADJUDICATED",
    "Pair",
    "TrackReport",
    "track_agreement",
    "adjudicate",
    "consensus_summary",
    "annotator_figures",
    "lane_labels",
]
