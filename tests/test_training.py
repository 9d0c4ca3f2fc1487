"""train-baseline: runs, checkpoints, resume, refusals, learnability, the CLI."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from v2c_data import Dataset
from v2c_data.errors import ConfigError
from v2c_data.model.data import Captions, FeatureTable, epoch_batches, holdout_split, load_clips
from v2c_data.model.evaluate import evaluate_run, most_frequent_baseline
from v2c_data.model.train import TrainConfig, load_checkpoint, load_run_model, train_baseline
from v2c_data.model.v2cnet import ModelConfig
from v2c_data.features.store import open_features
from v2c_data.hardware import probe_capabilities
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

from conftest import run_cli

SMALL = dict(hidden=24, tcn_channels=(24, 24, 16), fc=16, lr=3e-3)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def small_ds(tmp_path_factory) -> Dataset:
    ds = make_command_dataset(tmp_path_factory.mktemp("train") / "ds", n_train=120, n_test=30, seed=3)
    write_synthetic_features(ds, "synth", frames=8, dim=16, seed=3)
    return ds


def state_equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# -- data ----------------------------------------------------------------------------------
def test_feature_table_memory_and_mmap_agree(small_ds):
    store = open_features(small_ds, "synth")
    clips, missing = load_clips(small_ds, "train", store)
    assert len(clips) == 120 and missing == []
    mem = FeatureTable(store, clips.clip_ids, "yes")
    mm = FeatureTable(store, clips.clip_ids, "no")
    assert mem.mode.startswith("in memory") and mm.mode == "memory-mapped"
    idx = np.array([5, 0, 77, 5])
    (x1, m1), (x2, m2) = mem.batch(idx), mm.batch(idx)
    assert torch.equal(x1, x2) and torch.equal(m1, m2)
    ref, ref_mask = store.get(clips.clip_ids[77])
    assert np.array_equal(x1[2].numpy(), ref) and np.array_equal(m1[2].numpy(), ref_mask)


def test_captions_and_batches():
    from v2c_data.model.vocab import Vocab

    caps = Captions(Vocab.build(["a b c", "d"]), ["a b c", "d", "d zz"])
    w, t = caps.batch(np.array([1, 2]))
    assert w.shape == (2, 3)  # longest caption of the batch ("d zz" + eos), not of the data set
    assert t.tolist()[1] == [7, 3, 2]  # zz is unknown, not dropped
    b = epoch_batches(10, 4, seed=1, epoch=2)
    assert [len(x) for x in b] == [4, 4, 2] and sorted(np.concatenate(b).tolist()) == list(range(10))
    assert all(np.array_equal(x, y) for x, y in zip(b, epoch_batches(10, 4, seed=1, epoch=2)))
    assert not all(np.array_equal(x, y) for x, y in zip(b, epoch_batches(10, 4, seed=1, epoch=3)))


def test_holdout_is_deterministic_and_disjoint(small_ds):
    clips, _ = load_clips(small_ds, "train", open_features(small_ds, "synth"))
    tr, va = holdout_split(clips, 0.1, seed=0)
    tr2, va2 = holdout_split(clips, 0.1, seed=0)
    assert va.clip_ids == va2.clip_ids and len(va) == 12 and len(tr) == 108
    assert not set(tr.clip_ids) & set(va.clip_ids)
    with pytest.raises(ConfigError):
        holdout_split(clips.subset(np.arange(1)), 0.1, 0)


# -- runs, checkpoints, resume -------------------------------------------------------------
def test_run_folder_and_checkpoints(small_ds):
    r = train_baseline(
        small_ds, TrainConfig("synth", run="layout", epochs=3, checkpoint_every=2, val="holdout", **SMALL)
    )
    d = r.run_dir
    assert d == small_ds.root / "runs" / "layout"
    assert sorted(p.name for p in (d / "checkpoints").iterdir()) == ["best.pt", "epoch-0002.pt", "last.pt"]
    conf = json.loads((d / "config.json").read_text())
    assert conf["model"]["hidden"] == 24 and conf["train"]["lr"] == 3e-3 and conf["classes"]
    lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert [m["epoch"] for m in lines] == [1, 2, 3]
    assert {"train_loss", "train_trans", "train_cls", "val_loss", "val_word_acc", "val_action_acc"} <= set(lines[0])
    assert lines[-1]["train_loss"] < lines[0]["train_loss"]
    held = json.loads((d / "holdout.json").read_text())["clip_ids"]
    assert len(held) == 12
    ck = torch.load(d / "checkpoints" / "last.pt", weights_only=True)  # plain tensors and numbers only
    assert ck["epoch"] == 3 and set(ck) >= {"model", "optimizer", "rng", "model_config", "vocab_sha256"}
    # rerunning a finished run does nothing
    again = train_baseline(
        small_ds, TrainConfig("synth", run="layout", epochs=3, checkpoint_every=2, val="holdout", **SMALL)
    )
    assert "nothing to do" in again.note
    assert len((d / "metrics.jsonl").read_text().splitlines()) == 3


@pytest.mark.parametrize("rnn", ["lstm", "gru"])
def test_resume_equals_uninterrupted_run(small_ds, rnn):
    common = dict(rnn=rnn, dropout=0.2, seed=7, val="holdout", **SMALL)
    full = train_baseline(small_ds, TrainConfig("synth", run=f"full-{rnn}", epochs=4, **common))
    part = train_baseline(small_ds, TrainConfig("synth", run=f"part-{rnn}", epochs=2, **common))
    assert part.epochs_done == 2
    with pytest.raises(ConfigError, match="--resume"):
        train_baseline(small_ds, TrainConfig("synth", run=f"part-{rnn}", epochs=4, **common))
    resumed = train_baseline(small_ds, TrainConfig("synth", run=f"part-{rnn}", epochs=4, **common), resume=True)
    a = torch.load(full.run_dir / "checkpoints" / "last.pt", weights_only=True)
    b = torch.load(resumed.run_dir / "checkpoints" / "last.pt", weights_only=True)
    assert state_equal(a["model"], b["model"])
    assert torch.equal(a["rng"]["torch"], b["rng"]["torch"])
    la = [json.loads(x) for x in (full.run_dir / "metrics.jsonl").read_text().splitlines()]
    lb = [json.loads(x) for x in (resumed.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [x["train_loss"] for x in la] == [x["train_loss"] for x in lb]
    assert [x["val_loss"] for x in la] == [x["val_loss"] for x in lb]
    assert resumed.best_epoch == full.best_epoch


def test_resume_trims_metrics_written_after_the_last_checkpoint(small_ds):
    cfg = TrainConfig("synth", run="trim", epochs=2, **SMALL)
    r = train_baseline(small_ds, cfg)
    with open(r.run_dir / "metrics.jsonl", "a") as f:  # as if killed after logging epoch 3
        f.write(json.dumps({"epoch": 3, "train_loss": 0.0}) + "\n")
    train_baseline(small_ds, TrainConfig("synth", run="trim", epochs=3, **SMALL), resume=True)
    epochs = [json.loads(x)["epoch"] for x in (r.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert epochs == [1, 2, 3]


def test_refuses_other_settings_and_foreign_checkpoints(small_ds, tmp_path):
    r = train_baseline(small_ds, TrainConfig("synth", run="guard", epochs=1, **SMALL))
    with pytest.raises(ConfigError, match="hidden 24 → 32"):
        train_baseline(small_ds, TrainConfig("synth", run="guard", epochs=2, **{**SMALL, "hidden": 32}), resume=True)
    ck = r.run_dir / "checkpoints" / "last.pt"
    conf = json.loads((r.run_dir / "config.json").read_text())
    other = ModelConfig.from_json({**conf["model"], "hidden": 32})
    with pytest.raises(ConfigError, match="another model configuration.*hidden 24 vs 32"):
        load_checkpoint(ck, other)
    from v2c_data.model.vocab import Vocab

    with pytest.raises(ConfigError, match="another vocabulary"):
        load_checkpoint(ck, ModelConfig.from_json(conf["model"]), Vocab.build(["x y"]))
    # a checkpoint that is pickled code is refused by weights_only loading
    evil = tmp_path / "evil.pt"
    torch.save({"format": "v2c-checkpoint", "f": Path("x")}, evil)
    with pytest.raises(ConfigError, match="not a loadable checkpoint"):
        load_checkpoint(evil)
    # a run whose vocab.json was swapped is refused
    Vocab.build(["other words here"]).save(r.run_dir / "vocab.json")
    with pytest.raises(ConfigError, match="vocab"):
        load_run_model(r.run_dir)


def test_one_trainer_per_run(small_ds):
    from v2c_data.fsutil import dataset_lock

    run_dir = small_ds.root / "runs" / "busy"
    run_dir.mkdir(parents=True)
    with dataset_lock(run_dir):  # as if another train-baseline held the run
        with pytest.raises(ConfigError, match="another train-baseline"):
            train_baseline(small_ds, TrainConfig("synth", run="busy", epochs=1, **SMALL))
    assert train_baseline(small_ds, TrainConfig("synth", run="busy", epochs=1, **SMALL)).epochs_done == 1


@pytest.mark.bf16
def test_cpu_bfloat16_autocast_trains(small_ds, monkeypatch):
    """amp on: bf16 training where the CPU has native bf16 units; one clear line where it has not."""
    cfg = TrainConfig("synth", run="bf16", epochs=2, amp="on", val="holdout", **SMALL)
    if not probe_capabilities(cuda=False).cpu_bf16_units:  # this CPU (or V2C_NO_BF16=1): refused before training
        with pytest.raises(ConfigError, match="this CPU cannot train in bf16") as e:
            train_baseline(small_ds, cfg)
        assert "\n" not in str(e.value) and "fp32" in str(e.value) and "amp auto or off" in str(e.value)
        assert not (small_ds.root / "runs" / "bf16").exists()  # nothing written
    else:
        r = train_baseline(small_ds, cfg)
        assert all(np.isfinite(m["train_loss"]) and np.isfinite(m["val_loss"]) for m in r.history)
        assert r.history[-1]["train_loss"] < r.history[0]["train_loss"]
        model = load_run_model(r.run_dir)[0]
        assert all(p.dtype == torch.float32 for p in model.parameters())  # weights stay float32
        assert json.loads((r.run_dir / "config.json").read_text())["precision"]["precision"] == "bf16"
    with pytest.raises(ConfigError, match="--amp"):
        TrainConfig("synth", amp="yes")
    # the CLI, told the CPU has no bf16 units (on every machine): one line, exit 1, no traceback, no run
    monkeypatch.setenv("V2C_NO_BF16", "1")
    p = run_cli("train-baseline", small_ds.root, "--features", "synth", "--run", "cli-bf16", "--amp", "on")
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and "this CPU cannot train in bf16" in lines[0], lines
    assert not (small_ds.root / "runs" / "cli-bf16").exists()


def test_clear_errors(tmp_path):
    ds = make_command_dataset(tmp_path / "untagged", n_train=20, n_test=5, tag=False)
    write_synthetic_features(ds, "synth", frames=4, dim=8)
    with pytest.raises(ConfigError, match="tag-actions"):
        train_baseline(ds, TrainConfig("synth", epochs=1, **SMALL))
    # EDNet needs no action labels
    r = train_baseline(ds, TrainConfig("synth", epochs=1, classifier=False, val="none", **SMALL))
    assert r.epochs_done == 1 and not load_run_model(r.run_dir)[0].classifier
    with pytest.raises(ConfigError, match="no 'nosuch' clips"):
        train_baseline(ds, TrainConfig("synth", epochs=1, classifier=False, train_split="nosuch", **SMALL))
    with pytest.raises(ConfigError, match="--val"):
        TrainConfig("synth", val="train")


# -- learnability ----------------------------------------------------------------------------------
def test_v2cnet_and_ednet_learn_synthetic_commands(tmp_path, capsys):
    """On features that encode the command, both models beat the most-frequent-command baseline by far."""
    t0 = time.perf_counter()
    ds = make_command_dataset(tmp_path / "learn", n_train=1200, n_test=200, seed=0)
    write_synthetic_features(ds, "synth", frames=12, dim=32, seed=0)
    clips = ds.read_df("clips")
    train_cmds = clips[clips["split"] == "train"]["command"].tolist()
    test = clips[clips["split"] == "test"]
    refs = {c: [cmd] for c, cmd in zip(test["clip_id"], test["command"])}
    base = most_frequent_baseline(train_cmds, refs)
    rows = {"most frequent command": base}
    for clf in (True, False):
        cfg = TrainConfig(
            "synth",
            classifier=clf,
            epochs=20,
            hidden=64,
            tcn_channels=(64, 64, 32),
            fc=32,
            lr=3e-3,
            run="v2cnet" if clf else "ednet",
        )
        train_baseline(ds, cfg)
        rows[cfg.run] = evaluate_run(ds, cfg.run, meteor=False, tokenizer="simple").metrics
    with capsys.disabled():
        print(f"\nlearnability on held-out synthetic clips ({time.perf_counter() - t0:.0f}s):")
        for name, m in rows.items():
            cls = m.get("action_success_classifier")
            acts = (
                ""
                if "action_success_command" not in m
                else (
                    f"  action(classifier) {'-' if cls is None else f'{cls:.3f}'}"
                    f"  action(command) {m['action_success_command']:.3f}"
                )
            )
            print(f"  {name:22s} BLEU-4 {m['BLEU-4']:.3f}  CIDEr {m['CIDEr']:.3f}{acts}")
    v2c, ed = rows["v2cnet"], rows["ednet"]
    assert base["BLEU-4"] < 0.05
    for m in (v2c, ed):
        assert m["BLEU-4"] > 0.8 and m["BLEU-4"] > base["BLEU-4"] + 0.7
        assert m["action_success_command"] > 0.9
    assert v2c["action_success_classifier"] > 0.9
    assert ed["action_success_classifier"] is None


# -- the CLI ------------------------------------------------------------------------------------------
def test_cli_train_evaluate_predict(small_ds, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    p = run_cli(
        "train-baseline",
        small_ds.root,
        "--features",
        "synth",
        "--epochs",
        "2",
        "--hidden",
        "16",
        "--tcn-channels",
        "16,16,8",
        "--fc",
        "8",
        "--run",
        "cli",
        "--threads",
        "1",
        check=True,
    )
    assert "V2CNet on cpu" in p.stdout and "done" in p.stdout
    p = run_cli("evaluate", small_ds.root, "--run", "cli", "--no-meteor", check=True)
    for k in ("BLEU-1", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr", "classification branch", "verb of the generated"):
        assert k in p.stdout
    out = small_ds.root / "runs" / "cli" / "eval" / "test-last-greedy"
    assert {"metrics.json", "predictions.parquet", "per_class.csv"} <= {x.name for x in out.iterdir()}
    clip = small_ds.read("clips")["clip_id"][0].as_py()
    p = run_cli("predict", "--run", small_ds.root / "runs" / "cli", "--clip", clip, "--json", check=True)
    res = json.loads(p.stdout)
    assert res["source"] == f"clip {clip}" and len(res["actions"]) == 5
    assert abs(sum(a["probability"] for a in res["actions"])) <= 1.0 + 1e-6


def test_cli_errors_and_help(small_ds):
    from click.testing import CliRunner

    from v2c_data.cli.main import cli

    runner = CliRunner()
    p = runner.invoke(cli, ["train-baseline", str(small_ds.root), "--features", "nosuch", "--epochs", "1"])
    assert p.exit_code == 1 and "no feature set 'nosuch'" in p.output and "Traceback" not in p.output
    assert "the feature sets here:" in p.output  # the names one can give instead
    p = runner.invoke(cli, ["evaluate", str(small_ds.root), "--run", "nosuch"])
    assert p.exit_code == 1 and "no training run 'nosuch'" in p.output
    p = runner.invoke(cli, ["predict", "--run", str(small_ds.root)])
    assert p.exit_code == 1 and "--clip" in p.output
    p = runner.invoke(cli, ["predict", "--run", str(small_ds.root), "--clip", "x_1"])
    assert p.exit_code == 1 and "not a training run" in p.output
    p = runner.invoke(cli, ["train-baseline", str(small_ds.root), "--features", "synth", "--tcn-channels", "a,b"])
    assert p.exit_code == 2 and "comma" in p.output
    for cmd in ("train-baseline", "evaluate", "predict"):
        h = runner.invoke(cli, [cmd, "--help"])
        assert h.exit_code == 0 and "Example" in h.output
