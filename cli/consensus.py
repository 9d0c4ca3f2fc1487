"""``agree --tracks``: the agreement between the annotators of each video several people annotated."""

from __future__ import annotations

import json
from typing import Any

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.annotate.consensus import track_agreement

from .common import console

_KEYS = ("f1@10", "f1@25", "f1@50", "edit", "frame_accuracy")


def _pct(seg: Any, key: str) -> str:
    v = seg.to_json().get(key) if seg is not None else None
    return "n/a" if v is None else f"{v:.1f}"


def print_track_agreement(dataset: str, *, min_iou: float, version: Any, label: str, as_json: bool) -> None:
    """Print :func:`~v2c_data.annotate.consensus.track_agreement` as tables (or JSON)."""
    rep = track_agreement(dataset, min_iou=min_iou, version=version, label="action" if label == "action" else "command")
    if as_json:
        click.echo(json.dumps(rep.to_json(), sort_keys=True))
        return
    if not rep.pairs:
        n = len(rep.videos)
        console.print(
            f"no video of {escape(dataset)} has two tracks yet ({n} video(s) with one track); "
            "give videos to several people with `v2c-data assign DS --queue SPEC --overlap 2 --to a,b`",
            highlight=False,
        )
        return
    t = Table(
        title=f"agreement between tracks (each frame's {rep.label}; percent; second name the reference)",
        title_justify="left",
    )
    for c in ("video", "tracks", "F1@10", "F1@25", "F1@50", "Edit", "frame acc", "commands exact", "verbs", "BLEU-4"):
        t.add_column(c, justify="left" if c in ("video", "tracks") else "right")
    for (vid, a, b), p in sorted(rep.pairs.items()):
        ag = p.agreement
        t.add_row(
            escape(vid),
            escape(f"{a} / {b}"),
            *(_pct(p.segmental, k) for k in _KEYS),
            "n/a" if ag.command_exact is None else f"{ag.command_exact:.0%}",
            "n/a" if p.verb_match is None else f"{p.verb_match:.0%}",
            "n/a" if ag.bleu4 is None else f"{ag.bleu4:.3f}",
        )
    t.add_row("[bold]overall[/]", "", *(_pct(rep.overall, k) for k in _KEYS), "", "", "")
    console.print(t)
    who = Table(title="each annotator: against the others, and against the adjudicated clips", title_justify="left")
    for c in ("annotator", "F1@50 others", "Edit others", "F1@50 adjudicated", "Edit adjudicated"):
        who.add_column(c, justify="left" if c == "annotator" else "right")
    for name, parts in sorted(rep.annotators.items()):
        o, j = parts.get("others"), parts.get("adjudicated")
        who.add_row(escape(name), _pct(o, "f1@50"), _pct(o, "edit"), _pct(j, "f1@50"), _pct(j, "edit"))
    console.print(who)
    low = [v for v, _ in rep.disagreement()][:5]
    open_ = [v for v, d in rep.videos.items() if len(d["tracks"]) > 1 and not d["adjudicated"]]
    console.print(
        f"{len(open_)} video(s) wait for adjudication; lowest agreement first: {escape(', '.join(low))}",
        highlight=False,
    )


__all__ = ["print_track_agreement"]
