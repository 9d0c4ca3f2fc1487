"""Progress of the long commands: :class:`v2c_data.progress.ProgressEvent` rendered with rich.

Every long command (segment, tag-actions, extract-features, import-features,
train-baseline, evaluate) hands :func:`progress_renderer` to the library as its
``progress`` callback. Without ``--json`` each event stage gets a rich progress bar on
stderr (notes are printed above the bars); with ``--json`` every event is printed as one
JSON line on **stderr** (:meth:`ProgressEvent.to_json`), so whatever the command prints on
stdout (tables, or ``evaluate --json``'s metrics) stays parseable.
"""

from __future__ import annotations

import contextlib
import time
from typing import Iterator

import click
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from v2c_data.progress import ProgressEvent, ProgressFn

from .common import err_console

JSON_HELP = "Print progress as JSON lines on stderr (one ProgressEvent each) instead of progress bars."


def json_option():
    """The ``--json`` flag of the long commands (progress events as JSON lines on stderr)."""
    return click.option("--json", "as_json", is_flag=True, help=JSON_HELP)


def make_progress(*extra_columns) -> Progress:
    """A progress bar on stderr (stdout stays clean for results); hidden when not a terminal."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        *extra_columns,
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=err_console,
        transient=False,
    )


def _figures(ev: ProgressEvent, elapsed: float) -> str:
    """``12.3 videos/s, frames_decoded 4,567``: the rate of items and the live metrics."""
    parts = [f"{ev.done / elapsed:,.2f} {ev.unit}/s"] if ev.done and elapsed > 0 else []
    for k, v in ev.metrics.items():
        parts.append(f"{k} {v:,.0f}" if float(v).is_integer() else f"{k} {v:.3f}")
    return ", ".join(parts)


class RichProgress:
    """Renders events as rich bars, one task per stage (train-baseline's epochs and batches)."""

    def __init__(self, message_console: Console | None = None) -> None:
        self.bars = make_progress(TextColumn("{task.fields[figures]}"))
        self.tasks: dict[str, tuple[TaskID, float]] = {}
        # start/finish messages (what a run is about) go here; notes always go to stderr
        self.say = message_console or self.bars.console

    def __call__(self, ev: ProgressEvent) -> None:
        if ev.kind == "note":
            self.bars.console.print(f"[cyan]{escape(ev.message or '')}[/]", highlight=False)
            return
        if ev.kind == "start":
            if ev.message:
                self.say.print(escape(ev.message), highlight=False)
            if not self.tasks:
                self.bars.start()
            label = f"{ev.stage} ({ev.unit})"
            if ev.stage in self.tasks:
                task = self.tasks[ev.stage][0]
                self.bars.reset(task, total=ev.total, completed=ev.done, description=label, figures="")
            else:
                task = self.bars.add_task(label, total=ev.total, completed=ev.done, figures="")
            self.tasks[ev.stage] = (task, time.monotonic())
            return
        if ev.stage not in self.tasks:  # an event without its start: show it anyway
            self.tasks[ev.stage] = (self.bars.add_task(ev.stage, total=ev.total, figures=""), time.monotonic())
        task, t0 = self.tasks[ev.stage]
        self.bars.update(task, completed=ev.done, total=ev.total, figures=escape(_figures(ev, time.monotonic() - t0)))
        if ev.kind == "finish" and ev.message:
            self.say.print(escape(ev.message), highlight=False)

    def stop(self) -> None:
        self.bars.stop()


@contextlib.contextmanager
def progress_renderer(as_json: bool = False, message_console: Console | None = None) -> Iterator[ProgressFn]:
    """The ``progress`` callback for a library call: rich bars, or JSON lines with ``as_json``.

    ``message_console`` takes the events' start/finish messages (default: stderr, with the bars).

    >>> from v2c_data.progress import reporter
    >>> with progress_renderer(as_json=True) as show:
    ...     reporter("demo", show).start(total=1)  # prints {"stage": "demo", "kind": "start", ...} on stderr
    """
    if as_json:
        yield lambda ev: click.echo(ev.to_json(), err=True)
        return
    r = RichProgress(message_console)
    try:
        yield r
    finally:
        r.stop()
