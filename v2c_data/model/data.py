"""Training data from a dataset and its feature store: clips, captions, batches.

Features: :class:`FeatureTable` serves the ``(B, n, D)`` arrays of a fixed list of clips.
With ``in_memory="auto"`` (the default) it copies them once from the memory-mapped
shards into one contiguous array when that takes at most half the available RAM (IIT-V2C
at ResNet50: 7,700 × 30 × 2048 float32 = 1.9 GB), because random batches from one array
are a single gather; on a GPU the array then goes to GPU memory when it fits in a third of
the free memory, so an epoch moves nothing over PCIe. Otherwise each batch reads its
rows from the memory-mapped shards (``in_memory="no"`` forces that). float16 stores stay
float16 in memory and are widened per batch.

Captions: ``<bos> w1 … wk`` in, ``w1 … wk <eos>`` out, padded with ``<pad>`` to the
longest caption *of the batch* (no steps wasted on a global maximum length).

>>> import numpy as np
>>> from v2c_data.model.vocab import Vocab
>>> caps = Captions(Vocab.build(["a b", "c"]), ["a b", "c"])
>>> w_in, tgt = caps.batch(np.array([0, 1]))
>>> w_in.tolist(), tgt.tolist()
([[1, 4, 5], [1, 6, 0]], [[4, 5, 2], [6, 2, 0]])
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pyarrow.compute as pc
import torch

from ..annotations.proposed import proposed_mask, without_proposed
from ..dataset import Dataset
from ..errors import ConfigError, FeatureError
from ..features.store import FeatureStore
from .v2cnet import IGNORE_ACTION
from .vocab import BOS_ID, PAD_ID, Vocab


@dataclass
class ClipList:
    """The clips of one part of the data, in a fixed order (sorted by clip id)."""

    clip_ids: list[str]
    commands: list[str]
    actions: np.ndarray  # int64 class ids, IGNORE_ACTION where a clip has no label
    action_names: list[str | None]
    proposed_left_out: int = 0  # proposals nobody accepted that the part would otherwise hold (load_clips)

    def __len__(self) -> int:
        return len(self.clip_ids)

    def subset(self, idx: np.ndarray) -> "ClipList":
        idx = np.asarray(idx, dtype=np.int64)
        return ClipList(
            [self.clip_ids[i] for i in idx],
            [self.commands[i] for i in idx],
            self.actions[idx],
            [self.action_names[i] for i in idx],
        )


def load_clips(
    ds: Dataset, split: str | None, store: FeatureStore, need_features: bool = True
) -> tuple[ClipList, list[str]]:
    """Clips of ``split`` (all clips when None) that have features, and the ids that have none.

    A run's proposals that nobody accepted are no training or test data: left out, and
    counted in ``proposed_left_out`` (:mod:`v2c_data.annotations.proposed`).
    """
    table = ds.read("clips").select(["clip_id", "command", "split", "action", "action_id"])
    if split is not None:
        table = table.filter(pc.equal(table.column("split"), split))
    left_out = pc.sum(proposed_mask(ds, table).cast("int64")).as_py() or 0
    table, _ = without_proposed(ds, table)  # the proposals, and tracks nobody adjudicated (train says so)
    t = table.to_pydict()
    rows = list(range(table.num_rows))
    missing = [t["clip_id"][i] for i in rows if t["clip_id"][i] not in store]
    if need_features:
        rows = [i for i in rows if t["clip_id"][i] in store]
    rows.sort(key=lambda i: t["clip_id"][i])
    acts = np.array(
        [IGNORE_ACTION if t["action_id"][i] is None else int(t["action_id"][i]) for i in rows], dtype=np.int64
    )
    return ClipList(
        [t["clip_id"][i] for i in rows], [t["command"][i] for i in rows], acts, [t["action"][i] for i in rows], left_out
    ), missing


def class_names(ds: Dataset) -> list[str]:
    """Action class names by id (``class-<i>`` for an id actions.parquet leaves out)."""
    t = ds.read("actions").select(["action_id", "name"]).to_pydict()
    names = [f"class-{i}" for i in range(max(t["action_id"], default=-1) + 1)]
    for i, name in zip(t["action_id"], t["name"]):
        names[i] = name
    return names


def holdout_split(clips: ClipList, fraction: float, seed: int) -> tuple[ClipList, ClipList]:
    """Split ``clips`` into (train, held-out) with ``fraction`` held out, deterministically."""
    if not 0.0 < fraction < 1.0:
        raise ConfigError(f"validation fraction must be in (0, 1), not {fraction}")
    n = len(clips)
    k = int(round(n * fraction))
    if k < 1 or k >= n:
        raise ConfigError(f"cannot hold out {fraction:.0%} of {n} training clips; use --val test or --val none")
    perm = np.random.default_rng([seed, 7919]).permutation(n)
    return clips.subset(np.sort(perm[k:])), clips.subset(np.sort(perm[:k]))


class Captions:
    """Encoded, padded captions of a clip list; :meth:`batch` cuts them to the batch's length."""

    def __init__(self, vocab: Vocab, commands: list[str]):
        enc = [vocab.encode(c) for c in commands]  # words + <eos>
        self.lengths = np.array([len(e) for e in enc], dtype=np.int64)
        width = int(self.lengths.max()) if len(enc) else 1
        self.words_in = np.full((len(enc), width), PAD_ID, dtype=np.int64)
        self.targets = np.full((len(enc), width), PAD_ID, dtype=np.int64)
        for i, e in enumerate(enc):
            self.targets[i, : len(e)] = e
            self.words_in[i, 0] = BOS_ID
            self.words_in[i, 1 : len(e)] = e[:-1]

    def batch(self, idx: np.ndarray, device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """``(words_in, targets)`` as (B, L) long tensors, L = the batch's longest caption + 1."""
        L = int(self.lengths[idx].max())
        w = torch.from_numpy(self.words_in[idx, :L]).to(device, non_blocking=True)
        t = torch.from_numpy(self.targets[idx, :L]).to(device, non_blocking=True)
        return w, t


def _available_ram() -> int:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 0


class FeatureTable:
    """Features and masks of ``clip_ids`` (row ``i`` = ``clip_ids[i]``), served by :meth:`batch`."""

    def __init__(
        self, store: FeatureStore, clip_ids: list[str], in_memory: str = "auto", device: torch.device | str = "cpu"
    ):
        if in_memory not in ("auto", "yes", "no"):
            raise ConfigError(f"in_memory must be auto, yes or no, not {in_memory!r}")
        self.store, self.device = store, torch.device(device)
        self.frames, self.dim = store.frames, store.dim
        self._loc = [store._locate(c) for c in clip_ids]
        real = np.array([n for _, _, n in self._loc], dtype=np.int64)
        self.mask = torch.from_numpy(np.arange(store.frames)[None, :] < real[:, None])
        dtype = np.dtype(store.meta.get("dtype", "float32"))
        nbytes = len(clip_ids) * store.frames * store.dim * dtype.itemsize
        self.in_memory = in_memory == "yes" or (in_memory == "auto" and nbytes <= _available_ram() // 2)
        self.data: torch.Tensor | None = None
        if self.in_memory:
            arr = np.empty((len(clip_ids), store.frames, store.dim), dtype=dtype)
            by_shard: dict[int, list[tuple[int, int]]] = {}
            for i, (s, r, _) in enumerate(self._loc):
                by_shard.setdefault(s, []).append((i, r))
            for s, pairs in sorted(by_shard.items()):
                dst, rows = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
                order = np.argsort(rows)  # read each shard front to back
                arr[dst[order]] = store.shard(s)[rows[order]]
            data = torch.from_numpy(arr)
            if self.device.type == "cuda":
                free, _ = torch.cuda.mem_get_info(self.device)
                if nbytes <= free // 3:
                    data = data.to(self.device)
                else:
                    data = data.pin_memory()
            self.data = data
        self.mask = self.mask.to(self.device)

    @property
    def mode(self) -> str:
        if self.data is None:
            return "memory-mapped"
        return f"in memory ({'GPU' if self.data.device.type == 'cuda' else 'RAM'})"

    def __len__(self) -> int:
        return len(self._loc)

    def batch(self, idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """``(features (B, n, D) float32, mask (B, n) bool)`` on the table's device."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.data is not None:
            t = torch.from_numpy(idx).to(self.data.device)
            x = self.data.index_select(0, t)
        else:
            out = np.empty((len(idx), self.frames, self.dim), dtype=np.float32)
            for j, i in enumerate(idx):
                s, r, _ = self._loc[i]
                out[j] = self.store.shard(s)[r]
            x = torch.from_numpy(out)
        x = x.to(self.device, non_blocking=True).float()
        m = self.mask.index_select(0, torch.from_numpy(idx).to(self.mask.device))
        return x, m


def epoch_batches(n: int, batch_size: int, seed: int, epoch: int, shuffle: bool = True) -> list[np.ndarray]:
    """Index batches of one epoch: a permutation that depends only on (seed, epoch).

    So a resumed run sees the same batches as an uninterrupted one without saving a
    data-order state. The last batch may be smaller.

    >>> [b.tolist() for b in epoch_batches(5, 2, seed=0, epoch=1, shuffle=False)]
    [[0, 1], [2, 3], [4]]
    """
    if batch_size < 1:
        raise ConfigError(f"batch size must be at least 1, not {batch_size}")
    order = np.random.default_rng([seed, epoch]).permutation(n) if shuffle else np.arange(n)
    return [order[i : i + batch_size] for i in range(0, n, batch_size)]


def check_store(store: FeatureStore, frames: int, dim: int) -> None:
    if (store.frames, store.dim) != (frames, dim):
        raise FeatureError(
            f"{store.dir}: features are ({store.frames}, {store.dim}) per clip, the run was "
            f"trained on ({frames}, {dim})"
        )
