"""segment: index videos, check clips, cut clips (thin wrapper over v2c_data.video.segment)."""

from __future__ import annotations

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.annotations import FORMATS
from v2c_data.video.segment import CODEC_CHOICES, COPY, segment
from v2c_data.video.layout import LAYOUTS

from .common import console, dataset_arg, err_console
from .progress import json_option, progress_renderer
from .runner_options import check_ray_options, ray_options


def _jobs(value: str) -> int | str:
    if str(value).strip().lower() == "auto":
        return "auto"
    try:
        n = int(value)
    except ValueError:
        raise click.BadParameter("a number of worker processes, or auto") from None
    if n < 1:
        raise click.BadParameter("at least 1 (or auto)")
    return n


@click.command("segment")
@dataset_arg()
@click.option(
    "--videos",
    required=True,
    type=click.Path(exists=True, file_okay=False),
    help="Root folder of the raw videos (read only).",
)
@click.option(
    "--layout",
    type=click.Choice(LAYOUTS),
    default="auto",
    show_default=True,
    help="breakfast: <P>/<cam>/<P>_<activity>.avi; flat: <video_id>.avi (IIT-V2C avi_video/); auto tries both.",
)
@click.option(
    "--stereo-channel",
    type=click.Choice(["ch0", "ch1"]),
    default="ch0",
    show_default=True,
    help="Which stereo file a 'stereo01' video id means (Breakfast layout).",
)
@click.option("--write-clips", is_flag=True, help="Write each clip to DATASET/clips/<video_id>/<clip_id>.<ext>.")
@click.option(
    "--codec",
    type=click.Choice(CODEC_CHOICES),
    default=COPY,
    show_default=True,
    help="Clip codec. copy: the source's own codec and container, packets copied (bit-identical "
    "frames; a GOP codec's partial first/last GOP re-encoded), decode+encode as mjpg where that "
    "cannot be done exactly; or re-encode every frame: mjpg (every OpenCV build reads it), "
    "ffv1 (lossless), mp4v.",
)
@click.option(
    "--sample-frames",
    type=int,
    default=None,
    help="Also store N uniformly sampled frames per clip (samples/<video>/<clip>.npz).",
)
@click.option(
    "--jobs",
    "-j",
    default="1",
    show_default=True,
    callback=lambda c, p, v: _jobs(v),
    help="Videos processed in parallel worker processes; auto: one per CPU core this process may use.",
)
@click.option(
    "--video-timeout",
    type=float,
    default=None,
    help="Seconds one video may take; a worker stuck longer (a hanging decoder) is killed and the video recorded as failed.",
)
@click.option(
    "--annotations",
    multiple=True,
    type=click.Path(exists=True, dir_okay=False),
    help="Import these annotation files first (repeatable).",
)
@click.option("--format", "fmt", type=click.Choice(FORMATS), default=None, help="Format of --annotations.")
@ray_options(cnn=False)
@json_option()
def segment_cmd(
    dataset,
    videos,
    layout,
    stereo_channel,
    write_clips,
    codec,
    sample_frames,
    jobs,
    video_timeout,
    annotations,
    fmt,
    runner,
    ray_address,
    decode_workers,
    as_json,
):
    """Index the source videos of DATASET's clips, check each clip, optionally cut clip files.

    Each video is decoded once, sequentially; clips running past the frames a video really
    decodes are clamped (the annotated end is kept in end_frame_original). Interrupt and
    rerun to continue; a finished run does nothing the second time. Exit code 1 when some
    video is missing or unreadable.

    \b
    Example:
      v2c-data segment mydata --videos /data/BreakfastII_15fps_qvga_sync --write-clips -j auto
      v2c-data segment mydata --videos iit/avi_video --annotations train.txt --annotations test.txt --format iit-v2c
      v2c-data segment mydata --videos raw/ --json 2> progress.jsonl
      v2c-data segment mydata --videos /shared/breakfast --runner ray --ray-address auto
    """
    check_ray_options(runner, ray_address=ray_address, decode_workers=decode_workers)
    with progress_renderer(as_json) as show:
        r = segment(
            dataset,
            videos,
            layout=layout,
            stereo_channel=stereo_channel,
            write_clips=write_clips,
            codec=codec,
            sample_frames=sample_frames,
            jobs=jobs,
            video_timeout=video_timeout,
            annotations=list(annotations) or None,
            fmt=fmt,
            progress=show,
            runner=runner,
            ray_address=ray_address,
            decode_workers=decode_workers,
        )
    t = Table(title="segment", show_header=False, title_justify="left")
    t.add_row("videos", f"{r.videos_total} ({r.videos_done} processed, {r.videos_skipped} already done)")
    t.add_row("clips", str(r.clips))
    t.add_row("frames decoded", f"{r.frames_decoded:,} in {r.seconds:.1f} s ({r.jobs} worker process(es))")
    for status, n in sorted(r.flagged_clips.items()):
        t.add_row(f"clips {status}", str(n))
    if r.clip_files:
        t.add_row("clip files", ", ".join(f"{n} {mode}" for mode, n in sorted(r.clip_files.items())))
    console.print(t)
    for note in r.notices:
        err_console.print(f"[yellow]note:[/] {escape(note)}", highlight=False)
    if r.videos_done == 0 and not r.wrote_manifests:
        console.print("nothing to do: every video is already segmented with these settings")
    for vid, reason in r.failed_videos[:20]:
        err_console.print(f"[red]failed[/] {escape(vid)}: {escape(reason)}", highlight=False)
    if r.failed_videos:
        err_console.print(f"{len(r.failed_videos)} video(s) failed; their clips are flagged in clips.parquet")
        raise SystemExit(1)
