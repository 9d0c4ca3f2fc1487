"""users, serve, assign: thin wrappers over the team server (:mod:`v2c_data.team`)."""

from __future__ import annotations

import json
import sys

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.errors import ConfigError
from v2c_data.extras import require

from .common import console, dataset_arg, err_console

ROLE = click.Choice(["annotator", "reviewer", "admin"])


def _db(dataset: str):
    from v2c_data.dataset import Dataset
    from v2c_data.team.db import TeamDB

    return TeamDB(Dataset.open(dataset).root)


def _password(password_file: str | None, confirm: bool = True) -> str:
    """The password from ``--password-file`` (its first line; ``-`` reads stdin) or a hidden prompt."""
    if password_file is None:
        return click.prompt("password", hide_input=True, confirmation_prompt=confirm)
    try:
        text = sys.stdin.read() if password_file == "-" else open(password_file, encoding="utf-8").read()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{password_file}: cannot read the password file ({e})") from None
    return text.split("\n", 1)[0].rstrip("\r")


_PWFILE = click.option(
    "--password-file",
    default=None,
    metavar="PATH",
    help="Read the password from the first line of PATH ('-': stdin) instead of a prompt.",
)


@click.group("users")
def users_cmd() -> None:
    """Manage the team server's users (stored in DATASET/team.sqlite; passwords as Argon2id hashes).

    \b
    Examples:
      v2c-data users add mydata alice --role admin
      v2c-data users add mydata bob --role annotator --password-file bob.txt
      v2c-data users list mydata
      v2c-data users set-role mydata bob reviewer
    """


@users_cmd.command("add")
@dataset_arg()
@click.argument("name")
@click.option("--role", type=ROLE, required=True, help="annotator | reviewer | admin.")
@_PWFILE
def users_add_cmd(dataset, name, role, password_file):
    """Add user NAME with a ROLE; the password is asked for (twice) unless --password-file is given."""
    from v2c_data.team.users import add_user

    u = add_user(_db(dataset), name, role, _password(password_file))
    console.print(f"added [bold]{escape(u.name)}[/] ({u.role})", highlight=False)


@users_cmd.command("list")
@dataset_arg()
@click.option("--json", "as_json", is_flag=True, help="Print the users as JSON.")
def users_list_cmd(dataset, as_json):
    """List the users and their roles."""
    from v2c_data.team.users import list_users

    users = list_users(_db(dataset))
    if as_json:
        click.echo(json.dumps([u.to_json() for u in users]))
        return
    t = Table(title="users", title_justify="left")
    for col in ("name", "role", "created"):
        t.add_column(col)
    import datetime as dt

    for u in users:
        t.add_row(
            escape(u.name), u.role, dt.datetime.fromtimestamp(u.created_at, dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
        )
    console.print(t)


@users_cmd.command("remove")
@dataset_arg()
@click.argument("name")
def users_remove_cmd(dataset, name):
    """Remove user NAME (their sessions end at once; the audit log keeps their name)."""
    from v2c_data.team.users import remove_user

    u = remove_user(_db(dataset), name)
    console.print(f"removed [bold]{escape(u.name)}[/]", highlight=False)


@users_cmd.command("set-role")
@dataset_arg()
@click.argument("name")
@click.argument("role", type=ROLE)
def users_set_role_cmd(dataset, name, role):
    """Give user NAME another ROLE (from their next request on)."""
    from v2c_data.team.users import set_role

    u = set_role(_db(dataset), name, role)
    console.print(f"[bold]{escape(u.name)}[/] is now {u.role}", highlight=False)


@users_cmd.command("reset-password")
@dataset_arg()
@click.argument("name")
@_PWFILE
def users_reset_password_cmd(dataset, name, password_file):
    """Set a new password for NAME (asked for, or from --password-file); their sessions end."""
    from v2c_data.team.users import reset_password

    u = reset_password(_db(dataset), name, _password(password_file))
    console.print(f"new password set for [bold]{escape(u.name)}[/]; their sessions ended", highlight=False)


@click.command("serve")
@dataset_arg()
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on (any address: this is a team server; use TLS beyond loopback).",
)
@click.option(
    "--port", default=0, show_default=True, type=click.IntRange(0, 65535), help="TCP port; 0 picks a free one."
)
@click.option(
    "--public-url",
    "public_urls",
    multiple=True,
    metavar="URL",
    help="URL the page is reached by through a reverse proxy (e.g. https://team.example.org); repeatable.",
)
@click.option("--tls-cert", default=None, metavar="PEM", help="Serve HTTPS with this certificate (with --tls-key).")
@click.option("--tls-key", default=None, metavar="PEM", help="The certificate's private key.")
@click.option(
    "--idle-minutes",
    default=30.0,
    show_default=True,
    type=click.FloatRange(0.05, 24 * 60),
    help="A session ends after this long without a request.",
)
@click.option(
    "--forwarded-allow-ips",
    default=None,
    metavar="IPS",
    help="The reverse proxies whose X-Forwarded-For/-Proto headers are trusted (comma-separated), e.g. "
    "127.0.0.1 for nginx on this machine. Default: none (a client's own headers never count).",
)
@click.option(
    "--queue",
    "queue",
    default="unreviewed",
    show_default=True,
    metavar="SPEC",
    help="First queue the page opens: review's specs, plus mine (assigned to the user) and annotated (changed since the last review).",
)
@click.option(
    "--context",
    default=15,
    show_default=True,
    type=click.IntRange(0, 900),
    help="Frames of context shown before and after each clip.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the login URL as one JSON line ({url}).")
def serve_cmd(
    dataset, host, port, public_urls, tls_cert, tls_key, idle_minutes, forwarded_allow_ips, queue, context, as_json
):
    """Serve DATASET's review page to a team: log-in, roles, assignment, audited as each user.

    Users come from `v2c-data users`; annotators edit what `v2c-data assign` gives them,
    reviewers accept and reject, admins do everything. See the README section "Running a
    team server" for TLS and reverse-proxy set-ups. Stop with Ctrl+C.

    \b
    Examples:
      v2c-data serve mydata --port 8800
      v2c-data serve mydata --host 10.0.0.5 --port 8443 --tls-cert cert.pem --tls-key key.pem
      v2c-data serve mydata --port 8800 --public-url https://team.example.org   # behind nginx/Caddy
    """
    # the team extra: the server stack, and argon2 for logins (checked before anything listens;
    # without them the command line's error boundary names the extra, cli/common.py)
    require("argon2", "team")
    from v2c_data.team.server import ServeOptions, serve_team
    from v2c_data.team.service import TeamService

    svc = TeamService(dataset, _db(dataset), context=context, default_queue=queue)  # a bad spec stops here
    opts = ServeOptions(
        host=host,
        port=port,
        public_urls=list(public_urls),
        tls_cert=tls_cert,
        tls_key=tls_key,
        idle=idle_minutes * 60,
        forwarded_allow_ips=forwarded_allow_ips,
    )

    def ready(url: str) -> None:
        if as_json:
            click.echo(json.dumps({"url": url}))
        else:
            console.print(f"team server for [bold]{escape(str(dataset))}[/]; log in at:", highlight=False)
            click.echo(url)
        sys.stdout.flush()

    if not tls_cert and host not in ("127.0.0.1", "localhost", "::1") and not public_urls:
        err_console.print(
            f"[bold yellow]warning:[/] serving plain HTTP on {escape(host)}: passwords and session "
            "cookies cross the network unencrypted; use --tls-cert/--tls-key or a TLS proxy",
            highlight=False,
        )
    try:
        serve_team(svc, opts, on_ready=ready)
    except KeyboardInterrupt:
        pass


@click.command("assign")
@dataset_arg()
@click.option(
    "--to", "to", required=True, metavar="NAME", help="The user who gets the work (with --overlap: several, a,b,c)."
)
@click.option(
    "--queue",
    "queue",
    default=None,
    metavar="SPEC",
    help="Assign the clips of this queue (review's queue specs, e.g. unreviewed,person:P03); "
    "unannotated assigns the videos its gaps are in.",
)
@click.option(
    "--video",
    "videos",
    multiple=True,
    metavar="ID",
    help="Assign a whole video (its clips, and clips created in it later); repeatable.",
)
@click.option(
    "--overlap",
    type=int,
    default=None,
    metavar="K",
    help="Give each video of the queue to K of the annotators named in --to (a,b,c), balanced; each "
    "annotates it in their own track, and a reviewer adjudicates (agree --tracks shows how far they agree).",
)
@click.option("--by", default=None, help="Who assigns (written with the assignment). [default: $V2C_ACTOR, else login]")
def assign_cmd(dataset, to, queue, videos, overlap, by):
    """Assign clips (a queue) and/or whole videos of DATASET to user NAME.

    Assigning again moves the work to the new user. With --overlap K, each video goes to K
    of several annotators (--to a,b,c), each in their own track of it.

    \b
    Examples:
      v2c-data assign mydata --to bob --queue unreviewed,person:P03
      v2c-data assign mydata --to bob --video P03_cam01_P03_coffee
      v2c-data assign mydata --queue unannotated --overlap 2 --to ana,ben,cleo
    """
    from v2c_data.team.queue_assign import assign_overlap_queue, assign_queue

    if queue is None and not videos:
        raise click.UsageError("give --queue SPEC and/or --video ID")
    if overlap is not None:
        names = [n.strip() for n in to.split(",") if n.strip()]
        r = assign_overlap_queue(dataset, _db(dataset), names, overlap, spec=queue, videos=list(videos), by=by)
        each = ", ".join(f"{escape(n)} {c}" for n, c in r["tracks"].items())
        console.print(f"gave {r['videos']} video(s) to {overlap} annotators each: new tracks {each}", highlight=False)
        return
    n = assign_queue(dataset, _db(dataset), to, spec=queue, videos=list(videos), by=by)
    console.print(f"assigned {n['clips']} clip(s) and {n['videos']} video(s) to [bold]{escape(to)}[/]", highlight=False)
