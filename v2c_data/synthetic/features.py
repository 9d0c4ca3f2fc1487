"""Synthetic frame features that encode the command, for tests and benchmarks.

Real CNN features need real videos and a CNN; to check that a model *can* learn (and to
time it at IIT-V2C size) it is enough that the features carry the command. Here each
word has a fixed random direction (seeded by the word itself, so train and test agree);
the real frames of a clip are cut into as many equal segments as the command has words
and segment ``k`` shows word ``k``'s direction, plus Gaussian noise. Padded frames (a
share of the clips is shorter than ``frames``, as ~40% of IIT-V2C clips are) hold one
constant "mean frame" vector, as the padding frames of real features do. A model must
read the order of the segments to get the command right, and the verb segment to get
the action.

:func:`make_command_dataset` writes a dataset (annotation files → ``v2c-data import``)
with random commands in the style of IIT-V2C and simple action labels, without videos.

>>> import tempfile
>>> ds = make_command_dataset(tempfile.mkdtemp() + "/d", n_train=20, n_test=5, seed=1)
>>> store = write_synthetic_features(ds, "synth", frames=8, dim=16, seed=1)
>>> len(store), store.get(store.clip_ids[0])[0].shape
(25, (8, 16))
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Iterable

import numpy as np
import pyarrow as pa

from ..annotations.importer import import_annotations
from ..constants import GARBAGE
from ..constants import simple_verb as verb_rule
from ..dataset import Dataset
from ..features.store import FeatureStore, FeatureWriter, open_features
from .videos import ACTIVITIES, OBJECTS, random_command


def word_vector(word: str, dim: int) -> np.ndarray:
    """The fixed unit-length direction of ``word`` in ``dim`` dimensions (same in every process).

    >>> bool(np.allclose(word_vector("cup", 8), word_vector("cup", 8)))
    True
    """
    seed = int.from_bytes(hashlib.sha256(word.encode()).digest()[:8], "little")
    v = np.random.default_rng(seed).standard_normal(dim)
    return (v / np.linalg.norm(v)).astype(np.float32)


def command_features(
    command: str,
    frames: int,
    dim: int,
    real_frames: int,
    rng: np.random.Generator,
    noise: float = 0.3,
    scale: float = 3.0,
) -> np.ndarray:
    """``(frames, dim)`` float32 features of one clip showing ``command``.

    The first ``real_frames`` rows show the words in order (``scale`` × the word
    direction + ``noise`` × N(0, 1) per value), the rest is the padding vector.
    """
    if not 1 <= real_frames <= frames:
        raise ValueError(f"real_frames must be in [1, {frames}], not {real_frames}")
    words = command.split()
    out = np.empty((frames, dim), dtype=np.float32)
    seg = (np.arange(real_frames) * len(words)) // real_frames  # segment k → word k
    vecs = np.stack([word_vector(w, dim) for w in words]) * scale
    out[:real_frames] = vecs[seg] + noise * rng.standard_normal((real_frames, dim), dtype=np.float32)
    out[real_frames:] = word_vector("<mean-frame>", dim)
    return out


def write_synthetic_features(
    dataset: Dataset | str | os.PathLike,
    name: str = "synthetic",
    *,
    frames: int = 30,
    dim: int = 64,
    seed: int = 0,
    noise: float = 0.3,
    short_fraction: float = 0.4,
    dtype: str = "float32",
    clip_ids: Iterable[str] | None = None,
    shard_size: int = 512,
) -> FeatureStore:
    """Write features of every clip of ``dataset`` (or of ``clip_ids``) to ``features/<name>``.

    ``short_fraction`` of the clips get fewer real frames than ``frames`` (then padded).
    Deterministic for a seed; returns the opened store.
    """
    ds = Dataset.coerce(dataset)
    clips = ds.read("clips").select(["clip_id", "command"]).to_pydict()
    commands = dict(zip(clips["clip_id"], clips["command"]))
    ids = sorted(commands) if clip_ids is None else list(clip_ids)
    rng = np.random.default_rng(seed)
    settings = {"frames": frames, "dim": dim, "cnn": "synthetic", "seed": seed, "noise": noise}
    with FeatureWriter(ds, name, settings, dtype=dtype, shard_size=shard_size, flush_seconds=1e9) as w:
        for cid in ids:
            words = len(commands[cid].split())
            short = rng.random() < short_fraction and frames > words
            real = int(rng.integers(max(words, 1), frames)) if short else frames
            w.add(cid, command_features(commands[cid], frames, dim, real, rng, noise), real_frames=real)
    return open_features(ds, name)


def simple_verb(command: str) -> str | None:
    """The verb by :func:`v2c_data.constants.simple_verb` (without particles: synthetic
    commands have none); ``None`` for ``garbage`` (and an empty command).

    >>> simple_verb("righthand carry cup"), simple_verb("wait"), simple_verb("garbage")
    ('carry', 'wait', None)
    """
    return verb_rule(command, particles=False)


def tag_actions_simply(ds: Dataset) -> pa.Table:
    """Fill clips' verb/action/action_id and write actions.parquet by :func:`simple_verb`.

    A stand-in for ``tag-actions`` on synthetic data (whose commands need no POS tagger):
    classes sorted by name, ``garbage`` last, as tag-actions numbers them.
    """
    clips = ds.read_df("clips")
    verbs = [simple_verb(c) for c in clips["command"]]
    names = sorted({v for v in verbs if v is not None})
    if any(v is None for v in verbs):
        names.append(GARBAGE)
    ids = {n: i for i, n in enumerate(names)}
    action = [v if v is not None else GARBAGE for v in verbs]
    clips["verb"] = pa.array(verbs, pa.string()).to_pandas()
    clips["action"] = action
    clips["action_id"] = [ids[a] for a in action]
    with ds.lock():
        ds.write("clips", clips)
        rows = []
        for n in names:
            sel = clips["action"] == n
            tr = int((sel & (clips["split"] == "train")).sum())
            te = int((sel & (clips["split"] == "test")).sum())
            rows.append(
                {
                    "action_id": ids[n],
                    "name": n,
                    "verb": None if n == GARBAGE else n,
                    "kind": GARBAGE if n == GARBAGE else "verb",
                    "count_train": tr,
                    "count_test": te,
                    "count_other": int(sel.sum()) - tr - te,
                    "count_total": int(sel.sum()),
                }
            )
        return ds.write("actions", pa.Table.from_pylist(rows))


def synthetic_command(rng: np.random.Generator, long_fraction: float = 0.25) -> str:
    """:func:`v2c_data.synthetic.random_command`, with ``long_fraction`` of the agent–verb–object
    commands extended by a target (``righthand place cup on bowl``), so 4-grams are common.
    """
    cmd = random_command(rng)
    if len(cmd.split()) == 3 and rng.random() < long_fraction:
        objs = list(OBJECTS)
        cmd += f" {('to', 'into', 'on')[rng.integers(3)]} {objs[rng.integers(len(objs))]}"
    return cmd


def make_command_dataset(
    root: str | os.PathLike,
    n_train: int = 200,
    n_test: int = 60,
    seed: int = 0,
    tag: bool = True,
    videos: int = 20,
    long_fraction: float = 0.25,
) -> Dataset:
    """A dataset of ``n_train`` + ``n_test`` clips with random IIT-V2C-style commands (no videos).

    Writes ``root/annotations/train.txt`` / ``test.txt`` and imports them with
    the iit-v2c importer; with ``tag`` also fills the action columns (:func:`tag_actions_simply`).
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    ann = root / "annotations"
    ann.mkdir(parents=True, exist_ok=True)
    per_video: dict[int, int] = {}
    for split, n in (("train", n_train), ("test", n_test)):
        recs = []
        for _ in range(n):
            v = int(rng.integers(videos))
            per_video[v] = k = per_video.get(v, 0) + 1
            person = f"P{3 + v % 52:02d}"
            vid = f"{person}_cam01_{person}_{ACTIVITIES[(v // 52) % len(ACTIVITIES)]}"
            start = 40 * (k - 1)
            recs.append(f"{vid}_{k}\n{start} {start + 40}\n{synthetic_command(rng, long_fraction)}\n\n")
        (ann / f"{split}.txt").write_text("".join(recs))
    import_annotations(root, [ann / "train.txt", ann / "test.txt"], "iit-v2c")
    ds = Dataset.open(root)
    if tag:
        tag_actions_simply(ds)
    return ds
