"""Options of the Ray runner, shared by extract-features and segment (Ray is imported only when used)."""

from __future__ import annotations

import click

RUNNER_CHOICES = ("local", "ray")


def ray_options(cnn: bool):
    """--runner / --ray-address / --decode-workers (/ --cnn-workers): shared with segment."""
    opts = [
        click.option(
            "--runner",
            type=click.Choice(RUNNER_CHOICES),
            default="local",
            show_default=True,
            help="local: this process (threads / worker processes); ray: Ray tasks and actors on this "
            "machine or a cluster (needs the ray extra: pip install -c constraints.txt -e '.[ray]').",
        ),
        click.option(
            "--ray-address",
            default=None,
            help="With --runner ray: auto (the cluster this machine joined with `ray start`) or HOST:PORT "
            "[default: $RAY_ADDRESS, else a Ray instance started for this command].",
        ),
        click.option(
            "--decode-workers",
            type=click.IntRange(min=1),
            default=None,
            help="With --runner ray: videos decoded at once [default: the cluster's CPUs"
            + (" minus the CNN workers]." if cnn else "]."),
        ),
    ]
    if cnn:
        opts.append(
            click.option(
                "--cnn-workers",
                type=click.IntRange(min=1),
                default=None,
                help="With --runner ray: CNN actors, one GPU each where the cluster has GPUs "
                "[default: one per GPU, else 1].",
            )
        )

    def deco(f):
        for o in reversed(opts):
            f = o(f)
        return f

    return deco


def check_ray_options(runner: str, **given) -> None:
    """Ray must be installed for ``--runner ray``; Ray's options mean nothing to the local runner:
    say so instead of ignoring them."""
    if runner == "ray":  # checked before any work or output: without the extra, one line says so
        from v2c_data.runners.ray_session import require_ray

        require_ray()
    used = [k for k, v in given.items() if v is not None]
    if runner != "ray" and used:
        names = ", ".join("--" + k.replace("_", "-") for k in used)
        raise click.UsageError(f"{names} only apply with --runner ray")
