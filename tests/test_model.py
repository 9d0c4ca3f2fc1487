"""V2CNet / EDNet: shapes, masking, the ablation switch, decoding, vocabulary, reference equivalence."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import torch
from torch import nn

from v2c_data.errors import ConfigError
from v2c_data.model.reference import reference_from
from v2c_data.model.v2cnet import IGNORE_ACTION, ModelConfig, TemporalConv, V2CNet, v2c_loss
from v2c_data.model.vocab import BOS_ID, EOS_ID, PAD_ID, UNK_ID, Vocab


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def cfg(**kw) -> ModelConfig:
    base = dict(feature_dim=12, frames=7, vocab_size=11, num_classes=4, hidden=8, embed=6, tcn_channels=(8, 6, 5), fc=7)
    return ModelConfig(**{**base, **kw})


def batch(b=3, n=7, d=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, n, d, generator=g)
    mask = torch.ones(b, n, dtype=torch.bool)
    mask[0, 4:] = False  # clip 0 has 4 real frames
    words_in = torch.tensor([[BOS_ID, 4, 5, PAD_ID], [BOS_ID, 6, PAD_ID, PAD_ID], [BOS_ID, 7, 8, 9]])[:b]
    targets = torch.tensor([[4, 5, EOS_ID, PAD_ID], [6, EOS_ID, PAD_ID, PAD_ID], [7, 8, 9, EOS_ID]])[:b]
    actions = torch.tensor([1, IGNORE_ACTION, 3])[:b]
    return x, mask, words_in, targets, actions


# -- shapes and the ablation ------------------------------------------------------------
@pytest.mark.parametrize("rnn", ["lstm", "gru"])
def test_shapes(rnn):
    torch.manual_seed(0)
    m = V2CNet(cfg(rnn=rnn))
    x, mask, w, t, a = batch()
    out = m(x, mask, w)
    assert out.word_logits.shape == (3, 4, 11)
    assert out.action_logits.shape == (3, 4)
    loss, trans, cls = v2c_loss(out, t, a)
    assert loss.shape == () and torch.isclose(loss, trans + cls)
    assert cls > 0 and trans > 0
    tokens, score = m.greedy(x, mask, max_len=5)
    assert tokens.shape == (3, 5) and score.shape == (3,)
    assert m.classify(x, mask).shape == (3, 4)


def test_paper_sizes_build():
    m = V2CNet(ModelConfig(feature_dim=2048, frames=30, vocab_size=200, num_classes=46))
    convs = [c.weight.shape for c in m.classifier.convs]
    assert convs == [(2048, 2048, 3), (1024, 2048, 3), (512, 1024, 3)]
    assert m.classifier.fc.in_features == 4 * 512  # 30 → 15 → 8 → 4 steps, flattened
    assert m.classifier.fc.out_features == 256 and m.classifier.out.out_features == 46
    assert m.rnn1.hidden_size == m.rnn2.hidden_size == 512 and isinstance(m.rnn1, nn.LSTM)
    assert m.rnn2.input_size == 512 + 512


def test_ednet_ablation():
    torch.manual_seed(0)
    ed = V2CNet(cfg(classifier=False, num_classes=0))
    assert ed.classifier is None and ed.cfg.name == "EDNet"
    assert not any(k.startswith("classifier.") for k in ed.state_dict())
    x, mask, w, t, a = batch()
    out = ed(x, mask, w)
    assert out.action_logits is None and ed.classify(x, mask) is None
    loss, trans, cls = v2c_loss(out, t, a)
    assert float(cls) == 0.0 and torch.equal(loss, trans)
    # the translation branch is the same module in both: same init seed → same word logits
    torch.manual_seed(0)
    full = V2CNet(cfg())
    full.rnn1.load_state_dict(ed.rnn1.state_dict())
    full.rnn2.load_state_dict(ed.rnn2.state_dict())
    full.embed.load_state_dict(ed.embed.state_dict())
    full.out.load_state_dict(ed.out.state_dict())
    for name in ed.state_names():  # the first hidden state (drawn at init) too
        getattr(full, name).copy_(getattr(ed, name))
    assert torch.allclose(full(x, mask, w).word_logits, out.word_logits)


def test_v2cnet_needs_classes():
    with pytest.raises(ConfigError, match="tag-actions"):
        ModelConfig(feature_dim=4, frames=3, vocab_size=5, num_classes=0)
    with pytest.raises(ConfigError, match="lstm or gru"):
        cfg(rnn="rnn")
    with pytest.raises(ConfigError, match="odd"):
        cfg(tcn_kernel=2)


def test_wrong_feature_shape_is_a_clear_error():
    m = V2CNet(cfg())
    with pytest.raises(ConfigError, match=r"expects \(batch, 7, 12\)"):
        m(torch.zeros(2, 7, 10), None, torch.ones(2, 3, dtype=torch.long))


def test_config_json_round_trip():
    c = cfg(rnn="gru", dropout=0.1, mask_frames=True)
    assert ModelConfig.from_json(json.loads(json.dumps(c.to_json()))) == c
    with pytest.raises(ConfigError, match="unknown model settings"):
        ModelConfig.from_json({**c.to_json(), "attention": True})


# -- masking ----------------------------------------------------------------------------
@pytest.mark.parametrize("rnn", ["lstm", "gru"])
def test_padded_words_change_nothing(rnn):
    torch.manual_seed(1)
    m = V2CNet(cfg(rnn=rnn)).eval()
    x, mask, w, t, a = batch()
    out = m(x, mask, w)
    # replace the padded tail of the inputs with random real words: real positions unchanged
    lengths = (t != PAD_ID).sum(1)
    w2 = w.clone()
    for i, n in enumerate(lengths.tolist()):
        w2[i, n:] = torch.randint(4, 11, (w.shape[1] - n,))
    out2 = m(x, mask, w2)
    for i, n in enumerate(lengths.tolist()):
        assert torch.allclose(out.word_logits[i, :n], out2.word_logits[i, :n], atol=1e-6)
        if n < w.shape[1]:
            assert not torch.allclose(out.word_logits[i, n:], out2.word_logits[i, n:])
    assert torch.allclose(v2c_loss(out, t, a)[0], v2c_loss(out2, t, a)[0], atol=1e-6)
    # extra padding columns (a longer caption elsewhere in the batch) change nothing either
    wide_w = torch.cat([w, torch.full((3, 3), PAD_ID)], 1)
    wide_t = torch.cat([t, torch.full((3, 3), PAD_ID)], 1)
    out3 = m(x, mask, wide_w)
    assert torch.allclose(out3.word_logits[:, :4], out.word_logits, atol=1e-6)
    assert torch.allclose(v2c_loss(out3, wide_t, a)[1], v2c_loss(out, t, a)[1], atol=1e-6)
    # the loss counts real positions only: a pad target with a huge logit costs nothing
    out4 = out._replace(word_logits=out.word_logits.clone())
    out4.word_logits[1, 3, :] = 1e4 * torch.arange(11.0)
    assert torch.allclose(v2c_loss(out4, t, a)[1], v2c_loss(out, t, a)[1])


def test_pad_embedding_is_zero_and_untrained():
    m = V2CNet(cfg())
    assert torch.count_nonzero(m.embed.weight[PAD_ID]) == 0
    x, mask, w, t, a = batch()
    v2c_loss(m(x, mask, w), t, a)[0].backward()
    assert torch.count_nonzero(m.embed.weight.grad[PAD_ID]) == 0


def test_unlabelled_clips_carry_no_action_loss():
    torch.manual_seed(0)
    m = V2CNet(cfg())
    x, mask, w, t, _ = batch()
    out = m(x, mask, w)
    none = torch.full((3,), IGNORE_ACTION)
    assert float(v2c_loss(out, t, none)[2].detach()) == 0.0
    one = torch.tensor([2, IGNORE_ACTION, IGNORE_ACTION])
    expect = nn.functional.cross_entropy(out.action_logits[:1], one[:1])
    assert torch.allclose(v2c_loss(out, t, one)[2], expect)


def test_mask_frames_option():
    torch.manual_seed(0)
    x, mask, w, t, a = batch()
    x2 = x.clone()
    x2[0, 4:] += 5.0  # other values in clip 0's padded frames
    masked = V2CNet(cfg(mask_frames=True)).eval()
    o1, o2 = masked(x, mask, w), masked(x2, mask, w)
    assert torch.allclose(o1.word_logits, o2.word_logits) and torch.allclose(o1.action_logits, o2.action_logits)
    plain = V2CNet(cfg()).eval()  # default: padded frames are read as stored (the paper)
    assert not torch.allclose(plain(x, mask, w).word_logits[0], plain(x2, mask, w).word_logits[0])


# -- pieces and equivalences ------------------------------------------------------------------
@pytest.mark.parametrize("k", [1, 3, 5])
def test_temporal_conv_equals_conv1d(k):
    torch.manual_seed(0)
    tc = TemporalConv(6, 4, k)
    conv = nn.Conv1d(6, 4, k, padding=k // 2)
    with torch.no_grad():
        conv.weight.copy_(tc.weight)
        conv.bias.copy_(tc.bias)
    x = torch.randn(2, 9, 6)
    assert torch.allclose(tc(x), conv(x.transpose(1, 2)).transpose(1, 2), atol=1e-5)


@pytest.mark.parametrize("rnn,mask_frames", [("lstm", False), ("gru", True)])
def test_reference_computes_the_same_loss_and_gradients(rnn, mask_frames):
    torch.manual_seed(0)
    m = V2CNet(cfg(rnn=rnn, mask_frames=mask_frames))
    ref = reference_from(m)
    x, mask, w, t, a = batch()
    loss = v2c_loss(m(x, mask, w), t, a)[0]
    ref_loss = ref.loss(x, mask, t, a)
    assert torch.allclose(loss, ref_loss, atol=1e-5)
    loss.backward()
    ref_loss.backward()
    assert torch.allclose(m.rnn1.weight_hh_l0.grad, ref.cell1.weight_hh.grad, atol=1e-5)
    assert torch.allclose(m.classifier.convs[0].weight.grad, ref.convs[0].weight.grad, atol=1e-5)


# -- decoding -----------------------------------------------------------------------------------
@pytest.mark.parametrize("rnn", ["lstm", "gru"])
def test_greedy_matches_teacher_forcing_of_its_own_output(rnn):
    torch.manual_seed(3)
    m = V2CNet(cfg(rnn=rnn)).eval()
    x, mask, *_ = batch()
    tokens, score = m.greedy(x, mask, max_len=4)
    w = torch.cat([torch.full((3, 1), BOS_ID), tokens[:, :-1]], 1)
    logits = m(x, mask, w).word_logits
    assert torch.equal(logits.argmax(-1)[:, 0], tokens[:, 0])
    for i in range(3):
        row = tokens[i].tolist()
        n = row.index(EOS_ID) + 1 if EOS_ID in row else len(row)
        assert torch.equal(logits[i, :n].argmax(-1), tokens[i, :n])
        lp = torch.log_softmax(logits[i, :n], -1).gather(1, tokens[i, :n, None]).sum()
        assert torch.allclose(lp, score[i], atol=1e-5)


@pytest.mark.parametrize("rnn", ["lstm", "gru"])
def test_beam_search(rnn):
    torch.manual_seed(5)
    c = cfg(rnn=rnn, vocab_size=6)
    m = V2CNet(c).eval()
    x, mask, *_ = batch()
    g_tok, g_sc = m.greedy(x, mask, max_len=3)
    b_tok, b_sc = m.beam_search(x, mask, max_len=3, beam=1)
    assert torch.equal(g_tok, b_tok) and torch.allclose(g_sc, b_sc, atol=1e-5)
    # with beam >= vocabulary and 2 steps, beam search is exhaustive: compare with brute force
    tok, sc = m.beam_search(x, mask, max_len=2, beam=6)
    V = c.vocab_size
    torch.set_grad_enabled(False)
    for i in range(3):
        best, best_seq = -float("inf"), None
        for a_, b_ in itertools.product(range(V), range(V)):
            w = torch.tensor([[BOS_ID, a_]])
            lp = torch.log_softmax(m(x[i : i + 1], mask[i : i + 1], w).word_logits[0], -1)
            s = float(lp[0, a_]) if a_ == EOS_ID else float(lp[0, a_] + lp[1, b_])
            seq = [a_, PAD_ID] if a_ == EOS_ID else [a_, b_]
            if s > best + 1e-9:
                best, best_seq = s, seq
        assert tok[i].tolist() == best_seq
        assert abs(float(sc[i]) - best) < 1e-4
    torch.set_grad_enabled(True)
    with pytest.raises(ConfigError):
        m.beam_search(x, mask, 3, beam=0)


# -- vocabulary -------------------------------------------------------------------------------------
def test_vocab_specials_are_distinct_and_unknown_words_kept(tmp_path):
    v = Vocab.build(["righthand carry cup", "righthand take cup", "wait", "garbage"])
    assert len({PAD_ID, BOS_ID, EOS_ID, UNK_ID}) == 4
    assert v.words[:4] == ["<pad>", "<bos>", "<eos>", "<unk>"]
    ids = v.encode("righthand carry kettle")
    assert ids == [v.index["righthand"], v.index["carry"], UNK_ID, EOS_ID]  # unknown word not dropped
    assert v.decode(ids) == "righthand carry <unk>"
    assert v.unknown_rate(["righthand carry kettle"]) == pytest.approx(1 / 3)
    assert Vocab.build(["a b", "b"], min_count=2).words[4:] == ["b"]
    v.save(tmp_path / "vocab.json")
    back = Vocab.load(tmp_path / "vocab.json")
    assert back.words == v.words and back.fingerprint == v.fingerprint
    d = json.loads((tmp_path / "vocab.json").read_text())
    d["words"][5], d["words"][6] = d["words"][6], d["words"][5]
    (tmp_path / "vocab.json").write_text(json.dumps(d))
    with pytest.raises(ConfigError, match="sha256"):
        Vocab.load(tmp_path / "vocab.json")


def test_vocab_order_is_deterministic():
    cmds = ["b a", "c a", "b"]
    assert Vocab.build(cmds).words[4:] == ["a", "b", "c"]  # by count, then alphabetically
    assert Vocab.build(list(reversed(cmds))).fingerprint == Vocab.build(cmds).fingerprint


def test_synthetic_features_encode_the_command():
    from v2c_data.synthetic.features import command_features, word_vector

    rng = np.random.default_rng(0)
    f = command_features("righthand carry cup", frames=9, dim=32, real_frames=6, rng=rng, noise=0.0, scale=1.0)
    # 6 real frames, 3 words: two frames per word, in order
    assert np.allclose(f[0], word_vector("righthand", 32)) and np.allclose(f[1], word_vector("righthand", 32))
    assert np.allclose(f[2], word_vector("carry", 32)) and np.allclose(f[3], word_vector("carry", 32))
    assert np.allclose(f[5], word_vector("cup", 32)) and not np.allclose(f[3], word_vector("cup", 32))
    assert np.allclose(f[6], f[8])  # padding frames: one constant vector
