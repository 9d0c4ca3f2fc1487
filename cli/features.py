"""extract-features / import-features: thin wrappers over v2c_data.features.

torch is imported only when a command runs, so the other commands start fast; the choices
below mirror v2c_data.features.backbones.CNNS and extract.PRECISIONS/DEVICES/DTYPES (a
test keeps them equal); v2c_data.hardware and v2c_data.notices import no torch.
"""

from __future__ import annotations

import time

import click
from rich.markup import escape
from rich.panel import Panel
from rich.table import Table

from v2c_data.hardware import PRECISION_CHOICES
from v2c_data.notices import severity_of
from v2c_data.video.layout import LAYOUTS

from .common import console, dataset_arg, err_console
from .progress import json_option, progress_renderer
from .runner_options import RUNNER_CHOICES, check_ray_options, ray_options  # noqa: F401 (mirrored in tests)

CNN_CHOICES = ("resnet50", "vgg16", "inception_v3")
DEVICE_CHOICES = ("auto", "cpu", "cuda")
DTYPE_CHOICES = ("float32", "float16")


def _mean(ctx, param, value: str) -> tuple[int, int, int]:
    try:
        parts = tuple(int(v) for v in value.replace(" ", "").split(","))
    except ValueError:
        raise click.BadParameter("three integers B,G,R, e.g. 104,117,124") from None
    if len(parts) != 3 or not all(0 <= v <= 255 for v in parts):
        raise click.BadParameter("three integers 0..255 as B,G,R, e.g. 104,117,124")
    return parts  # type: ignore[return-value]


def _warn(msg: str) -> None:
    """Show a library warning; a Notice of severity danger (e.g. random weights) in a red panel."""
    if severity_of(msg) == "danger":
        err_console.print(Panel(escape(msg), title="WARNING", style="bold red"), highlight=False)
    else:
        err_console.print(f"[yellow]warning:[/] {escape(msg)}", highlight=False)


def _failures(failed: dict[str, str], directory) -> None:
    for cid, reason in sorted(failed.items())[:15]:
        err_console.print(f"[red]failed[/] {escape(cid)}: {escape(reason)}", highlight=False)
    if len(failed) > 15:
        err_console.print(f"... and {len(failed) - 15} more")
    err_console.print(f"reasons of every failed clip: {directory / 'failures.jsonl'}")


def _say_precision(precision: str, device: str) -> None:
    """Print, before the work starts, the precision that will run and why (the library records it)."""
    import torch

    from v2c_data.hardware import choose_precision

    if device == "cuda" and not torch.cuda.is_available():
        return  # the library says what is wrong
    dev = "cuda" if device == "cuda" or (device == "auto" and torch.cuda.is_available()) else "cpu"
    c = choose_precision(precision, dev)
    console.print(f"precision [bold]{c.precision}[/] on {dev}: {escape(c.reason)}", highlight=False)


@click.command("extract-features")
@dataset_arg()
@click.option(
    "--cnn",
    type=click.Choice(CNN_CHOICES),
    default="resnet50",
    show_default=True,
    help="resnet50: pool5 (2048); vgg16: fc2 after ReLU (4096); inception_v3: global pool (2048).",
)
@click.option(
    "--weights",
    default="imagenet",
    show_default=True,
    help="imagenet (torchvision's IMAGENET1K_V1, cached in ~/.cache/torch/hub/checkpoints), a torchvision "
    "weight name (IMAGENET1K_V2), a state-dict PATH, or none (random: meaningless, tests only).",
)
@click.option(
    "--frames", type=int, default=30, show_default=True, help="Frames sampled per clip (padded with the mean frame)."
)
@click.option(
    "--batch-size",
    type=int,
    default=None,
    help="Frames per CNN batch, across clips and videos [default: 16 on CPU, 128 on CUDA].",
)
@click.option(
    "--precision",
    type=click.Choice(PRECISION_CHOICES),
    default="auto",
    show_default=True,
    help="auto: bf16 on a CPU with native bf16 units (AMX-BF16/AVX512-BF16), else fp32; on CUDA bf16 "
    "where supported, else fp16 (`v2c-data doctor` shows the pick). bf16/fp16 autocast is faster "
    "there but changes the features slightly: stored under another name (resnet50-bf16).",
)
@click.option(
    "--device", type=click.Choice(DEVICE_CHOICES), default="auto", show_default=True, help="auto: cuda when available."
)
@click.option(
    "--dtype",
    type=click.Choice(DTYPE_CHOICES),
    default="float32",
    show_default=True,
    help="Storage type of the features.",
)
@click.option(
    "--name",
    default=None,
    help="Feature set name (features/NAME) [default: from the settings, e.g. resnet50, resnet50-bf16].",
)
@click.option(
    "--videos",
    type=click.Path(exists=True, file_okay=False),
    default=None,
    help="Video root [default: the one segment recorded, with videos.parquet].",
)
@click.option("--layout", type=click.Choice(LAYOUTS), default="auto", show_default=True, help="Layout under --videos.")
@click.option(
    "--stereo-channel",
    type=click.Choice(["ch0", "ch1"]),
    default="ch0",
    show_default=True,
    help="Which stereo file a 'stereo01' video id means (with --videos).",
)
@click.option(
    "--workers", type=int, default=None, help="Decode threads feeding the CNN [default: 1 on CPU, up to 8 on CUDA]."
)
@click.option(
    "--mean-bgr",
    default="104,117,124",
    show_default=True,
    callback=_mean,
    help="Padding frame colour, B,G,R (the Caffe ImageNet mean the paper gives).",
)
@click.option("--retry-failed", is_flag=True, help="Try again the clips an earlier run could not extract.")
@click.option(
    "--shard-size",
    type=int,
    default=256,
    show_default=True,
    help="Clips per shard (an interrupted run loses at most one).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random weights (--weights none).")
@ray_options(cnn=True)
@json_option()
def extract_features_cmd(
    dataset,
    cnn,
    weights,
    frames,
    batch_size,
    precision,
    device,
    dtype,
    name,
    videos,
    layout,
    stereo_channel,
    workers,
    mean_bgr,
    retry_failed,
    shard_size,
    seed,
    runner,
    ray_address,
    decode_workers,
    cnn_workers,
    as_json,
):
    """Extract CNN features of every clip of DATASET into DATASET/features/NAME.

    Each video is decoded once; the sampled frames of all its clips are batched through
    the CNN while the next frames decode. Interrupt and rerun to continue; a finished run
    does nothing the second time; other settings go to another NAME. Clips that cannot be
    extracted are listed with reasons and the exit code is 1.

    \b
    Example:
      v2c-data extract-features mydata --cnn resnet50
      v2c-data extract-features mydata --precision bf16 --frames 16 --dtype float16
      v2c-data extract-features mydata --weights ~/resnet50-0676ba61.pth --videos /data/avi_video
      v2c-data extract-features mydata --runner ray --ray-address auto --cnn-workers 4
    """
    from v2c_data.features.extract import extract_features

    check_ray_options(runner, ray_address=ray_address, decode_workers=decode_workers, cnn_workers=cnn_workers)
    t0 = time.monotonic()
    _say_precision(precision, device)
    with progress_renderer(as_json) as show:
        r = extract_features(
            dataset,
            cnn,
            weights=weights,
            frames=frames,
            batch_size=batch_size,
            precision=precision,
            device=device,
            dtype=dtype,
            name=name,
            videos=videos,
            layout=layout,
            stereo_channel=stereo_channel,
            workers=workers,
            mean_bgr=mean_bgr,
            retry_failed=retry_failed,
            shard_size=shard_size,
            seed=seed,
            runner=runner,
            ray_address=ray_address,
            decode_workers=decode_workers,
            cnn_workers=cnn_workers,
            progress=show,
            warn=_warn,
        )
    if r.nothing_to_do:
        extra = (
            f"; {r.failed_earlier} clip(s) failed earlier (--retry-failed to try them again)"
            if r.failed_earlier
            else ""
        )
        console.print(
            f"nothing to do: features/{r.name} already holds {r.already_done} of {r.clips_total} clip(s){extra}"
        )
    else:
        t = Table(title=f"extract-features → {r.directory}", show_header=False, title_justify="left")
        t.add_row(
            "clips",
            f"{r.computed} extracted, {r.already_done} already there, {len(r.failed)} failed"
            + (f", {r.failed_earlier} failed earlier" if r.failed_earlier else ""),
        )
        t.add_row("frames", f"{r.frames_computed:,} through the CNN, {r.frames_decoded:,} decoded")
        t.add_row(
            "speed",
            f"{r.clips_per_s:,.2f} clips/s, {r.frames_per_s:,.1f} frames/s on {r.device} "
            f"({time.monotonic() - t0:.1f} s in all; the CNN waited {r.waited_s:.1f} s for frames)",
        )
        w = r.settings.get("weights", {})
        t.add_row(
            "model",
            escape(
                f"{r.settings.get('model')} [{r.settings.get('layer')}], {r.settings.get('precision')}, "
                f"weights {w.get('name')} sha256 {str(w.get('sha256'))[:12]}"
            ),
        )
        console.print(t)
    if r.failed:
        _failures(r.failed, r.directory)
    if not r.ok:
        raise SystemExit(1)


@click.command("import-features")
@dataset_arg()
@click.argument("source", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["npy-per-clip"]),
    required=True,
    help="npy-per-clip: SOURCE holds one <clip_id>.npy (frames, dim) array per clip.",
)
@click.option("--name", default="resnet50-released", show_default=True, help="Feature set name (features/NAME).")
@click.option("--skip-unknown", is_flag=True, help="Leave out files whose name is no clip of DATASET (default: error).")
@click.option("--dtype", type=click.Choice(DTYPE_CHOICES), default="float32", show_default=True, help="Storage type.")
@click.option(
    "--model", default="resnet50 (released features)", show_default=True, help="What made the features (recorded)."
)
@click.option(
    "--frames",
    default=30,
    show_default=True,
    type=click.IntRange(min=1),
    help="Frames per clip the arrays must have first (catches transposed arrays).",
)
@json_option()
def import_features_cmd(dataset, source, fmt, name, skip_unknown, dtype, model, frames, as_json):
    """Import released per-clip feature files from SOURCE into DATASET/features/NAME.

    Checks every file first (2-D, one shape, numeric, no pickle, known clip ids). The
    mask comes from the clip lengths in clips.parquet: min(end - start, frames).

    \b
    Example:
      v2c-data import-features mydata --format npy-per-clip released/resnet50 --name resnet50-released
    """
    from v2c_data.features.import_npy import import_npy_features

    with progress_renderer(as_json) as show:
        r = import_npy_features(
            dataset,
            source,
            name=name,
            fmt=fmt,
            skip_unknown=skip_unknown,
            dtype=dtype,
            frames=frames,
            model=model,
            progress=show,
        )
    if r.skipped_unknown:
        err_console.print(
            f"[yellow]skipped[/] {len(r.skipped_unknown)} file(s) of unknown clips "
            f"({escape(', '.join(r.skipped_unknown[:5]))}{', ...' if len(r.skipped_unknown) > 5 else ''})"
        )
    if r.nothing_to_do:
        console.print(f"nothing to do: features/{r.name} already holds all {r.already_present} clip(s) of {source}")
    else:
        console.print(
            f"imported [bold]{r.imported}[/] clip(s) of shape ({r.frames}, {r.dim}) into {r.directory}"
            f" ({r.already_present} already there)"
        )
    if r.clips_without_file:
        console.print(f"{r.clips_without_file} clip(s) of the dataset have no file in {source}")
