"""Supervised worker processes: one bad input can crash or hang a worker, not the run.

Decoders can crash or hang on broken files. :func:`run_supervised` keeps ``jobs``
long-lived worker processes busy with items; a worker that dies is replaced and its item
is reported as failed; a worker that runs past ``timeout`` seconds on one item is killed,
replaced, and its item reported as timed out. Everything else goes on. An exception of
one of the ``expected`` types is that item's failure; any other exception is a bug: it
stops the run as a :class:`WorkerBug` carrying the worker's traceback.

>>> out = {}
>>> run_supervised(abs, [-1, -2, 3], jobs=2, on_done=out.__setitem__, on_fail=print)
>>> sorted(out.items())
[(0, 1), (1, 2), (2, 3)]
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection as mpc
import time
import traceback
from collections import deque
from typing import Any, Callable, Sequence


class WorkerBug(RuntimeError):
    """A worker raised an exception that is not one of the expected per-item failures."""


def _worker_loop(fn: Callable[[Any], Any], conn: mpc.Connection, expected: tuple[type[BaseException], ...]) -> None:
    while True:
        try:
            msg = conn.recv()
        except (EOFError, KeyboardInterrupt):
            return
        if msg is None:
            return
        idx, item = msg
        try:
            res = ("ok", fn(item))
        except expected as e:  # reported to the supervisor as this item's failure
            res = ("failed", f"{type(e).__name__}: {e}")
        except Exception:  # a bug: the supervisor stops the run with this traceback
            res = ("bug", traceback.format_exc())
        conn.send(res)


class _Worker:
    def __init__(self, ctx: Any, fn: Callable[[Any], Any], expected: tuple[type[BaseException], ...]):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_loop, args=(fn, child, expected), daemon=True)
        self.proc.start()
        child.close()
        self.idx: int | None = None
        self.started = 0.0

    def give(self, idx: int, item: Any) -> None:
        self.idx, self.started = idx, time.monotonic()
        self.conn.send((idx, item))

    def stop(self, kill: bool = False) -> None:
        if kill or self.idx is not None:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                self.proc.kill()
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def run_supervised(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    jobs: int,
    *,
    on_done: Callable[[int, Any], None],
    on_fail: Callable[[int, str], None],
    timeout: float | None = None,
    poll: float = 0.2,
    expected: tuple[type[BaseException], ...] = (Exception,),
) -> None:
    """Run ``fn(item)`` for every item in worker processes; call back as each ends.

    ``on_done(index, result)`` or ``on_fail(index, reason)`` is called in this process,
    in completion order. ``fn`` must be a picklable top-level function. ``fn`` raising
    one of ``expected`` fails that item; raising anything else raises :class:`WorkerBug`.
    """
    if not items:
        return
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    pending = deque(range(len(items)))
    workers = [_Worker(ctx, fn, expected) for _ in range(min(jobs, len(items)))]

    def feed(w: _Worker) -> None:
        if pending:
            i = pending.popleft()
            w.give(i, items[i])
        else:
            w.idx = None

    try:
        for w in workers:
            feed(w)
        while any(w.idx is not None for w in workers):
            busy = [w for w in workers if w.idx is not None]
            mpc.wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=poll)
            for k, w in enumerate(workers):
                if w.idx is None:
                    continue
                idx = w.idx
                if w.conn.poll():
                    try:
                        status, payload = w.conn.recv()
                    except (EOFError, OSError):
                        status, payload = "failed", f"worker crashed (exit code {w.proc.exitcode})"
                        w.idx = None
                        w.stop(kill=True)
                        workers[k] = w = _Worker(ctx, fn, expected)
                    if status == "bug":
                        raise WorkerBug(f"worker failed on item {idx} with an unexpected error:\n{payload}")
                    (on_done if status == "ok" else on_fail)(idx, payload)
                    feed(w)
                elif not w.proc.is_alive():
                    w.proc.join()
                    code = w.proc.exitcode
                    w.idx = None
                    w.stop(kill=True)
                    on_fail(idx, f"worker crashed (exit code {code})")
                    workers[k] = w = _Worker(ctx, fn, expected)
                    feed(w)
                elif timeout is not None and time.monotonic() - w.started > timeout:
                    w.stop(kill=True)
                    on_fail(idx, f"timed out after {timeout:g} s (worker killed)")
                    workers[k] = w = _Worker(ctx, fn, expected)
                    feed(w)
    finally:
        for w in workers:
            w.stop()
