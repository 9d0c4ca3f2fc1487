"""Hugging Face ``datasets``: ``export --format hf`` and ``import --format hf``.

The export, ``OUT/hf/``, opens both ways:

* ``datasets.load_from_disk("OUT/hf")`` (the Arrow files of ``save_to_disk``), and
* ``datasets.load_dataset("parquet", data_dir="OUT/hf/data")`` or ``load_dataset("OUT/hf")``
  (``data/<split>-00000-of-00001.parquet`` with the Hub's layout; ``README.md`` is the
  dataset card with the YAML header the Hub reads: features, splits, sizes, configs,
  license, citation).

One row per clip, one split per split of the dataset (clips without one are ``unsplit``).
Feature types: ``action`` is a ``ClassLabel`` with the class names (-1: untagged), ``clip``
a ``Video(decode=False)`` of the clip file (when ``segment --write-clips`` made them):
in the Parquet files its absolute path (``datasets`` resolves a relative one against the
working directory, so they point at this machine's dataset folder); in the Arrow copy the
file's bytes, which ``save_to_disk`` always embeds, and with ``features=NAME`` the feature set as
``Array2D((n, D), float32)`` plus ``real_frames`` (padding is at the end).

The import reads an export back (``load_from_disk``): clip id, video, frames (the
annotated end), command and split, the fields an importer fills; the derived columns
come back with ``tag-actions``.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from .annotations.proposed import without_proposed
from .card import PAPER_CITATION, card_markdown, card_stats, render_card_figures
from .annotations.common import annotated_end
from .dataset import Dataset
from .errors import ConfigError, Location
from .extras import require
from .features.store import open_features
from .annotations.common import ParseResult
from .annotations.segments import Segment, segments_to_records
from .model.data import class_names

TEXT_COLUMNS = ("clip_id", "video_id", "person", "camera", "activity", "command", "split", "released_split", "verb")
REQUIRED = ("clip_id", "video_id", "start_frame", "end_frame", "command")
_SPLIT_NAME = re.compile(r"\w+(\.\w+)*")


def hf_features(classes: list[str], *, clips: bool, frames: int | None = None, dim: int | None = None) -> Any:
    """The ``datasets.Features`` of an export."""
    datasets = require("datasets")
    V = datasets.Value
    f: dict[str, Any] = {c: V("string") for c in TEXT_COLUMNS}
    f.update(
        clip_index=V("int32"),
        start_frame=V("int64"),
        end_frame=V("int64"),
        end_frame_original=V("int64"),
        action=datasets.ClassLabel(names=classes or ["none"]),
    )
    if clips:
        f["clip"] = datasets.Video(decode=False)
    if frames is not None:
        f["features"] = datasets.Array2D(shape=(frames, dim), dtype="float32")
        f["real_frames"] = V("int32")
    order = [
        "clip_id",
        "video_id",
        "clip_index",
        "person",
        "camera",
        "activity",
        "start_frame",
        "end_frame",
        "end_frame_original",
        "command",
        "split",
        "released_split",
        "verb",
        "action",
        "clip",
        "features",
        "real_frames",
    ]
    return datasets.Features({k: f[k] for k in order if k in f})


def _split_name(split: str | None) -> str:
    name = split or "unsplit"
    if not _SPLIT_NAME.fullmatch(name):
        raise ConfigError(
            f"split {name!r} is not a Hugging Face split name (letters, digits, '_', '.'); rename it before exporting"
        )
    return name


def _columns(
    ds: Dataset, rows: list[dict[str, Any]], out: Path, features: str | None, classes: list[str]
) -> tuple[dict[str, list[Any]], dict[str, Any]]:
    cols: dict[str, list[Any]] = {k: [r.get(k) for r in rows] for k in TEXT_COLUMNS}
    for k in ("clip_index", "start_frame", "end_frame", "end_frame_original"):
        cols[k] = [r.get(k) for r in rows]
    cols["action"] = [
        r["action_id"] if r.get("action_id") is not None and r["action_id"] < len(classes) else -1 for r in rows
    ]
    info: dict[str, Any] = {"clips": any(r.get("clip_path") for r in rows)}
    if info["clips"]:
        # absolute: datasets resolves a relative Video path against the working directory
        cols["clip"] = [
            {"path": str((ds.root / r["clip_path"]).resolve()), "bytes": None} if r.get("clip_path") else None
            for r in rows
        ]
    if features:
        store = open_features(ds, features)
        info.update(frames=store.frames, dim=store.dim)
        feats, real = [], []
        for r in rows:
            if r["clip_id"] in store:
                x, m = store.get(r["clip_id"])
                feats.append(np.asarray(x, np.float32))
                real.append(int(m.sum()))
            else:
                feats.append(None)
                real.append(None)
        cols["features"], cols["real_frames"] = feats, real
    return cols, info


def export_hf(
    dataset: Dataset | str | os.PathLike,
    out: str | os.PathLike,
    *,
    features: str | None = None,
    license: str | None = None,
    citation: str | None = None,
) -> list[Path]:
    """Write ``out/hf/`` (see the module docs); returns the card, the Parquet files and dataset_dict.json.

    ``license`` / ``citation`` default to the ones ``v2c-data card`` keeps in dataset.json.
    """
    datasets = require("datasets")
    ds = Dataset.coerce(dataset)
    final = Path(out) / "hf"
    tmp = Path(out) / "hf.incomplete"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    classes = class_names(ds)
    by_split: dict[str, list[dict[str, Any]]] = {}
    # what is data only: no run's proposal nobody accepted, no track nobody adjudicated (as every export)
    for r in sorted(without_proposed(ds, ds.read("clips"))[0].to_pylist(), key=lambda r: r["clip_id"]):
        by_split.setdefault(_split_name(r.get("split")), []).append(r)
    parts, info = {}, {"clips": False}
    for name, rows in sorted(by_split.items()):
        cols, info_s = _columns(ds, rows, final, features, classes)
        info = {**info_s, "clips": info["clips"] or info_s["clips"]}
        parts[name] = cols
    feats = hf_features(classes, clips=info["clips"], frames=info.get("frames"), dim=info.get("dim"))
    for cols in parts.values():
        if info["clips"] and "clip" not in cols:
            cols["clip"] = [None] * len(cols["clip_id"])
    dd = datasets.DatasetDict({n: datasets.Dataset.from_dict(c, features=feats) for n, c in parts.items()})
    card = ds.meta.get("card", {})
    _write(dd, tmp, ds, license or card.get("license"), citation or card.get("citation"), features)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return [final / "README.md", *sorted((final / "data").glob("*.parquet")), final / "dataset_dict.json"]


def _quiet(datasets: Any) -> Any:
    """datasets' own progress bars off while we work (the CLI reports the result)."""
    import contextlib

    @contextlib.contextmanager
    def cm() -> Any:
        was = datasets.is_progress_bar_enabled()
        datasets.disable_progress_bars()
        try:
            yield
        finally:
            if was:
                datasets.enable_progress_bars()

    return cm()


def _write(dd: Any, d: Path, ds: Dataset, license: str | None, citation: str | None, features: str | None) -> None:
    datasets = require("datasets")
    hub = require("huggingface_hub")
    with _quiet(datasets):
        dd.save_to_disk(str(d))
        (d / "data").mkdir()
        for name, part in dd.items():
            part.to_parquet(str(d / "data" / f"{name}-00000-of-00001.parquet"))
    stats = card_stats(ds)
    figs = render_card_figures(stats, d / "card")
    body = card_markdown(
        ds, stats, license=license, citation=citation, figures={k: f"card/{v}" for k, v in figs.items()}
    )
    body += _loading_section(features)
    n = stats["clips"]
    size = "n<1K" if n < 1000 else "1K<n<10K" if n < 10_000 else "10K<n<100K" if n < 100_000 else "100K<n<1M"
    data = hub.DatasetCardData(
        license=license or "unknown",
        pretty_name=str(ds.meta.get("name", ds.root.name)),
        language=["en"],
        task_categories=["video-classification", "video-text-to-text"],
        tags=["robotics", "video-to-command"],
        size_categories=[size],
        configs=[{"config_name": "default", "data_files": [{"split": s, "path": f"data/{s}-*"} for s in dd]}],
    )
    infos = {}
    for name, part in dd.items():
        info = part.info
        info.splits = datasets.SplitDict(
            {name: datasets.SplitInfo(name, num_bytes=part.data.nbytes, num_examples=len(part))}
        )
        infos[name] = info
    merged = datasets.DatasetInfo(
        features=dd[next(iter(dd))].features,
        citation=(citation or PAPER_CITATION),
        license=license or "",
        splits=datasets.SplitDict({k: v.splits[k] for k, v in infos.items()}),
    )
    datasets.info.DatasetInfosDict({"default": merged}).to_dataset_card_data(data)
    (d / "README.md").write_text(f"---\n{data.to_yaml()}\n---\n\n{body}", encoding="utf-8")


def _loading_section(features: str | None) -> str:
    return (
        "\n## Loading\n\n```python\nimport datasets\n"
        'ds = datasets.load_from_disk("hf")                        # the Arrow copy\n'
        'ds = datasets.load_dataset("parquet", data_dir="hf/data")  # or the Parquet files\n'
        'ds["train"].features["action"].names                      # the action classes\n```\n'
        + (
            "\n`features` is the feature set "
            f"`{features}`, `(frames, dim)` float32, padded at the end; `real_frames` counts the real ones.\n"
            if features
            else ""
        )
    )


# -- import -------------------------------------------------------------------------------------
def parse_hf(path: str | os.PathLike, split: str | None = None) -> ParseResult:
    """Read clips back from an ``export --format hf`` directory (``load_from_disk``)."""
    datasets = require("datasets")
    path = Path(path)
    res = ParseResult()
    name = path.name
    try:
        with _quiet(datasets):
            dd = datasets.load_from_disk(str(path))
    except (FileNotFoundError, NotADirectoryError, ValueError, KeyError, TypeError, OSError) as e:
        res.problems.append((Location(name), f"not a Hugging Face dataset saved with save_to_disk ({e})"))
        return res
    parts = dd.items() if isinstance(dd, datasets.DatasetDict) else [(split or "train", dd)]
    segs: list[Segment] = []
    for part_name, part in parts:
        missing = [c for c in REQUIRED if c not in part.column_names]
        if missing:
            res.problems.append(
                (
                    Location(name),
                    f"split {part_name}: column(s) {', '.join(missing)} missing; expected {', '.join(REQUIRED)}",
                )
            )
            continue
        cols = [c for c in (*REQUIRED, "split", "end_frame_original") if c in part.column_names]
        for i, r in enumerate(part.select_columns(cols).to_iterable_dataset(), start=1):
            seg = _row_segment(r, part_name, i, res, name)
            if seg is not None:
                segs.append(seg)
    segments_to_records(segs, "hf", name, split, res)
    return res


def _row_segment(r: dict[str, Any], part: str, i: int, res: ParseResult, name: str) -> Segment | None:
    where = f"split {part} row {i}"
    ints = {k: r.get(k) for k in ("start_frame", "end_frame", "end_frame_original")}
    texts = {k: r.get(k) for k in ("clip_id", "video_id", "command")}
    if (
        any(v is not None and not isinstance(v, int) for v in ints.values())
        or ints["start_frame"] is None
        or ints["end_frame"] is None
        or any(not isinstance(v, str) for v in texts.values())
    ):
        res.problems.append(
            (
                Location(name),
                f"{where}: clip_id, video_id, command must be text and start_frame, end_frame whole numbers",
            )
        )
        return None
    end = annotated_end(ints)
    sp = r.get("split")
    sp = sp if isinstance(sp, str) and sp else (None if part == "unsplit" else part)
    return Segment(
        texts["video_id"], ints["start_frame"], end, texts["command"], clip_id=texts["clip_id"], split=sp, where=where
    )
