"""V2CNet: a classification branch (TCN) and a translation branch (2-layer RNN), one loss.

Both branches read the same ``(B, n, D)`` frame features.

**Classification branch.** Three temporal convolutions (2048, 1024, 512 filters by
default), each followed by ReLU and a temporal max-pool (size 2, stride 2), then a fully
connected layer of 256 units with ReLU, then an output layer over the action classes.

**Translation branch** (S2VT-style stacking, as in the paper's figure: "the first layer
encodes the frame features, the second reads the first layer's hidden states with the
word embeddings")::

    step         1 … n (encoding)            n+1 … n+L (decoding)
    layer 1 in   frame features x_t          a padding frame (zero vector)
    layer 2 in   [h1_t ; emb(<pad>) = 0]     [h1_t ; emb(previous word)], <bos> first
    output       —                           word logits (target: the words, then <eos>)

Training is teacher forcing over the whole ``n + L`` sequence in one call per layer
(cuDNN on GPU, oneDNN on CPU): there is no Python loop over time. Only decoding steps
word by word, because each input is the previous output.

Choices where the paper is silent or ambiguous (also in ``docs/reproduce.md``):

- *TCN kernel*: 3, "same" padding; max-pool 2/2 with ceil, so 30 frames → 15 → 8 → 4;
  the pooled map is flattened (time × channels) into the FC layer, keeping the order of
  events (take vs. place is the same picture in reverse).
- *Convolution as GEMM*: each temporal convolution is computed as an im2col matrix
  product (``unfold`` + ``linear``) on ``(B, T, C)`` tensors; identical to ``Conv1d``
  (the weights have Conv1d's layout) but about twice as fast on CPU.
- *Padded frames*: the store keeps the CNN features of the mean-colour padding frames,
  as the paper feeds them; by default both branches read them as they are. With
  ``mask_frames`` they are zeroed first, which makes them identical to the padding frames
  the first layer reads while decoding.
- *Word input*: a learned embedding (``embed`` units, default = hidden); ``<pad>`` embeds
  to zero and is the "padding word" of the encoding steps. ``word_input="onehot"``: the
  fixed one-hot vector of the word instead (``embed`` = vocabulary size, not trained).
- *First hidden state*: both layers start from a state drawn once, at construction, from
  U[-``init_range``, ``init_range``] (the paper: 0.1) with the seeded torch RNG, the same
  for every clip, saved in the checkpoint (buffers ``h0_1``, ``h0_2``, and ``c0_*`` for an
  LSTM); it is drawn after every weight, so the weights are those of ``init_state="zeros"``.
- *Last pooling*: a max-pool after every convolution, the third included (30 frames → 4
  steps); the paper's prose and equations read differently here, and ``pool_last=False``
  leaves out the pool after the last one, so the FC layer sees 8 steps.
- *Loss*: mean cross-entropy over real word positions (``<pad>`` targets carry no loss)
  plus mean cross-entropy over clips with an action label (L = L_cls + L_trans).
- *Mixed precision*: on GPU the convolutions and linear layers run under autocast; the
  cuDNN RNNs run in float32 (cuDNN RNN support for bfloat16 varies by version). On CPU
  (``amp="auto"`` on CPUs with AMX/AVX512-BF16, or ``amp="on"``) autocast also covers the
  oneDNN LSTM (bfloat16).

>>> import torch
>>> cfg = ModelConfig(feature_dim=16, frames=6, vocab_size=10, num_classes=3, hidden=8, embed=8,
...                   tcn_channels=(8, 8, 4), fc=8)
>>> m = V2CNet(cfg)
>>> out = m(torch.zeros(2, 6, 16), torch.ones(2, 6, dtype=torch.bool), torch.ones(2, 4, dtype=torch.long))
>>> tuple(out.word_logits.shape), tuple(out.action_logits.shape)
((2, 4, 10), (2, 3))
>>> V2CNet(ModelConfig(16, 6, 10, classifier=False, hidden=8, embed=8)).classifier is None  # EDNet
True
>>> bool(m.h0_1.abs().max() <= 0.1), [k for k, _ in m.named_buffers()]  # the first hidden state, U[-0.1, 0.1]
(True, ['h0_1', 'c0_1', 'h0_2', 'c0_2'])
>>> [k for k, _ in V2CNet(ModelConfig(16, 6, 10, classifier=False, init_state="zeros")).named_buffers()]
[]
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from ..constants import INIT_STATE_CHOICES, RNN_CHOICES, WORD_INPUT_CHOICES
from ..errors import ConfigError
from .vocab import BOS_ID, EOS_ID, PAD_ID

IGNORE_ACTION = -100  # action target of a clip without an action label (no L_cls)

#: What runs made before a setting existed did, so their checkpoints load unchanged.
BEFORE_SETTING: dict[str, Any] = {"init_state": "zeros", "word_input": "embedding", "pool_last": True}


def config_to_json(config: Any) -> dict[str, Any]:
    """A config dataclass (:class:`ModelConfig`, ``TrainConfig``) as JSON: its fields, with
    the ``tcn_channels`` tuple as a list.

    >>> config_to_json(ModelConfig(feature_dim=8, frames=4, vocab_size=10, num_classes=2))["tcn_channels"]
    [2048, 1024, 512]
    """
    d = asdict(config)
    d["tcn_channels"] = list(config.tcn_channels)
    return d


def config_from_json(cls: type, d: dict[str, Any], before: dict[str, Any]) -> Any:
    """The ``cls`` config that :func:`config_to_json` wrote as ``d``: a field ``d`` lacks
    (written before that field existed) takes its value in ``before``, else the default;
    keys that are no field of ``cls`` are ignored.

    >>> d = {"feature_dim": 8, "frames": 4, "vocab_size": 10, "num_classes": 2, "tcn_channels": [4]}
    >>> c = config_from_json(ModelConfig, d, BEFORE_SETTING)
    >>> c.tcn_channels, c.init_state
    ((4,), 'zeros')
    """
    known = {f.name for f in fields(cls)}
    d = {**{k: v for k, v in before.items() if k not in d}, **d}
    return cls(**{k: (tuple(v) if k == "tcn_channels" else v) for k, v in d.items() if k in known})


@dataclass(frozen=True)
class ModelConfig:
    """Everything that fixes the shapes and the math of a model; saved in every checkpoint.

    ``classifier=False`` gives EDNet (the translation branch alone). ``num_classes`` is
    the number of action classes (ignored by EDNet).
    """

    feature_dim: int
    frames: int
    vocab_size: int
    num_classes: int = 0
    classifier: bool = True
    rnn: str = "lstm"
    hidden: int = 512
    embed: int = 512
    tcn_channels: tuple[int, ...] = (2048, 1024, 512)
    tcn_kernel: int = 3
    fc: int = 256
    dropout: float = 0.0
    mask_frames: bool = False
    normalize: bool = False  # standardise features with training-set statistics (buffers in the model)
    init_state: str = "uniform"  # first hidden state of both RNN layers: U[-init_range, init_range] or zeros
    init_range: float = 0.1
    word_input: str = "embedding"  # or "onehot": fixed one-hot word vectors (embed = vocab_size)
    pool_last: bool = True  # max-pool after the last temporal convolution too

    def __post_init__(self) -> None:
        object.__setattr__(self, "tcn_channels", tuple(int(c) for c in self.tcn_channels))
        if self.word_input not in WORD_INPUT_CHOICES:
            raise ConfigError(f"word input must be one of {', '.join(WORD_INPUT_CHOICES)}, not {self.word_input!r}")
        if self.word_input == "onehot":  # the word vector is the one-hot vector: as wide as the vocabulary
            object.__setattr__(self, "embed", int(self.vocab_size))
        if self.init_state not in INIT_STATE_CHOICES:
            raise ConfigError(f"init state must be one of {', '.join(INIT_STATE_CHOICES)}, not {self.init_state!r}")
        if not self.init_range > 0:
            raise ConfigError(f"init range must be positive, not {self.init_range}")
        if self.rnn not in RNN_CHOICES:
            raise ConfigError(f"rnn must be lstm or gru, not {self.rnn!r}")
        if self.tcn_kernel < 1 or self.tcn_kernel % 2 == 0:
            raise ConfigError(f"tcn kernel must be a positive odd number, not {self.tcn_kernel}")
        for k in ("feature_dim", "frames", "vocab_size", "hidden", "embed", "fc"):
            if int(getattr(self, k)) < 1:
                raise ConfigError(f"model {k} must be at least 1")
        if self.classifier and (self.num_classes < 1 or not self.tcn_channels):
            raise ConfigError("V2CNet needs action classes and TCN channels (run tag-actions, or use --no-classifier)")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout must be in [0, 1), not {self.dropout}")

    @property
    def name(self) -> str:
        return "V2CNet" if self.classifier else "EDNet"

    def to_json(self) -> dict[str, Any]:
        return config_to_json(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "ModelConfig":
        """The settings of ``to_json``; a setting missing from an older run takes the value
        that run was trained with (:data:`BEFORE_SETTING`), not today's default."""
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise ConfigError(f"unknown model settings {', '.join(unknown)} (written by a newer v2c-data?)")
        return config_from_json(cls, d, BEFORE_SETTING)


class ModelOutput(NamedTuple):
    word_logits: torch.Tensor  # (B, L, V): logits of word j given the words before it
    action_logits: torch.Tensor | None  # (B, C), None for EDNet


class TemporalConv(nn.Module):
    """A 1-D convolution over time on ``(B, T, C)`` tensors, "same" padding, via im2col + GEMM.

    ``weight`` has the layout of ``nn.Conv1d`` (out, in, kernel), so the result equals
    ``nn.Conv1d(in, out, kernel, padding=kernel // 2)`` applied to ``x.transpose(1, 2)``.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel: int):
        super().__init__()
        self.kernel = kernel
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, kernel))
        self.bias = nn.Parameter(torch.empty(out_channels))
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))  # Conv1d's default init
        bound = 1 / math.sqrt(in_channels * kernel)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, c = x.shape
        w = self.weight.reshape(self.weight.shape[0], -1)  # (out, in*k), index in*k + j
        if self.kernel == 1:
            return F.linear(x, w, self.bias)
        p = self.kernel // 2
        cols = F.pad(x, (0, 0, p, p)).unfold(1, self.kernel, 1)  # (B, T, C, k)
        return F.linear(cols.reshape(b, t, c * self.kernel), w, self.bias)


def _pool_time(x: torch.Tensor) -> torch.Tensor:
    """Max-pool size 2, stride 2 over the time axis of ``(B, T, C)`` (ceil: a lone last step is kept)."""
    b, t, c = x.shape
    if t % 2:
        x = torch.cat([x, x[:, -1:]], 1)
    return x.view(b, (t + 1) // 2, 2, c).amax(2)


def pooled_length(frames: int, pools: int) -> int:
    """Time steps left after ``pools`` max-pools of size 2, stride 2, ceil (30, 3 → 4)."""
    for _ in range(pools):
        frames = (frames + 1) // 2
    return frames


class TCN(nn.Module):
    """Classification branch: temporal convs (ReLU + max-pool each), FC + ReLU, output layer."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        chans = (cfg.feature_dim,) + cfg.tcn_channels
        self.convs = nn.ModuleList(TemporalConv(a, b, cfg.tcn_kernel) for a, b in zip(chans[:-1], chans[1:]))
        # pool_last off: no max-pool after the last convolution (30 frames → 15 → 8 → 8)
        self.pools = len(self.convs) - (0 if cfg.pool_last else 1)
        self.fc = nn.Linear(pooled_length(cfg.frames, self.pools) * chans[-1], cfg.fc)
        self.out = nn.Linear(cfg.fc, cfg.num_classes)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, conv in enumerate(self.convs):
            x = F.relu(conv(x))
            if i < self.pools:
                x = _pool_time(x)
        return self.out(self.drop(F.relu(self.fc(x.flatten(1)))))


def _rnn(kind: str, inp: int, hidden: int) -> nn.RNNBase:
    return (nn.LSTM if kind == "lstm" else nn.GRU)(inp, hidden, batch_first=True)


State = Any  # (h, c) for an LSTM, h for a GRU; each (1, B, H)


def _state_select(state: State, idx: torch.Tensor) -> State:
    if isinstance(state, tuple):
        return tuple(s.index_select(1, idx) for s in state)
    return state.index_select(1, idx)


class V2CNet(nn.Module):
    """V2CNet (``cfg.classifier``) or EDNet. See the module docstring for the data flow."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.classifier = TCN(cfg) if cfg.classifier else None
        self.rnn1 = _rnn(cfg.rnn, cfg.feature_dim, cfg.hidden)
        self.rnn2 = _rnn(cfg.rnn, cfg.hidden + cfg.embed, cfg.hidden)
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed, padding_idx=PAD_ID)
        self.out = nn.Linear(cfg.hidden, cfg.vocab_size)
        self.drop = nn.Dropout(cfg.dropout)
        if cfg.normalize:  # set by the trainer from the training features; saved in checkpoints
            self.register_buffer("feat_mean", torch.zeros(cfg.feature_dim))
            self.register_buffer("feat_std", torch.ones(cfg.feature_dim))
        if cfg.word_input == "onehot":  # fixed, not learned: row w is the one-hot vector of w (<pad>: zeros)
            with torch.no_grad():
                self.embed.weight.copy_(torch.eye(cfg.vocab_size))
                self.embed.weight[PAD_ID] = 0.0
            self.embed.weight.requires_grad_(False)
        if cfg.init_state == "uniform":
            # drawn last, from the seeded torch RNG, so the weights above are the same as with zeros
            r = cfg.init_range
            for name in self.state_names():
                self.register_buffer(name, torch.empty(1, 1, cfg.hidden).uniform_(-r, r))

    def state_names(self) -> list[str]:
        """Buffer names of the first hidden state: ``h0_1``, ``h0_2`` (+ ``c0_1``, ``c0_2`` for an LSTM)."""
        cells = ("h0", "c0") if self.cfg.rnn == "lstm" else ("h0",)
        return [f"{c}_{layer}" for layer in (1, 2) for c in cells]

    def initial_state(self, layer: int, batch: int) -> State:
        """The first hidden state of RNN ``layer`` (1 or 2) for ``batch`` clips; None (zeros) with
        ``init_state="zeros"``. The same drawn vector for every clip and at every use."""
        if self.cfg.init_state != "uniform":
            return None
        h = getattr(self, f"h0_{layer}").expand(1, batch, -1).contiguous()
        if self.cfg.rnn == "lstm":
            return h, getattr(self, f"c0_{layer}").expand(1, batch, -1).contiguous()
        return h

    # -- helpers ------------------------------------------------------------------
    def _inputs(self, feats: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        if feats.dim() != 3 or feats.shape[1:] != (self.cfg.frames, self.cfg.feature_dim):
            raise ConfigError(
                f"features of shape {tuple(feats.shape)}, the model expects "
                f"(batch, {self.cfg.frames}, {self.cfg.feature_dim})"
            )
        x = feats.float()
        if self.cfg.normalize:
            x = (x - self.feat_mean) / self.feat_std
        if self.cfg.mask_frames and mask is not None:
            x = x * mask.to(x.dtype).unsqueeze(-1)
        return self.drop(x)

    def _run(self, rnn: nn.RNNBase, x: torch.Tensor, state: State = None) -> tuple[torch.Tensor, State]:
        if x.device.type == "cuda":  # cuDNN RNNs in float32 even under autocast (module docstring)
            with torch.autocast(device_type="cuda", enabled=False):
                return rnn(x.float(), state)
        if state is not None and x.dtype != torch.float32:  # CPU autocast: the state in the input's dtype
            state = tuple(s.to(x.dtype) for s in state) if isinstance(state, tuple) else state.to(x.dtype)
        return rnn(x, state)  # CPU: oneDNN runs the LSTM in bfloat16 under CPU autocast

    def _layer1(self, x: torch.Tensor, decode_steps: int) -> torch.Tensor:
        """Layer-1 outputs over the frames and then ``decode_steps`` padding frames."""
        b = x.shape[0]
        h1, _ = self._run(
            self.rnn1, torch.cat([x, x.new_zeros(b, decode_steps, x.shape[2])], 1), self.initial_state(1, b)
        )
        return h1

    def _encode2(self, h1_frames: torch.Tensor) -> State:
        b, n, _ = h1_frames.shape
        pad_words = h1_frames.new_zeros(b, n, self.cfg.embed)  # emb(<pad>) is zero
        _, state = self._run(self.rnn2, torch.cat([h1_frames, pad_words], -1), self.initial_state(2, b))
        return state

    # -- training -----------------------------------------------------------------
    def forward(self, feats: torch.Tensor, mask: torch.Tensor | None, words_in: torch.Tensor) -> ModelOutput:
        """Teacher-forced logits.

        ``feats`` (B, n, D); ``mask`` (B, n) True for real frames; ``words_in`` (B, L):
        ``<bos>`` then the command's words, ``<pad>`` after. ``word_logits[:, j]`` predicts
        the word after ``words_in[:, :j+1]`` (the last real one predicts ``<eos>``).
        """
        x = self._inputs(feats, mask)
        b, n, _ = x.shape
        L = words_in.shape[1]
        h1 = self._layer1(x, L)
        words = torch.cat([words_in.new_full((b, n), PAD_ID), words_in], 1)
        h2, _ = self._run(self.rnn2, torch.cat([h1, self.embed(words).to(h1.dtype)], -1), self.initial_state(2, b))
        logits = self.out(self.drop(h2[:, n:]))
        action = self.classifier(x) if self.classifier is not None else None
        return ModelOutput(logits, action)

    # -- inference ----------------------------------------------------------------
    @torch.no_grad()
    def classify(self, feats: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor | None:
        """Action-class probabilities (B, C), or None for EDNet."""
        if self.classifier is None:
            return None
        return torch.softmax(self.classifier(self._inputs(feats, mask)).float(), -1)

    @torch.no_grad()
    def greedy(self, feats: torch.Tensor, mask: torch.Tensor | None, max_len: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Greedy decoding: ``(tokens (B, max_len), log-prob (B,))``; ``<pad>`` after ``<eos>``."""
        x = self._inputs(feats, mask)
        b, n, _ = x.shape
        h1 = self._layer1(x, max_len)
        state = self._encode2(h1[:, :n])
        tok = x.new_full((b,), BOS_ID, dtype=torch.long)
        done = torch.zeros(b, dtype=torch.bool, device=x.device)
        out = x.new_full((b, max_len), PAD_ID, dtype=torch.long)
        score = x.new_zeros(b)
        for j in range(max_len):
            inp = torch.cat([h1[:, n + j : n + j + 1], self.embed(tok).unsqueeze(1).to(h1.dtype)], -1)
            h2, state = self._run(self.rnn2, inp, state)
            logp = torch.log_softmax(self.out(h2[:, 0]).float(), -1)
            lp, nxt = logp.max(-1)
            nxt = torch.where(done, torch.full_like(nxt, PAD_ID), nxt)
            score = score + torch.where(done, torch.zeros_like(lp), lp)
            out[:, j] = nxt
            done = done | (nxt == EOS_ID)
            tok = nxt
            if bool(done.all()):
                break
        return out, score

    @torch.no_grad()
    def beam_search(
        self, feats: torch.Tensor, mask: torch.Tensor | None, max_len: int, beam: int = 5, length_penalty: float = 0.0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Beam search: the best of ``beam`` hypotheses per clip by log-prob / length**penalty.

        Returns ``(tokens (B, max_len), score (B,))``. ``beam=1`` equals :meth:`greedy`.
        """
        if beam < 1:
            raise ConfigError(f"beam must be at least 1, not {beam}")
        x = self._inputs(feats, mask)
        b, n, _ = x.shape
        k, dev = beam, x.device
        h1 = self._layer1(x, max_len).repeat_interleave(k, 0)  # (B*K, n+max_len, H)
        state = self._encode2(h1[:, :n])
        scores = x.new_full((b, k), float("-inf"))
        scores[:, 0] = 0.0  # one live hypothesis at the start
        tokens = x.new_full((b, k, max_len), PAD_ID, dtype=torch.long)
        lengths = torch.zeros(b, k, device=dev)
        done = torch.zeros(b, k, dtype=torch.bool, device=dev)
        tok = x.new_full((b * k,), BOS_ID, dtype=torch.long)
        base = (torch.arange(b, device=dev) * k).unsqueeze(1)
        for j in range(max_len):
            inp = torch.cat([h1[:, n + j : n + j + 1], self.embed(tok).unsqueeze(1).to(h1.dtype)], -1)
            h2, state = self._run(self.rnn2, inp, state)
            logp = torch.log_softmax(self.out(h2[:, 0]).float(), -1).view(b, k, -1)
            v = logp.shape[-1]
            # a finished hypothesis continues only with <pad>, at no cost
            fin = torch.full_like(logp, float("-inf"))
            fin[..., PAD_ID] = 0.0
            logp = torch.where(done.unsqueeze(-1), fin, logp)
            cand = (scores.unsqueeze(-1) + logp).view(b, k * v)
            top, idx = cand.topk(k, -1)
            src, word = idx // v, idx % v
            tokens = tokens.gather(1, src.unsqueeze(-1).expand(-1, -1, max_len)).clone()
            tokens[:, :, j] = word
            prev_done = done.gather(1, src)
            lengths = lengths.gather(1, src) + (~prev_done).float()
            done = prev_done | (word == EOS_ID)
            scores = top
            state = _state_select(state, (base + src).view(-1))
            tok = word.view(-1)
            if bool(done.all()):
                break
        final = scores / lengths.clamp(min=1) ** length_penalty if length_penalty else scores
        best = final.argmax(-1)
        pick = best.view(b, 1, 1).expand(-1, 1, max_len)
        return tokens.gather(1, pick).squeeze(1), scores.gather(1, best.view(b, 1)).squeeze(1)


def v2c_loss(
    out: ModelOutput, targets: torch.Tensor, actions: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(L, L_trans, L_cls)`` with L = L_cls + L_trans.

    ``targets`` (B, L) are the words then ``<eos>``, ``<pad>`` after (no loss); ``actions``
    (B,) hold class ids, :data:`IGNORE_ACTION` for clips without a label. EDNet's L_cls is 0.
    """
    v = out.word_logits.shape[-1]
    trans = F.cross_entropy(out.word_logits.reshape(-1, v).float(), targets.reshape(-1), ignore_index=PAD_ID)
    cls = trans.new_zeros(())
    if out.action_logits is not None and actions is not None:
        # mean over labelled clips, without a host sync; 0 when a batch has none
        n = (actions != IGNORE_ACTION).sum().clamp(min=1)
        cls = F.cross_entropy(out.action_logits.float(), actions, ignore_index=IGNORE_ACTION, reduction="sum") / n
    return trans + cls, trans, cls
