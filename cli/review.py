"""review: a thin wrapper that starts the local review server (:mod:`v2c_data.review`)."""

from __future__ import annotations

import json
import sys

import click
from rich.markup import escape

from v2c_data.errors import ConfigError

from .common import console, dataset_arg, err_console


@click.command("review")
@dataset_arg()
@click.option(
    "--port", default=0, show_default=True, type=click.IntRange(0, 65535), help="TCP port; 0 picks a free one."
)
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on (resolved first). Loopback (127.0.0.1, ::1, localhost) is for this "
    "machine only; a wildcard (0.0.0.0, 0, ::) is refused; any other address lets other machines "
    "reach the page (token still needed) and a warning is printed.",
)
@click.option(
    "--queue",
    "queue",
    default="unreviewed",
    show_default=True,
    metavar="SPEC",
    help="First queue: unreviewed|accepted|rejected|fixed|proposed|uncertain|flagged|all, "
    "unannotated (videos without clips and gaps, longest first) or disagreement:RUN (clips "
    "the run disagrees with most first), and/or action:NAME, verb:V, person:P, camera:C, "
    "activity:A, video:ID, split:S, since:TAG, joined with commas.",
)
@click.option(
    "--actor",
    default=None,
    help="Reviewer name written to the audit log; on a team dataset (team.sqlite) "
    "one of the team's admins (the team works through `v2c-data serve`). [default: $V2C_ACTOR, else login]",
)
@click.option(
    "--context",
    default=15,
    show_default=True,
    type=click.IntRange(0, 900),
    help="Frames of context shown before and after each clip.",
)
@click.option("--prepare", is_flag=True, help="Make the previews of the whole first queue before serving.")
@click.option("--json", "as_json", is_flag=True, help="Print the URL as one JSON line ({url, host, port}).")
def review_cmd(dataset, port, host, queue, actor, context, prepare, as_json):
    """Review DATASET's clips in a local web page: player, boundaries, commands, accept/reject.

    Prints one URL with a secret token (valid for this run only); open it in a browser
    on this machine. Every change goes through the annotation API: audit log, versions,
    stale-edit refusal. Press ? on the page for the keys. Stop with Ctrl+C.

    \b
    Examples:
      v2c-data review mydata
      v2c-data review mydata --queue uncertain --port 8765
      v2c-data review mydata --queue unannotated
      v2c-data review mydata --queue unreviewed,action:carry,person:P03 --prepare
    """
    from v2c_data.review.queues import parse_queue

    # the server stack is the review extra: without it, the command line's error boundary
    # names the extra (cli/common.py)
    from v2c_data.review.server import listen_address, serve
    from v2c_data.review.service import ReviewService

    spec = parse_queue(queue)  # a bad spec stops here, before anything listens
    where = listen_address(host)  # resolved first: a wildcard is refused before any warning
    if not where.loopback:
        err_console.print(
            f"[bold yellow]warning:[/] listening on {escape(where.address)}: other machines can reach "
            "this page; anyone with the printed URL can edit the dataset",
            highlight=False,
        )
    from v2c_data.team.local import local_actor

    actor = local_actor(dataset, actor)  # a team dataset: one of its admins, or the team server
    svc = ReviewService(dataset, actor=actor, context=context, default_queue=queue)
    if spec.disagreement:
        svc.queue(queue)  # a run with no comparison stops here too
    if prepare:
        _prepare(svc, queue)

    def ready(url: str) -> None:
        if as_json:
            click.echo(json.dumps({"url": url, "host": host, "port": int(url.rsplit(":", 1)[1].split("/")[0])}))
        else:
            console.print(
                f"reviewing [bold]{escape(str(dataset))}[/] as [bold]{escape(svc.actor)}[/]; open:", highlight=False
            )
            click.echo(url)
        sys.stdout.flush()

    try:
        serve(svc, host=host, port=port, on_ready=ready)
    except KeyboardInterrupt:
        pass
    except OSError as e:
        raise ConfigError(f"cannot serve on {host}:{port}: {e}") from None


def _prepare(svc, queue: str) -> None:
    from v2c_data.errors import V2CError

    from .progress import make_progress

    ids = [i for i in svc.queue(queue)["ids"] if i in svc.state().by_id]  # a gap's preview is cut when opened
    failed = 0
    with make_progress() as prog:
        task = prog.add_task("previews", total=len(ids))
        for cid in ids:
            try:
                svc.preview(cid)
            except V2CError as e:
                failed += 1
                err_console.print(f"[yellow]{escape(str(e))}[/]", highlight=False)
            prog.advance(task)
    if failed:
        err_console.print(f"[yellow]{failed} preview(s) could not be made; the page says why when it opens them[/]")


@click.command("serve-media")
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--port", default=8081, show_default=True, type=click.IntRange(0, 65535), help="TCP port; 0 picks a free one."
)
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on; a wildcard (0.0.0.0, ::) is refused. Another address lets other machines "
    "fetch the files.",
)
@click.option(
    "--allow-origin",
    "origins",
    multiple=True,
    metavar="ORIGIN",
    help="A page origin allowed to play the media (repeatable), e.g. http://localhost:8080. "
    "[default: Label Studio's http://localhost:8080 and http://127.0.0.1:8080]",
)
def serve_media_cmd(folder, port, host, origins):
    """Serve FOLDER (an export's --out) so another tool's page can play and seek its media.

    Label Studio's player (<video crossorigin="anonymous">) needs CORS for its origin and HTTP
    Range to seek; `python -m http.server` gives neither. Prints the URL prefix to give
    `export --media-url`. Loopback only by default; stop with Ctrl+C.

    \b
    Example:
      v2c-data export mydata --format label-studio --out ls --playable --media-url http://127.0.0.1:8081
      v2c-data serve-media ls --port 8081
      v2c-data serve-media ls --allow-origin http://labelstudio.lab:8080
    """
    from v2c_data.review.media_server import DEFAULT_ORIGINS, serve_media

    def ready(url: str) -> None:
        console.print(
            f"serving [bold]{escape(str(folder))}[/] to {escape(', '.join(origins or DEFAULT_ORIGINS))}; "
            f"media URL prefix (export --media-url):",
            highlight=False,
        )
        click.echo(url, nl=True)
        sys.stdout.flush()

    try:
        serve_media(folder, host=host, port=port, origins=list(origins) or DEFAULT_ORIGINS, on_ready=ready)
    except KeyboardInterrupt:
        pass
    except OSError as e:
        raise ConfigError(f"cannot serve on {host}:{port}: {e}") from None
