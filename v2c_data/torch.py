"""The dataset as a ``torch.utils.data.Dataset``: the data path of the trainer, for your own models.

:class:`ClipDataset` serves the clips of one split (sorted by clip id) that have features
in a feature store. An item is a dict::

    clip_id   str
    command   str                       the annotated command
    tokens    (k+1,) int64              the command's word ids + <eos> (see :class:`Vocab`)
    action    () int64                  action class id, -100 when the clip has none
    features  (n, D) float32            the store's features (padded rows as stored: see mask)
    mask      (n,) bool                 True for real frames
    frames    (n, H, W, 3) uint8 BGR    only with ``frames=True``: n frames sampled
                                        uniformly from the clip file, mean-colour padded

:func:`collate` stacks items into a batch and pads the captions the way the trainer does
(``words_in`` = ``<bos> w1 … wk``, ``targets`` = ``w1 … wk <eos>``, both padded with
``<pad>`` to the longest caption of the batch). A DataLoader over a ClipDataset fetches
whole batches with one gather (``__getitems__``), so it is as fast as the trainer's loop.

Train your own model on it::

    from torch.utils.data import DataLoader
    from v2c_data.torch import ClipDataset, collate
    train = ClipDataset("mydata", features="resnet50", split="train")
    test = ClipDataset("mydata", features="resnet50", split="test", vocab=train.vocab)
    model = MyModel(train.store.frames, train.feature_dim, len(train.vocab), len(train.classes))
    opt = torch.optim.Adam(model.parameters(), 1e-4)
    for batch in DataLoader(train, batch_size=16, shuffle=True, collate_fn=collate):
        loss = model.loss(batch["features"], batch["mask"], batch["words_in"], batch["targets"], batch["actions"])
        opt.zero_grad(); loss.backward(); opt.step()

>>> import tempfile
>>> from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features
>>> ds = make_command_dataset(tempfile.mkdtemp() + "/d", n_train=8, n_test=2)
>>> _ = write_synthetic_features(ds, "synth", frames=6, dim=4)
>>> data = ClipDataset(ds, features="synth", split="train")
>>> len(data), data[0]["features"].shape
(8, torch.Size([6, 4]))
>>> b = collate([data[0], data[1]])
>>> b["features"].shape, b["words_in"].shape[0], b["actions"].dtype
(torch.Size([2, 6, 4]), 2, torch.int64)
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np
import torch

from .dataset import Dataset
from .errors import ConfigError, VideoError
from .features.store import FeatureStore, open_features
from .model.data import Captions, ClipList, FeatureTable, class_names, load_clips
from .model.vocab import BOS_ID, PAD_ID, Vocab
from .sampling import IMAGENET_MEAN_BGR, mean_frame, sample_frame_indices
from .video.reader import iter_frames

__all__ = ["ClipDataset", "collate", "read_clip_frames"]


class ClipDataset(torch.utils.data.Dataset):
    """Clips of ``split`` (None: all) of a dataset with their features, captions and actions.

    ``features``: the feature set (``features/<name>/``); clips without features are left
    out (``missing`` lists them). ``vocab``: the word ids (default: built from this split's
    commands; pass the training set's vocabulary to a test set). ``frames``: also read n
    frames per clip from the clip files that ``segment --write-clips`` wrote
    (``n_frames``, default the store's n). ``in_memory``/``device``: as
    :class:`~v2c_data.model.data.FeatureTable` (``"no"`` by default: memory-mapped reads,
    which DataLoader workers share for free).
    """

    def __init__(
        self,
        dataset: Dataset | str | os.PathLike,
        features: str,
        split: str | None = "train",
        *,
        vocab: Vocab | None = None,
        min_count: int = 1,
        frames: bool = False,
        n_frames: int | None = None,
        mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR,
        in_memory: str = "no",
        device: torch.device | str = "cpu",
    ):
        ds = Dataset.coerce(dataset)
        store = open_features(ds, features)
        clips, self.missing = load_clips(ds, split, store)
        if not len(clips):
            raise ConfigError(f"{ds.root}: no {split or 'any'} clips with features in features/{store.dir.name}")
        vocab = vocab or Vocab.build(clips.commands, min_count)
        self._bind(clips, store, vocab, in_memory, device)
        self.dataset, self.split = ds, split
        self.classes = class_names(ds)
        self.frames = frames
        self.n_frames = int(n_frames or store.frames)
        self.mean_bgr = tuple(mean_bgr)
        self._clip_files: dict[str, tuple[str | None, int | None]] = {}
        if frames:
            t = ds.read("clips").select(["clip_id", "clip_path", "clip_frames"]).to_pydict()
            self._clip_files = {c: (p, n) for c, p, n in zip(t["clip_id"], t["clip_path"], t["clip_frames"])}

    @classmethod
    def from_clips(
        cls,
        clips: ClipList,
        store: FeatureStore,
        vocab: Vocab,
        device: torch.device | str = "cpu",
        in_memory: str = "auto",
    ) -> "ClipDataset":
        """A ClipDataset over an already chosen clip list (what the trainer does after its holdout)."""
        self = cls.__new__(cls)
        self._bind(clips, store, vocab, in_memory, device)
        self.dataset, self.split, self.classes, self.missing = None, None, [], []
        self.frames, self.n_frames, self.mean_bgr, self._clip_files = False, store.frames, IMAGENET_MEAN_BGR, {}
        return self

    def _bind(
        self, clips: ClipList, store: FeatureStore, vocab: Vocab, in_memory: str, device: torch.device | str
    ) -> None:
        self.clips, self.store, self.vocab = clips, store, vocab
        self.table = FeatureTable(store, clips.clip_ids, in_memory, device)
        self.captions = Captions(vocab, clips.commands)
        self.actions = torch.from_numpy(clips.actions).to(self.table.device)

    # -- sizes --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.clips)

    @property
    def feature_dim(self) -> int:
        return self.store.dim

    @property
    def clip_ids(self) -> list[str]:
        return self.clips.clip_ids

    # -- the trainer's batch (one gather) ------------------------------------------------------
    def get(self, idx: np.ndarray) -> tuple[torch.Tensor, ...]:
        """``(features, mask, words_in, targets, actions)`` of the clips at ``idx``, on the device."""
        idx = np.asarray(idx, dtype=np.int64)
        x, m = self.table.batch(idx)
        w, t = self.captions.batch(idx, x.device)
        a = self.actions.index_select(0, torch.from_numpy(idx).to(self.actions.device))
        return x, m, w, t, a

    # -- items for DataLoader ------------------------------------------------------------------
    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= int(i) < len(self):
            raise IndexError(f"clip index {i} out of range for {len(self)} clips")
        return self.__getitems__([int(i) % len(self)])[0]

    def __getitems__(self, indices: Sequence[int]) -> list[dict[str, Any]]:
        """Items of several clips, read with one gather (DataLoader calls this per batch)."""
        idx = np.asarray(indices, dtype=np.int64)
        x, m = self.table.batch(idx)
        items = []
        for j, i in enumerate(idx.tolist()):
            n = int(self.captions.lengths[i])
            item = {
                "clip_id": self.clips.clip_ids[i],
                "command": self.clips.commands[i],
                "tokens": torch.from_numpy(self.captions.targets[i, :n].copy()),
                "action": self.actions[i].cpu(),
                "features": x[j].cpu(),
                "mask": m[j].cpu(),
            }
            if self.frames:
                item["frames"] = self.clip_frames(self.clips.clip_ids[i])
            items.append(item)
        return items

    def clip_frames(self, clip_id: str) -> torch.Tensor:
        """``(n, H, W, 3)`` uint8 BGR frames of one clip, read from its clip file."""
        if self.dataset is None:
            raise ConfigError("this ClipDataset was made from a clip list; it has no clip files")
        path, count = self._clip_files.get(clip_id, (None, None))
        if path is None:
            raise VideoError(f"clip {clip_id}: no clip file; write clips with 'segment --write-clips'")
        return torch.from_numpy(read_clip_frames(self.dataset.root / path, self.n_frames, count, self.mean_bgr))


def read_clip_frames(
    path: str | os.PathLike, n: int, count: int | None = None, mean_bgr: tuple[int, int, int] = IMAGENET_MEAN_BGR
) -> np.ndarray:
    """n frames sampled uniformly from a clip file (the rule of :mod:`v2c_data.sampling`), padded.

    ``count``: the frames the file holds (``clip_frames`` in clips.parquet), counted when None.
    """
    if count is None:
        count = sum(1 for _ in iter_frames(path, wanted=np.empty(0, dtype=np.int64)))
    if count < 1:
        raise VideoError(f"{path}: clip file has no frames")
    s = sample_frame_indices(0, int(count), n)
    out: np.ndarray | None = None
    got = 0
    for k, frame in iter_frames(path, wanted=s.indices, stop=int(s.indices.max()) + 1):
        if frame is None:
            continue
        if out is None:
            out = np.empty((n, *frame.shape), dtype=np.uint8)
            out[:] = mean_frame(frame.shape[0], frame.shape[1], mean_bgr)
        out[s.indices == k] = frame
        got += 1
    if out is None or got < s.real:
        raise VideoError(f"{path}: decoded {got} of the {s.real} sampled frames; the clip file is damaged")
    return out


def collate(items: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Stack ClipDataset items into a batch; captions padded like the trainer's.

    Returns ``clip_ids`` and ``commands`` (lists), ``features`` (B, n, D), ``mask`` (B, n),
    ``words_in`` / ``targets`` (B, L) with L = the longest caption + <eos>, ``actions`` (B,),
    and ``frames`` (B, n, H, W, 3) when the items have them.
    """
    if not items:
        raise ValueError("collate needs at least one item")
    L = max(len(it["tokens"]) for it in items)
    words_in = torch.full((len(items), L), PAD_ID, dtype=torch.int64)
    targets = torch.full((len(items), L), PAD_ID, dtype=torch.int64)
    for i, it in enumerate(items):
        tok = it["tokens"]
        targets[i, : len(tok)] = tok
        words_in[i, 0] = BOS_ID
        words_in[i, 1 : len(tok)] = tok[:-1]
    out: dict[str, Any] = {
        "clip_ids": [it["clip_id"] for it in items],
        "commands": [it["command"] for it in items],
        "features": torch.stack([it["features"] for it in items]),
        "mask": torch.stack([it["mask"] for it in items]),
        "words_in": words_in,
        "targets": targets,
        "actions": torch.stack([it["action"] for it in items]),
    }
    if "frames" in items[0]:
        out["frames"] = torch.stack([it["frames"] for it in items])
    return out
