"""add-videos and propose: videos without annotations, and clips proposed by a trained run."""

from __future__ import annotations

import click
from rich.markup import escape
from rich.table import Table

from .common import console, dataset_arg, err_console
from .progress import json_option, progress_renderer


@click.command("add-videos")
@dataset_arg()
@click.argument("paths", nargs=-1, required=True, type=click.Path(exists=True))
@json_option()
def add_videos_cmd(dataset, paths, as_json):
    """Register raw videos (files, or folders searched for .avi/.mp4/.mkv/.mov) that have no clips yet.

    Each video is indexed as segment does (fps, frame count, the frames that really decode,
    status); its id is the file name without the extension. A bad name, two files with the
    same id, or an id already registered for another file refuses the whole call. Adding
    the same files again changes nothing. Then annotate them on the review page, or let a
    trained run propose clips (v2c-data propose).

    \b
    Example:
      v2c-data add-videos mydata recordings/2026-12-17/
      v2c-data review-queue mydata --unannotated
    """
    from v2c_data.video.register import add_videos

    with progress_renderer(as_json) as show:
        r = add_videos(dataset, list(paths), progress=show)
    t = Table(
        title=f"add-videos: {r.added} added, {r.unchanged} already registered (video root {r.video_root})",
        title_justify="left",
    )
    for c in ("video", "frames", "fps", "status", "reason"):
        t.add_column(c)
    for v in r.videos:
        t.add_row(
            *map(
                escape,
                [
                    v["video_id"],
                    str(v.get("frames_decodable") or ""),
                    f"{v.get('fps') or 0:g}",
                    v["status"],
                    v.get("reason") or "",
                ],
            )
        )
    console.print(t)
    for v in r.problems:
        err_console.print(
            f"[yellow]{escape(v['video_id'])}[/]: {escape(v['status'])} ({escape(v.get('reason') or '')})",
            highlight=False,
        )


@click.command("propose")
@dataset_arg()
@click.option("--run", "run", required=True, help="Training run (name under DATASET/runs/, or its folder).")
@click.option(
    "--videos", "videos", multiple=True, help="Only these video ids (repeatable; default: every indexed video)."
)
@click.option(
    "--every", type=int, default=4, show_default=True, help="Frame step of the features boundaries are found in."
)
@click.option(
    "--method",
    type=click.Choice(["auto", "changepoint", "model"]),
    default="auto",
    show_default=True,
    help="Boundary detector: change points (ruptures), a boundary model learnt from the annotated clips, "
    "or auto: both measured on held-out annotated videos, the better kept.",
)
@click.option(
    "--checkpoint", default="last", show_default=True, help="Checkpoint of the run (last, best, epoch-N, a path)."
)
@click.option(
    "--weights",
    default=None,
    type=click.Path(exists=True, dir_okay=False),
    help="The CNN weights file the run's features were made with (when they came from a file).",
)
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda or auto.")
@click.option(
    "--no-compare", is_flag=True, help="Do not compare the run with the clips that exist (disagreement queue)."
)
@json_option()
def propose_cmd(dataset, run, videos, every, method, checkpoint, weights, device, no_compare, as_json):
    """Propose clips, with commands, for the videos and gaps that have no clip, from a trained run.

    Proposals are clips in review status 'proposed' (reviewer model:RUN): accept them on the
    review page (A) or with 'v2c-data accept', edit them (they become 'fixed'), delete them.
    A rerun proposes only for gaps still open. The run's command for each existing clip is
    kept beside the annotated one: 'review-queue --disagreement RUN' lists where they differ.

    \b
    Example:
      v2c-data add-videos mydata recordings/
      v2c-data propose mydata --run baseline
      v2c-data review-queue mydata --status proposed
    """
    from v2c_data.propose import propose
    from v2c_data.propose.disagree import compare_run

    with progress_renderer(as_json) as show:
        r = propose(
            dataset,
            run,
            videos=list(videos) or None,
            every=every,
            method=method,
            checkpoint=checkpoint,
            device=device,
            weights=weights,
            progress=show,
        )
        path = None if no_compare else compare_run(dataset, run, checkpoint=checkpoint, device=device)
    det = r.detector
    held = (det.get("scores") or {}).get("held_out") or {}
    t = Table(
        title=f"propose: {len(r.proposed)} clip(s) proposed in {r.videos_done} video(s) "
        f"({r.gaps} gap(s), {r.seconds:.1f} s)",
        show_header=False,
        title_justify="left",
    )
    t.add_row(
        "boundaries",
        escape(
            f"{det.get('method')} ("
            + ", ".join(f"{m} F1 {s['f1']:.2f}" for m, s in held.items())
            + " on held-out annotated videos)"
            if held
            else str(det.get("method"))
        ),
    )
    t.add_row("actor", escape(r.actor))
    t.add_row("frame features", escape(f"features/{r.frame_set}"))
    if path is not None:
        t.add_row("comparison", escape(str(path)))
    console.print(t)
    for vid, why in r.skipped:
        err_console.print(f"[yellow]skipped[/] {escape(vid)}: {escape(why)}", highlight=False)
