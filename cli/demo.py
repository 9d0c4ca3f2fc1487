"""demo: the whole pipeline on generated data."""

from __future__ import annotations

import click

from v2c_data.hardware import PRECISION_CHOICES

from .common import console

# defaults mirror v2c_data.synthetic.demo.DemoPlan (a test keeps them equal); not imported
# from there so that --help does not import torch
DEFAULTS = {"n_videos": 6, "clips_per_video": 14, "frames": 8, "input_size": 112, "epochs": 40}


@click.command("demo")
@click.argument("directory", default="v2c-demo", type=click.Path(file_okay=False))
@click.option(
    "--videos",
    "n_videos",
    default=DEFAULTS["n_videos"],
    show_default=True,
    type=click.IntRange(min=1),
    help="Synthetic videos to generate.",
)
@click.option("--clips-per-video", default=DEFAULTS["clips_per_video"], show_default=True, type=click.IntRange(min=2))
@click.option("--seed", default=0, show_default=True)
@click.option(
    "--frames",
    default=DEFAULTS["frames"],
    show_default=True,
    type=click.IntRange(min=1),
    help="Frames per clip for the features (the paper uses 30).",
)
@click.option(
    "--input-size",
    default=DEFAULTS["input_size"],
    show_default=True,
    type=click.IntRange(min=32),
    help="CNN input size in pixels (ResNet50's ImageNet size is 224: 4x the work).",
)
@click.option(
    "--epochs",
    default=DEFAULTS["epochs"],
    show_default=True,
    type=click.IntRange(min=1),
    help="Training epochs of the reduced V2CNet.",
)
@click.option(
    "--precision",
    type=click.Choice(PRECISION_CHOICES),
    default="auto",
    show_default=True,
    help="CNN precision; auto: bf16 on a CPU with AMX/AVX512-BF16, else fp32 (see v2c-data doctor).",
)
@click.option(
    "--weights",
    default="none",
    show_default=True,
    help="CNN weights: none (random, works offline), imagenet, or a state-dict file.",
)
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default="auto", show_default=True)
def demo_cmd(directory, n_videos, clips_per_video, seed, frames, input_size, epochs, precision, weights, device):
    """Generate a small synthetic dataset in DIRECTORY and run the whole pipeline on it.

    Real AVI files (Breakfast and flat IIT-V2C layouts) whose pictures depend on the
    command, IIT-V2C annotation files, then import, segment, validate, tag-actions,
    split, report, extract-features, train-baseline, evaluate and predict. Sized to
    finish in under 3 minutes on 2 CPU cores without bf16 units; it prints what it scaled
    down and how long it expects to take first. Deterministic by seed.

    \b
    Example:
      v2c-data demo /tmp/v2c-demo
      v2c-data demo /tmp/v2c-demo --frames 30 --input-size 224 --epochs 100   # closer to the paper, slower
    """
    from v2c_data.synthetic.demo import DemoPlan, run_demo

    plan = DemoPlan(
        n_videos=n_videos, clips_per_video=clips_per_video, frames=frames, input_size=input_size, epochs=epochs
    )
    r = run_demo(
        directory,
        plan=plan,
        seed=seed,
        weights=weights,
        device=device,
        precision=precision,
        log=lambda m: console.print(m, highlight=False, markup=False),
    )
    expected = f" (expected about {r.expected_s:.0f} s)" if r.expected_s else ""
    console.print(f"\n[bold green]demo done[/] in {r.total_s:.0f} s{expected}: dataset in {r.dataset}")
    if r.metrics:
        from rich.table import Table

        t = Table(title="test split", title_justify="left")
        t.add_column("")
        for k in r.metrics:
            t.add_column(
                k.replace("action_success_classifier", "act/cls").replace("action_success_command", "act/cmd"),
                justify="right",
            )
        t.add_row("V2CNet (demo)", *(f"{v:.3f}" for v in r.metrics.values()))
        t.add_row("most frequent command", *(f"{r.baseline[k]:.3f}" if k in r.baseline else "-" for k in r.metrics))
        console.print(t)
        console.print(
            "  act/cls: action success of the classification branch; act/cmd: of the generated "
            "command's verb. BLEU-4 stays low: most synthetic commands have 3 words (no 4-grams)."
        )
    console.print(f"  try: v2c-data info {r.dataset}; open {r.dataset / 'reports' / 'report.md'}")
