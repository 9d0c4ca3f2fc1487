"""tag-actions: a thin wrapper over :func:`v2c_data.actions.tag.tag_actions`."""

from __future__ import annotations

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.actions.tag import tag_actions
from v2c_data.actions.taggers import AUTO_ORDER, TAGGER_CHOICES
from v2c_data.actions.rules import FLAGS
from v2c_data.constants import PARTICLE_POLICIES

from .common import console, dataset_arg, err_console
from .progress import json_option, progress_renderer


@click.command("tag-actions")
@dataset_arg()
@click.option(
    "--tagger",
    default="auto",
    show_default=True,
    metavar="|".join(TAGGER_CHOICES),
    help=f"POS-tagger backend; auto = first installed of {', '.join(AUTO_ORDER)} (never downloads). "
    "NAME:MODEL names a model too.",
)
@click.option(
    "--model",
    default=None,
    help="Model of the backend (spacy: a package such as en_core_web_sm; stanza: LANG/PACKAGE; nltk: resource name).",
)
@click.option(
    "--particles",
    type=click.Choice(PARTICLE_POLICIES),
    default="drop",
    show_default=True,
    help="drop: 'turn on stove' is class 'turn'; keep: 'turn on' and 'turn off' are classes of their own.",
)
@click.option(
    "--override",
    type=click.Path(exists=True, dir_okay=False),
    help="Curator's file: 'command: <command> -> <verb|none>' and 'verb: <verb> -> <class>' lines, or JSON.",
)
@click.option(
    "--review-out",
    type=click.Path(dir_okay=False),
    help="Review list of uncertain commands (CSV). [default: DATASET/reports/tag-actions-review.csv]",
)
@click.option(
    "--compare",
    multiple=True,
    metavar="TAGGER",
    help="Also run this backend and list commands where it finds another verb (repeatable).",
)
@click.option(
    "--download/--no-download",
    default=None,
    help="Let a named backend download its missing model once. [default: yes when named and "
    "V2C_OFFLINE is unset, never for auto]",
)
@click.option("--no-cache", is_flag=True, help="Tag every distinct command again (the cache is not read or written).")
@click.option("--top", default=15, show_default=True, help="Classes shown in the table.")
@click.option(
    "--wait",
    is_flag=True,
    help="Kept for scripts: tag-actions no longer holds the dataset while it tags, and its commit waits for another writer's (milliseconds).",
)
@json_option()
def tag_actions_cmd(
    dataset, tagger, model, particles, override, review_out, compare, download, no_cache, top, wait, as_json
):
    """POS-tag each command of DATASET, take its verb, derive the action classes.

    Writes verb, action, action_id and pos_tags into clips.parquet, the class vocabulary
    (ids sorted by name, 'garbage' last) into actions.parquet, and a review list of
    uncertain commands into reports/. Each distinct command is tagged once and cached, so
    a rerun is instant.

    \b
    Examples:
      v2c-data tag-actions mydata
      v2c-data tag-actions mydata --tagger stanza --particles keep
      v2c-data tag-actions mydata --override curated.txt --review-out review.csv
    """
    with progress_renderer(as_json) as show:
        r = tag_actions(
            dataset,
            tagger=tagger,
            model=model,
            particles=particles,
            override=override,
            review_out=review_out,
            compare=compare,
            use_cache=not no_cache,
            download=download,
            wait=wait,
            progress=show,
        )
    how = f"picked by --tagger auto, first installed of {', '.join(AUTO_ORDER)}" if r.auto else "as named"
    console.print(
        f"tagger: [bold]{escape(r.tagger['tagger'])}[/] {escape(r.tagger['model'])} "
        f"{escape(r.tagger['model_version'])} ({how})",
        highlight=False,
    )
    for c in r.compared:
        console.print(
            f"compared with: {escape(c['tagger'])} {escape(c['model'])} {escape(c['model_version'])}", highlight=False
        )
    console.print(
        f"{r.clips} clips, {r.commands} distinct commands: {r.cached} from cache, {r.tagged} tagged ({r.seconds:.2f} s)"
    )
    share = 100.0 * r.garbage_clips / r.clips if r.clips else 0.0
    console.print(
        f"[bold]{r.verb_classes}[/] action classes (verbs, particles {r.particles}) "
        f"+ garbage: {r.garbage_clips} clip(s) without a verb ({share:.1f}%)"
    )
    for note in r.notes:
        err_console.print(f"[yellow]note[/]: {escape(note)}", highlight=False)
    if r.overrides_applied or r.overrides_unused:
        console.print(f"overrides applied to {r.overrides_applied} clip(s)")
    for u in r.overrides_unused:
        err_console.print(f"[yellow]override not used[/] (nothing matches): {escape(u)}", highlight=False)

    t = Table(title=f"top {min(top, len(r.actions))} of {len(r.actions)} classes", title_justify="left")
    for col, just in (
        ("id", "right"),
        ("class", "left"),
        ("train", "right"),
        ("test", "right"),
        ("other", "right"),
        ("total", "right"),
        ("%", "right"),
    ):
        t.add_column(col, justify=just)
    for a in sorted(r.actions, key=lambda a: (-a["count_total"], a["action_id"]))[:top]:
        name = escape(a["name"]) if a["kind"] == "verb" else f"[dim]{escape(a['name'])}[/]"
        t.add_row(
            str(a["action_id"]),
            name,
            str(a["count_train"]),
            str(a["count_test"]),
            str(a["count_other"]),
            str(a["count_total"]),
            f"{100.0 * a['count_total'] / r.clips:.1f}",
        )
    console.print(t)

    if not r.review:
        console.print(f"nothing to review; empty list written to {escape(str(r.review_path))}")
        return
    counts = ", ".join(f"{k} {v}" for k, v in r.review_counts().items())
    console.print(f"[yellow]{len(r.review)} command(s) to review[/] ({sum(i.clips for i in r.review)} clips): {counts}")
    rt = Table(show_header=True, title_justify="left")
    for col in ("command", "clips", "verb", "reasons", "detail"):
        rt.add_column(col)
    for it in r.review[:10]:
        rt.add_row(
            escape(it.command),
            str(it.clips),
            escape(it.verb or "-"),
            ", ".join(it.reasons),
            escape(it.detail + (f"; {it.other_taggers}" if it.other_taggers else "")),
        )
    console.print(rt)
    if len(r.review) > 10:
        console.print(f"... and {len(r.review) - 10} more")
    console.print(
        f"review list: {escape(str(r.review_path))} (decide with --override; reasons: "
        + "; ".join(f"{k} = {v}" for k, v in FLAGS.items() if k in r.review_counts())
        + ")"
    )
