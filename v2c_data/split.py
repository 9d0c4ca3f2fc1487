"""``v2c-data split``: assign every clip to train or test, reproducibly.

Four ways to split, all deterministic (same clips + same seed → the same ``split`` column,
hence a byte-identical ``clips.parquet``, on any machine, in any run):

* **per clip, stratified** (default when clips carry an ``action``): each action class is
  split by the ratio on its own, so every class is within one clip of ``ratio × size``;
* **per clip, unstratified** (``stratify="none"``, or no actions tagged yet);
* **grouped** (``group="video"`` / ``"person"``): all clips of a video (or a person) go to
  the same side, so nothing of a test video or person is seen in training. The released
  IIT-V2C split is per clip and leaks: nearly every video has clips on both sides;
* **released** (``keep_released=True``): ``split := released_split``, the split the
  annotation files came with.

Determinism: clips are put in a canonical order (``clip_id``, compared byte-wise) before
any random draw, random numbers come from ``numpy.random.default_rng([seed, stream])``
(PCG64, identical on every platform), every sort is explicit with explicit tie-breaks, and
nothing depends on hash order, dict order or the number of threads. The row order of
``clips.parquet`` is kept; only the ``split`` column changes.

Rules for the corner cases:

* **Small classes.** A class with a single clip cannot be on both sides; it goes to
  *train* (a class never seen in training cannot be learnt; a class missing from test is
  merely not evaluated) and a warning names it. A class with two or more clips always
  gets at least one clip on each side.
* **Apportionment.** Class ``k`` of ``n_k`` clips gets ``floor(ratio·n_k)`` or
  ``ceil(ratio·n_k)`` train clips; which classes get the extra clip is chosen by largest
  remainder (ties broken by a seeded draw) so that the total is ``round(ratio·N)``.
* **Groups.** Greedy, largest group first (equal sizes in seeded random order): each
  group goes to the side that still needs more of the group's classes (and clips), then
  single group moves that bring the train total closer to ``round(ratio·N)`` are applied.
  Clips whose ``person`` is unknown are grouped by their video. Since whole groups go
  to one side, the small-class rule above cannot be enforced: a class may end up entirely
  in train or entirely in test (a single-clip class always does). After grouping, a
  warning names every class missing from train and every class missing from test.

>>> import pyarrow as pa
>>> t = pa.table({"clip_id": [f"v{i // 5}_{i % 5}" for i in range(20)],
...               "video_id": [f"v{i // 5}" for i in range(20)],
...               "action": ["carry", "pour"] * 10})
>>> a = assign_split(t, ratio=0.7, seed=0)
>>> int(a.is_train.sum()), a.stratify
(14, 'action')
>>> g = assign_split(t, ratio=0.5, seed=0, group="video")
>>> int(g.is_train.sum())
10
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .actions.tag import recount_actions
from .annotations.proposed import proposed_mask
from .annotations.tracks import overlap_videos, track_mask, track_rule
from .dataset import Dataset
from .errors import ConfigError
from .schemas import get_schema

TRAIN, TEST = "train", "test"
STRATIFY_CHOICES = ("auto", "action", "none")
GROUP_CHOICES = ("none", "video", "person")
UNTAGGED = "(untagged)"
UNSPLIT = "unsplit"

# Independent random streams, so that adding draws to one never shifts another.
_STREAM_CLASSES, _STREAM_CLIPS, _STREAM_GROUPS = 1, 2, 3


class SplitWarning(UserWarning):
    """A split request was honoured with a documented compromise (small class, uneven groups)."""


# ---------------------------------------------------------------------------------------
# small vectorised helpers (also used by v2c_data.report)


def encode(values: pa.Array | pa.ChunkedArray) -> tuple[np.ndarray, list[str]]:
    """Integer codes of a string column and its distinct values, sorted byte-wise.

    Nulls get code ``-1``. The labels are sorted, so the codes do not depend on row order.

    >>> codes, labels = encode(pa.array(["b", None, "a", "b"]))
    >>> codes.tolist(), labels
    ([1, -1, 0, 1], ['a', 'b'])
    """
    if isinstance(values, pa.ChunkedArray):
        values = values.combine_chunks() if values.num_chunks != 1 else values.chunk(0)
    if not pa.types.is_string(values.type) and not pa.types.is_large_string(values.type):
        values = values.cast(pa.string())
    uniq = pc.drop_null(pc.unique(values))
    uniq = pc.take(uniq, pc.sort_indices(uniq))
    codes = pc.index_in(values, value_set=uniq)
    if codes.null_count:
        codes = pc.fill_null(codes, -1)
    return codes.to_numpy(zero_copy_only=False).astype(np.int64), uniq.to_pylist()


def crosstab(a: np.ndarray, na: int, b: np.ndarray, nb: int) -> np.ndarray:
    """Counts of each ``(a, b)`` code pair as an ``na × nb`` int64 matrix (codes ≥ 0)."""
    if na == 0 or nb == 0:
        return np.zeros((na, nb), dtype=np.int64)
    return np.bincount(a * nb + b, minlength=na * nb).reshape(na, nb)


def distinct_pairs(a: np.ndarray, na: int, b: np.ndarray, nb: int) -> np.ndarray:
    """For each code of ``b``: how many distinct codes of ``a`` occur with it (codes ≥ 0)."""
    if len(a) == 0 or nb == 0:
        return np.zeros(nb, dtype=np.int64)
    pairs = np.unique(b.astype(np.int64) * max(na, 1) + a)
    return np.bincount(pairs // max(na, 1), minlength=nb)


def split_order(labels: list[str]) -> list[str]:
    """Splits in display order: train, val, test first, other names sorted, unsplit last."""
    first = [s for s in (TRAIN, "val", TEST) if s in labels]
    rest = sorted(s for s in labels if s not in first and s != UNSPLIT)
    return first + rest + ([UNSPLIT] if UNSPLIT in labels else [])


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream])


def _as_table(table: pa.Table | Any) -> pa.Table:
    if isinstance(table, pa.Table):
        return table
    return pa.Table.from_pandas(table, preserve_index=False)


def _check_ratio(ratio: float) -> float:
    try:
        r = float(ratio)
    except (TypeError, ValueError):
        raise ConfigError(f"ratio must be a number between 0 and 1 (exclusive), got {ratio!r}") from None
    if not (0.0 < r < 1.0) or math.isnan(r):
        raise ConfigError(f"ratio must be strictly between 0 and 1 (the train share; 0.7 means 70/30), got {ratio}")
    return r


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


# ---------------------------------------------------------------------------------------
# assignment


@dataclass
class SplitAssignment:
    """Which clips go to train, aligned with the rows of the table it was computed from."""

    is_train: np.ndarray
    stratify: str
    group: str
    groups: int | None = None
    warnings: list[str] = field(default_factory=list)

    def split_array(self) -> pa.Array:
        """The assignment as a string array of ``train`` / ``test``."""
        return pc.take(pa.array([TEST, TRAIN]), pa.array(self.is_train.astype(np.int8)))


def assign_split(
    table: pa.Table | Any, ratio: float = 0.7, seed: int = 0, stratify: str = "auto", group: str = "none"
) -> SplitAssignment:
    """Compute a train/test assignment for the clips in ``table`` (no I/O).

    ``table`` needs ``clip_id`` and, as the options require, ``action``, ``video_id`` and
    ``person`` columns. ``ratio`` is the train share. ``stratify`` is ``"action"``,
    ``"none"`` or ``"auto"`` (action when any clip has one). ``group`` is ``"none"``,
    ``"video"`` or ``"person"``. The result does not depend on the row order of ``table``.

    >>> t = pa.table({"clip_id": [f"c{i:02d}" for i in range(10)], "action": ["a"] * 9 + ["b"]})
    >>> a = assign_split(t, 0.7, seed=1)
    >>> int(a.is_train.sum()), a.warnings[0].split(":")[0]
    (7, '1 action class has a single clip, which cannot be on both sides; it goes to train')
    """
    t = _as_table(table)
    r, seed = _check_options(t, ratio, seed, stratify, group)
    n = t.num_rows
    msgs: list[str] = []
    stratify = _resolve_stratify(t, stratify)
    # Canonical order: by clip id, so the result is independent of the stored row order.
    order = pc.sort_indices(t.column("clip_id")).to_numpy()
    cls, labels = _class_codes(t, stratify, order, msgs)
    if group == "none":
        train_c, small = _assign_clips(cls, len(labels), r, seed)
        if small:
            msgs.insert(0, _singletons_warning([labels[i] for i in small]))
        n_groups = None
    else:
        train_c, n_groups = _assign_grouped(t, group, order, cls, labels, r, seed, msgs)
        if stratify == "action":
            msgs.extend(_one_side_warnings(cls, labels, train_c, group))
    is_train = np.empty(n, dtype=bool)
    is_train[order] = train_c
    n_train = int(is_train.sum())
    if n_train == n:
        msgs.append("the test split is empty (too few clips or groups for this ratio)")
    elif group != "none" and abs(n_train / n - r) > 0.05:
        msgs.append(
            f"group={group}: the groups allow a train share of {n_train / n:.3f} only "
            f"(requested {r:.3f}); there are {n_groups} {group} groups"
        )
    return SplitAssignment(is_train=is_train, stratify=stratify, group=group, groups=n_groups, warnings=msgs)


def _check_options(t: pa.Table, ratio: float, seed: int, stratify: str, group: str) -> tuple[float, int]:
    r = _check_ratio(ratio)
    seed = _check_seed(seed)
    if stratify not in STRATIFY_CHOICES:
        raise ConfigError(f"stratify must be one of {', '.join(STRATIFY_CHOICES)}, got {stratify!r}")
    if group not in GROUP_CHOICES:
        raise ConfigError(f"group must be one of {', '.join(GROUP_CHOICES)}, got {group!r}")
    if t.num_rows == 0:
        raise ConfigError("no clips to split; import annotations first (v2c-data import)")
    if "clip_id" not in t.column_names:
        raise ConfigError("the clips table has no clip_id column")
    return r, seed


def _resolve_stratify(t: pa.Table, stratify: str) -> str:
    """``auto`` becomes ``action`` when any clip has an action class, else ``none``."""
    has_action = "action" in t.column_names and t.column("action").null_count < t.num_rows
    if stratify == "auto":
        return "action" if has_action else "none"
    if stratify == "action" and not has_action:
        raise ConfigError(
            "stratify='action' needs action classes, but no clip has one; "
            "run 'v2c-data tag-actions' first or use stratify='none'"
        )
    return stratify


def _class_codes(t: pa.Table, stratify: str, order: np.ndarray, msgs: list[str]) -> tuple[np.ndarray, list[str]]:
    """The stratification class of each clip in canonical order, and the class labels."""
    if stratify != "action":
        return np.zeros(t.num_rows, dtype=np.int64), ["(all)"]
    codes, labels = encode(t.column("action"))
    untagged = int((codes < 0).sum())
    if untagged:
        codes = np.where(codes < 0, len(labels), codes)
        labels = labels + [UNTAGGED]
        msgs.append(
            f"{untagged} clip(s) have no action class; they are stratified together as "
            f"'{UNTAGGED}' (run 'v2c-data tag-actions' to tag them)"
        )
    return codes[order], labels


def _shown(names: list[str]) -> str:
    return ", ".join(names[:10]) + (f" and {len(names) - 10} more" if len(names) > 10 else "")


def _singletons_warning(names: list[str]) -> str:
    several = len(names) != 1
    return (
        f"{len(names)} action class{'es have' if several else ' has'} a single clip, "
        f"which cannot be on both sides; {'they go' if several else 'it goes'} to train: {_shown(names)}"
    )


def _assign_grouped(
    t: pa.Table, group: str, order: np.ndarray, cls: np.ndarray, labels: list[str], r: float, seed: int, msgs: list[str]
) -> tuple[np.ndarray, int]:
    gcodes, glabels = encode(_group_keys(t, group, msgs))
    if len(glabels) < 2:
        raise ConfigError(
            f"group={group}: all clips belong to one {group} ({glabels[0]}); "
            "there is nothing to keep apart, use group='none'"
        )
    return _assign_groups(gcodes[order], len(glabels), cls, len(labels), r, seed), len(glabels)


def _one_side_warnings(cls: np.ndarray, labels: list[str], train_c: np.ndarray, group: str) -> list[str]:
    """A warning per side naming the classes that whole-group moves left off that side."""
    k = len(labels)
    in_tr = np.bincount(cls[train_c], minlength=k) > 0
    in_te = np.bincount(cls[~train_c], minlength=k) > 0
    out = []
    for side, missing in (("test", in_tr & ~in_te), ("train", in_te & ~in_tr)):
        names = [labels[i] for i in np.flatnonzero(missing).tolist()]
        if names:
            several = len(names) != 1
            out.append(
                f"group={group}: {len(names)} action class{'es are' if several else ' is'} "
                f"missing from {side} (all {'their' if several else 'its'} clips are in "
                f"{'train' if side == 'test' else 'test'}, since whole {group}s go to one side): "
                f"{_shown(names)}"
            )
    return out


def _train_quota(sizes: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest train count per class allowed by the stratification rule."""
    q = ratio * sizes
    lo = np.floor(q).astype(np.int64)
    hi = np.ceil(q).astype(np.int64)
    multi = sizes >= 2
    lo = np.where(multi, np.clip(lo, 1, np.maximum(sizes - 1, 1)), sizes)
    hi = np.where(multi, np.clip(hi, 1, np.maximum(sizes - 1, 1)), sizes)
    return lo, hi


def _assign_clips(cls: np.ndarray, k: int, ratio: float, seed: int) -> tuple[np.ndarray, list[int]]:
    """Per-clip stratified assignment in canonical order; returns (is_train, singleton classes)."""
    n = len(cls)
    sizes = np.bincount(cls, minlength=k)
    lo, hi = _train_quota(sizes, ratio)
    target = int(math.floor(ratio * n + 0.5))
    quota = lo.copy()
    cand = np.flatnonzero(hi > lo)
    extra = int(min(max(target - int(lo.sum()), 0), len(cand)))
    if extra:
        q = ratio * sizes[cand]
        remainder = q - np.floor(q)
        tiebreak = _rng(seed, _STREAM_CLASSES).random(k)[cand]
        quota[cand[np.lexsort((tiebreak, -remainder))[:extra]]] += 1
    # Rank of each clip inside its class, in a seeded random order.
    key = _rng(seed, _STREAM_CLIPS).random(n)
    perm = np.lexsort((key, cls))
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    sorted_cls = cls[perm]
    rank = np.arange(n) - starts[sorted_cls]
    out = np.empty(n, dtype=bool)
    out[perm] = rank < quota[sorted_cls]
    return out, np.flatnonzero(sizes == 1).tolist()


def _group_keys(t: pa.Table, group: str, msgs: list[str]) -> pa.Array:
    if group == "video":
        if "video_id" not in t.column_names:
            raise ConfigError("group='video' needs a video_id column")
        return t.column("video_id").combine_chunks()
    if "person" not in t.column_names or t.column("person").null_count == t.num_rows:
        raise ConfigError(
            "group='person': no clip has a person (video ids are not Breakfast-style "
            "'<person>_<camera>_<person>_<activity>'); use group='video'"
        )
    person = t.column("person").combine_chunks()
    if person.null_count:
        msgs.append(
            f"group=person: {person.null_count} clip(s) have no person; each of their videos "
            "is kept together as its own group"
        )
        fallback = pc.binary_join_element_wise(pa.scalar("video:"), t.column("video_id").combine_chunks(), "")
        person = pc.coalesce(person, fallback)
    return person


def _assign_groups(grp: np.ndarray, g: int, cls: np.ndarray, k: int, ratio: float, seed: int) -> np.ndarray:
    """Grouped assignment in canonical clip order: whole groups go to one side."""
    n = len(grp)
    size = np.bincount(grp, minlength=g)
    # Class counts per group, as a CSR matrix: groups are rows, classes columns.
    pair, cnt = np.unique(grp * k + cls, return_counts=True)
    pg, pk = pair // k, pair % k
    ptr = np.searchsorted(pg, np.arange(g + 1)).tolist()
    pk_l, cnt_l = pk.tolist(), cnt.tolist()
    class_size = np.bincount(cls, minlength=k)
    weight = (1.0 / np.maximum(class_size, 1)).tolist()
    need_tr = (ratio * class_size).tolist()
    need_te = ((1.0 - ratio) * class_size).tolist()
    tot_tr, tot_te = ratio * n, (1.0 - ratio) * n
    inv_n = 1.0 / n
    # Largest groups first; equal sizes in seeded random order.
    order = np.lexsort((_rng(seed, _STREAM_GROUPS).random(g), -size)).tolist()
    size_l = size.tolist()
    side = np.zeros(g, dtype=bool)
    for gi in order:
        s = size_l[gi]
        s_tr = s * tot_tr * inv_n
        s_te = s * tot_te * inv_n
        for j in range(ptr[gi], ptr[gi + 1]):
            c = pk_l[j]
            f = cnt_l[j] * weight[c]
            s_tr += f * need_tr[c]
            s_te += f * need_te[c]
        to_train = s_tr > s_te or (s_tr == s_te and tot_tr >= tot_te)
        side[gi] = to_train
        if to_train:
            tot_tr -= s
            for j in range(ptr[gi], ptr[gi + 1]):
                need_tr[pk_l[j]] -= cnt_l[j]
        else:
            tot_te -= s
            for j in range(ptr[gi], ptr[gi + 1]):
                need_te[pk_l[j]] -= cnt_l[j]
    # Refine the total: single moves that bring the train count closer to the target.
    target = int(math.floor(ratio * n + 0.5))
    x = int(size[side].sum())
    for _ in range(64):
        dev = x - target
        if dev == 0:
            break
        delta = np.where(side, -size, size)
        new_x = x + delta
        cost = np.abs(new_x - target).astype(np.float64)
        cost[(new_x <= 0) | (new_x >= n)] = np.inf  # never empty a side
        best = int(np.argmin(cost))
        if not cost[best] < abs(dev):
            break
        side[best] = not side[best]
        x = int(new_x[best])
    return side[grp]


# ---------------------------------------------------------------------------------------
# summary


@dataclass(frozen=True)
class SplitCounts:
    """One split's share of the clips: clips, share of all clips, distinct videos and people."""

    clips: int
    share: float
    videos: int
    people: int


@dataclass(frozen=True)
class ClassSplit:
    """One action class across the splits; ``train_share`` / ``deviation`` when it has train or test clips."""

    name: str
    clips: int
    splits: dict[str, int]
    train_share: float | None = None
    deviation: float | None = None  # train_k - ratio * (train_k + test_k), in clips

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"class": self.name, "clips": self.clips, "splits": dict(self.splits)}
        if self.deviation is not None:
            d["train_share"], d["deviation"] = self.train_share, self.deviation
        return d


@dataclass(frozen=True)
class ClassDeviation:
    """The class farthest from the ratio: ``clips`` off (signed), ``share`` off, of ``size`` clips."""

    name: str
    clips: float
    share: float
    size: int


@dataclass(frozen=True)
class SplitSummary:
    """What :func:`split_summary` counts; :meth:`to_dict` is the JSON form (``report.json``)."""

    clips: int
    ratio_requested: float | None
    ratio_achieved: float | None
    splits: dict[str, SplitCounts]
    videos: int
    videos_in_several_splits: int
    people_in_several_splits: int
    classes: list[ClassSplit]
    max_class_deviation: ClassDeviation | None

    @property
    def reference_ratio(self) -> float | None:
        """The ratio deviations are measured against: requested, else achieved."""
        return self.ratio_requested if self.ratio_requested is not None else self.ratio_achieved

    def to_dict(self) -> dict[str, Any]:
        w = self.max_class_deviation
        return {
            "clips": self.clips,
            "ratio_requested": self.ratio_requested,
            "ratio_achieved": self.ratio_achieved,
            "splits": {k: asdict(v) for k, v in self.splits.items()},
            "videos": self.videos,
            "videos_in_several_splits": self.videos_in_several_splits,
            "people_in_several_splits": self.people_in_several_splits,
            "classes": [c.to_dict() for c in self.classes],
            "max_class_deviation": None
            if w is None
            else {"class": w.name, "clips": w.clips, "share": w.share, "size": w.size},
        }


class _SplitCodes:
    """The split column as integer codes (nulls become ``unsplit``), with per-split counters."""

    def __init__(self, t: pa.Table) -> None:
        self.t, self.n, self.cols = t, t.num_rows, t.column_names
        split_col = t.column("split") if "split" in self.cols else pa.nulls(self.n, pa.string())
        codes, labels = encode(split_col)
        if (codes < 0).any():
            codes = np.where(codes < 0, len(labels), codes)
            labels = labels + [UNSPLIT]
        self.codes, self.labels, self.ns = codes, labels, len(labels)
        self.per_split = np.bincount(codes, minlength=self.ns) if self.n else np.zeros(self.ns, dtype=np.int64)
        self.order = split_order(labels)

    def index(self, name: str) -> int | None:
        return self.labels.index(name) if name in self.labels else None

    def count(self, name: str) -> int:
        i = self.index(name)
        return int(self.per_split[i]) if i is not None else 0

    def distinct_per_split(self, col: str) -> np.ndarray:
        if col not in self.cols:
            return np.zeros(self.ns, dtype=np.int64)
        codes, labels = encode(self.t.column(col))
        ok = codes >= 0
        return distinct_pairs(codes[ok], len(labels), self.codes[ok], self.ns)

    def in_several(self, col: str) -> int:
        if col not in self.cols or self.n == 0:
            return 0
        codes, labels = encode(self.t.column(col))
        ok = codes >= 0
        ns = max(self.ns, 1)
        pairs = np.unique(codes[ok] * ns + self.codes[ok])
        return int((np.bincount(pairs // ns, minlength=len(labels)) > 1).sum())


def split_summary(table: pa.Table | Any, ratio: float | None = None) -> SplitSummary:
    """Clips, videos, people and per-class counts per split, and the largest class deviation.

    ``ratio`` is the requested train share; without it the achieved share
    ``train / (train + test)`` is the reference (e.g. for the released split). A class's
    deviation is ``train_k − ratio × (train_k + test_k)`` in clips.

    >>> t = pa.table({"clip_id": ["a", "b", "c"], "video_id": ["v", "v", "w"],
    ...               "split": ["train", "test", "train"], "action": ["x", "x", "y"]})
    >>> s = split_summary(t, 0.5)
    >>> s.splits["train"].clips, s.videos_in_several_splits, s.max_class_deviation.name
    (2, 1, 'y')
    """
    t = _as_table(table)
    sc = _SplitCodes(t)
    n = sc.n
    n_tr, n_te = sc.count(TRAIN), sc.count(TEST)
    achieved = n_tr / (n_tr + n_te) if n_tr + n_te else None
    ref = ratio if ratio is not None else achieved
    videos, people = sc.distinct_per_split("video_id"), sc.distinct_per_split("person")
    splits = {}
    for name in sc.order:
        i = sc.labels.index(name)
        clips = int(sc.per_split[i])
        splits[name] = SplitCounts(clips, (clips / n) if n else 0.0, int(videos[i]), int(people[i]))
    classes, worst = _class_splits(t, sc, ref)
    return SplitSummary(
        clips=n,
        ratio_requested=ratio,
        ratio_achieved=achieved,
        splits=splits,
        videos=int(len(encode(t.column("video_id"))[1])) if "video_id" in sc.cols else 0,
        videos_in_several_splits=sc.in_several("video_id"),
        people_in_several_splits=sc.in_several("person"),
        classes=classes,
        max_class_deviation=worst,
    )


def _class_splits(t: pa.Table, sc: _SplitCodes, ref: float | None) -> tuple[list[ClassSplit], ClassDeviation | None]:
    """Per-class counts by split (largest class first) and the class farthest from ``ref``."""
    if "action" not in sc.cols or t.column("action").null_count == sc.n:
        return [], None
    acodes, alabels = encode(t.column("action"))
    if (acodes < 0).any():
        acodes = np.where(acodes < 0, len(alabels), acodes)
        alabels = alabels + [UNTAGGED]
    m = crosstab(acodes, len(alabels), sc.codes, sc.ns)
    totals = m.sum(axis=1)
    i_tr, i_te = sc.index(TRAIN), sc.index(TEST)
    classes: list[ClassSplit] = []
    worst: ClassDeviation | None = None
    for ci in np.lexsort((np.arange(len(alabels)), -totals)).tolist():
        row = {s: int(m[ci, sc.labels.index(s)]) for s in sc.order}
        tr = int(m[ci, i_tr]) if i_tr is not None else 0
        te = int(m[ci, i_te]) if i_te is not None else 0
        if ref is not None and tr + te:
            share, dev = tr / (tr + te), tr - ref * (tr + te)
            classes.append(ClassSplit(alabels[ci], int(totals[ci]), row, share, dev))
            if worst is None or abs(dev) > abs(worst.clips) + 1e-9:
                worst = ClassDeviation(alabels[ci], dev, share - ref, tr + te)
        else:
            classes.append(ClassSplit(alabels[ci], int(totals[ci]), row))
    return classes, worst


# ---------------------------------------------------------------------------------------
# the command


class SplitOptionsConflict(ConfigError):
    """``keep_released=True`` was combined with options of a computed split (``options`` names them)."""

    def __init__(self, options: Sequence[str]) -> None:
        self.options = tuple(options)
        super().__init__(
            f"keep_released restores the released split; it cannot be combined with {', '.join(self.options)}"
        )


class MissingReleasedSplit(ConfigError):
    """``keep_released=True``, but some clips were imported without a released split."""

    def __init__(self, missing: int, example: str) -> None:
        self.missing, self.example = missing, example
        super().__init__(
            f"keep_released: {missing} clip(s) have no released split (e.g. {example}; imported "
            "without a split from a file whose name does not give one); split them by a ratio instead"
        )


@dataclass
class SplitResult:
    """What :func:`split_dataset` did; ``summary`` is :func:`split_summary` of the result."""

    method: str
    ratio: float | None
    seed: int | None
    stratify: str | None
    group: str | None
    clips: int
    train: int
    test: int
    changed: int
    written: bool
    warnings: list[str]
    summary: SplitSummary
    proposed_left_out: int = 0  # a run's proposals nobody accepted: not split (see annotations.proposed)
    tracks_left_out: int = 0  # videos several people annotated that nobody adjudicated (annotations.tracks)

    @property
    def achieved_ratio(self) -> float | None:
        return self.summary.ratio_achieved


_DEFAULTS = {"ratio": 0.7, "seed": 0, "stratify": "auto", "group": "none"}


def split_dataset(
    dataset: Dataset | str | os.PathLike,
    ratio: float | None = None,
    seed: int | None = None,
    stratify: str | None = None,
    group: str | None = None,
    keep_released: bool = False,
) -> SplitResult:
    """Set the ``split`` column of ``dataset``'s clips.parquet (see the module doc for the rules).

    ``ratio``, ``seed``, ``stratify`` and ``group`` default to 0.7, 0, ``"auto"`` and
    ``"none"``. With ``keep_released`` the split the annotations came with is restored
    (``split := released_split``); giving any of those options as well raises
    :class:`SplitOptionsConflict`, and clips without a released split
    :class:`MissingReleasedSplit`. Writes only when a
    clip's split changes, under the dataset lock, and records the parameters in
    ``dataset.json`` under ``"split"``. When the dataset has an ``actions.parquet`` (after
    ``tag-actions``), its per-split counts (``count_train`` / ``count_test`` /
    ``count_other``) are recomputed from the new split and the file rewritten. Warnings are returned and also issued as
    :class:`SplitWarning`. Clips a run proposed that nobody accepted yet (review status
    ``proposed``) are left out: not assigned, not counted, their split kept as it was;
    ``proposed_left_out`` says how many (see :mod:`v2c_data.annotations.proposed`).

    >>> import tempfile, pathlib, warnings
    >>> from v2c_data.annotations.importer import import_annotations
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "train.txt").write_text("".join(f"v_{i}\\n{i} {i + 1}\\nwait\\n\\n" for i in range(1, 11)))
    >>> _ = import_annotations(d / "ds", [d / "train.txt"], "iit-v2c")
    >>> r = split_dataset(d / "ds", ratio=0.8, seed=3)
    >>> r.train, r.test, r.changed
    (8, 2, 2)
    >>> split_dataset(d / "ds", keep_released=True).train
    10
    >>> split_dataset(d / "ds", keep_released=True, seed=1)
    Traceback (most recent call last):
    ...
    v2c_data.split.SplitOptionsConflict: keep_released restores the released split; it cannot be combined with seed
    """
    given = {"ratio": ratio, "seed": seed, "stratify": stratify, "group": group}
    if keep_released and any(v is not None for v in given.values()):
        raise SplitOptionsConflict([k for k, v in given.items() if v is not None])
    opts = {k: _DEFAULTS[k] if v is None else v for k, v in given.items()}
    ds = Dataset.coerce(dataset)
    # The assignment is computed without the lock on the clips as of ``base_version`` and
    # committed against that version (edits made meanwhile stay; see _write_split).
    clips, base_version = ds.read_versioned("clips")
    if clips.num_rows == 0:
        raise ConfigError(f"{ds.path('clips')}: no clips to split; import annotations first (v2c-data import)")
    proposal = proposed_mask(ds, clips)  # a run's proposals nobody accepted: not split, their split kept
    rule = track_rule(
        clips, overlap_videos(ds.meta)
    )  # tracks of a video nobody adjudicated (or that has its own clips): the same
    if rule.left_out:
        proposal = pc.or_(proposal, track_mask(clips, rule))
    data = clips.filter(pc.invert(proposal))
    if data.num_rows == 0:
        raise ConfigError(
            f"{ds.path('clips')}: all {clips.num_rows} clips are proposals a run made that nobody "
            "accepted yet (review status 'proposed') or tracks of videos nobody adjudicated; "
            "accept, fix or adjudicate some first"
        )
    if keep_released:
        new_split, msgs, params = _released(data), [], {"method": "released"}
    else:
        a = assign_split(data, **opts)
        new_split, msgs = a.split_array(), a.warnings
        method = "grouped" if a.group != "none" else ("stratified" if a.stratify == "action" else "random")
        params = {
            "method": method,
            "ratio": float(opts["ratio"]),
            "seed": int(opts["seed"]),
            "stratify": a.stratify,
            "group": a.group,
        }
    if data.num_rows < clips.num_rows:
        new_split = pc.replace_with_mask(clips.column("split").combine_chunks(), pc.invert(proposal), new_split)
    with ds.lock():
        changed, out = _write_split(ds, clips, new_split, base_version)
        summary = split_summary(out.filter(pc.invert(proposal)), params.get("ratio"))
        params["achieved_ratio"] = summary.ratio_achieved
        if changed or ds.meta.get("split") != params:
            ds.meta["split"] = params
            ds.save_meta()
    for m in msgs:
        warnings.warn(m, SplitWarning, stacklevel=2)
    train, test = summary.splits.get(TRAIN), summary.splits.get(TEST)
    return SplitResult(
        method=params["method"],
        ratio=params.get("ratio"),
        seed=params.get("seed"),
        stratify=params.get("stratify"),
        group=params.get("group"),
        clips=data.num_rows,
        train=train.clips if train else 0,
        test=test.clips if test else 0,
        changed=changed,
        written=bool(changed),
        warnings=msgs,
        summary=summary,
        proposed_left_out=clips.num_rows - data.num_rows - len(rule.left_out),
        tracks_left_out=len(rule.videos_left_out),
    )


def _released(clips: pa.Table) -> pa.Array:
    rel = clips.column("released_split")
    if rel.null_count:
        missing = pc.filter(clips.column("clip_id"), pc.is_null(rel))
        raise MissingReleasedSplit(rel.null_count, missing[0].as_py())
    return rel.combine_chunks()


def _write_split(ds: Dataset, clips: pa.Table, new_split: pa.Array, base_version: int) -> tuple[int, pa.Table]:
    """Commit the new split column (when it changed) against ``base_version`` and recount actions.parquet.

    The split is derived: a clip whose split someone set since the base keeps it.
    """
    old = clips.column("split")
    changed = int(pc.sum(pc.fill_null(pc.not_equal(old, new_split), True).cast(pa.int64())).as_py() or 0)
    out = clips.set_column(clips.schema.get_field_index("split"), get_schema("clips").arrow.field("split"), new_split)
    if changed:
        out = ds.commit_table(
            "clips", out, command="split", base=clips, base_version=base_version, derived=("split",)
        ).table
    if ds.has("actions"):
        # The vocabulary's per-split counts follow the new split (ids, names, kinds unchanged).
        actions = ds.read("actions")
        recounted = recount_actions(actions, out)
        if not recounted.equals(actions):
            ds.write("actions", recounted)
    return changed, out
