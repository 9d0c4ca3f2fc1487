"""A run's proposals that nobody accepted are no data: split, the training loader that
train-baseline and evaluate share, and export leave them out, and say how many."""

from __future__ import annotations

import json

import pytest

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.proposed import proposed_count
from v2c_data.features.store import open_features
from v2c_data.model.data import load_clips
from v2c_data.model.train import TrainConfig, train_baseline
from v2c_data.split import split_dataset
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

from conftest import run_cli

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SMALL = dict(hidden=16, tcn_channels=(16, 16, 8), fc=8, lr=3e-3)


def add_proposals(ds: Dataset, n: int) -> list[str]:
    """``n`` clips as a tool adds them: after the last clip of a video, in train or test by
    turns (as a split run before would have put them), review status ``proposed``, reviewer ``model:r``."""
    clips = ds.read("clips").to_pylist()
    last: dict[str, dict] = {}
    for c in clips:
        if c["video_id"] not in last or c["end_frame"] > last[c["video_id"]]["end_frame"]:
            last[c["video_id"]] = c
    out = []
    for i, c in enumerate(sorted(last.values(), key=lambda c: c["video_id"])[:n]):
        r = an.add_clip(
            ds,
            video_id=c["video_id"],
            start=c["end_frame"],
            end=c["end_frame"] + 40,
            command=c["command"],
            split=("train", "test")[i % 2],
            actor="model:r",
            reason="proposed by run r",
            base_version=an.current_version(ds),
        )
        an.set_review(ds, r.clip_ids[0], "proposed", actor="model:r", base_version=an.current_version(ds))
        out.append(r.clip_ids[0])
    return out


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> tuple[Dataset, list[str]]:
    ds = make_command_dataset(tmp_path_factory.mktemp("proposed") / "ds", n_train=40, n_test=12, seed=5, videos=8)
    proposals = add_proposals(ds, 4)
    write_synthetic_features(ds, "synth", frames=8, dim=16, seed=5)  # proposals have features too
    return ds, proposals


def splits(ds: Dataset, ids: list[str]) -> dict[str, str | None]:
    return {c["clip_id"]: c["split"] for c in ds.read("clips").to_pylist() if c["clip_id"] in ids}


def test_split_leaves_proposals_out_and_counts_them(ds):
    d, proposals = ds
    before = splits(d, proposals)
    assert any(s == "train" for s in before.values())  # a proposal next to a training clip: in train so far
    r = split_dataset(d, ratio=0.5, seed=2)
    assert (r.clips, r.proposed_left_out) == (52, 4)
    assert sum(s.clips for s in r.summary.splits.values()) == 52  # the summary counts annotations only
    assert splits(d, proposals) == before  # not assigned: their split stays as it was
    p = run_cli("split", d.root, "--ratio", "0.6", check=True)
    assert "4 clip(s) a run proposed that nobody accepted yet (review status 'proposed') left out" in p.stdout
    assert splits(d, proposals) == before


def test_training_loader_and_export_leave_proposals_out(ds, tmp_path):
    d, proposals = ds
    store = open_features(d, "synth")
    assert all(p in store for p in proposals)  # they would be trained on: they have features and a split
    every, _ = load_clips(d, None, store)
    assert not set(proposals) & set(every.clip_ids) and every.proposed_left_out == 4 and len(every) == 52
    in_train = [p for p, s in splits(d, proposals).items() if s == "train"]
    train, _ = load_clips(d, "train", store)
    assert not set(proposals) & set(train.clip_ids) and train.proposed_left_out == len(in_train) > 0
    r = train_baseline(d, TrainConfig("synth", run="noprop", epochs=1, val="none", **SMALL))
    trained = json.loads((r.run_dir / "train_clips.json").read_text())["clip_ids"]
    conf = json.loads((r.run_dir / "config.json").read_text())
    assert not set(proposals) & set(trained) and len(trained) == len(train)
    assert conf["clips"]["proposed_left_out"] == len(in_train) and "left out" in r.note
    out = export_dataset(d, "jsonl", tmp_path / "x")
    exported = [json.loads(line)["clip_id"] for line in out[0].read_text().splitlines()]
    assert len(exported) == 52 and not set(proposals) & set(exported)
    p = run_cli("export", d.root, "--format", "jsonl", "--out", tmp_path / "y", check=True)
    assert "4 clip(s) a run proposed" in p.stderr
    # accepted, a proposal is an annotation like any other
    an.accept(d, in_train[0], actor="person", base_version=an.current_version(d))
    assert proposed_count(d) == 3 and in_train[0] in load_clips(d, "train", store)[0].clip_ids
