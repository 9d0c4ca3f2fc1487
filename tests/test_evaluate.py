"""evaluate / predict: coco-caption metrics on known cases, action success, outputs, predict on clips and videos."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from v2c_data import Dataset
from v2c_data.errors import ConfigError
from v2c_data.model.evaluate import (
    METRICS,
    caption_scores,
    evaluate_run,
    fallback_verbs,
    paper_row,
    ptb_tokenize,
    simple_tokenize,
    verbs_to_actions,
)
from v2c_data.model.predict import predict
from v2c_data.model.train import TrainConfig, train_baseline
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

HAS_JAVA = shutil.which("java") is not None
SMALL = dict(hidden=24, tcn_channels=(24, 24, 16), fc=16, lr=3e-3)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


# -- caption metrics on hand-made predictions ---------------------------------------------------
REFS = {
    "a": ["righthand carry cup"],
    "b": ["lefthand pour milk to bowl"],
    "c": ["wait"],
    "d": ["bothhand take egg from pan"],
}


def test_identical_predictions_score_one():
    s = caption_scores(REFS, {k: v[0] for k, v in REFS.items()}, meteor=False, tokenizer="simple")
    for k in ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "ROUGE_L"):
        assert s[k] == pytest.approx(1.0, abs=1e-6), k
    assert s["METEOR"] is None


def test_hand_computed_case():
    # one clip: 2 of 3 unigrams and 1 of 2 bigrams match, no trigram; same length (no brevity penalty)
    s = caption_scores(
        {"a": ["righthand carry cup"]}, {"a": "righthand carry spatula"}, meteor=False, tokenizer="simple"
    )
    assert s["BLEU-1"] == pytest.approx(2 / 3, abs=1e-6)
    assert s["BLEU-2"] == pytest.approx(math.sqrt(2 / 3 * 1 / 2), abs=1e-6)
    assert s["BLEU-3"] < 1e-4 and s["BLEU-4"] < 1e-4  # coco's tiny smoothing only
    # ROUGE_L, beta 1.2: LCS 2, P = R = 2/3 → F = 2/3
    assert s["ROUGE_L"] == pytest.approx(2 / 3, abs=1e-6)
    # brevity penalty: a 2-word guess for a 3-word reference, all words right
    s = caption_scores({"a": ["righthand carry cup"]}, {"a": "carry cup"}, meteor=False, tokenizer="simple")
    assert s["BLEU-1"] == pytest.approx(math.exp(1 - 3 / 2), abs=1e-6)
    # CIDEr-D on two distinct 3-word commands predicted exactly: n = 1..3 give cosine 1, n = 4 has
    # no 4-grams (0) → 10 × (1 + 1 + 1 + 0) / 4 = 7.5
    two = {"a": ["righthand carry cup"], "b": ["lefthand take egg"]}
    s = caption_scores(two, {k: v[0] for k, v in two.items()}, meteor=False, tokenizer="simple")
    assert s["CIDEr"] == pytest.approx(7.5, abs=1e-6)


@pytest.mark.skipif(not HAS_JAVA, reason="METEOR and PTBTokenizer need Java")
def test_meteor_and_ptb_with_java():
    notes: list[str] = []
    s = caption_scores(REFS, {k: v[0] for k, v in REFS.items()}, notes=notes)
    assert 0.9 < s["METEOR"] <= 1.0 and notes == []
    worse = caption_scores(
        REFS, {"a": "righthand carry spatula", "b": "lefthand pour milk", "c": "wait", "d": "garbage"}
    )
    assert worse["METEOR"] < s["METEOR"]
    # the Python tokenizer gives what PTBTokenizer gives for commands, including an empty one
    cmds = ["righthand carry cup", "", "Lefthand, take the EGG.", "wait"]
    assert ptb_tokenize(cmds) == [simple_tokenize(c) for c in cmds]


def test_no_java_skips_meteor_with_a_note(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # no java on PATH
    notes: list[str] = []
    s = caption_scores(REFS, {k: v[0] for k, v in REFS.items()}, notes=notes)
    assert s["METEOR"] is None and s["BLEU-4"] == pytest.approx(1.0, abs=1e-6)
    assert any("METEOR skipped" in n for n in notes) and any("simple rule" in n for n in notes)
    assert "METEOR -" in paper_row(s)


def test_bad_inputs():
    with pytest.raises(ConfigError, match="same ids"):
        caption_scores({"a": ["x"]}, {"b": "x"}, meteor=False)
    with pytest.raises(ConfigError, match="nothing to score"):
        caption_scores({}, {}, meteor=False)


def test_verbs_and_actions():
    assert fallback_verbs(["bothhand pour milk to cup", "body turn on stove", "wait", "garbage"]) == [
        "pour",
        "turn on",
        "wait",
        None,
    ]
    rows = [
        {"name": "pour", "verb": "pour", "kind": "verb"},
        {"name": "turn", "verb": "turn", "kind": "verb"},
        {"name": "garbage", "verb": None, "kind": "garbage"},
    ]
    assert verbs_to_actions(["pour", "turn on", None, "sing"], rows) == ["pour", "turn", "garbage", None]


def test_paper_row_layout():
    row = paper_row(dict(zip(METRICS, [0.5, 0.4, 0.3, 0.199, 0.198, 0.408, 1.656])))
    assert row.split()[::2] == list(METRICS)
    assert "BLEU-4 0.199" in row and "CIDEr 1.656" in row


# -- evaluate a run --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    ds = make_command_dataset(tmp_path_factory.mktemp("eval") / "ds", n_train=150, n_test=40, seed=5)
    write_synthetic_features(ds, "synth", frames=8, dim=16, seed=5)
    r = train_baseline(ds, TrainConfig("synth", run="r", epochs=8, val="holdout", **SMALL))
    return ds, r.run_dir


def test_evaluate_outputs(trained):
    ds, run_dir = trained
    res = evaluate_run(ds, "r", meteor=False)
    m = res.metrics
    assert set(METRICS) <= set(m) and m["clips"] == 40 and m["clips_with_action"] == 40 and m["model"] == "V2CNet"
    assert 0.0 <= m["action_success_classifier"] <= 1.0 and 0.0 <= m["action_success_command"] <= 1.0
    assert res.out_dir == run_dir / "eval" / "test-last-greedy"  # the paper's: the last epoch
    assert m["checkpoint"] == "last.pt" and m["epoch"] == 8 and m["recipe"] == "custom"
    assert {"epochs", "hidden", "lr", "val"} <= set(m["recipe_differs"])
    t = pq.read_table(res.out_dir / "predictions.parquet")
    assert t.num_rows == 40
    for col in (
        "clip_id",
        "reference",
        "prediction",
        "predicted_action",
        "predicted_action_prob",
        "action_probs",
        "command_action",
        "classifier_correct",
        "command_correct",
        "log_prob",
    ):
        assert col in t.column_names
    d = t.to_pydict()
    probs = np.array(d["action_probs"])
    assert np.allclose(probs.sum(1), 1.0, atol=1e-4)
    # the metrics are what the predictions file says
    assert np.mean(d["classifier_correct"]) == pytest.approx(m["action_success_classifier"])
    assert np.mean(d["command_correct"]) == pytest.approx(m["action_success_command"])
    assert np.mean([p == r for p, r in zip(d["prediction"], d["reference"])]) == pytest.approx(m["exact_match"])
    clips = ds.read_df("clips").set_index("clip_id")
    assert [clips.loc[c, "command"] for c in d["clip_id"]] == d["reference"]
    # BLEU recomputed from the file agrees
    again = caption_scores(
        {c: [r] for c, r in zip(d["clip_id"], d["reference"])}, dict(zip(d["clip_id"], d["prediction"])), meteor=False
    )
    assert again["BLEU-4"] == pytest.approx(m["BLEU-4"])
    per_class = (res.out_dir / "per_class.csv").read_text().splitlines()
    assert per_class[0].replace('"', "") == "action,clips,classifier_accuracy,command_accuracy"
    assert sum(r["clips"] for r in res.per_class) == 40
    summary = json.loads((run_dir / "metrics.json").read_text())
    assert summary["test-last-greedy"]["BLEU-4"] == m["BLEU-4"]


def test_evaluate_options(trained):
    ds, run_dir = trained
    beam = evaluate_run(ds, "r", beam=3, checkpoint="last", meteor=False)
    assert beam.out_dir.name == "test-last-beam3" and beam.metrics["decoding"] == "beam search, beam 3"
    val = evaluate_run(ds, run_dir, split="holdout", meteor=False)  # the run's held-out training clips
    held = json.loads((run_dir / "holdout.json").read_text())["clip_ids"]
    assert val.metrics["clips"] == len(held) == 15
    # a custom verb extractor: every command's verb is 'cut' → the command success is cut's share
    always_cut = evaluate_run(ds, "r", verb_extractor=lambda cmds: ["cut"] * len(cmds), meteor=False)
    acts = ds.read_df("clips").query("split == 'test'")["action"]
    assert always_cut.metrics["action_success_command"] == pytest.approx(float((acts == "cut").mean()))
    with pytest.raises(ConfigError, match="no such checkpoint"):
        evaluate_run(ds, "r", checkpoint="epoch-99", meteor=False)


def test_best_checkpoint_selected_on_test_is_not_used_by_default(trained):
    ds, _ = trained
    r = train_baseline(ds, TrainConfig("synth", run="vt", epochs=2, val="test", **SMALL))
    assert (r.run_dir / "checkpoints" / "best.pt").exists()
    assert evaluate_run(ds, "vt", meteor=False).out_dir.name == "test-last-greedy"
    assert evaluate_run(ds, "vt", checkpoint="best", meteor=False).out_dir.name == "test-best-greedy"


def test_cli_metric_columns_match_the_library():
    from v2c_data.cli.training import METRICS as CLI_METRICS

    assert CLI_METRICS == METRICS


# -- predict -----------------------------------------------------------------------------------------
def test_predict_clip_matches_evaluate(trained):
    ds, run_dir = trained
    res = evaluate_run(ds, "r", meteor=False)
    d = pq.read_table(res.out_dir / "predictions.parquet").to_pydict()
    for i in (0, 7):
        p = predict(run_dir, clip=d["clip_id"][i])
        assert p.command == d["prediction"][i] and p.reference == d["reference"][i]
        assert p.actions[0][0] == d["predicted_action"][i]
        assert p.actions[0][1] == pytest.approx(d["predicted_action_prob"][i], abs=1e-5)
        assert p.command_action == d["command_action"][i]
    with pytest.raises(ConfigError, match="either"):
        predict(run_dir)


def test_predict_on_a_video_uses_the_stores_cnn(tmp_path):
    import v2c_data.features.extract as extract
    from v2c_data.features.backbones import Backbone
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.synthetic.videos import make_synthetic
    from v2c_data.synthetic.features import tag_actions_simply

    s = make_synthetic(tmp_path / "raw", n_videos=2, clips_per_video=6, seed=2, layouts=("flat",))
    import_annotations(tmp_path / "ds", s.annotation_files, "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    tag_actions_simply(ds)
    torch.manual_seed(0)
    tiny = Backbone("tinycnn", torch.nn.Sequential(torch.nn.AdaptiveAvgPool2d(3), torch.nn.Flatten()), 27, (24, 24))
    r = extract.extract_features(ds, cnn=tiny, frames=6, videos=s.flat_root, name="tiny")
    assert not r.failed
    run = train_baseline(ds, TrainConfig("tiny", epochs=2, val="none", **SMALL))
    clip = s.clips[3]
    from_video = predict(run.run_dir, video=s.videos[clip.video_id], start=clip.start, end=clip.end, backbone=tiny)
    from_store = predict(run.run_dir, clip=clip.clip_id)
    assert from_video.command == from_store.command
    assert from_video.real_frames == from_store.real_frames == min(6, clip.end - clip.start)
    assert [a for a, _ in from_video.actions] == [a for a, _ in from_store.actions]
    assert np.allclose([p for _, p in from_video.actions], [p for _, p in from_store.actions], atol=1e-4)
    with pytest.raises(Exception, match="cannot rebuild"):
        predict(run.run_dir, video=s.videos[clip.video_id], start=clip.start, end=clip.end)


def test_cli_predict_video_rebuilds_the_cnn_from_the_store(tmp_path, monkeypatch):
    """predict --video with a real torchvision CNN named in the store's meta (random weights: no download)."""
    import v2c_data.features.extract as extract
    from click.testing import CliRunner

    from v2c_data.cli.main import cli
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.synthetic.videos import make_synthetic
    from v2c_data.synthetic.features import tag_actions_simply

    s = make_synthetic(tmp_path / "raw", n_videos=1, clips_per_video=4, seed=4, layouts=("flat",), max_len=30)
    import_annotations(tmp_path / "ds", s.annotation_files, "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    tag_actions_simply(ds)
    r = extract.extract_features(
        ds, cnn="resnet50", weights="none", frames=3, videos=s.flat_root, name="rn", warn=lambda m: None
    )
    assert not r.failed
    run = train_baseline(ds, TrainConfig("rn", epochs=1, val="none", hidden=16, tcn_channels=(16, 8), fc=8))
    clip = s.clips[1]
    res = CliRunner().invoke(
        cli,
        [
            "predict",
            "--run",
            str(run.run_dir),
            "--video",
            str(s.videos[clip.video_id]),
            "--start",
            str(clip.start),
            "--end",
            str(clip.end),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    got = json.loads(res.output)
    want = predict(run.run_dir, clip=clip.clip_id)
    assert got["command"] == want.command and got["real_frames"] == want.real_frames == 3
    assert np.allclose([a["probability"] for a in got["actions"]], [p for _, p in want.actions], atol=1e-3)
    res = CliRunner().invoke(
        cli,
        ["predict", "--run", str(run.run_dir), "--video", str(s.videos[clip.video_id]), "--start", "5", "--end", "5"],
    )
    assert res.exit_code == 1 and "empty" in res.output


# -- regressions found in review -------------------------------------------------------------
def _copy_ds(ds, tmp_path):
    import shutil

    shutil.copytree(ds.root, tmp_path / "ds")
    return Dataset.open(tmp_path / "ds")


def test_classifier_success_compares_class_names_not_ids(trained, tmp_path):
    ds, _ = trained
    before = evaluate_run(ds, "r", meteor=False).metrics["action_success_classifier"]
    ds2 = _copy_ds(ds, tmp_path)
    clips = ds2.read("clips").to_pandas()
    n = int(clips["action_id"].max()) + 1
    clips["action_id"] = (clips["action_id"] + 1) % n  # renumbered, same names (tag-actions rerun)
    ds2.write("clips", clips)
    after = evaluate_run(ds2, "r", meteor=False).metrics["action_success_classifier"]
    assert after == pytest.approx(before)


def test_scoring_trained_on_clips_is_flagged(trained, tmp_path):
    ds, _ = trained
    ds2 = _copy_ds(ds, tmp_path)
    clips = ds2.read("clips").to_pandas()
    clips["split"] = "test"  # the split changed since training: test now holds training clips
    ds2.write("clips", clips)
    res = evaluate_run(ds2, "r", meteor=False)
    assert any(n.startswith("WARNING") and "trained on" in n for n in res.notes)
    assert not any("trained on" in n for n in evaluate_run(ds, "r", meteor=False).notes)


def test_a_cut_metrics_line_does_not_block_resume(tmp_path):
    ds = make_command_dataset(tmp_path / "ds", n_train=40, n_test=10, seed=2)
    write_synthetic_features(ds, "synth", frames=6, dim=8, seed=2)
    r = train_baseline(ds, TrainConfig("synth", run="cut", epochs=2, **SMALL))
    with open(r.run_dir / "metrics.jsonl", "a") as f:
        f.write('{"epoch": 3, "train_lo')  # killed mid-write
    again = train_baseline(ds, TrainConfig("synth", run="cut", epochs=3, **SMALL), resume=True)
    assert again.epochs_done == 3


def test_action_success_over_verb_classes_leaves_garbage_out(trained, tmp_path):
    ds, _ = trained
    ds2 = _copy_ds(ds, tmp_path)
    clips = ds2.read("clips").to_pandas()
    test = clips.index[clips.split == "test"]
    clips.loc[test[:5], "action"] = "garbage"  # five test clips now have the no-verb class
    ds2.write("clips", clips)
    m = evaluate_run(ds2, "r", meteor=False, verb_extractor=lambda cmds: [None] * len(cmds)).metrics
    # every generated command "has no verb" → only the garbage clips count as command successes
    share = float((clips.loc[test, "action"] == "garbage").mean())
    assert share >= 5 / len(test)
    assert m["action_success_command"] == pytest.approx(share)
    assert m["action_success_command_verbs"] == 0.0
