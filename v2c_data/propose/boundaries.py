"""Clip boundaries from a video's frame features: change points, or a small learnt model.

Two detectors, both fitted on the dataset's annotated videos (their clips are the truth):

- ``changepoint``: penalised change-point detection (``ruptures``' PELT, least-squares
  cost) on the frame features, L2-normalised and projected on their first principal
  axes; the penalty (relative to the features' mean squared norm) is the one of a small
  grid that scores best on the annotated videos.
- ``model``: a logistic regression over the feature change at each grid step (cosine
  distance of neighbours and of the means of 2 and 4 steps before/after, each also
  relative to the video's median), trained on the annotated boundaries; boundaries are
  the local maxima above a threshold chosen on the annotated videos.

:func:`segment_scores` is how both are measured: proposed segments are matched one to
one with true clips at temporal IoU ≥ 0.5 (greedy, best IoU first) → precision, recall, F1.

>>> segment_scores([(0, 10), (10, 20)], [(0, 9), (9, 20)])["f1"]
1.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..annotate.agree import temporal_iou

METHODS = ("changepoint", "model")
PENALTIES = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)


@dataclass
class Track:
    """One video's grid frames, features, and (for fitting) its true clip ranges."""

    video_id: str
    frames: np.ndarray  # grid frame numbers
    feats: np.ndarray  # (n, dim)
    clips: list[tuple[int, int]] = field(default_factory=list)


def segment_scores(
    pred: Sequence[tuple[int, int]], true: Sequence[tuple[int, int]], threshold: float = 0.5
) -> dict[str, float]:
    """Precision, recall and F1 of segments ``pred`` against ``true`` at temporal IoU ≥ ``threshold``.

    Also ``tp``, ``n_pred``, ``n_true`` so scores of several videos can be summed.
    """
    pairs = sorted(
        (
            (temporal_iou(p, t), i, j)
            for i, p in enumerate(pred)
            for j, t in enumerate(true)
            if temporal_iou(p, t) >= threshold
        ),
        reverse=True,
    )
    used_p, used_t, tp = set(), set(), 0
    for _, i, j in pairs:
        if i not in used_p and j not in used_t:
            used_p.add(i), used_t.add(j)
            tp += 1
    return prf(tp, len(pred), len(true))


def prf(tp: int, n_pred: int, n_true: int) -> dict[str, float]:
    """Precision / recall / F1 from counts (0 when undefined)."""
    p = tp / n_pred if n_pred else 0.0
    r = tp / n_true if n_true else 0.0
    return {
        "precision": p,
        "recall": r,
        "f1": 2 * p * r / (p + r) if p + r else 0.0,
        "tp": tp,
        "n_pred": n_pred,
        "n_true": n_true,
    }


def _normalised(feats: np.ndarray, dims: int = 16) -> np.ndarray:
    x = feats / (np.linalg.norm(feats, axis=1, keepdims=True) + 1e-8)
    x = x - x.mean(0, keepdims=True)
    if len(x) > 2 and x.shape[1] > dims:
        _, _, vt = np.linalg.svd(x, full_matrices=False)
        x = x @ vt[:dims].T
    return x


def changepoints(feats: np.ndarray, penalty: float) -> list[int]:
    """Grid indices where a new segment starts (ruptures PELT, l2 cost)."""
    import ruptures as rpt

    if len(feats) < 3:
        return []
    x = _normalised(feats)
    scale = float((x**2).sum(1).mean()) + 1e-12  # the penalty is relative to the features' spread
    bk = rpt.Pelt(model="l2", min_size=1, jump=1).fit(x).predict(pen=penalty * scale)
    return [int(b) for b in bk if 0 < b < len(x)]


def step_features(feats: np.ndarray) -> np.ndarray:
    """``(n - 1, 6)``: for each step t-1 → t, the feature change (see the module docs)."""
    x = feats / (np.linalg.norm(feats, axis=1, keepdims=True) + 1e-8)
    n = len(x)
    cols = []
    for w in (1, 2, 4):
        d = np.zeros(n - 1)
        for t in range(1, n):
            a, b = x[max(0, t - w) : t].mean(0), x[t : min(n, t + w)].mean(0)
            d[t - 1] = 1 - float(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-8)
        cols += [d, d / (np.median(d) + 1e-6)]
    return np.stack(cols, axis=1) if n > 1 else np.zeros((0, 6))


def step_labels(frames: np.ndarray, clips: Sequence[tuple[int, int]]) -> np.ndarray:
    """1 for a step t-1 → t with a true clip start in ``(frames[t-1], frames[t]]``."""
    starts = np.array(sorted({s for s, _ in clips} | {e for _, e in clips}))
    if len(frames) < 2:
        return np.zeros(0)
    lo, hi = frames[:-1], frames[1:]
    return np.array([bool(((starts > a) & (starts <= b)).any()) for a, b in zip(lo, hi)], dtype=np.float64)


@dataclass
class BoundaryModel:
    """Logistic regression weights over :func:`step_features` (with standardisation)."""

    mean: np.ndarray
    std: np.ndarray
    w: np.ndarray
    b: float
    threshold: float = 0.5

    def prob(self, feats: np.ndarray) -> np.ndarray:
        z = (step_features(feats) - self.mean) / self.std
        return 1 / (1 + np.exp(-(z @ self.w + self.b)))

    def boundaries(self, feats: np.ndarray, threshold: float | None = None) -> list[int]:
        """Grid indices of local maxima of the boundary probability above the threshold."""
        p = self.prob(feats)
        th = self.threshold if threshold is None else threshold
        out = []
        for i, v in enumerate(p):
            if v >= th and v >= (p[i - 1] if i else 0) and v > (p[i + 1] if i + 1 < len(p) else 0):
                out.append(i + 1)
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "w": self.w.tolist(),
            "b": self.b,
            "threshold": self.threshold,
        }


def train_boundary_model(tracks: Sequence[Track], epochs: int = 300, lr: float = 0.1) -> BoundaryModel:
    """Fit the logistic regression on the annotated ``tracks`` (full-batch gradient descent, class-balanced)."""
    xs = [step_features(t.feats) for t in tracks]
    ys = [step_labels(t.frames, t.clips) for t in tracks]
    x, y = np.concatenate(xs), np.concatenate(ys)
    mean, std = x.mean(0), x.std(0) + 1e-6
    z = (x - mean) / std
    pos = max(y.mean(), 1e-3)
    weight = np.where(y > 0, 0.5 / pos, 0.5 / max(1 - pos, 1e-3))
    w, b = np.zeros(z.shape[1]), 0.0
    for _ in range(epochs):
        p = 1 / (1 + np.exp(-(z @ w + b)))
        g = weight * (p - y)
        w -= lr * (z.T @ g) / len(y)
        b -= lr * float(g.mean())
    return BoundaryModel(mean, std, w, b)


def to_segments(
    frames: np.ndarray, cuts: Sequence[int], start: int, end: int, min_len: int = 1
) -> list[tuple[int, int]]:
    """Segments of ``[start, end)`` cut before the grid indices ``cuts``; pieces shorter than ``min_len`` join the one before.

    >>> to_segments(np.array([0, 4, 8, 12]), [2], 0, 14)
    [(0, 6), (6, 14)]
    """
    edges = [start]
    for c in sorted(cuts):
        b = int((frames[c - 1] + frames[c] + 1) // 2)  # half way between the grid frames
        if start < b < end:
            edges.append(b)
    edges.append(end)
    segs: list[tuple[int, int]] = []
    for s, e in zip(edges, edges[1:]):
        if e <= s:
            continue
        if segs and e - s < min_len:
            segs[-1] = (segs[-1][0], e)
        else:
            segs.append((s, e))
    if len(segs) > 1 and segs[0][1] - segs[0][0] < min_len:
        segs[:2] = [(segs[0][0], segs[1][1])]
    return segs


@dataclass
class Detector:
    """A fitted detector: ``method`` and its parameter (penalty or boundary model)."""

    method: str
    penalty: float | None = None
    model: BoundaryModel | None = None
    min_len: int = 1
    scores: dict[str, Any] = field(default_factory=dict)

    def cuts(self, feats: np.ndarray) -> list[int]:
        if self.method == "changepoint":
            return changepoints(feats, float(self.penalty))
        return self.model.boundaries(feats) if self.model is not None else []

    def segments(self, frames: np.ndarray, feats: np.ndarray, start: int, end: int) -> list[tuple[int, int]]:
        """Proposed clips of the frames ``[start, end)`` of a track (``frames``/``feats`` inside it)."""
        inside = (frames >= start) & (frames < end)
        f, x = frames[inside], feats[inside]
        return to_segments(f, self.cuts(x) if len(x) >= 3 else [], start, end, self.min_len)

    def to_json(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "penalty": self.penalty,
            "min_len": self.min_len,
            "model": self.model.to_json() if self.model else None,
            "scores": self.scores,
        }


def score(det: Detector, tracks: Sequence[Track]) -> dict[str, float]:
    """Summed segment P/R/F1 of ``det`` over ``tracks`` (each track's whole annotated span)."""
    tp = n_pred = n_true = 0
    for t in tracks:
        if not t.clips:
            continue
        lo, hi = min(s for s, _ in t.clips), max(e for _, e in t.clips)
        s = segment_scores(det.segments(t.frames, t.feats, lo, hi), t.clips)
        tp, n_pred, n_true = tp + s["tp"], n_pred + s["n_pred"], n_true + s["n_true"]
    return prf(tp, n_pred, n_true)


def fit_detector(method: str, tracks: Sequence[Track], min_len: int = 1) -> Detector:
    """The detector ``method`` with its parameter chosen on ``tracks`` (best F1 of a small grid)."""
    if method == "changepoint":
        cands = [Detector("changepoint", penalty=p, min_len=min_len) for p in PENALTIES]
    else:
        bm = train_boundary_model(tracks)
        cands = [
            Detector("model", model=BoundaryModel(bm.mean, bm.std, bm.w, bm.b, th), min_len=min_len)
            for th in THRESHOLDS
        ]
    best = max(cands, key=lambda d: score(d, tracks)["f1"])
    best.scores["fit"] = score(best, tracks)
    return best


def choose_detector(tracks: Sequence[Track], method: str = "auto", min_len: int = 1) -> Detector:
    """``method`` fitted on ``tracks``; ``auto``: both are fitted on half the videos and scored
    on the other half, the better one (F1) is refitted on all and returned (scores of both kept)."""
    if method != "auto":
        return fit_detector(method, tracks, min_len)
    half = max(1, len(tracks) // 2)
    fit_on, held = list(tracks[:half]), list(tracks[half:]) or list(tracks[:half])
    held_scores = {m: score(fit_detector(m, fit_on, min_len), held) for m in METHODS}
    winner = max(METHODS, key=lambda m: (held_scores[m]["f1"], m == "changepoint"))
    det = fit_detector(winner, tracks, min_len)
    det.scores["held_out"] = held_scores
    return det


__all__ = [
    "METHODS",
    "Track",
    "Detector",
    "BoundaryModel",
    "segment_scores",
    "prf",
    "changepoints",
    "train_boundary_model",
    "to_segments",
    "score",
    "fit_detector",
    "choose_detector",
]
