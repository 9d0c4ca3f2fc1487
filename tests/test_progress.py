"""One progress event type: every long command reports start → advance… → finish with
consistent counts, and ``--json`` prints the events as JSON lines on stderr (issue #11)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch.nn as nn

from v2c_data.annotations.importer import import_annotations
from v2c_data.features.backbones import Backbone
from v2c_data.features.extract import extract_features
from v2c_data.features.import_npy import import_npy_features
from v2c_data.model.evaluate import evaluate_run
from v2c_data.model.train import TrainConfig, train_baseline
from v2c_data.progress import ProgressEvent
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features
from v2c_data.synthetic.videos import make_synthetic
from v2c_data.video.segment import segment

from conftest import run_cli

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = dict(hidden=8, tcn_channels=(8, 8, 8), fc=8, lr=3e-3)


def check_stage(events: list[ProgressEvent], stage: str, total: int | None = None) -> list[ProgressEvent]:
    """The events of ``stage``, checked: one start first, one finish last, counts that only grow
    and end at the total, advances in between."""
    evs = [e for e in events if e.stage == stage and e.kind != "note"]
    assert evs, f"no {stage} events"
    assert evs[0].kind == "start" and evs[-1].kind == "finish", [e.kind for e in evs]
    assert all(e.kind == "advance" for e in evs[1:-1]), [e.kind for e in evs]
    if total is not None:
        assert evs[0].total == total
    done = [e.done for e in evs]
    assert done == sorted(done) and all(b > a for a, b in zip(done[1:-1], done[2:-1]))
    assert evs[-1].done == evs[-1].total and all(e.total == evs[0].total for e in evs)
    assert len({e.unit for e in evs}) == 1
    for e in evs:  # every event survives JSON
        assert ProgressEvent(**{**json.loads(e.to_json()), "metrics": e.metrics}) == e
    return evs


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    return make_synthetic(
        tmp_path_factory.mktemp("raw"), n_videos=2, clips_per_video=3, seed=4, min_len=3, max_len=12, layouts=("flat",)
    )


def test_segment_events(tmp_path, raw):
    import_annotations(tmp_path / "ds", raw.annotation_files, "iit-v2c")
    events: list[ProgressEvent] = []
    r = segment(tmp_path / "ds", raw.root, progress=events.append)
    evs = check_stage(events, "segment", total=2)
    assert [e.item for e in evs[1:-1]] == sorted(raw.videos)
    assert evs[-1].metrics["frames_decoded"] == r.frames_decoded > 0
    again: list[ProgressEvent] = []
    segment(tmp_path / "ds", raw.root, progress=again.append)  # finished: nothing to do, still start/finish
    assert [(e.kind, e.done, e.total) for e in again] == [("start", 0, 0), ("finish", 0, 0)]


def test_extract_and_import_features_events(tmp_path, raw):
    import_annotations(tmp_path / "ds", raw.annotation_files, "iit-v2c")
    events: list[ProgressEvent] = []
    pool = Backbone("pool", nn.Sequential(nn.AdaptiveAvgPool2d(2), nn.Flatten()), 12, (16, 16), layer="2x2 mean")
    r = extract_features(
        tmp_path / "ds", pool, frames=4, batch_size=3, videos=raw.root, progress=events.append, warn=lambda m: None
    )
    evs = check_stage(events, "extract-features", total=6)
    assert r.computed == 6 and evs[-1].metrics["frames"] == r.frames_computed
    src = tmp_path / "npy"
    src.mkdir()
    for c in raw.clips[:4]:
        np.save(src / f"{c.clip_id}.npy", np.ones((5, 3), np.float32))
    events = []
    import_npy_features(tmp_path / "ds", src, name="released", frames=5, progress=events.append)
    evs = check_stage(events, "import-features", total=4)
    assert [e.item for e in evs[1:-1]] == sorted(c.clip_id for c in raw.clips[:4])


def test_tag_train_and_evaluate_events(tmp_path):
    from v2c_data.actions.tag import tag_actions

    ds = make_command_dataset(tmp_path / "ds", n_train=24, n_test=8, seed=1, tag=False)
    events: list[ProgressEvent] = []
    r = tag_actions(ds, tagger="spacy", progress=events.append)
    evs = check_stage(events, "tag-actions", total=r.commands)
    assert [e.item for e in evs[1:-1]] == ["spacy"]

    write_synthetic_features(ds, "synth", frames=4, dim=8, seed=1)
    events = []
    train_baseline(ds, TrainConfig("synth", run="p", epochs=2, batch_size=8, **SMALL), progress=events.append)
    ep = check_stage(events, "train-baseline", total=2)
    assert [e.item for e in ep[1:-1]] == ["epoch 1", "epoch 2"] and "train_loss" in ep[1].metrics
    assert "parameters" in ep[0].metrics and "run:" in ep[0].message
    batches = [e for e in events if e.stage == "train-epoch"]
    per_epoch = [batches[i : i + 5] for i in range(0, len(batches), 5)]  # 24 - 10% held out = 22 clips: 3 batches
    assert len(per_epoch) == 2 and all(check_stage(b, "train-epoch", total=3) for b in per_epoch)
    # the epoch bar of a resumed run starts at the epochs already done
    events = []
    train_baseline(
        ds, TrainConfig("synth", run="p", epochs=3, batch_size=8, **SMALL), resume=True, progress=events.append
    )
    ep = check_stage(events, "train-baseline", total=3)
    assert ep[0].done == 2 and [e.item for e in ep[1:-1]] == ["epoch 3"]

    events = []
    evaluate_run(ds, "p", meteor=False, progress=events.append)
    evs = check_stage(events, "evaluate", total=4)
    assert [e.item for e in evs[1:-1]] == ["decode", "caption metrics", "action success", "write"]


def test_cli_json_prints_events_on_stderr(tmp_path, raw):
    import_annotations(tmp_path / "ds", raw.annotation_files, "iit-v2c")
    p = run_cli("segment", tmp_path / "ds", "--videos", raw.root, "--json", check=True)
    lines = [json.loads(line) for line in p.stderr.splitlines() if line.startswith("{")]
    assert [e["kind"] for e in lines] == ["start", "advance", "advance", "finish"]
    assert all(e["stage"] == "segment" and e["unit"] == "videos" for e in lines)
    assert lines[-1]["done"] == lines[-1]["total"] == 2
    assert "segment" in p.stdout and "{" not in p.stdout  # results stay on stdout, as before
    p = run_cli("segment", tmp_path / "ds", "--videos", raw.root, check=True)
    assert '"kind"' not in p.stderr  # without --json: no JSON lines
