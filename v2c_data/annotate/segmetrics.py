"""Temporal action segmentation metrics, as MS-TCN and ASFormer report them on Breakfast.

Both annotations of a video become frame-wise labels (a frame in no clip is background,
``""``); consecutive frames with one label are one **segment** (so two adjacent clips with
the same label are one segment, as in the published metric), background is no segment.

- **F1@τ** (segmental F1 at IoU τ, τ = 0.10, 0.25, 0.50): each segment of ``pred`` is
  matched to the segment of ``ref`` with the same label and the highest IoU; it is a true
  positive when that IoU is ≥ τ and that reference segment was not matched before, else a
  false positive; reference segments never matched are false negatives. Over several videos
  the counts are summed before F1 = 2PR / (P + R) (MS-TCN's ``eval.py``).
- **Edit score**: 100 × (1 − Levenshtein(pred labels, ref labels) / the longer length), on
  the sequences of segment labels; averaged over videos.
- **Frame accuracy**: the share of frames with the same label (background included), over
  the frames of the video.

A worked case (``tests/test_segmetrics.py`` checks it by hand): reference A 0-10, B 10-20,
A 20-30; prediction A 0-8, B 8-22, C 22-25, A 26-30. IoUs 0.8, 0.71, (C has no C to match),
0.4: F1@10 = F1@25 = 2·(3/4)·(3/3)/(3/4+3/3) = 85.71; at τ = 0.5 the last A misses, so
TP 2, FP 2, FN 1: F1@50 = 57.14; Edit = 100·(1 − 1/4) = 75.0; accuracy 22/30 = 73.33.

>>> m = segment_scores(["A"] * 10 + ["B"] * 10, ["A"] * 12 + ["B"] * 8)
>>> round(m.f1(0.5), 2), m.edit, round(m.accuracy, 2)
(100.0, 100.0, 90.0)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

from ..annotations.segments import runs

#: The IoU thresholds the field reports F1 at.
F1_THRESHOLDS = (0.10, 0.25, 0.50)
BACKGROUND = ""


def segments(labels: Sequence[str]) -> list[tuple[str, int, int]]:
    """``(label, start, end)`` of each run of one label (end exclusive), background left out.

    >>> segments(["", "A", "A", "B", "", "B"])
    [('A', 1, 3), ('B', 3, 4), ('B', 5, 6)]
    """
    return [(label, a, b) for a, b, label in runs(labels) if label != BACKGROUND]


def levenshtein(a: Sequence[Any], b: Sequence[Any]) -> int:
    """Edit distance (insertions, deletions, substitutions) between two sequences.

    >>> levenshtein("ABCA", "ABA")
    1
    """
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, start=1):
        cur = [i]
        for j, y in enumerate(b, start=1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


@dataclass
class SegmentScores:
    """The counts behind the metrics of one video (or summed over several)."""

    tp: dict[float, int] = field(default_factory=dict)
    fp: dict[float, int] = field(default_factory=dict)
    fn: dict[float, int] = field(default_factory=dict)
    edits: list[float] = field(default_factory=list)  # one Edit score per video
    correct: int = 0
    frames: int = 0

    def f1(self, tau: float) -> float | None:
        """F1@tau in percent (None when neither side has a segment)."""
        tp, fp, fn = self.tp.get(tau, 0), self.fp.get(tau, 0), self.fn.get(tau, 0)
        if tp + fp + fn == 0:
            return None
        p = tp / (tp + fp) if tp + fp else 0.0
        r = tp / (tp + fn) if tp + fn else 0.0
        return 100.0 * 2 * p * r / (p + r) if p + r else 0.0

    @property
    def edit(self) -> float | None:
        return sum(self.edits) / len(self.edits) if self.edits else None

    @property
    def accuracy(self) -> float | None:
        """Frame accuracy in percent."""
        return 100.0 * self.correct / self.frames if self.frames else None

    def add(self, other: "SegmentScores") -> None:
        for tau in F1_THRESHOLDS:
            for mine, theirs in ((self.tp, other.tp), (self.fp, other.fp), (self.fn, other.fn)):
                mine[tau] = mine.get(tau, 0) + theirs.get(tau, 0)
        self.edits += other.edits
        self.correct += other.correct
        self.frames += other.frames

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {f"f1@{round(t * 100)}": _r(self.f1(t)) for t in F1_THRESHOLDS}
        out.update(edit=_r(self.edit), frame_accuracy=_r(self.accuracy))
        return out


def _r(v: float | None) -> float | None:
    return None if v is None else round(v, 4)


def segment_scores(pred: Sequence[str], ref: Sequence[str]) -> SegmentScores:
    """The metrics of frame-wise labels ``pred`` against ``ref`` (same length; module docs)."""
    if len(pred) != len(ref):
        raise ValueError(f"frame-wise labels differ in length: {len(pred)} and {len(ref)}")
    ps, rs = segments(pred), segments(ref)
    s = SegmentScores()
    for tau in F1_THRESHOLDS:
        hit = [False] * len(rs)
        tp = fp = 0
        for label, a, b in ps:
            best, best_iou = -1, 0.0
            for k, (rl, c, d) in enumerate(rs):
                if rl != label:
                    continue
                inter, union = min(b, d) - max(a, c), max(b, d) - min(a, c)
                iou = inter / union if inter > 0 else 0.0
                if iou > best_iou:
                    best, best_iou = k, iou
            if best >= 0 and best_iou >= tau and not hit[best]:
                tp, hit[best] = tp + 1, True
            else:
                fp += 1
        s.tp[tau], s.fp[tau], s.fn[tau] = tp, fp, len(rs) - sum(hit)
    longest = max(len(ps), len(rs))
    s.edits.append(100.0 * (1 - levenshtein([p[0] for p in ps], [r[0] for r in rs]) / longest) if longest else 100.0)
    s.correct = sum(x == y for x, y in zip(pred, ref))
    s.frames = len(ref)
    return s


__all__ = ["segment_scores", "segments", "levenshtein", "SegmentScores", "F1_THRESHOLDS"]
