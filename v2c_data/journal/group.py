"""Group commit: a server's small writes run one after another in one thread, many per lock.

A server taking edits from many people at once (the review page, the team server) used to
run each edit in its own request thread: each took the dataset lock, checked, appended,
``fsync``-ed and released. With Python's one interpreter lock, every hand-over of the
dataset lock between threads also waited for the interpreter lock behind every other busy
thread, so the dataset lock was held several times longer than its work, and writes queued.

Here, once :func:`group_commits` is on for a dataset, each write (an edit, a review, a split
…: the operations of :mod:`v2c_data.annotate` marked :func:`queued`) is handed to one
committer thread. It takes whatever writes are waiting, up to :data:`MAX_GROUP`, and runs
them back to back under one holding of the lock, each exactly as it would have run alone
(checked against the batches before it, refused alone), then makes all of their log lines
durable with one ``fsync`` (:func:`~v2c_data.journal.log.deferred_fsync`) before it answers
any of them. An acknowledged write is in the log, synced, as before; a refused one changed
nothing, as before. Commands and stages in other processes take the same lock between groups.

>>> import tempfile
>>> from v2c_data.examples import example_dataset
>>> from v2c_data import annotate as an
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n")
>>> group_commits(root)
>>> an.edit_clip(root, "v_1", end=8, base_version=1, actor="ana", reason="r").version
2
>>> stop_group_commits(root)
"""

from __future__ import annotations

import contextvars
import functools
import inspect
import os
import threading
from concurrent.futures import Future
from pathlib import Path
from typing import Any, Callable, TypeVar

from ..fsutil import dataset_lock, holds_lock
from .live import live, sole_writer
from .log import deferred_fsync

#: the most writes one holding of the lock runs: the lock is then free for a stage or a
#: command of another process (its wait is between two groups, not behind all the queue)
MAX_GROUP = 32

T = TypeVar("T")


class _Stopped(Exception):
    """The committer stopped before it took the write: the caller runs it itself."""


class _Committer:
    """One dataset's queue of writes and the thread that commits them."""

    def __init__(self, root: str):
        self.root = root
        self.cond = threading.Condition()
        self.queue: list[tuple[Callable[[], Any], Future, contextvars.Context]] = []
        self.stopping = False
        self.groups = 0  # how many holdings of the lock (for the tests and the bench)
        self.writes = 0
        self.thread = threading.Thread(target=self._run, name=f"v2c-commit-{Path(root).name}", daemon=True)
        self.thread.start()

    def submit(self, fn: Callable[[], T]) -> T:
        fut: Future = Future()
        with self.cond:
            if self.stopping:
                raise _Stopped
            self.queue.append((fn, fut, contextvars.copy_context()))
            self.cond.notify()
        return fut.result()

    def _take(self) -> list[tuple[Callable[[], Any], Future, contextvars.Context]] | None:
        with self.cond:
            while not self.queue and not self.stopping:
                self.cond.wait()
            if not self.queue:
                return None
            group, self.queue = self.queue[:MAX_GROUP], self.queue[MAX_GROUP:]
            return group

    def _run(self) -> None:
        _IN_COMMITTER.on = True
        while True:
            group = self._take()
            if group is None:
                return
            done: list[tuple[Future, Any, BaseException | None]] = []
            try:
                with dataset_lock(self.root, wait=True), deferred_fsync(), sole_writer(Path(self.root)):
                    for fn, fut, ctx in group:
                        try:
                            done.append((fut, ctx.run(fn), None))
                        except BaseException as e:  # refused alone: the others go on
                            done.append((fut, None, e))
                            for name in ("clips", "reviews"):  # a write that failed half-way: read the files
                                live(Path(self.root), name).refresh()
            except BaseException as e:  # the lock was not had, or the log could not be synced
                for fut, _, err in done:
                    fut.set_exception(err or e)
                for _, fut, _ in group[len(done) :]:
                    fut.set_exception(e)
                continue
            self.groups += 1
            self.writes += len(group)
            for fut, value, err in done:
                if err is not None:
                    fut.set_exception(err)
                else:
                    fut.set_result(value)

    def stop(self) -> None:
        with self.cond:
            self.stopping = True
            self.cond.notify_all()
        self.thread.join(30)


_COMMITTERS: dict[str, _Committer] = {}
_GUARD = threading.Lock()
_IN_COMMITTER = threading.local()


def _key(root: str | os.PathLike) -> str:
    return os.path.realpath(root)


def group_commits(root: str | os.PathLike) -> None:
    """From now on, in this process, the :func:`queued` writes to ``root`` run in its committer
    thread, grouped (module docs). For a server; a command line's one write gains nothing."""
    k = _key(root)
    with _GUARD:
        if k not in _COMMITTERS:
            _COMMITTERS[k] = _Committer(k)


def stop_group_commits(root: str | os.PathLike | None = None) -> None:
    """Let the queued writes finish, then run writes to ``root`` (all, when None) in their callers again."""
    with _GUARD:
        keys = [k for k in _COMMITTERS if root is None or k == _key(root)]
        gone = [_COMMITTERS.pop(k) for k in keys]
    for c in gone:
        c.stop()


def committer(root: str | os.PathLike) -> _Committer | None:
    """The committer of ``root`` in this process, when group commits are on."""
    return _COMMITTERS.get(_key(root)) if _COMMITTERS else None


def queued(op: Callable[..., T]) -> Callable[..., T]:
    """Mark a write of one dataset (its first argument: a :class:`~v2c_data.Dataset` or a path)
    to run in that dataset's committer when group commits are on (else, as it is, here)."""

    first = next(iter(inspect.signature(op).parameters))

    @functools.wraps(op)
    def run(*args: Any, **kwargs: Any) -> T:
        if not _COMMITTERS or in_committer():
            return op(*args, **kwargs)
        ds = args[0] if args else kwargs.get(first)
        # a path names the dataset itself (a Path's own ``root`` is "/"); a Dataset has its root
        root = ds if isinstance(ds, (str, os.PathLike)) else ds.root
        c = committer(root)
        # a caller that holds the lock already (a check and its write under one holding, as
        # create_in_gap does) writes itself: the committer would wait for that very lock
        if c is not None and not holds_lock(root):
            try:
                return c.submit(lambda: op(*args, **kwargs))
            except _Stopped:
                pass
        return op(*args, **kwargs)

    return run


def in_committer() -> bool:
    """Whether this thread is a committer (a write here runs at once, in the group)."""
    return getattr(_IN_COMMITTER, "on", False)


__all__ = ["MAX_GROUP", "group_commits", "stop_group_commits", "committer", "queued", "in_committer"]
