"""segment on Ray: one task per video, the same per-video function as the local runner.

Each task runs :func:`v2c_data.video.segment.process_video` (or the ``worker`` given) on
one video: it decodes the video once and writes that video's clip files and samples into
the dataset folder, which on a cluster must be on storage every node sees at the same
path. The results (the videos row and the clip updates) come back here, where the state
files and manifests are written exactly as by the local runner, so the outputs are
byte-identical. A task whose worker process dies is rerun by Ray (``max_retries``); one
that still dies, or runs past ``timeout`` (cancelled, its process killed), is recorded as
failed and retried by the next run, as locally. An exception of one of
:data:`v2c_data.video.segment.VIDEO_IO_ERRORS` (passed as ``expected``) fails that video; any other is a bug and
stops the run.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any, Callable, Sequence

from .ray_session import cluster_cpus, ensure_ray, release_ray

#: Reruns of a video's task after its worker process died (a crash or a killed node).
MAX_RETRIES = 3


def _run_one(worker: Callable[[Any], dict[str, Any]], job: Any) -> dict[str, Any]:
    return worker(job)


def run_ray_segment(
    worker: Callable[[Any], dict[str, Any]],
    jobs: Sequence[Any],
    *,
    on_done: Callable[[int, dict[str, Any]], None],
    on_fail: Callable[[int, str], None],
    address: str | None = None,
    workers: int | None = None,
    timeout: float | None = None,
    poll: float = 0.2,
    expected: tuple[type[BaseException], ...] = (OSError,),
) -> None:
    """Run ``worker(job)`` for every job as Ray tasks; call back here as each ends.

    ``workers`` tasks run at once (default: the cluster's CPUs); ``on_done(i, result)`` or
    ``on_fail(i, reason)`` is called in completion order, as by
    :func:`v2c_data.video.workers.run_supervised`. An exception of ``expected`` types fails
    one job; any other stops the run.
    """
    if workers is not None and workers < 1:
        raise ValueError("workers must be at least 1")
    if not jobs:
        return
    ray = ensure_ray(address)
    try:
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_run_one)
        limit = workers or cluster_cpus(ray)
        pending = deque(range(len(jobs)))
        running: dict[Any, tuple[int, float]] = {}
        while pending or running:
            while pending and len(running) < limit:
                i = pending.popleft()
                running[task.remote(worker, jobs[i])] = (i, time.monotonic())
            ready, _ = ray.wait(list(running), num_returns=1, timeout=poll)
            for ref in ready:
                i, _ = running.pop(ref)
                _collect(ray, ref, i, on_done, on_fail, expected)
            if timeout is not None:
                _cancel_overdue(ray, running, timeout, on_fail)
    finally:
        release_ray()


def _collect(
    ray: Any,
    ref: Any,
    i: int,
    on_done: Callable[[int, dict[str, Any]], None],
    on_fail: Callable[[int, str], None],
    expected: tuple[type[BaseException], ...],
) -> None:
    try:
        res = ray.get(ref)
    except ray.exceptions.RayTaskError as e:
        cause = e.cause
        if isinstance(cause, expected):  # this video's file or disk: the others go on
            on_fail(i, f"{type(cause).__name__}: {cause}")
            return
        raise  # a bug (RayTaskError is also an instance of the original exception's class)
    except ray.exceptions.RayError as e:  # the worker process died MAX_RETRIES + 1 times, OOM, a lost node
        on_fail(i, f"worker crashed ({type(e).__name__}, after {MAX_RETRIES} retries)")
        return
    on_done(i, res)


def _cancel_overdue(
    ray: Any, running: dict[Any, tuple[int, float]], timeout: float, on_fail: Callable[[int, str], None]
) -> None:
    now = time.monotonic()
    for ref, (i, started) in list(running.items()):
        if now - started > timeout:
            ray.cancel(ref, force=True)  # kills the worker process (a hanging decoder does not return)
            del running[ref]
            on_fail(i, f"timed out after {timeout:g} s (worker killed)")
