"""propose: boundaries and commands from a run trained on real (random-weight) CNN features of
synthetic videos; proposals are reviewable clips; reruns add nothing; mismatched runs are refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from v2c_data import Dataset
from v2c_data.annotate import accept, current_version, edit_clip, history, relabel
from v2c_data.errors import ConfigError
from v2c_data.gaps import find_gaps
from v2c_data.propose import propose, segment_scores
from v2c_data.propose.boundaries import Detector, Track, changepoints, score, to_segments, train_boundary_model
from v2c_data.propose.disagree import compare_run, disagreement_queue
from v2c_data.synthetic.proposals import make_proposal_setup
from v2c_data.video.register import add_videos

from conftest import run_cli

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    s = make_proposal_setup(tmp_path_factory.mktemp("prop"), n_videos=4, held_out=2, epochs=30)
    add_videos(s.dataset, list(s.held_out.values()))
    return s


@pytest.fixture(scope="module")
def proposed(setup):
    first = sorted(setup.held_out)[0]
    r1 = propose(setup.dataset, setup.run, videos=[first], backbone=setup.backbone)  # as if interrupted after one video
    r2 = propose(setup.dataset, setup.run, backbone=setup.backbone)
    return r1, r2


def test_boundary_helpers_on_known_features():
    rng = np.random.default_rng(0)
    levels = np.repeat(np.eye(4) * 3, [10, 6, 12, 8], axis=0) + rng.normal(0, 0.05, (36, 4))
    frames = np.arange(36) * 2
    assert changepoints(levels, 1.0) == [10, 16, 28]
    clips = [(0, 20), (20, 32), (32, 56), (56, 72)]
    t = Track("v", frames, levels, clips)
    assert score(Detector("changepoint", penalty=1.0), [t])["f1"] == 1.0
    bm = train_boundary_model([t])
    assert score(Detector("model", model=bm), [t])["f1"] == 1.0
    assert to_segments(frames, [10, 11], 0, 72, min_len=4) == [(0, 21), (21, 72)]
    assert segment_scores([(0, 10)], [(0, 30)])["f1"] == 0.0  # tIoU 1/3 < 0.5


def test_proposals_tile_the_unseen_videos_and_are_reviewable(setup, proposed):
    r1, r2 = proposed
    ds = Dataset.open(setup.dataset)
    assert r1.videos_done == 1 and r2.videos_done == 1 and r1.proposed and r2.proposed
    assert set(r2.detector["scores"]["held_out"]) == {"changepoint", "model"}
    assert r2.detector["method"] in ("changepoint", "model")
    clips = ds.read("clips").to_pylist()
    reviews = {r["clip_id"]: r for r in ds.read("reviews").to_pylist()}
    lengths = {v["video_id"]: v["frames_decodable"] for v in ds.read("videos").to_pylist()}
    tp = n_pred = n_true = 0
    for vid, truth in setup.truth.items():
        mine = sorted((c["start_frame"], c["end_frame"]) for c in clips if c["video_id"] == vid)
        assert mine[0][0] == 0 and mine[-1][1] == lengths[vid]
        assert all(a[1] == b[0] for a, b in zip(mine, mine[1:]))  # no overlap, no hole
        s = segment_scores(mine, [(c.start, c.end) for c in truth])
        tp, n_pred, n_true = tp + s["tp"], n_pred + s["n_pred"], n_true + s["n_true"]
    assert tp / n_true > 0.3  # random-weight CNN features still show where the picture changes
    for cid in r1.proposed + r2.proposed:
        assert reviews[cid]["status"] == "proposed" and reviews[cid]["reviewer"] == "model:r"
        assert {e.actor for e in history(ds, cid)} == {"model:r"}
    assert find_gaps(ds, videos=list(setup.truth), min_frames=8) == []
    assert (setup.dataset / "features" / "r50-32px.every4" / "meta.json").is_file()


def test_rerun_adds_nothing(setup, proposed):
    ds = Dataset.open(setup.dataset)
    v = current_version(ds)
    r = propose(ds, setup.run, backbone=setup.backbone)
    assert r.proposed == [] and current_version(ds) == v


def test_accept_and_edit_a_proposal(setup, proposed):
    ds = Dataset.open(setup.dataset)
    a, b = proposed[1].proposed[:2]
    accept(ds, a, base_version=current_version(ds), actor="ann")
    edit_clip(ds, b, command="righthand take cup", base_version=current_version(ds), actor="ann", reason="fix")
    rv = {r["clip_id"]: r for r in ds.read("reviews").to_pylist()}
    assert (rv[a]["status"], rv[a]["reviewer"]) == ("accepted", "ann")
    assert (rv[b]["status"], rv[b]["reviewer"]) == ("fixed", "ann")
    from v2c_data.annotations.export import export_dataset

    files = export_dataset(ds, "jsonl", setup.dataset.parent / "export")
    exported = {json.loads(line)["clip_id"] for line in files[0].read_text().splitlines()}
    still = {r["clip_id"] for r in ds.read("reviews").to_pylist() if r["status"] == "proposed"}
    assert a in exported and b in exported and still and not still & exported
    out = run_cli("review-queue", ds.root, "--status", "proposed", "--json", check=True)
    listed = {it["clip_id"] for it in json.loads(out.stdout)}
    assert a not in listed and b not in listed and listed <= set(proposed[0].proposed + proposed[1].proposed)


def test_disagreement_queue_order(setup, proposed):
    compare_run(setup.dataset, setup.run)
    items = disagreement_queue(setup.dataset, setup.run)
    still = {r["clip_id"] for r in Dataset.open(setup.dataset).read("reviews").to_pylist() if r["status"] == "proposed"}
    assert items and not still & {it["clip_id"] for it in items}
    keys = [(not it["action_differs"], it["bleu4"]) for it in items]
    assert keys == sorted(keys) and any(k[0] for k in keys) and any(not k[0] for k in keys)
    from v2c_data.review.restructure import model_opinions
    from v2c_data.review.service import ReviewService

    op = model_opinions(ReviewService(setup.dataset, actor="t"), items[0]["clip_id"])
    assert [(o["run"], o["command"]) for o in op] == [("r", items[0]["model_command"])]
    agree = [it for it in items if it["command"] == it["model_command"]]
    assert all(it["bleu4"] > 0.99 and not it["action_differs"] for it in agree)


def _copy(setup, tmp_path) -> Path:
    d = tmp_path / "ds"
    shutil.copytree(setup.dataset, d)
    return d


def test_refuses_mismatched_runs(setup, proposed, tmp_path):
    d = _copy(setup, tmp_path)
    meta = d / "features" / "r50-32px" / "meta.json"
    m = json.loads(meta.read_text())
    meta.write_text(json.dumps({**m, "precision": "bf16"}))
    with pytest.raises(ConfigError, match="changed since the run was trained.*precision"):
        propose(d, "r", backbone=setup.backbone)
    meta.write_text(json.dumps(m))
    ds = Dataset.open(d)
    words = sorted({w for c in ds.read("clips").column("command").to_pylist() for w in c.split()})
    relabel(ds, {w: f"zz{w}" for w in words}, whole_word=True, actor="t", reason="other words")
    with pytest.raises(ConfigError, match="vocabulary knows 0% of the dataset's words"):
        propose(d, "r", backbone=setup.backbone)
    p = run_cli("propose", d, "--run", "nope")
    assert p.returncode != 0 and "no training run 'nope'" in p.stderr + p.stdout
