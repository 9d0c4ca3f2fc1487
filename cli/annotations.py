"""import / export / validate / info: thin wrappers over the library."""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.annotate.imports import import_with_updates
from v2c_data import Dataset
from v2c_data.annotations import FORMATS
from v2c_data.annotations.export import EXPORT_FORMATS, export_dataset
from v2c_data.annotations.proposed import left_out_note, proposed_count, tracks_left_out
from v2c_data.annotations.tracks import tracks_note
from v2c_data.annotations.tools import NOT_EXPORTED
from v2c_data.annotations.importer import import_annotations
from v2c_data.info import dataset_info
from v2c_data.annotations.validate import validate_dataset
from v2c_data.team.local import local_actor

from .common import console, dataset_arg, err_console, kv_table
from .progress import json_option, progress_renderer


@click.command("import")
@dataset_arg()
@click.argument("files", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--format", "fmt", required=True, type=click.Choice(FORMATS), help="Annotation format of FILES.")
@click.option("--split", default=None, help="Split for every clip (default: from the file name, train/test/val).")
@click.option(
    "--skip-bad", is_flag=True, help="Import the good records; write bad ones with reasons to DATASET/rejects.jsonl."
)
@click.option("--keep-silence", is_flag=True, help="Breakfast formats: keep SIL segments as clips.")
@click.option(
    "--mapping", type=click.Path(exists=True, dir_okay=False), help="breakfast-framewise: mapping.txt ('id label')."
)
@click.option("--video-id", default=None, help="Breakfast formats: video id when the file name does not give it.")
@click.option(
    "--fps",
    type=float,
    default=None,
    help="label-studio, elan, via: the videos' frame rate (default: the file's, else 15).",
)
@click.option(
    "--update",
    is_flag=True,
    help="Apply the files' changes to existing clips (frames, command, a Label Studio label's action class, "
    "split) as audited edits, checked as `edit` checks them; without it such a difference is an error.",
)
@click.option(
    "--camera",
    default=None,
    metavar="KEY",
    help="lerobot: the camera whose video the clips are annotated on (a video feature such as "
    "observation.images.front; needed when the dataset has several).",
)
@json_option()
@click.option(
    "--actor",
    default=None,
    help="With --update: who makes the edits (default: $V2C_ACTOR, else the "
    "login name; on a team dataset one of its admins).",
)
@click.option(
    "--why",
    "reason",
    default=None,
    help="With --update: the reason recorded in the log (default: 'import --update from FILES').",
)
def import_cmd(
    dataset, files, fmt, split, skip_bad, keep_silence, mapping, video_id, fps, update, camera, as_json, actor, reason
):
    """Import annotation FILES into DATASET (created when missing).

    By default one malformed record rejects the whole import and nothing is written.
    Importing the same files again changes nothing. Times (ELAN, VIA) go to the nearest
    frame boundary at --fps; hf takes the directory an hf export wrote; lerobot takes a
    LeRobotDataset v3.0 folder (its episodes' videos are copied by packets into
    DATASET/media/lerobot/, each run of one task or subtask becomes a clip; the folder is only read).

    \b
    Example:
      v2c-data import mydata --format iit-v2c train.txt test.txt
      v2c-data import mydata --format label-studio project-export.json
      v2c-data import mydata --format hf exported/hf
      v2c-data import mydata --format lerobot ~/lerobot/my_robot_data --camera observation.images.front
      v2c-data import mydata --format label-studio export.json --update --why "labels fixed in Label Studio"
    """
    if (actor or reason) and not update:
        raise click.UsageError("--actor and --why go with --update (the edits an import makes)")
    if update and (Path(dataset) / "dataset.json").exists():
        actor = local_actor(dataset, actor)
    if camera and fmt != "lerobot":
        raise click.UsageError("--camera goes with --format lerobot")
    if fmt == "lerobot" and not update:
        _import_lerobot(dataset, files, camera, split, skip_bad, as_json)
        return
    options = dict(split=split, skip_bad=skip_bad, keep_silence=keep_silence, mapping=mapping, video_id=video_id)
    if update:
        r = import_with_updates(dataset, files, fmt, actor=actor, reason=reason, fps=fps, **options)
    else:
        r = import_annotations(dataset, files, fmt, fps=fps, **options)
    updated = f"{r.updated} updated, " if update else ""
    console.print(
        f"imported [bold]{r.added}[/] new clip(s), {updated}{r.unchanged} unchanged, "
        f"{r.rejected} rejected; dataset has {r.total_clips} clip(s)"
    )
    if r.deleted:
        err_console.print(
            f"{len(r.deleted)} clip(s) of the files were deleted here and are not imported again "
            f"(ids are never reused; `v2c-data revert` brings a deleted clip back): "
            f"{escape(', '.join(r.deleted[:5]))}" + (" …" if len(r.deleted) > 5 else ""),
            highlight=False,
        )
    if r.problems:
        for loc, msg in r.problems[:10]:
            err_console.print(f"[yellow]skipped[/] {escape(str(loc))}: {escape(msg)}", highlight=False)
        err_console.print(f"bad records written to {r.rejects_path}")


def _import_lerobot(dataset, files, camera, split, skip_bad, as_json) -> None:
    from v2c_data.lerobot import import_lerobot

    if len(files) != 1:
        raise click.UsageError("--format lerobot takes one LeRobot dataset folder")
    with progress_renderer(as_json) as show:
        r = import_lerobot(dataset, files[0], camera=camera, split=split, skip_bad=skip_bad, progress=show)
    c = r.clips
    console.print(
        f"imported [bold]{c.added}[/] new clip(s), {c.unchanged} unchanged, {c.rejected} rejected from camera "
        f"{escape(r.camera)}; episodes' videos: {r.videos_copied} copied, {r.videos_kept} already here; "
        f"dataset has {c.total_clips} clip(s)"
    )
    for loc, msg in c.problems[:10]:
        err_console.print(f"[yellow]skipped[/] {escape(str(loc))}: {escape(msg)}", highlight=False)
    for note in r.notes:
        err_console.print(f"[yellow]note:[/] {escape(note)}", highlight=False)


@click.command("export")
@dataset_arg()
@click.option("--format", "fmt", required=True, type=click.Choice(EXPORT_FORMATS), help="Output format.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output directory.")
@click.option(
    "--features",
    default=None,
    help="hf: include this feature set (features/NAME; a bare CNN name picks its only set) as Array2D.",
)
@click.option("--version", "version", default=None, help="Export the clips as they were at this version or tag.")
@click.option(
    "--media-url",
    default=None,
    metavar="PREFIX",
    help="label-studio, elan, via: the URL the tool loads each video from is PREFIX + its path (relative to "
    "the video root, or to --out with --playable), e.g. http://host:8081 or "
    "/data/local-files/?d= (Label Studio's local files).",
)
@click.option(
    "--playable",
    is_flag=True,
    help="label-studio, elan, via: also write browser-playable VP8 WebM copies of the videos to OUT/media/ "
    "(the review page's encoder; frame offsets in OUT/media/<video>.json and the task's "
    "frame_offset) and point the export at them.",
)
@click.option(
    "--camera",
    default=None,
    metavar="KEY",
    help="lerobot: the video feature's name (default: the one imported from, else observation.images.camera).",
)
@click.option(
    "--cameras",
    type=click.Choice(("video", "recording")),
    default=None,
    help="lerobot: an episode per video (default), or per recording with a camera key per camera where the "
    "video ids name them (Breakfast: P03_cam01_P03_coffee is camera cam01 of recording P03_coffee).",
)
@click.option(
    "--update",
    is_flag=True,
    help="lerobot: rewrite only the commands (per-frame task or subtask, the task list, their stats) of the "
    "LeRobot dataset in --out, the one imported from or exported to; videos and other frame data untouched.",
)
@json_option()
def export_cmd(dataset, fmt, out, features, version, media_url, playable, camera, cameras, update, as_json):
    """Export the clips of DATASET.

    iit-v2c writes one <split>.txt per split in the original record order (an unchanged
    IIT-V2C import comes back byte for byte); coco-captions writes the reference JSON of
    caption metrics; label-studio, elan and via write files those tools open; hf writes a
    Hugging Face dataset (load_from_disk / load_dataset("parquet")) with a dataset card;
    lerobot writes a LeRobotDataset v3.0 (one episode per video, each clip's command the task
    of its frames, videos copied into MP4), or with --update rewrites only the commands of the
    LeRobot dataset they were imported from.

    \b
    Example:
      v2c-data export mydata --format iit-v2c --out exported/
      v2c-data export mydata --format label-studio --out review/
      v2c-data export mydata --format label-studio --out review/ --playable --media-url http://host:8081
      v2c-data export mydata --format hf --features resnet50 --out exported/
      v2c-data export mydata --format iit-v2c --out v1/ --version v1-fixed
      v2c-data export mydata --format lerobot --out my_lerobot/
      v2c-data export mydata --format lerobot --update --out ~/lerobot/my_robot_data
    """
    if version is not None:
        from v2c_data.annotate.versions import at_version

        dataset = at_version(dataset, version)
    if (camera or cameras or update) and fmt != "lerobot":
        raise click.UsageError("--camera, --cameras and --update go with --format lerobot")
    options = {"features": features, "media_url": media_url, "playable": playable, "camera": camera}
    options.update(cameras=cameras, update=update)
    with progress_renderer(as_json) as show:
        if fmt == "lerobot":
            options["progress"] = show
        written = export_dataset(dataset, fmt, out, **{k: v for k, v in options.items() if v})
    for p in written:
        console.print(f"wrote {p}")
    if update and not written:
        console.print("nothing to update: the LeRobot dataset already has these commands")
    ds = Dataset.coerce(dataset)
    for left_out in (left_out_note(proposed_count(ds)), tracks_note(tracks_left_out(ds))):
        if left_out:
            err_console.print(f"[yellow]not exported:[/] {escape(left_out)}", highlight=False)
    for what in NOT_EXPORTED.get(fmt, ()) if not update else ():
        err_console.print(f"[yellow]not in a {fmt} export:[/] {escape(what)}", highlight=False)


@click.command("validate")
@dataset_arg()
@click.option("--strict", is_flag=True, help="Treat warnings as errors.")
@click.option("--max-shown", default=50, show_default=True, help="Problems to list.")
def validate_cmd(dataset, strict, max_shown):
    """Check DATASET: schemas, ids, frame ranges, overlaps, commands, videos.

    Exit code 0 only when there are no errors (and, with --strict, no warnings).

    \b
    Example:
      v2c-data validate mydata --strict
    """
    rep = validate_dataset(dataset)
    counts: dict[tuple[str, str], int] = {}
    for p in rep.problems:
        counts[(p.level, p.code)] = counts.get((p.level, p.code), 0) + 1
    t = Table(title=f"validate {dataset}: {rep.clips} clips, {rep.videos} videos indexed", title_justify="left")
    t.add_column("level")
    t.add_column("check")
    t.add_column("count", justify="right")
    for (level, code), n in sorted(counts.items()):
        t.add_row(f"[red]{level}[/]" if level == "error" else f"[yellow]{level}[/]", code, str(n))
    if counts:
        console.print(t)
    for p in rep.problems[:max_shown]:
        where = f" ({p.where})" if p.where else ""
        console.print(f"{p.level}: {escape(p.message)}{escape(where)}", highlight=False)
    if len(rep.problems) > max_shown:
        console.print(f"... {len(rep.problems) - max_shown} more")
    ok = rep.ok(strict)
    console.print(
        "[green]valid[/]"
        if ok
        else f"[red]invalid[/]: {rep.count('error')} error(s), {rep.count('warning')} warning(s)"
    )
    raise SystemExit(0 if ok else 1)


@click.command("info")
@dataset_arg()
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def info_cmd(dataset, as_json):
    """Summarise DATASET: videos, clips per split, people, cameras, vocabulary, features, runs.

    \b
    Example:
      v2c-data info mydata --json
    """
    info = dataset_info(dataset)
    if as_json:
        click.echo(json.dumps(info.to_dict(), indent=2, sort_keys=True))
        return

    def counts(c: dict[str, int]) -> str:
        return ", ".join(f"{k}={n}" for k, n in c.items())

    rows = [
        ("name", info.name),
        ("path", info.path),
        ("tool_version", info.tool_version),
        ("clips", info.clips),
        ("videos", info.videos),
        ("videos_indexed", info.videos_indexed),
        ("splits", counts(info.splits)),
        ("people", info.people),
        ("cameras", counts(info.cameras)),
        ("activities", counts(info.activities)),
        ("vocabulary_size", info.vocabulary_size),
        ("distinct_commands", info.distinct_commands),
        ("action_classes", info.action_classes),
        ("features", ", ".join(info.features)),
        ("runs", ", ".join(info.runs)),
        ("sources", info.sources),
        ("version", info.version),
        ("tags", ", ".join(info.tags)),
        ("review", counts(info.review)),
        ("unannotated", counts(info.unannotated)),
    ]
    from rich.markup import escape

    rows += [
        (f"team: {escape(name)}", counts({k: v for k, v in p.items() if k != "role"}) + f" ({p['role']})")
        for name, p in info.team.items()
    ]
    c = info.consensus
    if c:  # several annotators per video (assign --overlap)
        o = c["overall"]
        rows.append(
            (
                "consensus",
                f"videos_with_tracks={c['videos_with_tracks']}, waiting={c['waiting']}, "
                f"F1@50={o['f1@50']}, Edit={o['edit']} (agree --tracks for more)",
            )
        )
    console.print(kv_table(f"dataset {info.name}", rows))
