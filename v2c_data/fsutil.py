"""File-system helpers: atomic writes, hashing, a dataset lock."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Iterator

from .errors import DatasetError


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in chunks.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"; _ = p.write_bytes(b"abc")
    >>> sha256_file(p)[:12]
    'ba7816bf8f01'
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


_UMASK = os.umask(0)
os.umask(_UMASK)
_HELD_LOCKS: set[int] = set()
_HELD_PATHS: set[str] = set()  # "dataset dir:thread" of the locks this process holds


def _held_key(directory: str | os.PathLike, real: str | None = None) -> str:
    """The key of this thread's holding of ``directory`` (``real``: its real path, when known)."""
    return f"{real if real is not None else os.path.realpath(directory)}:{threading.get_ident()}"


def holds_lock(directory: str | os.PathLike) -> bool:
    """Whether this thread holds :func:`dataset_lock` on ``directory`` (so a library call
    made inside a locked command must not take it again)."""
    return _held_key(directory) in _HELD_PATHS


def _close_locks_in_child() -> None:
    # A forked worker must not keep the dataset locked after its parent is killed.
    for fd in list(_HELD_LOCKS):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD_LOCKS.clear()
    _HELD_PATHS.clear()
    global _THREAD_LOCKS_GUARD
    _THREAD_LOCKS_GUARD = threading.Lock()  # the parent's threads' locks are not the child's
    _THREAD_LOCKS.clear()


os.register_at_fork(after_in_child=_close_locks_in_child)


@contextlib.contextmanager
def atomic_path(final: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``final``; rename it over ``final`` on success.

    On any exception the temporary file is removed and ``final`` is untouched, so a
    reader never sees a half-written file (rename is atomic on POSIX file systems).
    """
    final = Path(final)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".incomplete" + suffix, dir=final.parent)
    except OSError as e:
        raise DatasetError(f"{final}: cannot write here ({e.strerror or e})") from e
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; manifests follow the umask
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp_path, final)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        # A full disk or a read-only folder is the user's to fix: say so, keep the old file.
        raise DatasetError(f"{final}: write failed ({e.strerror or e}); the previous version is unchanged") from e
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(final: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``final`` atomically."""
    with atomic_path(final) as tmp:
        tmp.write_bytes(data)


def atomic_write_with(final: str | os.PathLike, writer: Callable[[Path], None], suffix: str = "") -> None:
    """Call ``writer(tmp_path)`` and move the result to ``final`` atomically."""
    with atomic_path(final, suffix=suffix) as tmp:
        writer(tmp)


#: how long a writer waits for another's commit before it gives up (seconds); commits hold
#: the lock for milliseconds, so a longer wait means a stuck or foreign holder
LOCK_WAIT_S = 10.0


_PROCESS_WAIT: list[float] = []  # the running servers' own, longer waits (push_process_lock_wait)


def lock_wait_seconds() -> float:
    """The lock wait: ``$V2C_LOCK_WAIT`` seconds, else this process's own
    (the longest :func:`push_process_lock_wait` of a server running here), else :data:`LOCK_WAIT_S`."""
    try:
        return float(os.environ["V2C_LOCK_WAIT"])
    except (KeyError, ValueError):
        return max(_PROCESS_WAIT) if _PROCESS_WAIT else LOCK_WAIT_S


def push_process_lock_wait(seconds: float) -> None:
    """While a server runs in this process, wait up to ``seconds`` for the lock
    (``$V2C_LOCK_WAIT`` still wins): it queues a person's write behind a stage's commits
    instead of refusing it. :func:`pop_process_lock_wait` when it stops."""
    _PROCESS_WAIT.append(float(seconds))


def pop_process_lock_wait(seconds: float) -> None:
    """Undo one :func:`push_process_lock_wait` of ``seconds``."""
    with contextlib.suppress(ValueError):
        _PROCESS_WAIT.remove(float(seconds))


def _acquire(fd: int, directory: str | os.PathLike, wait: bool, deadline: float) -> None:
    pause = 0.001
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
        if time.monotonic() >= deadline:
            raise _busy(directory, wait) from None
        time.sleep(pause)
        pause = min(pause * 2, 0.02)


#: one in-process lock per dataset directory, taken before ``flock``: the threads of one
#: process (a server's requests) queue on it and the next one runs the moment the commit
#: before it ends, instead of each polling ``flock`` with growing sleeps
_THREAD_LOCKS: dict[str, threading.Lock] = {}
_THREAD_LOCKS_GUARD = threading.Lock()


def _thread_lock(real: str) -> threading.Lock:
    with _THREAD_LOCKS_GUARD:
        lk = _THREAD_LOCKS.get(real)
        if lk is None:
            lk = _THREAD_LOCKS[real] = threading.Lock()
        return lk


def _busy(directory: str | os.PathLike, wait: bool) -> DatasetError:
    held = f" (waited {lock_wait_seconds():g} s)" if wait else ""
    return DatasetError(f"{directory}: another v2c-data command is writing this dataset{held}; wait for it to finish")


@contextlib.contextmanager
def dataset_lock(directory: str | os.PathLike, wait: bool = False) -> Iterator[None]:
    """Hold an exclusive lock on a dataset directory.

    Uses ``flock`` on ``.v2c.lock``: the kernel releases it when the holder dies, so a
    killed process never leaves the dataset locked. Without ``wait`` a second writer
    stops at once with a clear message; with it, it waits up to :func:`lock_wait_seconds`.
    The threads of one process queue on an in-process lock first (woken at once when the
    holder is done); ``flock`` then orders the process among the others.
    """
    real = os.path.realpath(directory)
    key = _held_key(directory, real)
    deadline = time.monotonic() + (lock_wait_seconds() if wait else 0.0)
    mine = _thread_lock(real)
    got = mine.acquire(timeout=max(0.0, deadline - time.monotonic())) if wait else mine.acquire(blocking=False)
    if not got:
        raise _busy(directory, wait)
    try:
        fd = os.open(os.path.join(real, ".v2c.lock"), os.O_RDWR | os.O_CREAT, 0o644)
    except BaseException:
        mine.release()
        raise
    try:
        _acquire(fd, directory, wait, deadline)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        _HELD_LOCKS.add(fd)
        _HELD_PATHS.add(key)
        yield
    finally:
        _HELD_LOCKS.discard(fd)
        _HELD_PATHS.discard(key)
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
        mine.release()
