"""v2c_data.torch: ClipDataset + collate, the trainer's data path (issue #16, point 1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from v2c_data import Dataset
from v2c_data.errors import ConfigError, VideoError
from v2c_data.features.store import open_features
from v2c_data.model.data import Captions, FeatureTable, load_clips
from v2c_data.model.vocab import Vocab
from v2c_data.sampling import IMAGENET_MEAN_BGR, sample_frame_indices
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features
from v2c_data.synthetic.videos import make_synthetic
from v2c_data.torch import ClipDataset, collate
from v2c_data.video.segment import segment

from conftest import read_video_frames

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def feat_ds(tmp_path_factory) -> Dataset:
    ds = make_command_dataset(tmp_path_factory.mktemp("torch") / "ds", n_train=40, n_test=12, seed=5)
    write_synthetic_features(ds, "synth", frames=6, dim=8, seed=5)
    return ds


def test_items_are_the_stores_features_and_the_manifests_labels(feat_ds):
    data = ClipDataset(feat_ds, features="synth", split="train")
    store = open_features(feat_ds, "synth")
    clips = feat_ds.read("clips").to_pylist()
    by_id = {r["clip_id"]: r for r in clips}
    assert len(data) == 40 and data.clip_ids == sorted(r["clip_id"] for r in clips if r["split"] == "train")
    assert data.classes[:1] and data.feature_dim == 8
    for i in (0, 17, 39, -1):
        it = data[i]
        row = by_id[it["clip_id"]]
        x, m = store.get(it["clip_id"])
        assert np.array_equal(it["features"].numpy(), x) and np.array_equal(it["mask"].numpy(), m)
        assert it["command"] == row["command"]
        assert data.vocab.decode(it["tokens"].tolist()) == row["command"]
        assert int(it["action"]) == row["action_id"] and data.classes[row["action_id"]] == row["action"]
    with pytest.raises(IndexError):
        data[40]
    with pytest.raises(ConfigError):
        ClipDataset(feat_ds, features="synth", split="nosuchsplit")


def test_collate_of_items_equals_the_trainers_batch(feat_ds):
    """One data path: items collated one by one == the batch the trainer gathers."""
    store = open_features(feat_ds, "synth")
    clips, _ = load_clips(feat_ds, "train", store)
    vocab = Vocab.build(clips.commands)
    data = ClipDataset.from_clips(clips, store, vocab, in_memory="yes")
    idx = np.array([3, 0, 21, 8, 39])
    x, m, w, t, a = data.get(idx)
    b = collate([data[int(i)] for i in idx])
    for got, want in ((b["features"], x), (b["mask"], m), (b["words_in"], w), (b["targets"], t), (b["actions"], a)):
        assert torch.equal(got, want)
    # and what the pre-ClipDataset trainer built from FeatureTable + Captions
    fx, fm = FeatureTable(store, clips.clip_ids, "no").batch(idx)
    cw, ct = Captions(vocab, clips.commands).batch(idx)
    assert torch.equal(fx, x) and torch.equal(fm, m) and torch.equal(cw, w) and torch.equal(ct, t)
    # the caption width is the batch's longest caption + <eos>
    assert w.shape[1] == max(len(clips.commands[i].split()) for i in idx) + 1


def test_dataloader_batches_and_a_test_set_with_the_train_vocab(feat_ds):
    train = ClipDataset(feat_ds, features="synth", split="train")
    test = ClipDataset(feat_ds, features="synth", split="test", vocab=train.vocab)
    assert test.vocab is train.vocab and len(test) == 12
    seen = []
    for batch in DataLoader(
        train, batch_size=16, shuffle=True, collate_fn=collate, generator=torch.Generator().manual_seed(0)
    ):
        assert batch["features"].shape[1:] == (6, 8) and batch["words_in"][:, 0].eq(1).all()
        seen += batch["clip_ids"]
    assert sorted(seen) == train.clip_ids


def test_own_model_trains_on_it(feat_ds):
    """The README's ten lines, really run: a tiny model of one's own learns the actions."""
    train = ClipDataset(feat_ds, features="synth", split="train")
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(6 * 8, len(train.classes)))
    opt = torch.optim.Adam(model.parameters(), 1e-2)
    losses = []
    for _ in range(30):
        for batch in DataLoader(train, batch_size=16, shuffle=True, collate_fn=collate):
            keep = batch["actions"] >= 0
            loss = torch.nn.functional.cross_entropy(model(batch["features"][keep]), batch["actions"][keep])
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
    assert np.mean(losses[-3:]) < 0.5 * np.mean(losses[:3])


def test_the_readme_example_runs(feat_ds, monkeypatch):
    """The README's ten lines, as written there, on a tiny dataset."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = readme.split("Your own model in ten lines:", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 12
    monkeypatch.chdir(feat_ds.root.parent)
    env: dict = {}
    exec(
        compile(code.replace('"DS"', f'"{feat_ds.root.name}"').replace('"resnet50"', '"synth"'), "README", "exec"), env
    )
    assert env["loss"].item() > 0 and len(env["test"]) == 12


def test_frames_from_clip_files(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=1, clips_per_video=3, layouts=("flat",), min_len=4, max_len=20)
    segment(tmp_path / "ds", s.flat_root, write_clips=True, codec="ffv1", annotations=s.annotation_files, fmt="iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    write_synthetic_features(ds, "synth", frames=10, dim=4)
    data = ClipDataset(ds, features="synth", split=None, frames=True, n_frames=16)
    rows = {r["clip_id"]: r for r in ds.read("clips").to_pylist()}
    checked_padding = False
    for i in range(len(data)):
        it = data[i]
        row = rows[it["clip_id"]]
        ref = read_video_frames(tmp_path / "ds" / row["clip_path"])  # lossless FFV1: exact frames
        sample = sample_frame_indices(0, row["clip_frames"], 16)
        assert it["frames"].shape == (16, *ref[0].shape) and it["frames"].dtype == torch.uint8
        for pos, f in enumerate(sample.indices):
            if f >= 0:
                assert np.array_equal(it["frames"][pos].numpy(), ref[f])
            else:
                assert (it["frames"][pos].numpy() == np.array(IMAGENET_MEAN_BGR, np.uint8)).all()
                checked_padding = True
    assert checked_padding  # some clip is shorter than 16 frames
    b = collate([data[0], data[1]])
    assert b["frames"].shape[:2] == (2, 16)


def test_frames_without_clip_files_is_a_clear_error(feat_ds):
    data = ClipDataset(feat_ds, features="synth", split="test", frames=True)
    with pytest.raises(VideoError, match="--write-clips"):
        data[0]
