"""Joining Ray for ``runner="ray"``: one place that imports Ray, connects and cleans up.

``address=None`` follows Ray's own rule (``RAY_ADDRESS`` if set, else a new local Ray
instance for this process, shut down when the command ends); ``"auto"`` joins the cluster
this machine belongs to (started with ``ray start``); anything else is a cluster address
(``HOST:PORT`` or ``ray://HOST:PORT``). A process that already called ``ray.init`` (a
notebook, a test) keeps its Ray instance: it is used and left running.

>>> RAY_EXTRA
'ray[data]==2.61.0'
"""

from __future__ import annotations

import logging
import os
from typing import Any

import torch

from ..errors import ConfigError
from ..extras import MissingExtra, install_hint

#: The tested Ray version (pinned in pyproject's ``ray`` extra and constraints.txt).
RAY_EXTRA = "ray[data]==2.61.0"
_started_here = False  # whether this module started the Ray instance in use


def require_ray() -> Any:
    """Import Ray (with Ray Data), or say how to install it."""
    try:
        import ray
        import ray.data  # noqa: F401
    except ImportError as e:
        raise MissingExtra(
            f"runner 'ray' needs the ray extra ({e}): {install_hint('ray')} ({RAY_EXTRA}), or use the local runner",
            module="ray",
            extra="ray",
        ) from None
    return ray


def ensure_ray(address: str | None = None) -> Any:
    """Connect to (or start) Ray once per process; returns the ``ray`` module."""
    global _started_here
    ray = require_ray()
    if not ray.is_initialized():
        # Ray's C++ core logs informational warnings to stderr (e.g. about actor arguments kept in
        # its object store); a CLI user needs only errors from it.
        os.environ.setdefault("RAY_BACKEND_LOG_LEVEL", "error")
        try:
            ray.init(
                address=address,
                include_dashboard=False,
                logging_level=logging.WARNING,
                configure_logging=True,
                log_to_driver=False,
            )
        except (ConnectionError, ValueError, RuntimeError) as e:
            where = f"at {address}" if address else "for this machine"
            raise ConfigError(f"cannot join or start a Ray cluster {where}: {e}") from None
        _started_here = True
    _quiet_ray_data(ray)
    return ray


def release_ray() -> None:
    """Shut Ray down if :func:`ensure_ray` started it (a Ray instance joined earlier stays)."""
    global _started_here
    if _started_here:
        import ray

        ray.shutdown()
        _started_here = False


def cluster_device(device: str, address: str | None = None) -> torch.device:
    """The device the CNN actors will use: cuda when the cluster has GPUs (``auto``) or when asked."""
    from ..features.encode import DEVICES

    if device not in DEVICES:
        raise ConfigError(f"device must be one of {', '.join(DEVICES)}")
    gpus = cluster_gpus(ensure_ray(address))
    if device == "cuda" and gpus == 0:
        release_ray()
        raise ConfigError("device cuda: the Ray cluster has no GPU (use device cpu or auto)")
    return torch.device("cuda" if device != "cpu" and gpus > 0 else "cpu")


def cluster_gpus(ray: Any) -> int:
    return int(ray.cluster_resources().get("GPU", 0))


def cluster_cpus(ray: Any) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _quiet_ray_data(ray: Any) -> None:
    # The CLI draws its own progress bar; Ray Data's bars and per-run banners would interleave with it.
    logging.getLogger("ray.data").setLevel(logging.ERROR)
    ctx = ray.data.DataContext.get_current()
    ctx.enable_progress_bars = False
    ctx.print_on_execution_start = False
