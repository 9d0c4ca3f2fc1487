"""Agreement between two annotations of the same videos (two annotators, or two versions).

Clips of the same video are matched one to one by temporal IoU (greedily, highest IoU
first, ties by clip id), and a pair counts when its IoU reaches ``min_iou``. For matched
pairs: mean IoU, boundary error in frames (start, end, both), Cohen's kappa on the action
classes, exact agreement and BLEU (coco-caption's) on the commands; per video and overall.
Beside them the temporal action segmentation metrics published numbers use (F1@10/25/50,
Edit score, frame accuracy: :mod:`v2c_data.annotate.segmetrics`), on the frame-wise labels
of both (the action class when both have one, else the command; ``label=``).

>>> temporal_iou((0, 10), (5, 15))
0.3333333333333333
>>> round(cohen_kappa(["a", "a", "b", "b"], ["a", "b", "b", "b"]), 3)
0.5
"""

from __future__ import annotations

import os
from collections import Counter, defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..dataset import Dataset
from ..actions.tag import actions_for_commands
from ..annotations import FORMATS, parse_file
from ..errors import ConfigError
from .errors import EditRefused
from ..annotations.segments import frame_labels
from ..annotations.tracks import overlap_videos, track_rule
from .segmetrics import SegmentScores, segment_scores
from .versions import read_clips


def temporal_iou(a: tuple[int, int], b: tuple[int, int]) -> float:
    """Intersection over union of two end-exclusive frame ranges."""
    inter = max(0, min(a[1], b[1]) - max(a[0], b[0]))
    union = max(a[1], b[1]) - min(a[0], b[0])
    return inter / union if union > 0 else 0.0


def cohen_kappa(x: Sequence[Any], y: Sequence[Any]) -> float | None:
    """Cohen's kappa of two label sequences; None when there is nothing to compare.

    When both annotators use one and the same label throughout, chance agreement is 1 and
    kappa is undefined; it is reported as 1.0 (they agree on everything).
    """
    if len(x) != len(y):
        raise ValueError("label sequences differ in length")
    n = len(x)
    if n == 0:
        return None
    po = sum(a == b for a, b in zip(x, y)) / n
    cx, cy = Counter(x), Counter(y)
    pe = sum(cx[k] * cy.get(k, 0) for k in cx) / (n * n)
    if pe >= 1.0:
        return 1.0 if po == 1.0 else 0.0
    return (po - pe) / (1 - pe)


def match_clips(a: list[dict[str, Any]], b: list[dict[str, Any]], min_iou: float) -> list[tuple[int, int, float]]:
    """One-to-one matches ``(i, j, iou)`` between clips of one video, best IoU first."""
    cand = []
    for i, ca in enumerate(a):
        for j, cb in enumerate(b):
            iou = temporal_iou((ca["start_frame"], ca["end_frame"]), (cb["start_frame"], cb["end_frame"]))
            if iou >= min_iou and iou > 0:
                cand.append((-iou, ca["clip_id"], cb["clip_id"], i, j))
    cand.sort()
    used_a, used_b, out = set(), set(), []
    for neg, _, _, i, j in cand:
        if i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        out.append((i, j, -neg))
    return out


@dataclass
class Agreement:
    """Agreement figures for one video or overall (None where there is nothing to measure)."""

    clips_a: int = 0
    clips_b: int = 0
    matched: int = 0
    mean_iou: float | None = None
    start_error: float | None = None
    end_error: float | None = None
    boundary_error: float | None = None
    action_kappa: float | None = None
    action_pairs: int = 0
    command_exact: float | None = None
    bleu1: float | None = None
    bleu4: float | None = None
    segmental: SegmentScores | None = None  # F1@10/25/50, Edit, frame accuracy (percent)

    def to_json(self) -> dict[str, Any]:
        out = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in asdict(self).items() if k != "segmental"}
        out.update(self.segmental.to_json() if self.segmental else {})
        return out


@dataclass
class AgreementReport:
    overall: Agreement
    videos: dict[str, Agreement] = field(default_factory=dict)
    min_iou: float = 0.5
    notes: list[str] = field(default_factory=list)
    label: str = "command"  # what the segmental metrics compare: action or command

    def to_json(self) -> dict[str, Any]:
        return {
            "min_iou": self.min_iou,
            "label": self.label,
            "overall": self.overall.to_json(),
            "videos": {v: a.to_json() for v, a in sorted(self.videos.items())},
            "notes": self.notes,
        }


def _bleu(pairs: list[tuple[str, str]]) -> tuple[float | None, float | None]:
    if not pairs:
        return None, None
    from pycocoevalcap.bleu.bleu import Bleu

    gts = {str(i): [b] for i, (_, b) in enumerate(pairs)}
    res = {str(i): [a] for i, (a, _) in enumerate(pairs)}
    scores, _ = Bleu(4).compute_score(gts, res, verbose=0)
    return float(scores[0]), float(scores[3])


def _measure(pairs: list[tuple[dict, dict, float]], n_a: int, n_b: int) -> Agreement:
    ag = Agreement(clips_a=n_a, clips_b=n_b, matched=len(pairs))
    if not pairs:
        return ag
    k = len(pairs)
    ag.mean_iou = sum(p[2] for p in pairs) / k
    ag.start_error = sum(abs(a["start_frame"] - b["start_frame"]) for a, b, _ in pairs) / k
    ag.end_error = sum(abs(a["end_frame"] - b["end_frame"]) for a, b, _ in pairs) / k
    ag.boundary_error = (ag.start_error + ag.end_error) / 2
    acts = [(a.get("action"), b.get("action")) for a, b, _ in pairs if a.get("action") and b.get("action")]
    ag.action_pairs = len(acts)
    ag.action_kappa = cohen_kappa([x for x, _ in acts], [y for _, y in acts])
    ag.command_exact = sum(a["command"] == b["command"] for a, b, _ in pairs) / k
    ag.bleu1, ag.bleu4 = _bleu([(a["command"], b["command"]) for a, b, _ in pairs])
    return ag


def load_other(other: str | os.PathLike, fmt: str | None = None) -> tuple[list[dict[str, Any]], bool]:
    """Clips of the other annotation: a dataset directory or an annotation file.

    Returns the rows and whether they carry actions (a tagged dataset does).
    """
    p = Path(other)
    if (p / "dataset.json").exists():
        rows = Dataset.open(p).read("clips").to_pylist()
        return rows, any(r.get("action") for r in rows)
    if not p.is_file():
        raise ConfigError(f"{p}: neither a v2c-data dataset nor an annotation file")
    fmt = fmt or {".txt": "iit-v2c", ".csv": "csv", ".jsonl": "jsonl", ".labels": "breakfast-segments"}.get(p.suffix)
    if fmt not in FORMATS:
        raise ConfigError(f"{p}: cannot tell the annotation format from the name; give the format")
    parsed = parse_file(p, fmt)
    if parsed.problems:
        loc, msg = parsed.problems[0]
        raise EditRefused(
            f"{loc}: {msg}" + (f" (and {len(parsed.problems) - 1} more)" if len(parsed.problems) > 1 else "")
        )
    return [r.to_row() if hasattr(r, "to_row") else dict(r) for r in parsed.records], False


def agreement(
    dataset: Dataset | str | os.PathLike,
    other: str | os.PathLike,
    *,
    min_iou: float = 0.5,
    fmt: str | None = None,
    version: int | str | None = None,
    label: str = "auto",
) -> AgreementReport:
    """Agreement of ``dataset`` (at ``version``, default now) with ``other`` (dataset or file).

    When ``other`` has no action classes and ``dataset`` was tagged, its commands are
    classed with the dataset's own tag-actions rules, so kappa compares like with like.
    ``label``: what the segmental metrics compare frame by frame, ``action``, ``command`` or
    ``auto`` (the action class when both sides have them, else the command). ``other``
    is the reference of F1 (its segments are the ones missed or found).
    """
    if label not in ("auto", "action", "command"):
        raise ConfigError(f"label must be auto, action or command, not {label!r}")
    if not 0.0 <= min_iou <= 1.0:
        raise ConfigError(f"min_iou must be within 0..1, not {min_iou}")
    ds = Dataset.coerce(dataset)
    table = read_clips(ds, version)
    rule = track_rule(table, overlap_videos(ds.meta))  # a video's tracks: only what is its data (agree --tracks
    a_rows = [r for r in table.to_pylist() if r["clip_id"] not in rule.left_out]  # compares the tracks)
    b_rows, b_actions = load_other(other, fmt)
    rep = AgreementReport(Agreement(), min_iou=min_iou)
    if not b_actions and ds.meta.get("tagging") and b_rows:
        for r, act in zip(b_rows, actions_for_commands(ds, [r["command"] for r in b_rows])):
            r["action"] = act
        rep.notes.append("actions of the other annotation derived with this dataset's tag-actions rules")
    per_a, per_b = defaultdict(list), defaultdict(list)
    for r in a_rows:
        per_a[r["video_id"]].append(r)
    for r in b_rows:
        per_b[r["video_id"]].append(r)
    if label == "auto":
        both = a_rows and b_rows and all(r.get("action") for r in a_rows + b_rows)
        label = "action" if both else "command"
    rep.label = label
    frames = _video_frames(ds)
    all_pairs: list[tuple[dict, dict, float]] = []
    overall = SegmentScores()
    for vid in sorted(set(per_a) | set(per_b)):
        ca, cb = per_a.get(vid, []), per_b.get(vid, [])
        pairs = [(ca[i], cb[j], iou) for i, j, iou in match_clips(ca, cb, min_iou)]
        rep.videos[vid] = _measure(pairs, len(ca), len(cb))
        n = max([frames.get(vid, 0)] + [c["end_frame"] for c in ca + cb])
        seg = segment_scores(
            *(frame_labels(((c["start_frame"], c["end_frame"], c.get(label)) for c in cs), n) for cs in (ca, cb))
        )
        rep.videos[vid].segmental = seg
        overall.add(seg)
        all_pairs += pairs
    rep.overall = _measure(all_pairs, len(a_rows), len(b_rows))
    rep.overall.segmental = overall
    return rep


def _video_frames(ds: Dataset) -> dict[str, int]:
    """Each video's frames (decodable, else reported), where the dataset knows them."""
    if not ds.has("videos"):
        return {}
    out = {}
    for v in ds.read("videos").select(["video_id", "frames_decodable", "frames_reported"]).to_pylist():
        n = v["frames_decodable"] or v["frames_reported"]
        if n:
            out[v["video_id"]] = int(n)
    return out
