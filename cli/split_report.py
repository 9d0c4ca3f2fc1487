"""split / report: thin wrappers over v2c_data.split and v2c_data.report."""

from __future__ import annotations

import warnings

import click
from click.core import ParameterSource
from rich.markup import escape
from rich.table import Table

from v2c_data.annotations.proposed import left_out_note
from v2c_data.annotations.tracks import tracks_note
from v2c_data.errors import ConfigError
from v2c_data.report import REPORT_FORMATS, write_report
from v2c_data.split import (
    GROUP_CHOICES,
    STRATIFY_CHOICES,
    SplitOptionsConflict,
    SplitResult,
    SplitSummary,
    SplitWarning,
    split_dataset,
)

from .common import console, dataset_arg, err_console, kv_table

MAX_CLASS_ROWS = 60


@click.command("split")
@dataset_arg()
@click.option(
    "--ratio",
    default=0.7,
    show_default=True,
    type=float,
    help="Train share, strictly between 0 and 1 (0.7 = 70/30 train/test).",
)
@click.option("--seed", default=0, show_default=True, type=int, help="Random seed (non-negative).")
@click.option(
    "--stratify",
    type=click.Choice(STRATIFY_CHOICES),
    default="auto",
    show_default=True,
    help="Split each action class by the ratio on its own; auto = action when clips are tagged.",
)
@click.option(
    "--group",
    type=click.Choice(GROUP_CHOICES),
    default="none",
    show_default=True,
    help="Keep all clips of a video / person on one side (no leakage between train and test); "
    "classes that end up on one side only are named in a warning.",
)
@click.option(
    "--keep-released", is_flag=True, help="Use the split the annotations came with (split := released_split)."
)
def split_cmd(dataset, ratio, seed, stratify, group, keep_released):
    """Assign the clips of DATASET to train and test.

    The same clips and seed give a byte-identical clips.parquet on any machine. With
    stratification every action class is within one clip of its share; a class with a
    single clip goes to train (with a warning). Clips a run proposed that nobody accepted
    yet (review status proposed) are left out, and counted.

    The released IIT-V2C split is per clip, so it leaks: nearly every video has clips in
    both train and test. Use --group video (or person) to keep videos (people) apart;
    the achieved ratio is then as close as the group sizes allow, and is reported.
    Whole groups go to one side, so a class can end up only in train or only in test;
    every such class is named in a warning.

    \b
    Examples:
      v2c-data split mydata                      # 70/30, seed 0, stratified by action
      v2c-data split mydata --group video --seed 1
      v2c-data split mydata --keep-released      # back to IIT-V2C's train.txt/test.txt
    """
    ctx = click.get_current_context()
    # Options left at their defaults are not passed: the library decides what conflicts.
    given = {
        p: v
        for p, v in (("ratio", ratio), ("seed", seed), ("stratify", stratify), ("group", group))
        if ctx.get_parameter_source(p) in (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SplitWarning)
        try:
            r = split_dataset(dataset, keep_released=keep_released, **given)
        except SplitOptionsConflict as e:
            raise ConfigError(
                "--keep-released restores the released split; "
                f"it cannot be combined with {', '.join('--' + o for o in e.options)}"
            ) from None
    for w in r.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(w)}", highlight=False, soft_wrap=True)
    _print_split(dataset, r)
    if r.proposed_left_out:
        console.print(
            f"not split: {escape(left_out_note(r.proposed_left_out))}; accept them (review page, A) and split again",
            highlight=False,
            soft_wrap=True,
        )
    if r.tracks_left_out:
        console.print(f"not split: {escape(tracks_note(r.tracks_left_out))}", highlight=False, soft_wrap=True)


def _print_split(dataset: str, r: SplitResult) -> None:
    s = r.summary
    if r.method == "released":
        how = "released split (from the annotation files)"
    else:
        how = f"{r.method}, ratio {r.ratio:g}, seed {r.seed}, stratify {r.stratify}" + (
            f", group {r.group}" if r.group != "none" else ""
        )
    console.print(f"[bold]split {escape(dataset)}[/]: {escape(how)}", highlight=False, soft_wrap=True)
    t = Table()
    for col in ("split", "clips", "share", "videos", "people"):
        t.add_column(col, justify="left" if col == "split" else "right")
    for name, x in s.splits.items():
        t.add_row(name, str(x.clips), f"{100 * x.share:.1f}%", str(x.videos), str(x.people))
    console.print(t)
    console.print(
        f"videos with clips on both sides: [bold]{s.videos_in_several_splits}[/] of {s.videos}"
        + (
            f"; people on both sides: {s.people_in_several_splits}"
            if r.group == "person" or s.people_in_several_splits
            else ""
        ),
        highlight=False,
        soft_wrap=True,
    )
    if s.classes:
        _print_classes(s)
    w, ref = s.max_class_deviation, s.reference_ratio
    if s.ratio_achieved is not None:
        console.print(
            f"train share: [bold]{s.ratio_achieved:.4f}[/]"
            + (f" (requested {r.ratio:g})" if r.ratio is not None else ""),
            highlight=False,
            soft_wrap=True,
        )
    if w is not None:
        console.print(
            f"largest per-class deviation: [bold]{escape(w.name)}[/] {w.clips:+.2f} clips "
            f"(train share {w.share + ref:.3f} vs {ref:.3f}, {w.size} clips)",
            highlight=False,
            soft_wrap=True,
        )
    if r.written:
        console.print(
            f"[green]wrote[/] {escape(dataset)}/clips.parquet: {r.changed} clip(s) changed split",
            highlight=False,
            soft_wrap=True,
        )
    else:
        console.print("clips.parquet unchanged: every clip already had this split")


def _print_classes(s: SplitSummary) -> None:
    ct = Table(title="per action class", title_justify="left", title_style="bold")
    for col in ("class", "clips", *s.splits.keys(), "train share", "deviation"):
        ct.add_column(col, justify="left" if col == "class" else "right")
    for c in s.classes[:MAX_CLASS_ROWS]:
        ct.add_row(
            escape(c.name),
            str(c.clips),
            *(str(c.splits[k]) for k in s.splits),
            f"{c.train_share:.3f}" if c.train_share is not None else "-",
            f"{c.deviation:+.2f}" if c.deviation is not None else "-",
        )
    console.print(ct)
    if len(s.classes) > MAX_CLASS_ROWS:
        console.print(f"... {len(s.classes) - MAX_CLASS_ROWS} smaller classes not shown")


@click.command("report")
@dataset_arg()
@click.option(
    "--out", type=click.Path(file_okay=False), default=None, help="Output directory (default: DATASET/reports)."
)
@click.option(
    "--format",
    "formats",
    type=click.Choice(REPORT_FORMATS),
    multiple=True,
    default=("md",),
    show_default=True,
    help="md or html: report with PNG figures; json: the same numbers for machines. Repeatable.",
)
@click.option(
    "--max-items",
    default=50,
    show_default=True,
    type=click.IntRange(min=1),
    help="Largest entries shown per breakdown in figures and tables (report.json has all).",
)
def report_cmd(dataset, out, formats, max_items):
    """Write a report on DATASET: class distribution, lengths, durations, vocabulary.

    Figures (PNG): action classes by frequency split by train/test, command length,
    clip duration (frames and seconds, the 30-frame line marked), clips by person,
    camera and activity. Every number is computed from clips.parquet.

    \b
    Examples:
      v2c-data report mydata                     # mydata/reports/report.md + PNGs
      v2c-data report mydata --format html --format json --out card/
    """
    r = write_report(dataset, out=out, formats=formats, max_items=max_items)
    st = r.stats
    a, v, d, cl = st.actions, st.vocabulary, st.duration, st.command_length
    rows = [
        ("clips", st.clips),
        ("splits", ", ".join(f"{k}={x.clips} ({100 * x.share:.1f}%)" for k, x in st.splits.items())),
        ("videos", f"{st.videos} ({st.videos_in_several_splits} in several splits)"),
        (
            "people / cameras / activities",
            " / ".join(str(st.breakdowns[k].distinct) for k in ("person", "camera", "activity")),
        ),
        (
            "action classes (verbs)",
            f"{a.classes} ({a.untagged_clips} clips untagged)" if a.untagged_clips else a.classes,
        ),
        ("garbage clips (no verb)", a.garbage_clips),
        ("largest class", f"{a.distribution[0]['action']} ({a.distribution[0]['clips']})" if a.distribution else "-"),
        ("vocabulary", f"{v.size} words, {v.test_only_count} only in test"),
        ("command length", f"{cl.min}-{cl.max} words, mean {cl.mean:.2f}"),
        (
            "clip duration",
            f"median {d.frames['median']:g} frames ({d.seconds['median']:.2f} s), max {d.frames['max']:g}",
        ),
        (f"shorter than {d.short_threshold_frames} frames", f"{d.short_clips} ({100 * d.short_share:.1f}%)"),
    ]
    console.print(f"[bold]report {escape(dataset)}[/]", highlight=False, soft_wrap=True)
    console.print(kv_table("", [(k, escape(str(x))) for k, x in rows]))
    for p in r.files.values():
        console.print(f"[green]wrote[/] {escape(str(p))}", highlight=False, soft_wrap=True)
