"""``v2c-data demo``: the whole pipeline on generated data, in under 3 minutes on 2 CPU cores.

Writes synthetic Breakfast-style videos (both layouts) and IIT-V2C annotation files, then
runs import + segment, validate, tag-actions, split (the released split), report,
extract-features (ResNet50 through the real extraction code; random weights unless
``weights`` names real ones, so the features only carry what a random CNN keeps),
train-baseline (a reduced V2CNet), evaluate and predict. Every step is the library
function the matching command calls.

Sizes are chosen so the demo fits a 2-core CPU *without* bf16 units (where ``auto``
precision is fp32): few clips, 8 frames per clip, a 112×112 CNN input (a quarter of the
ResNet50 FLOPs of 224×224) and a small V2CNet. :meth:`DemoPlan.scaled_down` says what was
scaled down; before any work the demo times the CNN for a moment and prints how long it
expects to take (:func:`estimate_seconds`).
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..actions.tag import tag_actions
from ..annotations.validate import validate_dataset
from ..dataset import Dataset
from ..hardware import choose_precision
from ..report import write_report
from ..split import split_dataset
from ..video.segment import segment
from .videos import make_synthetic

HEADLINE = ("BLEU-1", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr", "action_success_classifier", "action_success_command")

#: Measured on the project's 2-core AMX VM, quiet, precision fp32 (bench/bench_demo.py): the
#: demo's seconds outside the CNN (start-up, data, segment, tagger, report, training,
#: evaluation with METEOR's Java), and what the demo's own one-batch timing of ResNet50 in
#: fp32 at 112×112 gave there. The estimate scales the first by how much slower this
#: machine's fp32 CNN is.
REF_REST_S = 30.0
REF_FP32_FPS_112 = 40.0


@dataclass(frozen=True)
class DemoPlan:
    """The demo's sizes (defaults fit a 2-core CPU without bf16 units in < 3 minutes)."""

    n_videos: int = 6
    clips_per_video: int = 14
    frames: int = 8
    input_size: int = 112
    epochs: int = 40
    hidden: int = 128
    tcn_channels: tuple[int, ...] = (256, 128, 64)

    @property
    def clips(self) -> int:
        return self.n_videos * self.clips_per_video

    @property
    def cnn_frames(self) -> int:
        """Frames through the CNN at most (shared and short clips need fewer), + predict's."""
        return self.clips * self.frames + self.frames

    def scaled_down(self) -> list[str]:
        """What is smaller than the paper / IIT-V2C, one phrase each."""
        return [
            f"{self.clips} clips of {self.n_videos} synthetic videos (IIT-V2C: 11,000 of 419)",
            f"{self.frames} frames per clip (paper: 30)",
            f"CNN input {self.input_size}x{self.input_size} (ResNet50: 224x224)",
            f"V2CNet with {self.hidden} hidden units, TCN {'/'.join(map(str, self.tcn_channels))} "
            "(paper: 512, 2048/1024/512)",
            f"{self.epochs} epochs (paper: 300)",
        ]


@dataclass
class DemoResult:
    root: Path
    dataset: Path
    steps: list[tuple[str, str]] = field(default_factory=list)  # (step, what it produced)
    seconds: dict[str, float] = field(default_factory=dict)  # step -> seconds it took
    metrics: dict[str, Any] = field(default_factory=dict)
    baseline: dict[str, Any] = field(default_factory=dict)  # most frequent training command
    precision: dict[str, Any] = field(default_factory=dict)  # feature precision choice (and why)
    expected_s: float | None = None
    prediction: dict[str, Any] = field(default_factory=dict)

    @property
    def total_s(self) -> float:
        return sum(self.seconds.values())


def estimate_seconds(plan: DemoPlan, fps: float, fp32_fps: float) -> float:
    """Expected wall time: the CNN's frames at ``fps`` plus the other steps, scaled by how
    much slower this CPU's fp32 CNN (``fp32_fps`` at the plan's input size) is than the
    reference machine's.

    >>> round(estimate_seconds(DemoPlan(), fps=40.0, fp32_fps=40.0))  # the reference machine, fp32
    47
    """
    scale = (REF_FP32_FPS_112 / max(fp32_fps, 1e-6)) * (112 / plan.input_size) ** 2
    return plan.cnn_frames / max(fps, 1e-6) + REF_REST_S * max(scale, 0.5)


def _cnn_fps(backbone: Any, precision: str, size: int, batch: int = 8, repeats: int = 3) -> float:
    """Frames/s of ``backbone`` at ``precision`` on a batch of ``size``² inputs: one warm-up,
    then the fastest of ``repeats`` batches (one batch, timed once, caught a busy moment of a
    loaded machine and made the estimate 2.4× too high)."""
    import contextlib

    import torch

    dt = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(precision)
    x = torch.randn(batch, 3, size, size).contiguous(memory_format=torch.channels_last)
    m = backbone.module.eval().to(memory_format=torch.channels_last)
    ctx = (lambda: torch.autocast("cpu", dtype=dt)) if dt else contextlib.nullcontext
    with torch.inference_mode():
        with ctx():
            m(x)
        best = float("inf")
        for _ in range(max(1, repeats)):
            t = time.perf_counter()
            with ctx():
                m(x)
            best = min(best, time.perf_counter() - t)
        return batch / best


def run_demo(
    out: str | os.PathLike,
    *,
    plan: DemoPlan | None = None,
    seed: int = 0,
    weights: str = "none",
    device: str = "auto",
    precision: str = "auto",
    log: Callable[[str], None] = print,
    hardware: Any = None,
) -> DemoResult:
    """Run the demo pipeline into ``out`` (``out/raw`` videos, ``out/dataset`` the dataset).

    ``plan``: the sizes (default :class:`DemoPlan`); ``precision``: the CNN's (auto picks
    from the hardware, see :func:`v2c_data.hardware.choose_precision`; ``hardware``
    overrides the probed facts). Training runs in the same precision (fp32: ``amp="off"``,
    bf16: ``amp="on"``), so ``precision="fp32"`` is the demo a CPU without bf16 units runs.

    Example (under 3 minutes on 2 CPU cores)::

        from v2c_data.synthetic.demo import DemoPlan, run_demo
        r = run_demo("/tmp/v2c-demo", plan=DemoPlan(epochs=20))
        print(r.metrics, r.baseline, r.total_s)
    """
    import torch

    from ..features.backbones import build_backbone, resolve_weights
    from ..features.extract import default_feature_name

    plan = plan or DemoPlan()
    root = Path(out)
    res = DemoResult(root, root / "dataset")
    dev = "cuda" if device == "cuda" or (device == "auto" and torch.cuda.is_available()) else "cpu"
    choice = choose_precision(precision, dev, caps=hardware)
    if precision == "bf16" and dev == "cpu":  # trains with amp="on": a CPU that cannot is refused before any work
        from ..model.train import amp_choice

        amp_choice(torch.device("cpu"), "on", caps=hardware)
    res.precision = choice.to_json()
    wchoice = resolve_weights("resnet50", weights, seed=seed)
    backbone = build_backbone("resnet50", wchoice)
    backbone = dataclasses.replace(backbone, input_size=(plan.input_size, plan.input_size))
    log(f"demo: scaled down to fit a 2-core CPU: {'; '.join(plan.scaled_down())}")
    log(f"precision {choice.precision} on {dev} ({choice.reason})")
    if dev == "cpu":
        fps = _cnn_fps(backbone, choice.precision, plan.input_size)
        fp32 = fps if choice.precision == "fp32" else _cnn_fps(backbone, "fp32", plan.input_size)
        res.expected_s = estimate_seconds(plan, fps, fp32)
        log(
            f"expected: about {res.expected_s / 60:.1f} min (ResNet50 here: {fps:.0f} frames/s at "
            f"{plan.input_size}x{plan.input_size} in {choice.precision}, {plan.cnn_frames} frames)"
        )
    name = default_feature_name("resnet50", wchoice.label, plan.frames, choice.precision) + f"-{plan.input_size}px"
    _pipeline(res, plan, backbone, name, seed, device, choice.precision, log)
    return res


def _pipeline(
    res: DemoResult,
    plan: DemoPlan,
    backbone: Any,
    name: str,
    seed: int,
    device: str,
    precision: str,
    log: Callable[[str], None],
) -> None:
    from ..features.extract import extract_features
    from ..model.evaluate import evaluate_run, most_frequent_baseline
    from ..model.predict import predict
    from ..model.train import TrainConfig, train_baseline

    ds = res.dataset
    t = [time.perf_counter()]

    def step(name_: str, what: str) -> None:
        now = time.perf_counter()
        res.seconds[name_] = now - t[0]
        t[0] = now
        res.steps.append((name_, what))
        log(f"[{len(res.steps)}] {name_}: {what} ({res.seconds[name_]:.0f} s)")

    data = make_synthetic(res.root / "raw", n_videos=plan.n_videos, clips_per_video=plan.clips_per_video, seed=seed)
    step("synthetic data", f"{len(data.videos)} videos, {len(data.clips)} clips under {res.root / 'raw'}")
    seg = segment(ds, res.root / "raw", annotations=data.annotation_files, fmt="iit-v2c", write_clips=True, jobs="auto")
    step("import + segment", f"{seg.clips} clips of {seg.videos_total} videos, clip files in {ds / 'clips'}")
    rep = validate_dataset(ds)
    step("validate", f"{rep.count('error')} error(s), {rep.count('warning')} warning(s)")
    tag = tag_actions(ds)
    step(
        "tag-actions",
        f"{len(tag.actions)} action classes via {tag.tagger.get('tagger', '?')} "
        f"({tag.tagger.get('model', '')}) -> {ds / 'actions.parquet'}",
    )
    split_dataset(ds, keep_released=True)
    step("split", "released split kept (train.txt / test.txt)")
    write_report(ds, formats=("md",))
    step("report", f"{ds / 'reports' / 'report.md'} with PNG figures")
    feats = extract_features(
        ds, backbone, frames=plan.frames, device=device, precision=precision, name=name, warn=lambda m: None
    )
    step(
        "extract-features",
        f"{feats.name}: {feats.computed} clips, {feats.frames_computed} frames in "
        f"{feats.seconds:.0f} s ({feats.frames_per_s:.0f} frames/s, {precision}) -> {feats.directory}",
    )
    cfg = TrainConfig(
        features=feats.name,
        run="demo",
        epochs=plan.epochs,
        batch_size=16,
        lr=1e-3,
        hidden=plan.hidden,
        tcn_channels=plan.tcn_channels,
        fc=64,
        val="none",
        normalize=True,
        checkpoint_every=max(plan.epochs, 1),
        device=device,
        amp="off" if precision == "fp32" else ("on" if precision == "bf16" else "auto"),
    )
    train_baseline(ds, cfg)
    step("train-baseline", f"{plan.epochs} epochs -> {ds / 'runs' / 'demo'}")
    ev = evaluate_run(ds, "demo", split="test", device=device)
    res.metrics = {k: v for k, v in ev.metrics.items() if k in HEADLINE}
    clips = (
        Dataset.open(ds)
        .read("clips")
        .select(["clip_id", "video_id", "start_frame", "end_frame", "command", "split"])
        .to_pylist()
    )
    train = [c["command"] for c in clips if c["split"] == "train"]
    refs = {c["clip_id"]: [c["command"]] for c in clips if c["split"] == "test"}
    base = most_frequent_baseline(train, refs)
    res.baseline = {k: v for k, v in base.items() if k in HEADLINE and v is not None}
    step("evaluate", f"{ev.out_dir} (metrics.json, predictions.parquet, per-class table)")
    c = next(c for c in clips if c["split"] == "test")
    video = data.videos[c["video_id"]]
    p = predict(
        ds / "runs" / "demo", video=video, start=c["start_frame"], end=c["end_frame"], device=device, backbone=backbone
    )
    res.prediction = {"clip": c["clip_id"], "command": p.command, "reference": c["command"]}
    step(
        "predict",
        f'{Path(video).name} frames [{c["start_frame"]}, {c["end_frame"]}) -> "{p.command}" '
        f'(annotated: "{c["command"]}")',
    )
