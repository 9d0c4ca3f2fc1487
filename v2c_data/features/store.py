"""The feature store: ``features/<name>/`` with sharded arrays, an index and a meta file.

Layout::

    features/<name>/
      meta.json             model, layer, weights, preprocessing, frames, dim, dtype, tool version
      shard-00000.npy       (rows, frames, dim) array, float32 or float16
      shard-00000.json      the clip ids of those rows and their real-frame counts
      failures.jsonl        clips that could not be extracted, with reasons
      index.parquet         clip id -> shard, row, real_frames, status (written by finalize)

A shard counts only once its ``.json`` exists; both files are written atomically, the
array first, so a killed writer never leaves a shard that looks complete. The writer
flushes a shard every ``shard_size`` clips or ``flush_seconds``, so an interrupted run
loses at most that much work and resumes by skipping the clips already stored.

>>> import tempfile, numpy as np
>>> from v2c_data import Dataset
>>> ds = Dataset.create(tempfile.mkdtemp() + "/d")
>>> with FeatureWriter(ds, "toy", {"frames": 2, "dim": 3}) as w:
...     w.add("a_1", np.ones((2, 3), np.float32), real_frames=1)
>>> fs = open_features(ds, "toy")
>>> arr, mask = fs.get("a_1"); arr.shape, mask.tolist()
((2, 3), [True, False])
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import time
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
import pyarrow as pa

from .. import __version__
from ..constants import CNNS
from ..dataset import Dataset, read_parquet_checked, write_parquet_checked
from ..errors import DatasetError, FeatureError
from ..fsutil import atomic_write_bytes, atomic_write_with, dataset_lock
from ..ids import id_problem

_SHARD = re.compile(r"shard-(\d{5})\.json")
#: meta.json keys that describe the state of a store or how a run chose its settings
#: (``precision_choice``: auto or asked for, and why), not the settings of its features.
_STATE_KEYS = ("tool_version", "complete", "clips", "failed", "precision_choice")


def features_dir(ds: Dataset, name: str) -> Path:
    bad = id_problem(name, "feature set name")
    if bad:
        raise FeatureError(bad)
    return ds.root / "features" / name


@contextlib.contextmanager
def store_lock(store_dir: Path) -> Iterator[None]:
    """One writer per feature store (other stores of the dataset may be written meanwhile)."""
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(dataset_lock(store_dir))
    except DatasetError:
        raise FeatureError(f"{store_dir}: another command is writing this feature set; wait for it to finish") from None
    with stack:
        yield


def _as_dataset(dataset: Dataset | str | os.PathLike) -> Dataset:
    return Dataset.coerce(dataset)


class FeatureWriter:
    """Append clips' ``(frames, dim)`` arrays to a store, resumably.

    ``settings`` must contain ``frames`` and ``dim``; it is saved as ``meta.json``. Opening
    a writer on an existing store with different settings raises FeatureError, so two
    configurations never overwrite each other (give them different names).
    """

    def __init__(
        self,
        dataset: Dataset | str | os.PathLike,
        name: str,
        settings: dict[str, Any],
        dtype: str = "float32",
        shard_size: int = 256,
        flush_seconds: float = 30.0,
    ):
        self.ds = _as_dataset(dataset)
        self.name = name
        self.dir = features_dir(self.ds, name)
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float32, np.float16):
            raise FeatureError(f"dtype must be float32 or float16, not {dtype}")
        self.frames, self.dim = int(settings["frames"]), int(settings["dim"])
        # JSON round trip: tuples become lists, so settings compare equal to a reloaded meta.json.
        meta = json.loads(json.dumps({**settings, "name": name, "dtype": self.dtype.name, "tool_version": __version__}))
        self.dir.mkdir(parents=True, exist_ok=True)
        meta_path = self.dir / "meta.json"
        if meta_path.exists():
            old = _read_json(meta_path)
            a = {k: v for k, v in old.items() if k not in _STATE_KEYS}
            b = {k: v for k, v in meta.items() if k not in _STATE_KEYS}
            if a != b:
                diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
                raise FeatureError(
                    f"{self.dir}: holds features made with other settings ({', '.join(diff)}); "
                    "choose another --name, or delete that folder to recompute"
                )
            meta = {**old, **meta, "complete": old.get("complete", False)}
        else:
            meta["complete"] = False
            atomic_write_bytes(meta_path, (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode())
        self.meta = meta
        self.shard_size, self.flush_seconds = shard_size, flush_seconds
        self.done: set[str] = set(_read_shard_ids(self.dir))
        # clip id -> (start, end) the stored features were computed from (None: not recorded)
        self.ranges: dict[str, tuple[int, int] | None] = _read_shard_ranges(self.dir)
        # A clip that failed once and was stored later is not failed any more.
        self.failed: dict[str, str] = {k: v for k, v in _read_failures(self.dir).items() if k not in self.done}
        self._next_shard = _next_shard_no(self.dir)
        self._buf: list[np.ndarray] = []
        self._ids: list[str] = []
        self._real: list[int] = []
        self._ranges: list[list[int] | None] = []
        self._last_flush = time.monotonic()

    def __enter__(self) -> "FeatureWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Keep what was computed even when interrupted: it is valid work.
        self.flush()
        if exc_type is None:
            self.finalize()

    def has(self, clip_id: str, frame_range: tuple[int, int] | None = None) -> bool:
        """Whether the clip is stored; with ``frame_range``, stored from that same range.

        A clip whose frames changed (segment clamped it differently, the annotation was
        edited) is not "done": its new features are added and the newest row wins.
        """
        if clip_id in self._ids:
            return True
        if clip_id not in self.done:
            return False
        old = self.ranges.get(clip_id)
        return frame_range is None or old is None or tuple(old) == tuple(frame_range)

    def add(
        self, clip_id: str, features: np.ndarray, real_frames: int, frame_range: tuple[int, int] | None = None
    ) -> None:
        """Queue one clip's features; flushes a shard when it is full or old enough."""
        if features.shape != (self.frames, self.dim):
            raise FeatureError(
                f"clip {clip_id}: features of shape {features.shape}, expected {(self.frames, self.dim)}"
            )
        if self.has(clip_id, frame_range):
            return
        self._buf.append(np.asarray(features, dtype=self.dtype))
        self._ids.append(clip_id)
        self._real.append(int(real_frames))
        self._ranges.append(list(map(int, frame_range)) if frame_range is not None else None)
        self.failed.pop(clip_id, None)
        if len(self._buf) >= self.shard_size or time.monotonic() - self._last_flush > self.flush_seconds:
            self.flush()

    def add_failure(self, clip_id: str, reason: str) -> None:
        """Record that a clip could not be extracted (the run goes on)."""
        self.add_failures({clip_id: reason})

    def add_failures(self, reasons: dict[str, str]) -> None:
        """Record several failed clips with one rewrite of ``failures.jsonl``."""
        if not reasons:
            return
        self.failed.update(reasons)
        text = "".join(json.dumps({"clip_id": k, "reason": v}) + "\n" for k, v in sorted(self.failed.items()))
        atomic_write_bytes(self.dir / "failures.jsonl", text.encode())

    def flush(self) -> None:
        """Write the queued clips as one shard (array first, then its id list)."""
        self._last_flush = time.monotonic()
        if not self._buf:
            return
        if self.meta.get("complete"):  # new clips: the index is stale until finalize
            self.meta = {**self.meta, "complete": False}
            atomic_write_bytes(
                self.dir / "meta.json", (json.dumps(self.meta, indent=2, sort_keys=True) + "\n").encode()
            )
        no = self._next_shard
        arr = np.stack(self._buf)
        atomic_write_with(self.dir / f"shard-{no:05d}.npy", lambda p: _save_npy(p, arr), suffix=".npy")
        ids = {"clip_ids": self._ids, "real_frames": self._real, "ranges": self._ranges}
        atomic_write_bytes(self.dir / f"shard-{no:05d}.json", json.dumps(ids).encode())
        self.done.update(self._ids)
        self.ranges.update((c, tuple(r) if r else None) for c, r in zip(self._ids, self._ranges))
        self._next_shard += 1
        self._buf, self._ids, self._real, self._ranges = [], [], [], []

    def finalize(self) -> Path:
        """Flush, write ``index.parquet`` and mark the store complete."""
        self.flush()
        write_index(self.dir)
        meta = {**self.meta, "complete": True, "clips": len(self.done), "failed": len(self.failed)}
        atomic_write_bytes(self.dir / "meta.json", (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode())
        self.meta = meta
        return self.dir


def _read_json(path: Path) -> Any:
    """A store's JSON file, or a FeatureError naming it (a damaged store is not a crash)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise FeatureError(f"{path}: damaged feature-store file ({e}); delete the store folder to recompute") from None


def _save_npy(path: Path, arr: np.ndarray) -> None:
    with open(path, "wb") as f:
        np.save(f, arr, allow_pickle=False)


def _shard_files(d: Path) -> list[tuple[int, Path]]:
    out = []
    for p in d.glob("shard-*.json"):
        m = _SHARD.fullmatch(p.name)
        if m and (d / f"shard-{m[1]}.npy").exists():
            out.append((int(m[1]), p))
    return sorted(out)


def _read_shard_ids(d: Path) -> Iterable[str]:
    for _, p in _shard_files(d):
        yield from _read_json(p)["clip_ids"]


def _read_shard_ranges(d: Path) -> dict[str, tuple[int, int] | None]:
    out: dict[str, tuple[int, int] | None] = {}
    for _, p in _shard_files(d):  # in shard order: a later shard's row replaces an earlier one
        s = _read_json(p)
        for cid, r in zip(s["clip_ids"], s.get("ranges") or [None] * len(s["clip_ids"])):
            out[cid] = tuple(r) if r else None
    return out


def stored_ranges(store_dir: Path) -> dict[str, tuple[int, int] | None]:
    """Clip id -> the frame range its stored features were computed from (None: not recorded)."""
    return _read_shard_ranges(Path(store_dir))


def _next_shard_no(d: Path) -> int:
    nums = [int(m[1]) for p in d.glob("shard-*") if (m := re.match(r"shard-(\d{5})\.", p.name))]
    return max(nums) + 1 if nums else 0


def _read_failures(d: Path) -> dict[str, str]:
    p = d / "failures.jsonl"
    if not p.exists():
        return {}
    out = {}
    for line in p.read_text().splitlines():
        if line.strip():
            try:
                r = json.loads(line)
                out[r["clip_id"]] = r["reason"]
            except (ValueError, KeyError, TypeError):  # a cut line: that clip is simply retried
                continue
    return out


def write_index(d: Path) -> pa.Table:
    """Rebuild ``index.parquet`` from the committed shards and the failure list."""
    rows: dict[str, dict[str, Any]] = {}
    for no, p in _shard_files(d):
        s = _read_json(p)
        for row, (cid, real) in enumerate(zip(s["clip_ids"], s["real_frames"])):
            rows[cid] = {"clip_id": cid, "shard": no, "row": row, "real_frames": real, "status": "ok", "reason": None}
    for cid, reason in _read_failures(d).items():
        if cid not in rows:
            rows[cid] = {"clip_id": cid, "shard": -1, "row": -1, "real_frames": 0, "status": "failed", "reason": reason}
    table = pa.Table.from_pylist([rows[k] for k in sorted(rows)])
    return write_parquet_checked(d / "index.parquet", table, "features_index")


class FeatureStore:
    """Read access to ``features/<name>/``: per clip arrays and masks, memory-mapped.

    ``clip_ids`` lists the clips with features (sorted). ``get`` returns one clip's
    ``(frames, dim)`` float32 array and boolean mask; ``batch`` stacks several;
    ``shard(i)`` is the memory-mapped array of a shard, for training without loading all.
    """

    def __init__(self, directory: Path):
        self.dir = directory
        meta_path = directory / "meta.json"
        if not meta_path.exists():
            raise FeatureError(f"{directory}: no feature store here; {_sets_here(directory.parent)}")
        self.meta: dict[str, Any] = _read_json(meta_path)
        self.frames, self.dim = int(self.meta["frames"]), int(self.meta["dim"])
        index_path = directory / "index.parquet"
        if index_path.exists() and self.meta.get("complete"):
            t = read_parquet_checked(index_path, "features_index").to_pydict()
        else:  # an unfinished store is still readable: rebuild the index in memory
            t = {"clip_id": [], "shard": [], "row": [], "real_frames": [], "status": []}
            for no, p in _shard_files(directory):
                s = _read_json(p)
                for row, (cid, real) in enumerate(zip(s["clip_ids"], s["real_frames"])):
                    for k, v in zip(t, (cid, no, row, real, "ok")):
                        t[k].append(v)
        self._loc: dict[str, tuple[int, int, int]] = {
            c: (s, r, n)
            for c, s, r, n, st in zip(t["clip_id"], t["shard"], t["row"], t["real_frames"], t["status"])
            if st == "ok"
        }
        self.failed = {c for c, st in zip(t["clip_id"], t["status"]) if st != "ok"}
        self.clip_ids: list[str] = sorted(self._loc)
        self._shards: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.clip_ids)

    def __contains__(self, clip_id: object) -> bool:
        return clip_id in self._loc

    def shard(self, no: int) -> np.ndarray:
        if no not in self._shards:
            p = self.dir / f"shard-{no:05d}.npy"
            try:
                a = np.load(p, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError) as e:
                raise FeatureError(f"{p}: unreadable shard ({e})") from None
            if a.ndim != 3 or a.shape[1:] != (self.frames, self.dim):
                raise FeatureError(f"{p}: shape {a.shape} does not match meta.json ({self.frames}, {self.dim})")
            self._shards[no] = a
        return self._shards[no]

    def real_frames(self, clip_id: str) -> int:
        return self._locate(clip_id)[2]

    def _locate(self, clip_id: str) -> tuple[int, int, int]:
        try:
            return self._loc[clip_id]
        except KeyError:
            raise FeatureError(f"clip {clip_id}: no features in {self.dir}") from None

    def get(self, clip_id: str) -> tuple[np.ndarray, np.ndarray]:
        """``(frames, dim)`` float32 features and ``(frames,)`` bool mask of one clip."""
        s, r, n = self._locate(clip_id)
        arr = np.asarray(self.shard(s)[r], dtype=np.float32)
        mask = np.zeros(self.frames, dtype=bool)
        mask[:n] = True
        return arr, mask

    def batch(self, clip_ids: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Stacked ``(B, frames, dim)`` float32 features and ``(B, frames)`` masks."""
        out = np.empty((len(clip_ids), self.frames, self.dim), dtype=np.float32)
        mask = np.zeros((len(clip_ids), self.frames), dtype=bool)
        for i, c in enumerate(clip_ids):
            s, r, n = self._locate(c)
            out[i] = self.shard(s)[r]
            mask[i, :n] = True
        return out, mask


def open_features(dataset: Dataset | str | os.PathLike, name: str) -> FeatureStore:
    """Open the feature set ``name`` of a dataset (see :func:`resolve_feature_set`).

    >>> import tempfile
    >>> from v2c_data import Dataset
    >>> open_features(Dataset.create(tempfile.mkdtemp() + "/d"), "resnet50")
    Traceback (most recent call last):
    ...
    v2c_data.errors.FeatureError: ...: no feature set 'resnet50'; this dataset has none yet (make one with extract-features or import-features)
    """
    ds = _as_dataset(dataset)
    return FeatureStore(features_dir(ds, resolve_feature_set(ds, name)))


def list_feature_sets(dataset: Dataset | str | os.PathLike) -> list[str]:
    """The names of a dataset's feature sets (``features/<name>/`` with a ``meta.json``), sorted."""
    return _list_sets(_as_dataset(dataset).root / "features")


def _list_sets(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if (p / "meta.json").exists()) if d.is_dir() else []


def _sets_here(features_root: Path) -> str:
    sets = _list_sets(features_root)
    if not sets:
        return "this dataset has none yet (make one with extract-features or import-features)"
    return "the feature sets here: " + ", ".join(sets)


def resolve_feature_set(dataset: Dataset | str | os.PathLike, name: str) -> str:
    """The feature set ``name`` means: itself when it exists, else a CNN's only set.

    Names are ``<cnn>[-f<frames>][-<precision>][-<weights>][-<dtype>][-mean<b-g-r>]``
    (each part only where it differs from 30 frames, fp32, ImageNet weights, float32 and
    the ImageNet mean; the demo adds ``-<size>px``). A bare CNN name (``resnet50``) that
    is not a set itself picks the one set of that CNN; with several it is an error
    listing them, as is any name that matches nothing.

    >>> import tempfile, numpy as np
    >>> ds = Dataset.create(tempfile.mkdtemp() + "/d")
    >>> with FeatureWriter(ds, "resnet50-f8-random", {"frames": 8, "dim": 2}) as w:
    ...     w.add("a_1", np.ones((8, 2), np.float32), real_frames=8)
    >>> resolve_feature_set(ds, "resnet50")
    'resnet50-f8-random'
    """
    ds = _as_dataset(dataset)
    features_dir(ds, name)  # a safe name, or FeatureError
    sets = list_feature_sets(ds)
    if name in sets:
        return name
    root = ds.root / "features"
    if name in CNNS:
        of_cnn = [s for s in sets if s.startswith(name + "-")]
        if len(of_cnn) == 1:
            return of_cnn[0]
        if of_cnn:
            raise FeatureError(f"{root}: {len(of_cnn)} feature sets of {name}: {', '.join(of_cnn)}; name one of them")
    raise FeatureError(f"{root}: no feature set {name!r}; {_sets_here(root)}")
