"""Shared CLI pieces: consoles, the error boundary, small renderers."""

from __future__ import annotations

import os
import sys
from typing import Any

import click
from rich.console import Console
from rich.table import Table

from v2c_data.errors import V2CError
from v2c_data.extras import MissingExtra, install_hint, missing_extra

#: commands that need an extra as a whole (their other imports may be named by another extra)
COMMAND_EXTRAS = {"serve": "team", "users": "team", "review": "review", "serve-media": "review", "query": "duckdb"}

console = Console()
err_console = Console(stderr=True)


class GuardedGroup(click.Group):
    """A click group that turns the project's errors into one message and an exit code.

    Bad input is the user's problem to fix, not a bug: they get a clear message, never a
    traceback (set V2C_DEBUG=1 to see one anyway).
    """

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except (MissingExtra, ModuleNotFoundError) as e:
            # An optional package missing in the base install: one line naming the extra, for
            # a lazily imported module too (an import that fails deep inside a command).
            missing = missing_extra(e, COMMAND_EXTRAS.get(ctx.invoked_subcommand or ""))
            if missing is None or os.environ.get("V2C_DEBUG"):
                raise
            print_error(
                f"v2c-data {ctx.invoked_subcommand} needs the {missing.extra} extra "
                f"(no module '{missing.module}'): {install_hint(missing.extra)}"
            )
            sys.exit(missing.exit_code)
        except V2CError as e:
            if os.environ.get("V2C_DEBUG"):
                raise
            print_error(str(e))
            sys.exit(e.exit_code)
        except KeyboardInterrupt:
            err_console.print("[yellow]interrupted[/]; rerun the same command to continue where it stopped")
            sys.exit(130)


def dataset_arg() -> Any:
    return click.argument("dataset", type=click.Path(file_okay=False, path_type=str))


def kv_table(title: str, rows: list[tuple[str, Any]]) -> Table:
    t = Table(title=title, show_header=False, title_justify="left")
    t.add_column(style="bold")
    t.add_column()
    for k, v in rows:
        t.add_row(k, str(v))
    return t


def print_error(msg: str) -> None:
    from rich.markup import escape

    err_console.print(f"[bold red]error:[/] {escape(msg)}", highlight=False, soft_wrap=True)
