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
    t = Table(title=f"add-videos: {r.added} added, {r.unchanged} already registered (video root {r.video_root})",
              title_justify="left")
    for c in ("video", "frames", "fps", "status", "reason"):
        t.add_column(c)
    for v in r.videos:
        t.add_row(*map(escape, [v["video_id"], str(v.get("frames_decodable") or ""), f"{v.get('fps') or 0:g}",
                                v["status"], v.get("reason") or ""]))
    console.print(t)
    for v in r.problems:
        err_console.print(f"[yellow]{escape(v['video_id'])}[/]: {escape(v['status'])} ({escape(v.get('reason') or '')})",
                          highlight=False)
