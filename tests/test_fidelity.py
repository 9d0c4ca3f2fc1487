"""Paper fidelity (issue 14): the recipe, the first hidden state, Table 2's success rates,
verb-less commands, and the flags that pick the other readings of the paper."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from v2c_data.actions.tag import tag_actions
from v2c_data.actions.taggers import get_tagger
from v2c_data.actions.verbs import extract_verbs
from v2c_data.annotations.importer import import_annotations
from v2c_data.cli.main import cli
from v2c_data.model.evaluate import evaluate_run
from v2c_data.model.success import success_rates
from v2c_data.model.train import PAPER_RECIPE, TrainConfig, cap_words, load_run_model, recipe_of, train_baseline
from v2c_data.model.v2cnet import ModelConfig, V2CNet, v2c_loss
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

TINY = dict(hidden=16, tcn_channels=(16, 16, 8), fc=8, lr=3e-3, epochs=2)

pytestmark = pytest.mark.usefixtures("one_torch_thread")

# The numbers of the paper (V2CNet, "Implementation"), written out here on purpose, not read
# from the code under test.
PAPER = {
    "train_split": "train",
    "val": "none",
    "epochs": 300,
    "optimizer": "adam",
    "lr": 1e-4,
    "batch_size": 16,
    "evaluate_checkpoint": "last",
    "rnn": "lstm",
    "hidden": 512,
    "init_state": "uniform",
    "init_range": 0.1,
    "max_words": 30,
    "tcn_channels": [2048, 1024, 512],
    "fc": 256,
}


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    d = make_command_dataset(tmp_path_factory.mktemp("fid") / "ds", n_train=48, n_test=12, seed=4)
    write_synthetic_features(d, "synth", frames=30, dim=12, seed=4)
    return d


def model_cfg(**kw) -> ModelConfig:
    base = dict(
        feature_dim=12, frames=30, vocab_size=9, num_classes=3, hidden=16, embed=16, tcn_channels=(8, 8, 4), fc=8
    )
    return ModelConfig(**{**base, **kw})


def batch(b: int = 3):
    g = torch.Generator().manual_seed(1)
    return (
        torch.randn(b, 30, 12, generator=g),
        torch.ones(b, 30, dtype=torch.bool),
        torch.tensor([[1, 4, 5, 0], [1, 6, 0, 0], [1, 7, 8, 4]][:b]),
        torch.tensor([[4, 5, 2, 0], [6, 2, 0, 0], [7, 8, 4, 2]][:b]),
    )


# -- the recipe -------------------------------------------------------------------------------
def test_defaults_are_the_paper_recipe():
    cfg = TrainConfig("resnet50")
    r = recipe_of(cfg)
    assert r["name"] == "paper" and r["differs"] == {} and r["values"] == PAPER
    assert PAPER_RECIPE == PAPER
    m = ModelConfig(2048, 30, 100, num_classes=46)
    assert (m.init_state, m.init_range, m.hidden, m.rnn, m.word_input, m.pool_last) == (
        "uniform",
        0.1,
        512,
        "lstm",
        "embedding",
        True,
    )


def test_recipe_recorded_in_the_run_and_named_by_evaluate(ds):
    r = train_baseline(ds, TrainConfig("synth", run="recipe", **TINY))
    conf = json.loads((r.run_dir / "config.json").read_text())
    rec = conf["recipe"]
    assert rec["name"] == "custom"
    assert set(rec["differs"]) == {"epochs", "hidden", "tcn_channels", "fc", "lr"}
    assert rec["differs"]["epochs"] == {"paper": 300, "run": 2}
    unchanged = {k: v for k, v in PAPER.items() if k not in rec["differs"]}
    assert {k: rec["values"][k] for k in unchanged} == unchanged
    # all of the training split is trained on (no held-out part) and no best.pt is selected
    n_train = int((ds.read_df("clips")["split"] == "train").sum())
    assert conf["clips"]["train"] == n_train and conf["clips"]["val"] == 0
    assert not (r.run_dir / "holdout.json").exists()
    assert sorted(p.name for p in (r.run_dir / "checkpoints").iterdir()) == ["last.pt"]
    m = evaluate_run(ds, "recipe", meteor=False, tokenizer="simple").metrics
    assert m["checkpoint"] == "last.pt" and m["epoch"] == 2
    assert m["recipe"] == "custom" and set(m["recipe_differs"]) == set(rec["differs"])
    res = CliRunner().invoke(cli, ["evaluate", str(ds.root), "--run", "recipe", "--no-meteor"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())  # rich wraps the table title
    assert "last.pt = epoch 2, recipe custom" in text and "recipe differs from the paper's" in text
    assert "(Table 2)" in text


def test_cli_recipe_paper_refuses_other_values(ds):
    res = CliRunner().invoke(
        cli,
        [
            "train-baseline",
            str(ds.root),
            "--features",
            "synth",
            "--recipe",
            "paper",
            "--epochs",
            "2",
            "--val",
            "holdout",
        ],
    )
    assert res.exit_code == 2 and "--epochs 2 (paper: 300)" in res.output and "--val holdout" in res.output


def test_commands_capped_at_max_words(ds):
    from v2c_data.model.data import ClipList

    cl = ClipList(["a", "b"], ["righthand pour milk to cup", "wait"], np.array([0, 1]), ["pour", "wait"])
    assert cap_words(cl, 3).commands == ["righthand pour milk", "wait"]
    r = train_baseline(ds, TrainConfig("synth", run="cap2", max_words=2, **TINY))
    conf = json.loads((r.run_dir / "config.json").read_text())
    vocab = json.loads((r.run_dir / "vocab.json").read_text())
    words = set(vocab["words"])
    objects = {c.split()[2] for c in ds.read_df("clips").query("split == 'train'")["command"] if len(c.split()) > 2}
    assert objects and not objects & words  # third words never reach the vocabulary
    assert conf["max_len"] == 3  # at most 2 words + <eos>


# -- the first hidden state ----------------------------------------------------------------------
def test_initial_state_uniform_in_range_and_seeded():
    torch.manual_seed(0)
    a = V2CNet(ModelConfig(64, 30, 50, num_classes=5, tcn_channels=(8, 8, 8), fc=8))  # 512 hidden, LSTM
    state = {k: v.clone() for k, v in a.named_buffers()}
    assert sorted(state) == ["c0_1", "c0_2", "h0_1", "h0_2"] and all(v.shape == (1, 1, 512) for v in state.values())
    vals = torch.cat([v.flatten() for v in state.values()])
    assert float(vals.min()) >= -0.1 and float(vals.max()) <= 0.1
    assert float(vals.min()) < -0.098 and float(vals.max()) > 0.098  # the whole range is used
    assert abs(float(vals.mean())) < 0.01 and abs(float((vals.abs() < 0.05).float().mean()) - 0.5) < 0.05  # uniform
    torch.manual_seed(0)
    b = V2CNet(ModelConfig(64, 30, 50, num_classes=5, tcn_channels=(8, 8, 8), fc=8))
    assert all(torch.equal(state[k], v) for k, v in b.named_buffers())  # same seed, same state
    torch.manual_seed(1)
    c = V2CNet(ModelConfig(64, 30, 50, num_classes=5, tcn_channels=(8, 8, 8), fc=8))
    assert not torch.equal(state["h0_1"], c.h0_1)
    # drawn after the weights: the weights are those of a zeros-state model of the same seed
    torch.manual_seed(0)
    z = V2CNet(ModelConfig(64, 30, 50, num_classes=5, tcn_channels=(8, 8, 8), fc=8, init_state="zeros"))
    assert list(z.named_buffers()) == []
    sa = a.state_dict()
    assert all(torch.equal(sa[k], v) for k, v in z.state_dict().items())


def test_initial_state_is_used_and_saved(ds):
    torch.manual_seed(0)
    m = V2CNet(model_cfg())
    x, mask, w, _ = batch()
    # the drawn state is the first hx of both LSTMs (captured where they are called), for every clip:
    # over 30 frames its effect on the word logits decays to rounding noise, so it is checked at the source
    seen: dict[str, list] = {"rnn1": [], "rnn2": []}
    hooks = [
        getattr(m, name).register_forward_pre_hook(lambda mod, args, name=name: seen[name].append(args[1]))
        for name in seen
    ]
    m(x, mask, w)
    for name, layer in (("rnn1", 1), ("rnn2", 2)):
        h0, c0 = seen[name][0]  # the first call of the layer: its first hidden and cell state
        assert h0.shape == c0.shape == (1, 3, 16)
        for clip in range(3):
            assert torch.equal(h0[0, clip], getattr(m, f"h0_{layer}")[0, 0])
            assert torch.equal(c0[0, clip], getattr(m, f"c0_{layer}")[0, 0])
    # ... and it is read: one step from it differs from one step from zeros far above rounding
    one_step = x[:, :1]
    with torch.no_grad():
        drawn, _ = m.rnn1(one_step, m.initial_state(1, 3))
        from_zero, _ = m.rnn1(one_step, None)
    assert float((drawn - from_zero).abs().max()) > 1e-3
    zeros = V2CNet(model_cfg(init_state="zeros"))
    h = [k for k, _ in m.named_buffers()]
    zeros.load_state_dict({k: v for k, v in m.state_dict().items() if k not in h})
    for hook in hooks:
        hook.remove()
    hooks = [zeros.rnn1.register_forward_pre_hook(lambda mod, args: seen["rnn1"].append(args[1]))]
    zeros(x, mask, w)
    assert seen["rnn1"][-1] is None  # init_state="zeros": torch's zero state
    hooks[0].remove()
    for k in h:  # the same weights with the drawn state zeroed give the zeros model's outputs
        getattr(m, k).zero_()
    assert torch.allclose(zeros(x, mask, w).word_logits, m(x, mask, w).word_logits, atol=1e-6)
    # a trained run keeps its state in the checkpoint (not trained: buffers, not parameters)
    r = train_baseline(ds, TrainConfig("synth", run="state", seed=3, **TINY))
    model, _, _, ckpt = load_run_model(r.run_dir, "last")
    torch.manual_seed(3)
    fresh = V2CNet(model.cfg)
    for k in model.state_names():
        assert torch.equal(getattr(model, k), getattr(fresh, k)) and torch.equal(ckpt["model"][k], getattr(fresh, k))
        assert float(getattr(model, k).abs().max()) <= 0.1


# -- Table 2 success rates ---------------------------------------------------------------------------
def test_success_rates_on_hand_made_predictions():
    truth = ["carry", "carry", "pour", "take", "garbage", "garbage", "pour", None]
    classifier = ["carry", "take", "pour", "take", "garbage", "carry", "carry", "carry"]  # right: 0, 2, 3, 4
    command = ["carry", "carry", "carry", None, "garbage", "garbage", "pour", "pour"]  # right: 0, 1, 4, 5, 6
    r = success_rates(truth, classifier=classifier, command=command)
    assert r["action_success_classifier"] == 4 / 8  # Table 2: over all testing clips (no label: wrong)
    assert r["action_success_command"] == 5 / 8
    assert r["action_success_classifier_verbs"] == 3 / 5  # the five clips of verb classes
    assert r["action_success_command_verbs"] == 3 / 5
    ed = success_rates(truth[:3], classifier=None, command=["carry", "take", "pour"])  # EDNet: no classifier
    assert ed["action_success_classifier"] is None and ed["action_success_command"] == 2 / 3
    assert success_rates(["garbage"], classifier=["garbage"], command=["x"])["action_success_command_verbs"] is None


# -- verb-less commands ------------------------------------------------------------------------------
VERBLESS = [
    "righthand fridge",
    "bothhand cup and chocolate",
    "lefthand milk",
    "righthand water",
    "bothhand pan",
    "righthand plate and knife",
    "bothhand bowl and spoon",
    "righthand and lefthand sugar",
    "left hand salt",
    "righthand egg and pan and cup",
    "righthand juice",
]
REAL = {
    "righthand juice orange": "juice",
    "righthand pour milk": "pour",
    "righthand spread butter": "spread",
    "lefthand pour juice to cup": "pour",
    "righthand pour": "pour",
    "body turn": "turn",
    "wait": "wait",
    "lefthand spread": "spread",
    "righthand open fridge": "open",
    "bothhand stir egg": "stir",
    "righthand butter bread": "butter",
}


def test_verbless_commands_get_no_verb_and_real_verbs_stay():
    t = get_tagger("spacy")
    got = {r.command: r for r in extract_verbs(VERBLESS + list(REAL), t)}
    for c in VERBLESS:
        assert got[c].verb is None and got[c].status == "no_verb" and got[c].flags == ("no_verb",), c
    assert {c: got[c].verb for c in REAL} == REAL
    # each alone too: the lexicon (pour: a verb only) and the body agent need no other command
    alone = {
        c: extract_verbs([c], t)[0].verb
        for c in ("righthand pour", "body turn", "righthand cup", "bothhand cup and chocolate")
    }
    assert alone == {
        "righthand pour": "pour",
        "body turn": "turn",
        "righthand cup": None,
        "bothhand cup and chocolate": None,
    }
    # a lone word the tagger reads as a verb where a noun could stand, never a noun in the data
    # (the release's 'bothhand search'); a noun by use stays verb-less though the tagger agrees
    with_search = {r.command: r.verb for r in extract_verbs(VERBLESS + list(REAL) + ["bothhand search"], t)}
    assert with_search["bothhand search"] == "search" and with_search["lefthand milk"] is None
    assert extract_verbs(["bothhand search"], t)[0].verb == "search"
    used = extract_verbs(["bothhand search", "righthand open search"], t)  # 'search' an object here
    assert [r.verb for r in used] == [None, "open"] and used[0].flags == ("no_verb",)
    # evidence from the data: 'spread' alone is a verb next to 'spread butter', not without it
    assert extract_verbs(["lefthand spread"], t, known_verbs=set())[0].verb is None
    assert extract_verbs(["lefthand spread"], t, known_verbs={"spread"})[0].verb == "spread"


def test_class_inventory_holds_verbs_only(tmp_path):
    cmds = VERBLESS + list(REAL) + ["garbage"]
    (tmp_path / "train.txt").write_text(
        "".join(f"P03_cam01_P03_coffee_{i + 1}\n{10 * i} {10 * i + 10}\n{c}\n\n" for i, c in enumerate(cmds))
    )
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    r = tag_actions(tmp_path / "ds", tagger="spacy")
    names = [a["name"] for a in r.actions]
    assert names == sorted(set(REAL.values())) + ["garbage"]
    garbage = next(a for a in r.actions if a["name"] == "garbage")
    assert garbage["count_total"] == len(VERBLESS) + 1
    # generated commands are classed with the same guard (the dataset's verbs are the evidence)
    from v2c_data.actions.tag import actions_for_commands

    assert actions_for_commands(tmp_path / "ds", ["righthand cup", "bothhand spread", "righthand pour"]) == [
        "garbage",
        "spread",
        "pour",
    ]


# -- the flags of the other readings ----------------------------------------------------------------
def test_pool_last_off_keeps_eight_steps():
    on, off = V2CNet(model_cfg()), V2CNet(model_cfg(pool_last=False))
    assert on.classifier.fc.in_features == 4 * 4 and off.classifier.fc.in_features == 8 * 4  # 30→15→8→4 / 8
    seen = []
    off.classifier.fc.register_forward_hook(lambda mod, inp, out: seen.append(inp[0].shape))
    x, mask, w, _ = batch()
    assert off(x, mask, w).action_logits.shape == (3, 3) and seen == [torch.Size([3, 32])]


def test_init_state_zeros_is_a_zero_state():
    torch.manual_seed(0)
    m = V2CNet(model_cfg(init_state="zeros"))
    x, mask, w, _ = batch()
    h1 = m._layer1(m._inputs(x, mask), w.shape[1])
    b = x.shape[0]
    zero = (torch.zeros(1, b, 16), torch.zeros(1, b, 16))
    seq = torch.cat([x, x.new_zeros(b, w.shape[1], 12)], 1)
    assert torch.allclose(h1, m.rnn1(seq, zero)[0], atol=1e-6) and m.initial_state(1, b) is None


def test_word_input_onehot_is_fixed_one_hot():
    torch.manual_seed(0)
    m = V2CNet(model_cfg(word_input="onehot"))
    assert m.cfg.embed == 9 and m.rnn2.input_size == 16 + 9
    e = m.embed.weight
    assert not e.requires_grad and torch.equal(e[1:], torch.eye(9)[1:]) and float(e[0].abs().sum()) == 0.0
    from v2c_data.model.train import make_optimizer

    opt = make_optimizer(m, 1e-2)
    x, mask, w, t = batch()
    v2c_loss(m(x, mask, w), t, torch.tensor([0, 1, 2]))[0].backward()
    opt.step()
    assert e.grad is None and torch.equal(m.embed.weight[1:], torch.eye(9)[1:])  # not learned
    emb = V2CNet(model_cfg())
    assert emb.embed.weight.requires_grad and emb.rnn2.input_size == 16 + 16


def test_flags_reach_the_run_through_the_cli(ds):
    res = CliRunner().invoke(
        cli,
        [
            "train-baseline",
            str(ds.root),
            "--features",
            "synth",
            "--epochs",
            "1",
            "--hidden",
            "16",
            "--tcn-channels",
            "16,16,8",
            "--fc",
            "8",
            "--run",
            "flags",
            "--pool-last",
            "off",
            "--init-state",
            "zeros",
            "--word-input",
            "onehot",
            "--threads",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    run = ds.root / "runs" / "flags"
    conf = json.loads((run / "config.json").read_text())
    assert (conf["model"]["pool_last"], conf["model"]["init_state"], conf["model"]["word_input"]) == (
        False,
        "zeros",
        "onehot",
    )
    assert conf["model"]["embed"] == conf["model"]["vocab_size"]
    assert {"init_state", "init_range"} <= set(conf["recipe"]["differs"])
    model, *_ = load_run_model(run, "last")
    assert model.classifier.fc.in_features == 8 * 8 and list(model.named_buffers()) == []
    assert torch.equal(model.embed.weight[1:], torch.eye(len(model.embed.weight))[1:])


def test_runs_from_before_these_settings_load_as_they_were():
    old = model_cfg().to_json()
    for k in ("init_state", "init_range", "word_input", "pool_last"):
        old.pop(k)
    mc = ModelConfig.from_json(old)
    assert (mc.init_state, mc.word_input, mc.pool_last) == ("zeros", "embedding", True)
    tc = TrainConfig.from_json({"features": "x", "val": "holdout"})
    assert tc.init_state == "zeros" and tc.val == "holdout"


# -- the docs ------------------------------------------------------------------------------------------
def test_readme_reproducing_section_matches_docs():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme, docs = (root / "README.md").read_text(), (root / "docs" / "reproduce.md").read_text()
    section = readme[readme.index("## Reproducing the paper") :]
    section = section[: section.index("\n## ", 5)]

    def rows(text: str, header: str) -> list[str]:
        start = text.index(header)
        out = []
        for line in text[start:].splitlines():
            if not line.startswith("|"):
                break
            out.append(line)
        return out

    for header in ("| the paper's words |", "| | the paper | option |"):
        assert rows(section, header) == rows(docs, header), header
    ambiguities = rows(docs, "| the paper's words |")[2:]
    assert len(ambiguities) >= 13  # every item of the issue, one line each
    for flag in ("--pool-last off", "--init-state zeros", "--word-input onehot", "--max-words", "--mean-bgr"):
        assert flag in section, flag
    assert "V2CNet: A Deep Learning Framework" in readme and "ICRA 2018" in readme
    import v2c_data

    assert "V2CNet: A Deep Learning Framework" in v2c_data.__doc__ and "ICRA 2018" in v2c_data.__doc__
