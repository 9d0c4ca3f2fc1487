"""``v2c-data report``: dataset statistics as numbers, figures and a Markdown/HTML/JSON report.

Computation and rendering are separate. :func:`report_stats` turns a clips manifest into
a :class:`ReportStats` (every number of the report comes from it; ``.to_dict()`` is the
JSON form); :func:`render_figures`
draws PNGs from that dict with matplotlib's Agg backend; :func:`render_markdown` /
:func:`render_html` lay out the same numbers; :func:`write_report` does all of it for a
dataset directory.

Everything is vectorised (pyarrow/numpy), so a million clips take seconds. Long
breakdowns (thousands of people) are complete in the dict and in ``report.json``, but
figures and tables show only the ``max_items`` largest entries and say so.

>>> import pyarrow as pa
>>> t = pa.table({"clip_id": ["v_1", "v_2", "v_3"], "video_id": ["v", "v", "v"],
...               "start_frame": [0, 20, 80], "end_frame": [20, 80, 90],
...               "command": ["righthand carry cup", "wait", "lefthand pour milk"],
...               "split": ["train", "train", "test"], "action": ["carry", "wait", "pour"]})
>>> s = report_stats(t)
>>> s.clips, s.duration.short_clips, s.vocabulary.test_only_words
(3, 2, ['lefthand', 'milk', 'pour'])
"""

from __future__ import annotations

import html
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .annotations.proposed import without_proposed
from . import __version__
from .dataset import Dataset
from .errors import ConfigError
from .fsutil import atomic_path, atomic_write_bytes
from .split import TEST, TRAIN, UNSPLIT, SplitCounts, crosstab, distinct_pairs, encode, split_order, split_summary

FPS = 15.0
N_FRAMES = 30
REPORT_FORMATS = ("md", "html", "json")
BREAKDOWNS = ("person", "camera", "activity")
UNKNOWN = "(unknown)"
REQUIRED = ("clip_id", "video_id", "start_frame", "end_frame", "command")
OPTIONAL = ("split", "action", "person", "camera", "activity", "clip_status")
FIG_DPI = 100


# ---------------------------------------------------------------------------------------
# statistics


GARBAGE = "garbage"


def _garbage_names(ds: Dataset) -> set[str]:
    """Names of the classes that are not verb classes: ``kind != "verb"`` in actions.parquet."""
    if not ds.has("actions"):
        return {GARBAGE}
    acts = ds.read("actions")
    if "kind" not in acts.column_names:
        return {GARBAGE}
    return {
        n
        for n, k in zip(acts.column("name").to_pylist(), acts.column("kind").to_pylist())
        if k is not None and k != "verb"
    }


def _load(source: Dataset | str | os.PathLike | pa.Table | Any) -> tuple[pa.Table, str | None, set[str]]:
    if isinstance(source, (str, os.PathLike)):
        source = Dataset.open(source)
    if isinstance(source, Dataset):  # its data: no proposal nobody accepted, no unadjudicated track
        return without_proposed(source, source.read("clips"))[0], source.meta.get("name"), _garbage_names(source)
    if isinstance(source, pa.Table):
        return source, None, {GARBAGE}
    try:
        return pa.Table.from_pandas(source, preserve_index=False), None, {GARBAGE}
    except (TypeError, ValueError, pa.ArrowException) as e:
        raise ConfigError(
            f"report_stats needs a Dataset, a dataset path or a clips table, got {type(source).__name__} ({e})"
        ) from None


def _codes_with(col: pa.ChunkedArray | pa.Array, null_label: str) -> tuple[np.ndarray, list[str]]:
    codes, labels = encode(col)
    if (codes < 0).any():
        codes = np.where(codes < 0, len(labels), codes)
        labels = labels + [null_label]
    return codes, labels


def _num(x: float) -> float:
    return float(round(float(x), 6))


def _describe(values: np.ndarray) -> dict[str, float]:
    q = np.percentile(values, [10, 50, 90]) if len(values) else [0, 0, 0]
    return {
        "min": _num(values.min()) if len(values) else 0.0,
        "p10": _num(q[0]),
        "median": _num(q[1]),
        "mean": _num(values.mean()) if len(values) else 0.0,
        "p90": _num(q[2]),
        "max": _num(values.max()) if len(values) else 0.0,
    }


def duration_edges(max_frames: int) -> list[int]:
    """Histogram bin edges in frames: 0, then ~√2 steps through 30 (the sampled length)
    until past ``max_frames``. Bins are ``[edge_i, edge_i+1)``.

    >>> duration_edges(100)
    [0, 1, 2, 3, 4, 5, 8, 11, 15, 21, 30, 42, 60, 85, 120]
    """
    edges = {0}
    k = -10
    while True:
        e = int(round(N_FRAMES * 2 ** (k / 2)))
        edges.add(max(e, 1))
        if e > max_frames:
            break
        k += 1
    return sorted(edges)


@dataclass(frozen=True)
class ActionStats:
    """The class distribution: verb classes, garbage clips apart, classes on one side only."""

    classes: int
    garbage_clips: int
    tagged_clips: int
    untagged_clips: int
    distribution: list[dict[str, Any]]  # {"action", "clips", "share", "splits"}, largest first
    only_in_train: list[str]
    only_in_test: list[str]


@dataclass(frozen=True)
class LengthStats:
    """Words per command."""

    min: int
    max: int
    mean: float
    histogram: list[dict[str, Any]]  # {"words", "clips", "splits"}


@dataclass(frozen=True)
class VocabularyStats:
    """Words and commands, per split, and what test has that train has not."""

    size: int
    words: int
    by_split: dict[str, int]
    test_only_count: int
    test_only_words: list[str]
    test_clips_with_test_only_words: int
    top_words: list[dict[str, Any]]
    distinct_commands: int
    distinct_commands_by_split: dict[str, int]
    test_commands_unseen_in_train: int


@dataclass(frozen=True)
class DurationStats:
    """Clip durations in frames and seconds, and the clips shorter than the sampled length."""

    frames: dict[str, float]  # min, p10, median, mean, p90, max
    seconds: dict[str, float]
    total_hours: float
    short_threshold_frames: int
    short_clips: int
    short_share: float
    short_by_split: dict[str, dict[str, Any]]
    histogram: dict[str, Any]  # edges_frames, counts, splits


@dataclass(frozen=True)
class Breakdown:
    """Clips by one key (person, camera, activity)."""

    distinct: int
    unknown_clips: int
    items: list[dict[str, Any]]  # {"value", "clips", "videos", "splits"}, largest first


@dataclass(frozen=True)
class ReportStats:
    """Every number of the report; :meth:`to_dict` is ``report.json``'s ``stats``."""

    dataset: str | None
    clips: int
    videos: int
    fps: float
    n_frames: int
    splits: dict[str, SplitCounts]
    videos_in_several_splits: int
    people_in_several_splits: int
    actions: ActionStats
    command_length: LengthStats
    vocabulary: VocabularyStats
    duration: DurationStats
    breakdowns: dict[str, Breakdown]
    clip_status: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        """A plain, JSON-ready dict with the fields in order (nested records become dicts)."""
        return asdict(self)


class _BySplit:
    """The split column as codes, in display order; ``per_split`` turns a count row into a dict."""

    def __init__(self, split_col: pa.ChunkedArray) -> None:
        self.codes, self.labels = _codes_with(split_col, UNSPLIT)
        self.ns = len(self.labels)
        self.order = split_order(self.labels)
        self.idx = [self.labels.index(s) for s in self.order]

    def per_split(self, row: np.ndarray) -> dict[str, int]:
        return {s: int(row[i]) for s, i in zip(self.order, self.idx)}

    def has(self, row: np.ndarray, name: str, size: int) -> np.ndarray:
        """``row > 0`` in split ``name`` (all False when there is no such split)."""
        return row[:, self.labels.index(name)] > 0 if name in self.labels else np.zeros(size, bool)


def report_stats(
    source: Dataset | str | os.PathLike | pa.Table | Any, fps: float = FPS, n_frames: int = N_FRAMES
) -> ReportStats:
    """Every number of the report, as a :class:`ReportStats` (``.to_dict()``: JSON-ready).

    ``source`` is a :class:`Dataset`, a dataset path, or a clips table (pyarrow or pandas)
    with at least ``clip_id, video_id, start_frame, end_frame, command``; ``split``,
    ``action``, ``person``, ``camera``, ``activity`` are used when present. ``fps`` turns
    frames into seconds; clips shorter than ``n_frames`` need padding.

    Sections: ``splits`` (clips/share/videos/people per split),
    ``videos_in_several_splits``, ``people_in_several_splits``, ``actions`` (class
    distribution, sorted by frequency, with per-split counts), ``command_length``
    (words per command), ``duration`` (frames and seconds, histogram, short clips),
    ``vocabulary`` (size, per split, words seen only in test), ``breakdowns``
    (person/camera/activity) and ``clip_status``. ``actions.classes`` counts verb
    classes only; clips of the garbage class (``kind="garbage"`` in actions.parquet, or the
    class named ``garbage`` without one) are counted apart in ``actions.garbage_clips``.

    >>> import pyarrow as pa
    >>> t = pa.table({"clip_id": ["a_1", "b_1"], "video_id": ["a", "b"], "start_frame": [0, 0],
    ...               "end_frame": [45, 15], "command": ["wait", "body walk"], "split": ["train", "test"]})
    >>> s = report_stats(t)
    >>> s.duration.seconds["max"], s.command_length.histogram[1]["clips"]
    (3.0, 1)
    """
    table, name, garbage = _load(source)
    missing = [c for c in REQUIRED if c not in table.column_names]
    if missing:
        raise ConfigError(f"clips table lacks column(s) {', '.join(missing)}")
    n = table.num_rows
    if n == 0:
        raise ConfigError("no clips to report on; import annotations first (v2c-data import)")
    if not fps > 0:
        raise ConfigError(f"fps must be positive, got {fps}")
    cols = {
        c: (table.column(c) if c in table.column_names else pa.chunked_array([pa.nulls(n, pa.string())]))
        for c in OPTIONAL
    }
    summary = split_summary(
        table.select([c for c in ("clip_id", "video_id", "split", "person") if c in table.column_names])
    )
    by = _BySplit(cols["split"])
    words = pc.utf8_split_whitespace(table.column("command"))
    return ReportStats(
        dataset=name,
        clips=n,
        videos=summary.videos,
        fps=float(fps),
        n_frames=int(n_frames),
        splits=summary.splits,
        videos_in_several_splits=summary.videos_in_several_splits,
        people_in_several_splits=summary.people_in_several_splits,
        actions=_action_stats(cols["action"], garbage, by, n),
        command_length=_length_stats(words, by),
        vocabulary=_vocabulary_stats(table.column("command"), words, by, n),
        duration=_duration_stats(table, by, fps, n_frames),
        breakdowns={key: _breakdown(cols[key], table.column("video_id"), by, n) for key in BREAKDOWNS},
        clip_status=_clip_status(cols["clip_status"]),
    )


def _action_stats(action: pa.ChunkedArray, garbage: set[str], by: _BySplit, n: int) -> ActionStats:
    acodes, alabels = encode(action)
    tagged = acodes >= 0
    m = crosstab(acodes[tagged], len(alabels), by.codes[tagged], by.ns)
    totals = m.sum(axis=1)
    dist = [
        {"action": alabels[i], "clips": int(totals[i]), "share": _num(totals[i] / n), "splits": by.per_split(m[i])}
        for i in np.lexsort((np.arange(len(alabels)), -totals)).tolist()
    ]
    in_tr, in_te = by.has(m, TRAIN, len(alabels)), by.has(m, TEST, len(alabels))
    is_garbage = np.array([lab in garbage for lab in alabels], dtype=bool)
    return ActionStats(
        classes=int((~is_garbage).sum()),
        garbage_clips=int(totals[is_garbage].sum()),
        tagged_clips=int(tagged.sum()),
        untagged_clips=int(n - tagged.sum()),
        distribution=dist,
        only_in_train=[alabels[i] for i in np.flatnonzero(in_tr & ~in_te)],
        only_in_test=[alabels[i] for i in np.flatnonzero(in_te & ~in_tr)],
    )


def _length_stats(words: pa.ChunkedArray, by: _BySplit) -> LengthStats:
    lengths = pc.fill_null(pc.list_value_length(words), 0).to_numpy(zero_copy_only=False).astype(np.int64)
    max_len = int(lengths.max())
    lm = crosstab(lengths, max_len + 1, by.codes, by.ns)
    return LengthStats(
        min=int(lengths.min()),
        max=max_len,
        mean=_num(lengths.mean()),
        histogram=[
            {"words": int(w), "clips": int(lm[w].sum()), "splits": by.per_split(lm[w])}
            for w in range(max_len + 1)
            if lm[w].sum() or w >= 1
        ],
    )


def _vocabulary_stats(command: pa.ChunkedArray, words: pa.ChunkedArray, by: _BySplit, n: int) -> VocabularyStats:
    flat = pc.list_flatten(words)
    parent = pc.list_parent_indices(words).to_numpy(zero_copy_only=False)
    wcodes, vocab = encode(flat)
    nv = len(vocab)
    wm = crosstab(wcodes, nv, by.codes[parent], by.ns)
    word_tot = wm.sum(axis=1)
    test_only = by.has(wm, TEST, nv) & ~by.has(wm, TRAIN, nv)
    test_clips_unseen = 0
    if TEST in by.labels and test_only.any():
        flagged = np.zeros(n, dtype=bool)
        flagged[parent[test_only[wcodes]]] = True
        test_clips_unseen = int((flagged & (by.codes == by.labels.index(TEST))).sum())
    ccodes, cvocab = encode(command)
    cm = crosstab(ccodes, len(cvocab), by.codes, by.ns)
    top = np.lexsort((np.arange(nv), -word_tot))[:20]
    return VocabularyStats(
        size=nv,
        words=int(word_tot.sum()),
        by_split=by.per_split((wm > 0).sum(axis=0)),
        test_only_count=int(test_only.sum()),
        test_only_words=[vocab[i] for i in np.flatnonzero(test_only)],
        test_clips_with_test_only_words=test_clips_unseen,
        top_words=[{"word": vocab[i], "count": int(word_tot[i])} for i in top.tolist()],
        distinct_commands=len(cvocab),
        distinct_commands_by_split=by.per_split((cm > 0).sum(axis=0)),
        test_commands_unseen_in_train=int((by.has(cm, TEST, len(cvocab)) & ~by.has(cm, TRAIN, len(cvocab))).sum()),
    )


def _duration_stats(table: pa.Table, by: _BySplit, fps: float, n_frames: int) -> DurationStats:
    start = table.column("start_frame").to_numpy().astype(np.int64)
    end = table.column("end_frame").to_numpy().astype(np.int64)
    frames = np.maximum(end - start, 0)
    edges = duration_edges(int(frames.max()))
    bins = np.searchsorted(np.asarray(edges), frames, side="right") - 1
    dm = crosstab(bins, len(edges) - 1, by.codes, by.ns)
    short = frames < n_frames
    short_by_split = np.bincount(by.codes[short], minlength=by.ns)
    all_by_split = np.bincount(by.codes, minlength=by.ns)
    return DurationStats(
        frames=_describe(frames.astype(np.float64)),
        seconds=_describe(frames / fps),
        total_hours=_num(frames.sum() / fps / 3600.0),
        short_threshold_frames=int(n_frames),
        short_clips=int(short.sum()),
        short_share=_num(short.mean()),
        short_by_split={
            s: {
                "clips": int(short_by_split[i]),
                "share": _num(short_by_split[i] / all_by_split[i]) if all_by_split[i] else 0.0,
            }
            for s, i in zip(by.order, by.idx)
        },
        histogram={
            "edges_frames": edges,
            "counts": dm.sum(axis=1).astype(int).tolist(),
            "splits": {s: dm[:, i].astype(int).tolist() for s, i in zip(by.order, by.idx)},
        },
    )


def _breakdown(col: pa.ChunkedArray, video_id: pa.ChunkedArray, by: _BySplit, n: int) -> Breakdown:
    vcodes, vlabels = encode(video_id)
    kc, kl = encode(col)
    known = kc >= 0
    km = crosstab(kc[known], len(kl), by.codes[known], by.ns)
    kv = distinct_pairs(vcodes[known], len(vlabels), kc[known], len(kl))
    kt = km.sum(axis=1)
    return Breakdown(
        distinct=len(kl),
        unknown_clips=int(n - known.sum()),
        items=[
            {"value": kl[i], "clips": int(kt[i]), "videos": int(kv[i]), "splits": by.per_split(km[i])}
            for i in np.lexsort((np.arange(len(kl)), -kt)).tolist()
        ],
    )


def _clip_status(col: pa.ChunkedArray) -> dict[str, int]:
    stc, stl = encode(col)
    counts = np.bincount(stc[stc >= 0], minlength=len(stl))
    out = {stl[i]: int(counts[i]) for i in range(len(stl))}
    if (stc < 0).any() and stl:
        out["(not segmented)"] = int((stc < 0).sum())
    return out


def _stats_dict(stats: ReportStats | dict[str, Any]) -> dict[str, Any]:
    return stats.to_dict() if isinstance(stats, ReportStats) else stats


# ---------------------------------------------------------------------------------------
# figures

_SPLIT_COLOURS = {TRAIN: "#4C72B0", TEST: "#DD8452", "val": "#55A868", UNSPLIT: "#8C8C8C"}
_OTHER_COLOURS = ["#8172B3", "#937860", "#DA8BC3", "#CCB974", "#64B5CD"]


def _colour(split: str, i: int) -> str:
    return _SPLIT_COLOURS.get(split, _OTHER_COLOURS[i % len(_OTHER_COLOURS)])


def _new_figure(width_in: float, height_in: float):
    # The Agg canvas directly: no pyplot, no global backend state, no display needed.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=FIG_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> dict[str, Any]:
    w, h = fig.canvas.get_width_height()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=FIG_DPI, metadata={"Software": None})
    return {"file": path.name, "width": int(w), "height": int(h)}


def _stacked_bars(
    labels: Sequence[str],
    series: dict[str, Sequence[int]],
    title: str,
    xlabel: str,
    ylabel: str = "clips",
    rotate: bool = True,
):
    """Vertical bars, one per label, stacked by split; width grows with the label count."""
    k = len(labels)
    longest = max((len(s) for s in labels), default=1)
    fig = _new_figure(max(8.0, 0.3 * k + 2.0), 5.0 + (0.07 * min(longest, 30) if rotate else 0))
    ax = fig.add_subplot()
    x = np.arange(k)
    bottom = np.zeros(k)
    for i, (s, vals) in enumerate(series.items()):
        v = np.asarray(vals, dtype=float)
        if not v.any():
            continue
        ax.bar(x, v, 0.8, bottom=bottom, label=s, color=_colour(s, i))
        bottom += v
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylim(0, max(float(bottom.max()) if k else 1.0, 1.0) * 1.12)
    ax.set_xticks(x)
    if rotate:
        ax.set_xticklabels(labels, rotation=60, ha="right", rotation_mode="anchor", fontsize=9)
    else:
        ax.set_xticklabels(labels, fontsize=9)
    ax.set_xlim(-0.6, k - 0.4)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    if len([v for v in series.values() if np.any(v)]) > 1:
        ax.legend(frameon=False)
    return fig


def _split_series(items: list[dict[str, Any]], splits: Iterable[str]) -> dict[str, list[int]]:
    return {s: [it["splits"].get(s, 0) for it in items] for s in splits}


def _duration_figure(d: dict[str, Any], fps: float, splits: list[str]):
    """Clip durations on a log axis in frames (seconds on top), stacked by split, the sampled length marked."""
    edges = np.asarray(d["histogram"]["edges_frames"], dtype=float)
    lefts = np.maximum(edges[:-1], 0.8)
    widths = edges[1:] - lefts
    fig = _new_figure(9.0, 4.8)
    ax = fig.add_subplot()
    bottom = np.zeros(len(lefts))
    for i, s in enumerate(splits):
        v = np.asarray(d["histogram"]["splits"][s], dtype=float)
        if v.any():
            ax.bar(
                lefts,
                v,
                widths,
                bottom=bottom,
                align="edge",
                label=s,
                color=_colour(s, i),
                edgecolor="white",
                linewidth=0.5,
            )
            bottom += v
    ax.set_xscale("log")
    thr = d["short_threshold_frames"]
    from matplotlib.ticker import FuncFormatter, MaxNLocator, NullFormatter

    filled = np.flatnonzero(np.asarray(d["histogram"]["counts"]) > 0)
    lo, hi = 1.0, 4000.0
    if len(filled):
        lo, hi = min(lefts[filled[0]], thr) / 1.15, max(edges[filled[-1] + 1], thr) * 1.15
    ax.set_xlim(lo, hi)
    ax.set_xticks(
        [t for t in (1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 1200, 3000, 6000, 12000, 30000) if lo <= t <= hi]
    )
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylim(0, max(float(bottom.max()), 1.0) * 1.15)
    ax.axvline(
        thr,
        color="#C44E52",
        linestyle="--",
        linewidth=1.5,
        label=f"{thr} frames: {100 * d['short_share']:.1f}% of clips shorter (padded)",
    )
    top = ax.secondary_xaxis("top", functions=(lambda f: f / fps, lambda s: s * fps))
    top.set_xlabel("seconds")
    top.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel(f"frames (at {fps:g} fps)")
    ax.set_ylabel("clips")
    ax.set_title(f"Clip duration: median {d['frames']['median']:g} frames ({d['seconds']['median']:.2f} s)")
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    ax.legend(frameon=False, fontsize=9)
    return fig


def render_figures(
    stats: ReportStats | dict[str, Any], out_dir: str | os.PathLike, max_items: int = 50
) -> dict[str, dict[str, Any]]:
    """Draw the report's PNG figures from :func:`report_stats`'s dict into ``out_dir``.

    Returns ``{name: {"file", "width", "height"}}`` (pixels). Figures for which the
    manifest has no data (no actions, no people) are skipped; breakdowns with more than
    ``max_items`` entries show the largest ``max_items`` only (the dict keeps them all).
    """
    stats = _stats_dict(stats)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    splits = list(stats["splits"])
    figs: dict[str, dict[str, Any]] = {}

    dist = stats["actions"]["distribution"]
    if dist:
        shown = dist[: max(max_items, 100)]
        more = f" (top {len(shown)} of {len(dist)})" if len(shown) < len(dist) else ""
        fig = _stacked_bars(
            [d["action"] for d in shown],
            _split_series(shown, splits),
            f"Action classes by frequency{more}: {stats['actions']['classes']} verb classes"
            + (" + garbage" if stats["actions"].get("garbage_clips") else "")
            + f", {stats['actions']['tagged_clips']} clips",
            "action class",
        )
        figs["class_distribution"] = _save(fig, out / "class_distribution.png")

    hist = [h for h in stats["command_length"]["histogram"] if h["words"] >= 1 or h["clips"]]
    fig = _stacked_bars(
        [str(h["words"]) for h in hist],
        _split_series(hist, splits),
        f"Command length (mean {stats['command_length']['mean']:.2f} words)",
        "words per command",
        rotate=False,
    )
    figs["command_length"] = _save(fig, out / "command_length.png")

    figs["clip_duration"] = _save(_duration_figure(stats["duration"], stats["fps"], splits), out / "clip_duration.png")

    for key in BREAKDOWNS:
        b = stats["breakdowns"][key]
        if not b["items"]:
            continue
        shown = b["items"][:max_items]
        more = f" (top {len(shown)} of {b['distinct']} by clips)" if len(shown) < b["distinct"] else ""
        fig = _stacked_bars([it["value"] for it in shown], _split_series(shown, splits), f"Clips by {key}{more}", key)
        figs[f"by_{key}"] = _save(fig, out / f"by_{key}.png")
    return figs


# ---------------------------------------------------------------------------------------
# documents: a list of blocks rendered to Markdown or HTML


@dataclass
class _Table:
    headers: list[str]
    rows: list[list[Any]]
    note: str | None = None


@dataclass
class _Doc:
    title: str
    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def h(self, text: str) -> None:
        self.blocks.append(("h", text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def img(self, alt: str, file: str) -> None:
        self.blocks.append(("img", (alt, file)))

    def table(self, headers: list[str], rows: list[list[Any]], note: str | None = None) -> None:
        self.blocks.append(("table", _Table(headers, rows, note)))


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
    return str(v)


def _build_doc(stats: dict[str, Any], figures: dict[str, dict[str, Any]], max_items: int) -> _Doc:
    name = stats.get("dataset") or "dataset"
    doc = _Doc(f"{name}: dataset report")
    splits = list(stats["splits"])
    _doc_summary(doc, stats)
    _doc_actions(doc, stats["actions"], figures, splits)
    _doc_lengths(doc, stats["command_length"], figures, splits)
    _doc_durations(doc, stats["duration"], stats["fps"], figures, splits)
    _doc_vocabulary(doc, stats["vocabulary"])
    for key in BREAKDOWNS:
        _doc_breakdown(doc, key, stats["breakdowns"][key], figures, splits, max_items)
    if stats["clip_status"]:
        doc.h("Clip status")
        doc.table(["status", "clips"], [[k, n] for k, n in stats["clip_status"].items()])
    return doc


def _doc_summary(doc: _Doc, stats: dict[str, Any]) -> None:
    a, v, d = stats["actions"], stats["vocabulary"], stats["duration"]
    doc.h("Summary")
    doc.table(
        ["quantity", "value"],
        [
            ["clips", stats["clips"]],
            ["videos", stats["videos"]],
            ["people", stats["breakdowns"]["person"]["distinct"]],
            ["cameras", stats["breakdowns"]["camera"]["distinct"]],
            ["activities", stats["breakdowns"]["activity"]["distinct"]],
            ["action classes (verbs)", a["classes"]],
            ["garbage clips (no verb)", a.get("garbage_clips", 0)],
            ["vocabulary size", v["size"]],
            ["words seen only in test", v["test_only_count"]],
            ["distinct commands", v["distinct_commands"]],
            ["total duration (hours)", f"{d['total_hours']:.2f}"],
            [
                f"clips shorter than {d['short_threshold_frames']} frames (padded)",
                f"{d['short_clips']} ({_pct(d['short_share'])})",
            ],
        ],
    )
    doc.h("Splits")
    doc.table(
        ["split", "clips", "share", "videos", "people"],
        [[s, x["clips"], _pct(x["share"]), x["videos"], x["people"]] for s, x in stats["splits"].items()],
    )
    doc.p(
        f"Videos with clips in more than one split: {stats['videos_in_several_splits']}; "
        f"people in more than one split: {stats['people_in_several_splits']}. "
        "A per-clip split (such as the released IIT-V2C one) shares videos between train and test; "
        "`v2c-data split --group video` keeps them apart."
    )


def _doc_actions(doc: _Doc, a: dict[str, Any], figures: dict[str, dict[str, Any]], splits: list[str]) -> None:
    doc.h("Action classes")
    if not a["distribution"]:
        doc.p("No action classes yet: run `v2c-data tag-actions`.")
        return
    if "class_distribution" in figures:
        doc.img("Action classes by frequency, split into train and test", figures["class_distribution"]["file"])
    doc.table(
        ["action", "clips", "share"] + splits,
        [[x["action"], x["clips"], _pct(x["share"])] + [x["splits"][s] for s in splits] for x in a["distribution"]],
    )
    doc.p(
        f"{a['classes']} verb classes over {a['tagged_clips']} tagged clips"
        + (f", of which {a['garbage_clips']} in the garbage class (no verb)" if a.get("garbage_clips") else "")
        + (f"; {a['untagged_clips']} clips untagged" if a["untagged_clips"] else "")
        + ". "
        + f"Classes only in train: {', '.join(a['only_in_train']) or 'none'}. "
        + f"Classes only in test: {', '.join(a['only_in_test']) or 'none'}."
    )


def _doc_lengths(doc: _Doc, cl: dict[str, Any], figures: dict[str, dict[str, Any]], splits: list[str]) -> None:
    doc.h("Command length")
    if "command_length" in figures:
        doc.img("Words per command, by split", figures["command_length"]["file"])
    doc.table(
        ["words", "clips"] + splits,
        [[h["words"], h["clips"]] + [h["splits"][s] for s in splits] for h in cl["histogram"] if h["clips"]],
    )
    doc.p(f"Commands have {cl['min']} to {cl['max']} words, {cl['mean']:.2f} on average.")


def _doc_durations(
    doc: _Doc, d: dict[str, Any], fps: float, figures: dict[str, dict[str, Any]], splits: list[str]
) -> None:
    doc.h("Clip duration")
    if "clip_duration" in figures:
        doc.img(
            "Clip duration histogram in frames and seconds; the 30-frame line is marked",
            figures["clip_duration"]["file"],
        )
    keys = ("min", "p10", "median", "mean", "p90", "max")
    doc.table(
        ["", *keys],
        [
            ["frames"] + [f"{d['frames'][k]:.1f}".removesuffix(".0") for k in keys],
            ["seconds"] + [f"{d['seconds'][k]:.2f}" for k in keys],
        ],
    )
    doc.p(
        f"The model samples {d['short_threshold_frames']} frames per clip; {d['short_clips']} clips "
        f"({_pct(d['short_share'])}) are shorter and get padded. By split: "
        + ", ".join(f"{s} {x['clips']} ({_pct(x['share'])})" for s, x in d["short_by_split"].items())
        + "."
    )
    e = d["histogram"]["edges_frames"]
    doc.table(
        ["frames", "seconds", "clips"] + splits,
        [
            [f"{e[i]}–{e[i + 1] - 1}", f"{e[i] / fps:.2f}–{e[i + 1] / fps:.2f}", d["histogram"]["counts"][i]]
            + [d["histogram"]["splits"][s][i] for s in splits]
            for i in range(len(e) - 1)
            if d["histogram"]["counts"][i]
        ],
    )


def _doc_vocabulary(doc: _Doc, v: dict[str, Any]) -> None:
    doc.h("Vocabulary")
    doc.table(
        ["quantity", "value"],
        [["vocabulary size", v["size"]], ["word tokens", v["words"]]]
        + [[f"words in {s}", n] for s, n in v["by_split"].items()]
        + [
            ["words seen only in test", v["test_only_count"]],
            ["test clips with a test-only word", v["test_clips_with_test_only_words"]],
            ["distinct commands", v["distinct_commands"]],
            ["test commands not in train", v["test_commands_unseen_in_train"]],
        ],
    )
    shown = v["test_only_words"][:200]
    doc.p(
        "Words seen only in test: "
        + (", ".join(f"`{w}`" for w in shown) or "none")
        + (f" … and {len(v['test_only_words']) - len(shown)} more" if len(shown) < len(v["test_only_words"]) else "")
        + ". The vocabulary must handle them as unknown words."
    )
    doc.table(["word", "count"], [[x["word"], x["count"]] for x in v["top_words"]], note="Most frequent words.")


def _doc_breakdown(
    doc: _Doc, key: str, b: dict[str, Any], figures: dict[str, dict[str, Any]], splits: list[str], max_items: int
) -> None:
    doc.h(f"By {key}")
    if not b["items"]:
        doc.p(f"No {key} information (video ids are not Breakfast-style).")
        return
    if f"by_{key}" in figures:
        doc.img(f"Clips by {key}, by split", figures[f"by_{key}"]["file"])
    items = b["items"][:max_items]
    note = f"Largest {len(items)} of {b['distinct']}; all are in report.json." if len(items) < b["distinct"] else None
    doc.table(
        [key, "clips", "videos"] + splits,
        [[x["value"], x["clips"], x["videos"]] + [x["splits"][s] for s in splits] for x in items],
        note,
    )
    if b["unknown_clips"]:
        doc.p(f"{b['unknown_clips']} clips have no {key}.")


def _md_cell(v: Any) -> str:
    return _fmt(v).replace("&", "&amp;").replace("<", "&lt;").replace("|", "\\|").replace("\n", " ")


def render_markdown(
    stats: ReportStats | dict[str, Any], figures: dict[str, dict[str, Any]] | None = None, max_items: int = 50
) -> str:
    """The report as Markdown; ``figures`` (from :func:`render_figures`) are embedded by file name.

    >>> import pyarrow as pa
    >>> t = pa.table({"clip_id": ["a_1"], "video_id": ["a"], "start_frame": [0], "end_frame": [9],
    ...               "command": ["wait"], "split": ["train"]})
    >>> "| clips | 1 |" in render_markdown(report_stats(t))
    True
    """
    doc = _build_doc(_stats_dict(stats), figures or {}, max_items)
    lines = [f"# {doc.title}", ""]
    for kind, x in doc.blocks:
        if kind == "h":
            lines += [f"## {x}", ""]
        elif kind == "p":
            lines += [x, ""]
        elif kind == "img":
            lines += [f"![{x[0]}]({x[1]})", ""]
        else:
            lines.append("| " + " | ".join(_md_cell(h) for h in x.headers) + " |")
            lines.append("|" + "|".join(" --- " if i == 0 else " ---: " for i in range(len(x.headers))) + "|")
            lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in x.rows]
            lines.append("")
            if x.note:
                lines += [f"*{x.note}*", ""]
    lines.append(f"*Generated by v2c-data {__version__} from clips.parquet.*")
    return "\n".join(lines) + "\n"


def _inline_html(text: str) -> str:
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def render_html(
    stats: ReportStats | dict[str, Any], figures: dict[str, dict[str, Any]] | None = None, max_items: int = 50
) -> str:
    """The report as a standalone HTML page (figures referenced by relative file name)."""
    doc = _build_doc(_stats_dict(stats), figures or {}, max_items)
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(doc.title)}</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:2px 8px}"
        "td.n{text-align:right}img{max-width:100%}</style></head><body>",
        f"<h1>{html.escape(doc.title)}</h1>",
    ]
    for kind, x in doc.blocks:
        if kind == "h":
            out.append(f"<h2>{html.escape(x)}</h2>")
        elif kind == "p":
            out.append(f"<p>{_inline_html(x)}</p>")
        elif kind == "img":
            out.append(f'<p><img src="{html.escape(x[1])}" alt="{html.escape(x[0])}"></p>')
        else:
            out.append(
                "<table><thead><tr>"
                + "".join(f"<th>{html.escape(str(h))}</th>" for h in x.headers)
                + "</tr></thead><tbody>"
            )
            for r in x.rows:
                out.append(
                    "<tr>"
                    + "".join(
                        f'<td class="n">{html.escape(_fmt(c))}</td>'
                        if isinstance(c, (int, float)) and i
                        else f"<td>{html.escape(_fmt(c))}</td>"
                        for i, c in enumerate(r)
                    )
                    + "</tr>"
                )
            out.append("</tbody></table>")
            if x.note:
                out.append(f"<p><em>{html.escape(x.note)}</em></p>")
    out.append(f"<p><em>Generated by v2c-data {html.escape(__version__)} from clips.parquet.</em></p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------
# the command


@dataclass
class ReportResult:
    """What :func:`write_report` wrote: ``files`` by kind, ``figures`` with pixel sizes."""

    stats: ReportStats
    out_dir: Path
    files: dict[str, Path]
    figures: dict[str, dict[str, Any]]


def write_report(
    dataset: Dataset | str | os.PathLike,
    out: str | os.PathLike | None = None,
    formats: Sequence[str] = ("md",),
    max_items: int = 50,
    fps: float = FPS,
    n_frames: int = N_FRAMES,
) -> ReportResult:
    """Compute :func:`report_stats` for ``dataset`` and write the report into ``out``.

    ``out`` defaults to ``DATASET/reports``. ``formats`` is any of ``md``, ``html``
    (each with the PNG figures) and ``json`` (``report.json``: the stats dict, no figures).
    Files are written atomically.

    >>> from v2c_data.examples import example_dataset
    >>> root = example_dataset("v_1\\n0 45\\nrighthand carry cup\\n\\n")
    >>> r = write_report(root, formats=["json"])
    >>> sorted(r.files), json.loads(r.files["json"].read_text())["stats"]["clips"]
    (['json'], 1)
    """
    ds = Dataset.coerce(dataset)
    fmts = list(dict.fromkeys(formats))
    bad = [f for f in fmts if f not in REPORT_FORMATS]
    if bad or not fmts:
        raise ConfigError(
            f"unknown report format {', '.join(bad) or '(none)'}; choose from {', '.join(REPORT_FORMATS)}"
        )
    if max_items < 1:
        raise ConfigError(f"max_items must be at least 1, got {max_items}")
    out_dir = Path(out) if out is not None else ds.root / "reports"
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"{out_dir}: exists and is not a directory")
    stats = report_stats(ds, fps=fps, n_frames=n_frames)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{out_dir}: cannot create the report directory ({e.strerror or e})") from None
    files: dict[str, Path] = {}
    figures: dict[str, dict[str, Any]] = {}
    plain = stats.to_dict()
    if "md" in fmts or "html" in fmts:
        figures = render_figures(plain, out_dir, max_items=max_items)
        for name, f in figures.items():
            files[name] = out_dir / f["file"]
    if "md" in fmts:
        files["md"] = out_dir / "report.md"
        atomic_write_bytes(files["md"], render_markdown(plain, figures, max_items).encode())
    if "html" in fmts:
        files["html"] = out_dir / "report.html"
        atomic_write_bytes(files["html"], render_html(plain, figures, max_items).encode())
    if "json" in fmts:
        files["json"] = out_dir / "report.json"
        doc = {"format": "v2c-data-report", "version": 1, "tool_version": __version__, "stats": plain}
        atomic_write_bytes(files["json"], (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode())
    return ReportResult(stats=stats, out_dir=out_dir, files=files, figures=figures)
