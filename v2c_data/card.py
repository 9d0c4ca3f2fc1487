"""``v2c-data card``: the dataset card, ``DS/README.md``, made from the dataset itself.

Sizes, splits, the class distribution (table and figure), clip lengths, feature sets, how
the dataset was made (the tool version, the commands of the annotation log when there is
one, the source files with their SHA-256 from ``dataset.json``), and the license and
citation the user gives (kept in ``dataset.json`` under ``card``, so a later run keeps
them). The Hugging Face export puts the same card, with HF's YAML header, beside its data.

>>> import tempfile, pathlib
>>> from v2c_data.synthetic.features import make_command_dataset
>>> ds = make_command_dataset(tempfile.mkdtemp() + "/d", n_train=8, n_test=3)
>>> p = write_card(ds, license="cc-by-4.0")
>>> p.name, "| train | 8 |" in p.read_text(), (ds.root / "card" / "class_distribution.png").exists()
('README.md', True, True)
"""

from __future__ import annotations

import os
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

from . import __version__
from .dataset import Dataset
from .features.store import list_feature_sets, open_features
from .fsutil import atomic_write_bytes
from .query import read_log  # pyarrow only; DuckDB is not needed to read the log
from .report import render_figures, report_stats

PAPER_CITATION = """@inproceedings{nguyen2018translating,
  title     = {Translating Videos to Commands for Robotic Manipulation with Deep Recurrent Neural Networks},
  author    = {Nguyen, Anh and Kanoulas, Dimitrios and Muratore, Luca and Caldwell, Darwin G. and Tsagarakis, Nikos G.},
  booktitle = {IEEE International Conference on Robotics and Automation (ICRA)},
  year      = {2018}
}"""
FIGURES = ("class_distribution", "clip_duration")


def card_stats(ds: Dataset) -> dict[str, Any]:
    """The numbers of the card: :func:`~v2c_data.report.report_stats` plus files, features, log."""
    stats = report_stats(ds).to_dict()
    stats["feature_sets"] = []
    for name in list_feature_sets(ds):
        st = open_features(ds, name)
        stats["feature_sets"].append(
            {
                "name": name,
                "clips": len(st),
                "frames": st.frames,
                "dim": st.dim,
                "model": st.meta.get("model") or st.meta.get("cnn"),
                "dtype": st.meta.get("dtype", "float32"),
            }
        )
    stats["manifest_bytes"] = {m: ds.path(m).stat().st_size for m in ("clips", "videos", "actions") if ds.has(m)}
    stats["history"] = _history(ds)
    return stats


def _history(ds: Dataset) -> list[dict[str, Any]]:
    """One row per batch of the annotation log (``DS/log/``): version, time, actor, command, events."""
    if not (ds.root / "log").is_dir():
        return []
    batches: dict[str, dict[str, Any]] = {}
    for e in read_log(ds.root / "log").to_pylist():
        b = batches.setdefault(
            e["batch_id"], {k: e[k] for k in ("version", "time", "actor", "command", "tool_version")} | {"events": 0}
        )
        b["events"] += 1
    return sorted(batches.values(), key=lambda b: b["version"] or 0)


def card_markdown(
    ds: Dataset,
    stats: dict[str, Any],
    *,
    license: str | None = None,
    citation: str | None = None,
    figures: dict[str, str] | None = None,
) -> str:
    """The card's Markdown (no YAML header); ``figures`` maps figure names to relative paths."""
    figures = figures or {}
    n, splits = stats["clips"], stats["splits"]
    out = [
        f"# {ds.meta.get('name', ds.root.name)}",
        "",
        f"A video-to-command dataset made with v2c-data {ds.meta.get('tool_version', __version__)}: "
        f"{n} clips from {stats['videos']} videos, each with a robot command "
        f"(`righthand carry spatula`) and an action class, after V2CNet / IIT-V2C.",
        "",
        "## Sizes",
        "",
        "| | |",
        "|---|---|",
        f"| clips | {n} |",
        f"| videos | {stats['videos']} |",
        f"| action classes | {stats['actions'].get('classes', 0)} |",
        f"| vocabulary | {stats['vocabulary'].get('size', 0)} words |",
        f"| total duration | {stats['duration'].get('total_hours', 0):.2f} h at {stats['fps']:g} fps |",
    ]
    out += [f"| {m}.parquet | {b:,} bytes |" for m, b in stats["manifest_bytes"].items()]
    out += ["", "## Splits", "", "| split | clips | share | videos | people |", "|---|---:|---:|---:|---:|"]
    out += [f"| {s} | {v['clips']} | {v['share']:.1%} | {v['videos']} | {v['people']} |" for s, v in splits.items()]
    out += _class_section(stats, figures)
    if "clip_duration" in figures:
        out += ["", "## Clip lengths", "", f"![clip lengths]({figures['clip_duration']})"]
    if stats["feature_sets"]:
        out += ["", "## Features", "", "| set | clips | frames × dim | model | dtype |", "|---|---:|---|---|---|"]
        out += [
            f"| {f['name']} | {f['clips']} | {f['frames']} × {f['dim']} | {f['model'] or ''} | {f['dtype']} |"
            for f in stats["feature_sets"]
        ]
    out += _provenance(ds, stats)
    out += [
        "",
        "## License",
        "",
        license or "Not stated yet: set it with `v2c-data card DS --license ID`.",
        "",
        "## Citation",
        "",
    ]
    if citation:
        out += [citation.strip(), ""]
    out += ["The model and the IIT-V2C dataset this follows:", "", "```bibtex", PAPER_CITATION, "```", ""]
    return "\n".join(out)


def _class_section(stats: dict[str, Any], figures: dict[str, str]) -> list[str]:
    dist = stats["actions"].get("distribution", [])
    if not dist:
        return ["", "## Classes", "", "No action classes yet (run `v2c-data tag-actions`)."]
    names = list(stats["splits"])
    out = [
        "",
        "## Class distribution",
        "",
        "| action | clips | share | " + " | ".join(names) + " |",
        "|---|---:|---:|" + "---:|" * len(names),
    ]
    out += [
        f"| {d['action']} | {d['clips']} | {d['share']:.1%} | "
        + " | ".join(str(d["splits"].get(s, 0)) for s in names)
        + " |"
        for d in dist
    ]
    if "class_distribution" in figures:
        out += ["", f"![class distribution]({figures['class_distribution']})"]
    return out


def _provenance(ds: Dataset, stats: dict[str, Any]) -> list[str]:
    out = [
        "",
        "## How it was made",
        "",
        f"- made with v2c-data {ds.meta.get('tool_version', __version__)}, created {ds.meta.get('created', '?')}",
    ]
    hist = stats["history"]
    if hist:
        counts = Counter(b["command"] for b in hist)
        out += [
            f"- {len(hist)} change(s) in the annotation log: "
            + ", ".join(f"{c} × {k}" for k, c in sorted(counts.items())),
            "",
            "| version | time | actor | command | events | tool |",
            "|---:|---|---|---|---:|---|",
        ]
        out += [
            f"| {b['version']} | {_cell(b['time'])} | {_cell(b['actor'])} | {_cell(b['command'])} | {b['events']} "
            f"| {_cell(b['tool_version'])} |"
            for b in hist
        ]
    sources = ds.meta.get("sources", [])
    if sources:
        out += ["", "Source files:", "", "| file | kind | bytes | sha256 |", "|---|---|---:|---|"]
        out += [
            f"| {_cell(s.get('file'))} | {_cell(s.get('kind'))} | {s.get('size')} | `{_cell(s.get('sha256'))}` |"
            for s in sources
        ]
    return out


def _cell(v: Any) -> str:
    """Text safe inside a Markdown table cell (user data: names, actors)."""
    return str(v).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ").replace("\r", " ")


def render_card_figures(stats: dict[str, Any], out_dir: Path) -> dict[str, str]:
    """Draw the card's figures into ``out_dir``; returns ``{name: file name}``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        drawn = render_figures(stats, tmp)
        kept = {}
        for name in FIGURES:
            if name in drawn:
                os.replace(Path(tmp) / drawn[name]["file"], out_dir / drawn[name]["file"])
                kept[name] = drawn[name]["file"]
    return kept


def write_card(
    dataset: Dataset | str | os.PathLike, *, license: str | None = None, citation: str | None = None
) -> Path:
    """Write ``DS/README.md`` and its figures (``DS/card/``); returns the README's path.

    ``license`` / ``citation`` are kept in dataset.json, so a rerun without them keeps them.
    """
    ds = Dataset.coerce(dataset)
    with ds.lock():
        card = ds.meta.setdefault("card", {})
        if license is not None:
            card["license"] = license
        if citation is not None:
            card["citation"] = citation
        ds.save_meta()
        stats = card_stats(ds)
        figs = render_card_figures(stats, ds.root / "card")
        text = card_markdown(
            ds,
            stats,
            license=card.get("license"),
            citation=card.get("citation"),
            figures={k: f"card/{v}" for k, v in figs.items()},
        )
        path = ds.root / "README.md"
        atomic_write_bytes(path, text.encode("utf-8"))
    return path


__all__ = ["write_card", "card_markdown", "card_stats", "render_card_figures", "PAPER_CITATION"]
