"""Annotation management commands: edit, add, delete, split-clip, merge-clips, relabel,
history, diff, tag, revert, accept, reject, review-queue, compact — thin over v2c_data.annotate."""

from __future__ import annotations

import functools
import json
from typing import Any

import click
from rich.markup import escape
from rich.table import Table

from v2c_data import annotate as an
from v2c_data.annotate.consensus import adjudicate
from v2c_data.dataset import Dataset
from v2c_data.team.local import local_actor

from .common import console, dataset_arg, kv_table
from .consensus import print_track_agreement

_ACTOR_HELP = (
    "Who makes the change (default: $V2C_ACTOR, else the login name). On a team dataset "
    "(team.sqlite) it must be one of the team's admins; the team works through `v2c-data serve`."
)


def actor_opt(f):
    """``--actor``; on a team dataset it must name one of the team's admins (checked before the command runs)."""

    @functools.wraps(f)
    def checked(*args: Any, **kw: Any) -> Any:
        kw["actor"] = local_actor(kw["dataset"], kw.get("actor"))
        return f(*args, **kw)

    return click.option("--actor", default=None, help=_ACTOR_HELP)(checked)


def base_opt(f):
    return click.option(
        "--base-version",
        type=int,
        default=None,
        help="Version the edit is based on (default: the current one). Refused when a field "
        "it changes was changed after that version by someone else.",
    )(f)


def json_opt(f):
    return click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")(f)


def edit_opts(base: bool = True):
    """The options of every logged edit: a required ``--why``, ``--actor``, ``--base-version``
    (where the edit can go stale) and ``--json``."""

    def apply(f):
        f = json_opt(f)
        if base:
            f = base_opt(f)
        f = actor_opt(f)
        return click.option("--why", required=True, help="Reason, recorded in the log (one line).")(f)

    return apply


def _base(ds: Dataset, base: int | None) -> int:
    return an.current_version(ds) if base is None else base


def _done(r: an.EditResult, as_json: bool, what: str) -> None:
    if as_json:
        click.echo(json.dumps(r.to_json(), sort_keys=True))
        return
    if not r.events:
        console.print(f"nothing changed; dataset stays at version {r.version}")
        return
    clips = ", ".join(r.clip_ids[:5]) + (f" and {len(r.clip_ids) - 5} more" if len(r.clip_ids) > 5 else "")
    console.print(
        f"{what}: {escape(clips)} — version {r.version}, batch {r.batch_id} ({r.events} event(s))", highlight=False
    )


@click.command("edit")
@dataset_arg()
@click.argument("clip")
@click.option("--start", type=int, default=None, help="New start frame (0-based, inclusive).")
@click.option("--end", type=int, default=None, help="New end frame (exclusive).")
@click.option("--command", "command_text", default=None, help="New command (normalised to lower-case single-spaced).")
@click.option("--action", default=None, help="New action class (must exist in actions.parquet).")
@edit_opts()
def edit_cmd(dataset, clip, start, end, command_text, action, why, actor, base_version, as_json):
    """Change CLIP's frames, command or action class (one audited, undoable batch).

    A changed command is re-tagged like tag-actions would; changed frames mark a cut clip
    file and its features stale.

    \b
    Example:
      v2c-data edit mydata P03_cam01_P03_coffee_2 --end 88 --why "hand leaves cup at 88"
    """
    ds = Dataset.open(dataset)
    r = an.edit_clip(
        ds,
        clip,
        start=start,
        end=end,
        command=command_text,
        action=action,
        base_version=_base(ds, base_version),
        actor=actor,
        reason=why,
    )
    _done(r, as_json, "edited")


@click.command("add")
@dataset_arg()
@click.option("--video", "video_id", required=True, help="Video id of the new clip.")
@click.option("--start", type=int, required=True, help="Start frame (0-based, inclusive).")
@click.option("--end", type=int, required=True, help="End frame (exclusive).")
@click.option("--command", "command_text", required=True, help="The clip's command.")
@click.option("--split", default=None, help="Split (default: that of the clip before it in the video).")
@click.option("--clip-id", default=None, help="Clip id (default: <video>_<next k>).")
@click.option(
    "--track",
    default=None,
    help="Add it to this annotator's track of the video (several people annotating one video; see agree --tracks).",
)
@edit_opts(base=False)
def add_cmd(dataset, video_id, start, end, command_text, split, clip_id, track, why, actor, as_json):
    """Add a clip to DATASET.

    \b
    Example:
      v2c-data add mydata --video P03_cam01_P03_coffee --start 130 --end 160 \\
          --command "righthand stir milk" --why "missing segment"
    """
    r = an.add_clip(
        dataset,
        video_id=video_id,
        start=start,
        end=end,
        command=command_text,
        split=split,
        clip_id=clip_id,
        actor=actor,
        reason=why,
        track=track,
    )
    _done(r, as_json, "added")


@click.command("adjudicate")
@dataset_arg()
@click.argument("video")
@click.option("--take", "take", required=True, help="The annotator whose track becomes the video's clips.")
@edit_opts()
def adjudicate_cmd(dataset, video, take, why, actor, base_version, as_json):
    """Make one annotator's track of VIDEO the video's own clips (one audited batch; the tracks stay).

    To take segments from several tracks, use the review page's adjudication (key J on a video
    several people annotated), or :func:`v2c_data.annotate.consensus.adjudicate`.

    \b
    Example:
      v2c-data agree mydata --tracks
      v2c-data adjudicate mydata P03_cam01_P03_coffee --take ana --why "ana's boundaries are closer"
    """
    ds = Dataset.coerce(dataset)
    rows = [r for r in an.read_clips(ds).to_pylist() if r["video_id"] == video and r.get("track") == take]
    if not rows:
        raise click.BadParameter(f"video {video} has no track {take!r}", param_hint="--take")
    segs = [{k: r[k] for k in ("start_frame", "end_frame", "command")} | {"track": take} for r in rows]
    r = adjudicate(ds, video, segs, base_version=_base(ds, base_version), actor=actor, reason=why)
    _done(r, as_json, f"adjudicated {video} from {take}'s track")


@click.command("delete")
@dataset_arg()
@click.argument("clip")
@edit_opts()
def delete_cmd(dataset, clip, why, actor, base_version, as_json):
    """Delete CLIP (kept in the log: revert brings it back).

    \b
    Example:
      v2c-data delete mydata P04_webcam02_P04_tea_2 --why "duplicate of _3"
    """
    ds = Dataset.open(dataset)
    _done(an.delete_clip(ds, clip, base_version=_base(ds, base_version), actor=actor, reason=why), as_json, "deleted")


@click.command("split-clip")
@dataset_arg()
@click.argument("clip")
@click.option("--at", "at", type=int, required=True, help="Frame where the second clip starts.")
@edit_opts()
def split_clip_cmd(dataset, clip, at, why, actor, base_version, as_json):
    """Cut CLIP in two at frame --at; the new clip gets the next free id of its video.

    \b
    Example:
      v2c-data split-clip mydata P03_cam01_P03_coffee_2 --at 60 --why "two actions"
    """
    ds = Dataset.open(dataset)
    _done(
        an.split_clip(ds, clip, at=at, base_version=_base(ds, base_version), actor=actor, reason=why), as_json, "split"
    )


@click.command("merge-clips")
@dataset_arg()
@click.argument("a")
@click.argument("b")
@edit_opts()
def merge_clips_cmd(dataset, a, b, why, actor, base_version, as_json):
    """Merge clip B into clip A (same video and split); A keeps its command.

    \b
    Example:
      v2c-data merge-clips mydata P03_cam01_P03_coffee_1 P03_cam01_P03_coffee_2 --why "one action"
    """
    ds = Dataset.open(dataset)
    _done(an.merge_clips(ds, a, b, base_version=_base(ds, base_version), actor=actor, reason=why), as_json, "merged")


@click.command("relabel")
@dataset_arg()
@click.option("--map", "maps", multiple=True, help="OLD=NEW (repeatable).")
@click.option("--map-file", type=click.Path(exists=True, dir_okay=False), help="File of OLD=NEW lines.")
@click.option(
    "--field",
    type=click.Choice(["command", "action"]),
    default="command",
    show_default=True,
    help="Relabel commands or action classes.",
)
@click.option("--whole-word", is_flag=True, help="Commands: replace OLD as a whole word/phrase inside commands.")
@edit_opts(base=False)
def relabel_cmd(dataset, maps, map_file, field, whole_word, why, actor, as_json):
    """Relabel many clips in one batch (exact values, or whole words with --whole-word).

    Chains (A=B with B=C) and cycles are refused as ambiguous.

    \b
    Examples:
      v2c-data relabel mydata --map "bothhand cup and chocolate=garbage" --why "not a command"
      v2c-data relabel mydata --whole-word --map stirfry=stir --why "spelling"
      v2c-data relabel mydata --field action --map-file merge.txt --why "merge classes"
    """
    if bool(maps) == bool(map_file):
        raise click.UsageError("give --map OLD=NEW (repeatable) or --map-file, not both")
    if map_file:
        mapping: Any = an.parse_map_file(map_file)
    else:
        pairs = []
        for m in maps:
            old, sep, new = m.partition("=")
            if not sep:
                raise click.BadParameter(f"{m!r} is not OLD=NEW", param_hint="--map")
            pairs.append((old.strip(), new.strip()))
        mapping = pairs
    r = an.relabel(dataset, mapping, field=field, whole_word=whole_word, actor=actor, reason=why)
    _done(r, as_json, "relabelled")


def _event_row(e: an.Event) -> list[str]:
    def show(v: Any) -> str:
        s = json.dumps(v) if not isinstance(v, str) else v
        return s if len(s) <= 60 else s[:57] + "..."

    what = e.field if e.field else ("created" if e.new is not None else "deleted")
    change = f"{show(e.old)} → {show(e.new)}" if e.field else ""
    return [
        str(e.version),
        e.time[:19].replace("T", " "),
        e.actor,
        e.command,
        e.clip_id,
        what,
        change,
        e.reason or "",
        e.batch_id,
    ]


@click.command("history")
@dataset_arg()
@click.argument("clip", required=False)
@click.option("--since", default=None, help="Only changes after this version or tag.")
@click.option("--batch", default=None, help="Only this batch.")
@click.option("--limit", type=int, default=200, show_default=True, help="Most recent events shown (text output).")
@json_opt
def history_cmd(dataset, clip, since, batch, limit, as_json):
    """Who changed what and why: every logged change of DATASET, or of CLIP.

    \b
    Examples:
      v2c-data history mydata P03_cam01_P03_coffee_2
      v2c-data history mydata --since v1-release --json
    """
    events = an.history(dataset, clip, since=since, batch=batch)
    if as_json:
        click.echo(json.dumps([e.to_json() for e in events], sort_keys=True))
        return
    t = Table(title=f"history of {clip or dataset}: {len(events)} event(s)", title_justify="left")
    columns = [
        c
        for c in ("ver", "time (UTC)", "actor", "command", "clip", "field", "change", "why")
        if not (clip and c == "clip")
    ]  # one clip: its id is in the title
    for c in columns:
        t.add_column(c)
    t.add_column("batch", no_wrap=True, min_width=12)  # whole, in any width: revert --batch needs it
    for e in events[-limit:]:
        row = _event_row(e)
        t.add_row(*map(escape, row[:4] + row[5:] if clip else row))
    console.print(t)


@click.command("diff")
@dataset_arg()
@click.argument("a")
@click.argument("b")
@click.option("--max-shown", type=int, default=100, show_default=True, help="Clips listed per kind (text output).")
@json_opt
def diff_cmd(dataset, a, b, max_shown, as_json):
    """Clips added, removed and changed (field by field) between versions or tags A and B.

    \b
    Example:
      v2c-data diff mydata v1-release 42
    """
    d = an.diff(dataset, a, b)
    if as_json:
        click.echo(json.dumps(d.to_json(), sort_keys=True))
        return
    console.print(
        f"version {d.a} → {d.b}: {len(d.added)} added, {len(d.removed)} removed, "
        f"{len(d.changed)} changed, {len(d.reviews)} review change(s)"
    )
    for cid in d.added[:max_shown]:
        console.print(f"[green]+ {escape(cid)}[/]", highlight=False)
    for cid in d.removed[:max_shown]:
        console.print(f"[red]- {escape(cid)}[/]", highlight=False)
    for cid, fields in list(d.changed.items())[:max_shown]:
        for f, (o, n) in fields.items():
            console.print(f"~ {escape(cid)} {f}: {escape(repr(o))} → {escape(repr(n))}", highlight=False)


@click.command("tag")
@dataset_arg()
@click.argument("name", required=False)
@click.option("--version", "version", default=None, help="Version to name (default: the current one).")
@click.option("--actor", default=None, help=_ACTOR_HELP)
@json_opt
def tag_cmd(dataset, name, version, actor, as_json):
    """Name the current version (or --version) NAME; without NAME list the tags.

    \b
    Example:
      v2c-data tag mydata v1-fixed
    """
    if name is None:
        tg = an.tags(dataset)
        if as_json:
            click.echo(json.dumps(tg, sort_keys=True))
        else:
            console.print(
                kv_table(
                    f"tags of {dataset} (now version {an.current_version(dataset)})",
                    [(k, f"version {v['version']} by {v['actor']} at {v['time']}") for k, v in sorted(tg.items())],
                )
            )
        return
    v = an.tag(dataset, name, version, actor=local_actor(dataset, actor))  # listing tags needs no actor
    click.echo(json.dumps({"tag": name, "version": v})) if as_json else console.print(f"tagged version {v} as {name}")


@click.command("revert")
@dataset_arg()
@click.option("--batch", default=None, help="Undo this batch (ids in 'v2c-data history').")
@click.option("--to", "to", default=None, help="Bring clips and reviews back to this version or tag.")
@click.option("--why", default="revert", show_default=True, help="Reason, recorded in the log.")
@actor_opt
@json_opt
def revert_cmd(dataset, batch, to, why, actor, as_json):
    """Undo one batch, or return to a version or tag — as a new batch (nothing is erased).

    \b
    Examples:
      v2c-data revert mydata --batch 3f2a9c1d0b7e
      v2c-data revert mydata --to v1-release --why "start over"
    """
    if (batch is None) == (to is None):
        raise click.UsageError("give --batch ID or --to VERSION|TAG")
    _done(an.revert(dataset, batch=batch, to=to, actor=actor, reason=why), as_json, "reverted")


def _review_cmd(name: str, status: str):
    @click.command(name)
    @dataset_arg()
    @click.argument("clips", nargs=-1, required=True)
    @click.option("--comment", default=None, help="Comment (one line).")
    @actor_opt
    @base_opt
    @json_opt
    def cmd(dataset, clips, comment, actor, base_version, as_json):
        ds = Dataset.open(dataset)
        base = _base(ds, base_version)
        for clip in clips:
            r = an.set_review(ds, clip, status, base_version=base, actor=actor, comment=comment)
            _done(r, as_json, status)

    cmd.help = (
        f"Mark CLIPS {status} (refused when a clip changed after --base-version).\n\n"
        f"\b\nExample:\n  v2c-data {name} mydata P03_cam01_P03_coffee_2"
        + (' --comment "end too late"' if status == "rejected" else "")
    )
    return cmd


accept_cmd = _review_cmd("accept", "accepted")
reject_cmd = _review_cmd("reject", "rejected")


@click.command("review-queue")
@dataset_arg()
@click.option("--action", default=None, help="Only clips of this action class.")
@click.option("--uncertain", is_flag=True, help="Only clips whose command tag-actions flagged.")
@click.option(
    "--status",
    "statuses",
    multiple=True,
    type=click.Choice(an.REVIEW_STATUSES),
    help="Statuses to list (repeatable; default: all but accepted).",
)
@click.option("--limit", type=int, default=50, show_default=True, help="Clips listed.")
@click.option(
    "--unannotated",
    is_flag=True,
    help="List what has no clip yet instead: videos without clips and gaps between clips, longest first.",
)
@click.option(
    "--disagreement",
    "disagreement",
    default=None,
    metavar="RUN",
    help="List the clips where the run's command (v2c-data propose) disagrees most with the annotation.",
)
@json_opt
def review_queue_cmd(dataset, action, uncertain, statuses, limit, unannotated, disagreement, as_json):
    """What needs a look: flagged tags first, then rejected, fixed, unreviewed clips.

    --status proposed lists the clips a run proposed (v2c-data propose) that nobody accepted yet.

    \b
    Example:
      v2c-data review-queue mydata --uncertain --limit 20
      v2c-data review-queue mydata --status proposed
      v2c-data review-queue mydata --unannotated
    """
    if unannotated:
        return _unannotated(dataset, limit, as_json)
    if disagreement:
        return _disagreement(dataset, disagreement, limit, as_json)
    items = an.review_queue(dataset, action=action, uncertain=uncertain, status=list(statuses) or None)
    if as_json:
        click.echo(json.dumps(items[:limit], sort_keys=True))
        return
    p = an.review_progress(dataset)
    t = Table(
        title=f"review queue: {len(items)} clip(s); reviewed {p['reviewed_share']:.0%} "
        f"({p['accepted']} accepted, {p['rejected']} rejected, {p['fixed']} fixed)",
        title_justify="left",
    )
    for c in ("clip", "frames", "command", "action", "status", "flags", "comment"):
        t.add_column(c)
    for it in items[:limit]:
        t.add_row(
            *map(
                escape,
                [
                    it["clip_id"],
                    f"{it['start_frame']}-{it['end_frame']}",
                    it["command"],
                    it["action"] or "",
                    it["status"],
                    it["flags"] or "",
                    it["comment"] or "",
                ],
            )
        )
    console.print(t)


@click.command("compact")
@dataset_arg()
@json_opt
def compact_cmd(dataset, as_json):
    """Seal the edit log's active file; rewrite clips.parquet / reviews.parquet if a killed
    writer left them behind the log (every commit already rewrites them).

    \b
    Example:
      v2c-data compact mydata
    """
    r = an.compact(dataset)
    click.echo(json.dumps(r, sort_keys=True)) if as_json else console.print(
        f"compacted at version {r['version']} in {r['seconds']:.2f} s ({', '.join(r['written']) or 'already compact'})"
    )


@click.command("agree")
@dataset_arg()
@click.argument("other", type=click.Path(exists=True), required=False)
@click.option(
    "--tracks",
    is_flag=True,
    help="Compare the tracks of each video several people annotated (assign --overlap) instead of OTHER.",
)
@click.option("--format", "fmt", default=None, help="Format of OTHER when it is a file (default: from its suffix).")
@click.option("--min-iou", type=float, default=0.5, show_default=True, help="Temporal IoU a matched pair needs.")
@click.option("--version", "version", default=None, help="Compare DATASET as it was at this version or tag.")
@click.option(
    "--label",
    type=click.Choice(("auto", "action", "command")),
    default="auto",
    show_default=True,
    help="What F1@k, Edit and frame accuracy compare frame by frame (auto: the action class when both have one).",
)
@json_opt
def agree_cmd(dataset, other, tracks, fmt, min_iou, version, label, as_json):
    """Agreement of DATASET with OTHER (another dataset or annotation file) on the same videos,
    or, with --tracks, between the annotators of each video several people annotated.

    Clips are matched per video by temporal IoU; reported per video and overall: mean
    IoU, boundary error in frames, Cohen's kappa on actions, exact and BLEU agreement on
    commands; and the temporal action segmentation metrics of MS-TCN / ASFormer on
    Breakfast (OTHER the reference): segmental F1 at IoU 10/25/50 %, Edit score, frame
    accuracy (percent; summed over videos as those papers do).

    \b
    Examples:
      v2c-data agree annotator_a/ annotator_b/
      v2c-data agree mydata second_pass/train.txt --min-iou 0.3 --json
      v2c-data agree mydata --tracks
    """
    if tracks:
        if other is not None:
            raise click.UsageError("--tracks compares the tracks inside DATASET: give no OTHER")
        return print_track_agreement(dataset, min_iou=min_iou, version=version, label=label, as_json=as_json)
    if other is None:
        raise click.UsageError("give OTHER (a dataset or annotation file), or --tracks")
    rep = an.agreement(dataset, other, min_iou=min_iou, fmt=fmt, version=version, label=label)
    if as_json:
        click.echo(json.dumps(rep.to_json(), sort_keys=True))
        return

    def f(v: Any, pct: bool = False) -> str:
        if v is None:
            return "n/a"
        return f"{v:.1%}" if pct else (f"{v:.3f}" if isinstance(v, float) else str(v))

    t = Table(title=f"agreement of {dataset} with {other} (pairs need IoU ≥ {min_iou})", title_justify="left")
    for c in (
        "video",
        "clips A",
        "clips B",
        "matched",
        "mean IoU",
        "boundary err (frames)",
        "kappa (actions)",
        "commands exact",
        "BLEU-1",
        "BLEU-4",
    ):
        t.add_column(c, justify="right" if c != "video" else "left")
    rows = list(rep.videos.items()) + [("[bold]overall[/]", rep.overall)]
    for vid, a in rows:
        t.add_row(
            vid if vid.startswith("[") else escape(vid),
            str(a.clips_a),
            str(a.clips_b),
            str(a.matched),
            f(a.mean_iou),
            f(a.boundary_error),
            f(a.action_kappa),
            f(a.command_exact, True),
            f(a.bleu1),
            f(a.bleu4),
        )
    console.print(t)
    seg = Table(
        title=f"temporal segmentation, {other} the reference (each frame's {rep.label}; percent)", title_justify="left"
    )
    for c in ("video", "F1@10", "F1@25", "F1@50", "Edit", "frame acc"):
        seg.add_column(c, justify="right" if c != "video" else "left")
    for vid, a in rows:
        keys = ("f1@10", "f1@25", "f1@50", "edit", "frame_accuracy")
        seg.add_row(vid if vid.startswith("[") else escape(vid), *(_pct(a.segmental, k) for k in keys))
    console.print(seg)
    for n in rep.notes:
        console.print(f"note: {escape(n)}", highlight=False)


def _pct(seg: Any, key: str) -> str:
    v = seg.to_json().get(key) if seg is not None else None
    return "n/a" if v is None else f"{v:.1f}"


def _unannotated(dataset: str, limit: int, as_json: bool) -> None:
    from v2c_data.gaps import unannotated_queue

    items = unannotated_queue(dataset)
    if as_json:
        click.echo(json.dumps(items[:limit], sort_keys=True))
        return
    t = Table(
        title=f"unannotated: {len(items)} video(s) and gap(s), {sum(i['frames'] for i in items):,} frames",
        title_justify="left",
    )
    for c in ("video", "kind", "frames", "length"):
        t.add_column(c)
    for it in items[:limit]:
        t.add_row(escape(it["video_id"]), it["kind"], f"{it['start']}-{it['end']}", str(it["frames"]))
    console.print(t)


def _disagreement(dataset: str, run: str, limit: int, as_json: bool) -> None:
    from v2c_data.propose.disagree import disagreement_queue

    items = disagreement_queue(dataset, run, limit=limit)
    if as_json:
        click.echo(json.dumps(items, sort_keys=True))
        return
    t = Table(
        title=f"disagreement with run {escape(run)}: different action first, then low BLEU-4, then low confidence",
        title_justify="left",
    )
    for c in ("clip", "annotated", "run says", "actions", "BLEU-4", "confidence"):
        t.add_column(c)
    for it in items:
        conf = "" if it["confidence"] is None else f"{it['confidence']:.2f}"
        t.add_row(
            escape(it["clip_id"] + (" (edited since)" if it["stale"] else "")),
            escape(it["command"]),
            escape(it["model_command"]),
            escape(f"{it['action']} / {it['model_action']}"),
            f"{it['bleu4']:.2f}",
            conf,
        )
    console.print(t)
