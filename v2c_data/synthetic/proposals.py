"""A small dataset with a trained run on real CNN features, to propose clips with.

Synthetic videos (:func:`v2c_data.synthetic.videos.make_synthetic`) with known clips are
imported and segmented, tagged (:func:`v2c_data.synthetic.features.tag_actions_simply`),
their clips' features extracted by ResNet50 with random weights at a small input size
(what the demo does, smaller), and a small V2CNet trained on them; ``held_out`` more
videos of the same kind are written but not imported: the unseen videos to propose on,
with their true clips.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..annotations.importer import import_annotations
from ..dataset import Dataset
from ..video.segment import segment
from .features import tag_actions_simply
from .videos import SynthClip, make_synthetic


@dataclass
class ProposalSetup:
    """The dataset, its run, the backbone, and the unseen videos with their true clips."""

    dataset: Path
    run: str
    backbone: Any
    held_out: dict[str, Path]
    truth: dict[str, list[SynthClip]]


def make_proposal_setup(
    out: str | os.PathLike,
    *,
    n_videos: int = 4,
    held_out: int = 2,
    clips_per_video: int = 6,
    frames: int = 4,
    input_size: int = 32,
    epochs: int = 30,
    seed: int = 0,
    min_len: int = 12,
    max_len: int = 40,
) -> ProposalSetup:
    """Write the setup under ``out`` (``raw/`` annotated videos, ``new/`` unseen ones, ``ds/``)."""
    from ..features.backbones import build_backbone, resolve_weights
    from ..features.extract import extract_features
    from ..model.train import TrainConfig, train_baseline

    root = Path(out)
    data = make_synthetic(
        root / "raw",
        n_videos=n_videos,
        clips_per_video=clips_per_video,
        seed=seed,
        layouts=("flat",),
        gap_prob=0.0,
        min_len=min_len,
        max_len=max_len,
    )
    new = make_synthetic(
        root / "new",
        n_videos=n_videos + held_out,
        clips_per_video=clips_per_video,
        seed=seed + 1000,
        layouts=("flat",),
        gap_prob=0.0,
        min_len=min_len,
        max_len=max_len,
    )
    unseen = sorted(new.videos)[n_videos:]  # ids the annotated videos do not use
    ds = root / "ds"
    import_annotations(ds, data.annotation_files, "iit-v2c")
    segment(ds, data.flat_root)
    tag_actions_simply(Dataset.open(ds))
    bb = build_backbone("resnet50", resolve_weights("resnet50", "none", seed=seed))
    bb = dataclasses.replace(bb, input_size=(input_size, input_size))
    feats = extract_features(ds, bb, frames=frames, device="cpu", name=f"r50-{input_size}px", warn=lambda m: None)
    cfg = TrainConfig(
        features=feats.name,
        run="r",
        epochs=epochs,
        batch_size=16,
        lr=3e-3,
        hidden=32,
        tcn_channels=(32, 32, 16),
        fc=16,
        val="none",
        normalize=True,
        checkpoint_every=epochs,
        device="cpu",
        amp="off",
        train_split="train",
    )
    train_baseline(ds, cfg)
    truth = {v: [c for c in new.clips if c.video_id == v] for v in unseen}
    return ProposalSetup(ds, "r", bb, {v: new.videos[v] for v in unseen}, truth)
