"""import-features: bring released per-clip feature files into a feature store.

The V2CNet authors released ResNet50 features as one ``<clip_id>.npy`` array of shape
``(30, 2048)`` per clip. :func:`import_npy_features` checks every file before it writes
anything (2-D, one shape for all, a numeric dtype, no pickled objects, finite values,
clip ids that exist in ``clips.parquet``) and stores them like extracted features, so
training reads either the same way. The released files do not say which frames were
padding, so the real-frame count (the mask) is taken from the clip: ``min(end - start, n)``.

Resumable like extraction: an interrupted import continues, a finished one does nothing.

>>> import tempfile, pathlib, numpy as np
>>> from v2c_data.annotations.importer import import_annotations
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "train.txt").write_text("P03_cam01_P03_coffee_1\\n0 3\\nrighthand take cup\\n\\n")
>>> _ = import_annotations(d / "ds", [d / "train.txt"], "iit-v2c")
>>> (d / "npy").mkdir(); np.save(d / "npy" / "P03_cam01_P03_coffee_1.npy", np.ones((5, 8), np.float32))
>>> r = import_npy_features(d / "ds", d / "npy", name="toy", frames=5)
>>> r.imported, r.frames, r.dim, r.real_frames["P03_cam01_P03_coffee_1"]
(1, 5, 8, 3)
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
import numpy as np

from ..dataset import Dataset
from ..errors import ConfigError, FeatureError
from ..progress import ProgressFn, reporter
from .store import FeatureWriter, features_dir, store_lock

IMPORT_FORMATS = ("npy-per-clip",)


@dataclass
class ImportFeaturesResult:
    name: str
    directory: Path
    files: int = 0
    imported: int = 0
    already_present: int = 0
    skipped_unknown: list[str] = field(default_factory=list)
    clips_without_file: int = 0
    frames: int = 0
    dim: int = 0
    real_frames: dict[str, int] = field(default_factory=dict)  # of the clips imported by this run

    @property
    def nothing_to_do(self) -> bool:
        return self.imported == 0


def _peek(path: Path) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of a .npy file without reading its data (no pickle, ever)."""
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            else:  # 3.0 (utf-8 field names): let np.load read the header
                a = np.load(path, mmap_mode="r", allow_pickle=False)
                shape, dtype = a.shape, a.dtype
    except (ValueError, OSError, EOFError) as e:
        raise FeatureError(f"{path}: not a readable .npy array ({e})") from None
    return tuple(shape), np.dtype(dtype)


def _check_dtype(path: Path, dtype: np.dtype) -> None:
    if dtype.hasobject:
        raise FeatureError(
            f"{path}: holds Python objects (dtype {dtype}); only numeric arrays are accepted, "
            "pickled data is never loaded"
        )
    if dtype.fields is not None or dtype.kind not in "fiu":
        raise FeatureError(f"{path}: dtype {dtype} is not numeric (expected float or integer features)")


def _common_shape(files: list[Path], frames: int | None) -> tuple[int, int]:
    """The ``(frames, dim)`` the files share; the ones that differ are blamed, never a correct one.

    The reference is the most common shape (among those with ``frames`` rows first, when
    given), so one transposed file that sorts first does not make every other file wrong.
    """
    shapes: dict[Path, tuple[int, ...]] = {}
    for p in files:
        shape, dt = _peek(p)
        _check_dtype(p, dt)
        if len(shape) != 2:
            raise FeatureError(f"{p}: array of shape {shape}; expected 2-D (frames, dim)")
        shapes[p] = shape
    counts = Counter(shapes.values())
    fitting = [sh for sh in counts if frames is None or sh[0] == frames]
    if not fitting:  # e.g. transposed (2048, 30) arrays throughout
        sh = counts.most_common(1)[0][0]
        raise FeatureError(
            f"{files[0].parent}: arrays of shape {sh[0]}, expected {frames} frames first "
            f"(the released features are (30, 2048)); give the right frames if this is intended"
        )
    ref = max(fitting, key=lambda sh: counts[sh])
    odd = [p for p in files if shapes[p] != ref]
    if odd:
        shown = ", ".join(f"{p.name} {shapes[p]}" for p in odd[:5]) + (", ..." if len(odd) > 5 else "")
        raise FeatureError(
            f"{odd[0]}: shape {shapes[odd[0]]} differs from {ref} of the other "
            f"{len(files) - len(odd)} file(s); all clips must have the same (frames, dim) "
            f"({len(odd)} differ: {shown})"
        )
    if ref[0] < 1 or ref[1] < 1:
        raise FeatureError(f"{files[0]}: empty feature array {ref}")
    return ref[0], ref[1]


def import_npy_features(
    dataset: Dataset | str | os.PathLike,
    source: str | os.PathLike,
    *,
    name: str = "resnet50-released",
    fmt: str = "npy-per-clip",
    skip_unknown: bool = False,
    dtype: str = "float32",
    model: str = "resnet50 (released features)",
    frames: int | None = 30,
    progress: ProgressFn | None = None,
) -> ImportFeaturesResult:
    """Import ``source/<clip_id>.npy`` arrays into ``features/<name>/`` of ``dataset``.

    The names, shapes and dtypes of all files are checked first (reading headers only);
    any problem raises FeatureError naming the file and nothing is written. Values are
    checked (finite) as each file is loaded; a bad one stops the import there, the clips
    stored so far are kept and a rerun after the fix continues. Clip ids not in ``clips.parquet`` are an error listing a few,
    unless ``skip_unknown``. ``progress`` gets a :class:`~v2c_data.progress.ProgressEvent` as each file is stored.
    """
    if fmt not in IMPORT_FORMATS:
        raise ConfigError(f"import format must be one of {', '.join(IMPORT_FORMATS)}")
    ds = Dataset.coerce(dataset)
    src = Path(source)
    if not src.is_dir():
        raise ConfigError(f"{source}: not a directory of <clip_id>.npy files")
    files = sorted(p for p in src.iterdir() if p.suffix == ".npy" and p.is_file())
    if not files:
        raise FeatureError(f"{src}: no .npy files (expected one <clip_id>.npy per clip)")
    clips = ds.read("clips").select(["clip_id", "start_frame", "end_frame"]).to_pydict()
    length = {c: int(e) - int(s) for c, s, e in zip(clips["clip_id"], clips["start_frame"], clips["end_frame"])}
    known, unknown = [], []
    for p in files:
        (known if p.stem in length else unknown).append(p)
    if unknown and not skip_unknown:
        shown = ", ".join(p.name for p in unknown[:5]) + (", ..." if len(unknown) > 5 else "")
        raise FeatureError(
            f"{src}: {len(unknown)} file(s) name no clip of clips.parquet ({shown}); "
            "fix the names or skip unknown files (skip_unknown) to leave them out"
        )
    if not known:
        raise FeatureError(f"{src}: none of the {len(files)} .npy files names a clip of clips.parquet")
    first_shape = _common_shape(known, frames)
    n, dim = first_shape
    settings = {
        "frames": n,
        "dim": dim,
        "model": model,
        "source_format": fmt,
        "real_frames": "unknown in the source: min(end_frame - start_frame, frames) from clips.parquet",
    }
    result = ImportFeaturesResult(
        name=name,
        directory=features_dir(ds, name),
        files=len(files),
        skipped_unknown=[p.stem for p in unknown],
        frames=n,
        dim=dim,
    )
    result.clips_without_file = len(set(length) - {p.stem for p in known})
    result.directory.mkdir(parents=True, exist_ok=True)
    with store_lock(result.directory):
        writer = FeatureWriter(ds, name, settings, dtype=dtype)
        todo = [p for p in known if not writer.has(p.stem)]
        result.already_present = len(known) - len(todo)
        if not todo:
            if not writer.meta.get("complete"):
                writer.finalize()
            return result
        report = reporter("import-features", progress, unit="files")
        report.start(len(todo))
        with writer:
            for p in todo:
                try:
                    arr = np.load(p, allow_pickle=False)
                except (ValueError, OSError, EOFError) as e:
                    raise FeatureError(f"{p}: cannot be read ({e})") from None
                if arr.shape != first_shape:  # changed since it was checked
                    raise FeatureError(f"{p}: shape {arr.shape} differs from {first_shape}")
                if not np.isfinite(arr).all():
                    raise FeatureError(f"{p}: contains NaN or infinite values")
                real = max(0, min(length[p.stem], n))
                writer.add(p.stem, arr.astype(np.float32, copy=False), real)
                result.real_frames[p.stem] = real
                result.imported += 1
                report.advance(item=p.stem)
        report.finish()
    return result
