"""A slow reference V2CNet in the style of the public V2C code, for the training benchmark.

Same model, same math as :class:`v2c_data.model.v2cnet.V2CNet` (weights can be copied
across with :func:`reference_from`, and the loss then agrees to float precision), but
written the way public video-captioning code of the time is:

- ``nn.LSTMCell`` / ``nn.GRUCell`` stepped in a Python loop over all ``n + L`` time
  steps for both layers, feeding one frame / one word per step;
- the output layer and the loss evaluated per step inside that loop;
- captions padded to one global maximum length, not to the batch's longest;
- the TCN as ``nn.Conv1d`` on channel-first tensors with ``nn.MaxPool1d``;
- features loaded clip by clip in a ``torch.utils.data.Dataset`` and stacked by the
  default collate function.

Not for training models: only for measuring what the batched implementation saves.
"""

from __future__ import annotations

import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader
from torch.utils.data import Dataset as TorchDataset

from ..features.store import FeatureStore
from .v2cnet import IGNORE_ACTION, ModelConfig, V2CNet, pooled_length
from .vocab import BOS_ID, PAD_ID, Vocab


class ReferenceV2CNet(nn.Module):
    """Per-step reference of V2CNet / EDNet (see the module docstring)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        cell = nn.LSTMCell if cfg.rnn == "lstm" else nn.GRUCell
        self.cell1 = cell(cfg.feature_dim, cfg.hidden)
        self.cell2 = cell(cfg.hidden + cfg.embed, cfg.hidden)
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed, padding_idx=PAD_ID)
        self.out = nn.Linear(cfg.hidden, cfg.vocab_size)
        self.convs: nn.ModuleList | None = None
        if cfg.classifier:
            chans = (cfg.feature_dim,) + cfg.tcn_channels
            self.convs = nn.ModuleList(
                nn.Conv1d(a, b, cfg.tcn_kernel, padding=cfg.tcn_kernel // 2) for a, b in zip(chans[:-1], chans[1:])
            )
            self.pool = nn.MaxPool1d(2, 2, ceil_mode=True)
            self.pools = len(self.convs) - (0 if cfg.pool_last else 1)
            self.fc = nn.Linear(pooled_length(cfg.frames, self.pools) * chans[-1], cfg.fc)
            self.cls_out = nn.Linear(cfg.fc, cfg.num_classes)
        # the first hidden state (copied from the model by reference_from); zeros without
        self.first = nn.ParameterDict() if cfg.init_state == "uniform" else None
        if self.first is not None:
            names = ("h0_1", "c0_1", "h0_2", "c0_2") if cfg.rnn == "lstm" else ("h0_1", "h0_2")
            for name in names:
                self.first[name] = nn.Parameter(torch.zeros(cfg.hidden), requires_grad=False)

    def _first_state(self, layer: int, like: torch.Tensor):
        b, hdim = like.shape[0], self.cfg.hidden
        if self.first is None:
            h = like.new_zeros(b, hdim)
            return (h, h.clone()) if self.cfg.rnn == "lstm" else h
        h = self.first[f"h0_{layer}"].expand(b, hdim)
        return (h, self.first[f"c0_{layer}"].expand(b, hdim)) if self.cfg.rnn == "lstm" else h

    def _step(self, cell: nn.Module, x: torch.Tensor, state):
        if self.cfg.rnn == "lstm":
            h, c = cell(x, state)
            return h, (h, c)
        h = cell(x, state)
        return h, h

    def loss(
        self, feats: torch.Tensor, mask: torch.Tensor, captions: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """L_trans + L_cls for ``captions`` (B, T) = words, ``<eos>``, ``<pad>``… (fixed T)."""
        b, n, d = feats.shape
        x = feats * mask.unsqueeze(-1).float() if self.cfg.mask_frames else feats
        s1, s2 = self._first_state(1, x), self._first_state(2, x)
        pad_word = x.new_zeros(b, self.cfg.embed)
        for t in range(n):  # encoding: one frame per step, the padding word for layer 2
            h1, s1 = self._step(self.cell1, x[:, t], s1)
            _, s2 = self._step(self.cell2, torch.cat([h1, pad_word], 1), s2)
        zero_frame = x.new_zeros(b, d)
        prev = torch.full((b,), BOS_ID, dtype=torch.long, device=x.device)
        total = x.new_zeros(())
        count = x.new_zeros(())
        for t in range(captions.shape[1]):  # decoding: one word per step, loss per step
            h1, s1 = self._step(self.cell1, zero_frame, s1)
            h2, s2 = self._step(self.cell2, torch.cat([h1, self.embed(prev)], 1), s2)
            logits = self.out(h2)
            target = captions[:, t]
            keep = (target != PAD_ID).float()
            total = total + (F.cross_entropy(logits, target, reduction="none") * keep).sum()
            count = count + keep.sum()
            prev = target
        loss = total / count.clamp(min=1)
        if self.convs is not None:
            y = x.transpose(1, 2)
            for i, conv in enumerate(self.convs):
                y = F.relu(conv(y))
                y = self.pool(y) if i < self.pools else y
            y = y.transpose(1, 2).flatten(1)  # (time, channels) order, as V2CNet flattens
            logits = self.cls_out(F.relu(self.fc(y)))
            lab = actions != IGNORE_ACTION
            loss = loss + F.cross_entropy(
                logits, actions, ignore_index=IGNORE_ACTION, reduction="sum"
            ) / lab.sum().clamp(min=1)
        return loss


def reference_from(model: V2CNet) -> ReferenceV2CNet:
    """A reference model with ``model``'s weights (for checking that both compute the same)."""
    ref = ReferenceV2CNet(model.cfg)
    with torch.no_grad():
        for cell, rnn in ((ref.cell1, model.rnn1), (ref.cell2, model.rnn2)):
            cell.weight_ih.copy_(rnn.weight_ih_l0)
            cell.weight_hh.copy_(rnn.weight_hh_l0)
            cell.bias_ih.copy_(rnn.bias_ih_l0)
            cell.bias_hh.copy_(rnn.bias_hh_l0)
        ref.embed.weight.copy_(model.embed.weight)
        if ref.first is not None:
            for name in ref.first:
                ref.first[name].copy_(getattr(model, name).reshape(-1))
        ref.out.load_state_dict(model.out.state_dict())
        if ref.convs is not None and model.classifier is not None:
            for conv, tconv in zip(ref.convs, model.classifier.convs):
                conv.weight.copy_(tconv.weight)
                conv.bias.copy_(tconv.bias)
            ref.fc.load_state_dict(model.classifier.fc.state_dict())
            ref.cls_out.load_state_dict(model.classifier.out.state_dict())
    return ref


class ClipFeatures(TorchDataset):
    """Public-style data: one clip per ``__getitem__``, read from the store, caption padded to ``max_len``."""

    def __init__(
        self,
        store: FeatureStore,
        clip_ids: list[str],
        commands: list[str],
        actions: np.ndarray,
        vocab: Vocab,
        max_len: int,
    ):
        self.store, self.ids, self.actions = store, clip_ids, actions
        self.caps = []
        for c in commands:
            e = vocab.encode(c)[:max_len]
            self.caps.append(e + [PAD_ID] * (max_len - len(e)))

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, i: int):
        feats, mask = self.store.get(self.ids[i])
        return (
            torch.from_numpy(np.array(feats)),
            torch.from_numpy(mask),
            torch.tensor(self.caps[i]),
            torch.tensor(int(self.actions[i])),
        )


def reference_train(
    model: ReferenceV2CNet,
    data: ClipFeatures,
    batch_size: int,
    lr: float = 1e-4,
    seed: int = 0,
    max_batches: int | None = None,
    device: str = "cpu",
    opt: torch.optim.Optimizer | None = None,
) -> tuple[float, int]:
    """Train the reference for (up to ``max_batches`` batches of) one epoch; ``(seconds, batches)``."""
    torch.manual_seed(seed)
    opt = opt or torch.optim.Adam(model.parameters(), lr=lr)
    loader = DataLoader(data, batch_size=batch_size, shuffle=True, num_workers=0)
    model.train()
    t0 = time.perf_counter()
    done = 0
    for feats, mask, caps, acts in loader:
        feats, mask, caps, acts = feats.to(device), mask.to(device), caps.to(device), acts.to(device)
        loss = model.loss(feats, mask, caps, acts)
        opt.zero_grad()
        loss.backward()
        opt.step()
        done += 1
        if max_batches is not None and done >= max_batches:
            break
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return time.perf_counter() - t0, done
