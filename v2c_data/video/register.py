"""``v2c-data add-videos``: register raw videos that have no annotation yet.

Each file is indexed as ``segment`` indexes a video (container facts, one full decode to
count the frames that really decode, the status ``ok`` / ``truncated`` / ``unreadable``)
and gets a row of ``videos.parquet`` with layout ``added``; no clip is made. The video id
is the file name without its extension, checked as import checks ids (letters, digits,
``_ . -``), so a hostile name is refused, not turned into a path. Adding is all or
nothing: one bad file (unsafe name, two files with the same id, an id already registered
for another file) refuses the whole call and nothing is written. Adding the same file
again changes nothing. The rows are written in one atomic write under the dataset lock.

Paths are stored relative to the dataset's video root (set to the files' common folder
when the dataset has none yet); a file outside that root is stored with its absolute path.

>>> import tempfile, pathlib
>>> from v2c_data.synthetic.videos import make_synthetic
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> s = make_synthetic(d / "raw", n_videos=1, clips_per_video=2, layouts=("flat",))
>>> r = add_videos(d / "ds", [s.flat_root])
>>> r.added, r.unchanged, add_videos(d / "ds", [s.flat_root]).unchanged
(1, 0, 1)
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..dataset import Dataset
from ..errors import AnnotationError, Location
from ..ids import id_problem
from ..progress import ProgressFn, reporter
from .layout import EXTENSIONS
from .segment import SegmentOptions, VideoJob, process_video

ADDED_LAYOUT = "added"


@dataclass
class AddVideosResult:
    """What :func:`add_videos` did; ``videos`` are the rows written (new ones)."""

    added: int = 0
    unchanged: int = 0
    video_root: str | None = None
    videos: list[dict[str, Any]] = field(default_factory=list)

    @property
    def problems(self) -> list[dict[str, Any]]:
        """The added videos whose status is not ok (they are registered all the same)."""
        return [v for v in self.videos if v["status"] != "ok"]


def video_files(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """The video files named by ``paths``: files as given, folders searched recursively.

    >>> video_files([]) == []
    True
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in EXTENSIONS))
        else:
            out.append(p)
    return out


def _checked_ids(files: list[Path], known: dict[str, dict[str, Any]], root: Path | None) -> dict[str, Path]:
    """``video id -> file``; AnnotationError naming every bad file (nothing is written then)."""
    problems: list[tuple[Location, str]] = []
    ids: dict[str, Path] = {}
    for f in files:
        vid = f.stem if f.suffix.lower() in EXTENSIONS else f.name
        why = None if f.is_file() else "no such file"
        why = why or id_problem(vid, "video id")
        if why is None and vid in ids and ids[vid].resolve() != f.resolve():
            why = f"video id {vid!r} is also the name of {ids[vid]}; rename one of the two files"
        old = known.get(vid)
        if why is None and old is not None and old.get("path") and _stored(f, root) != old["path"]:
            why = f"video id {vid!r} is already registered for {old['path']}; rename the file"
        if why:
            problems.append((Location(str(f)), why))
        else:
            ids[vid] = f
    if problems:
        raise AnnotationError(problems)
    return ids


def _stored(f: Path, root: Path | None) -> str:
    """How videos.parquet records ``f``: relative to the video root, else absolute."""
    a = f.resolve()
    if root is not None and root in a.parents:
        return a.relative_to(root).as_posix()
    return str(a)


def add_videos(
    dataset: Dataset | str | os.PathLike, paths: Sequence[str | os.PathLike], *, progress: ProgressFn | None = None
) -> AddVideosResult:
    """Register the videos under ``paths`` (files or folders) in ``dataset`` (created if missing).

    See the module docs. ``progress`` receives one event per video indexed.
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset, create=True)
    files = video_files(paths)
    res = AddVideosResult()
    with ds.lock():
        known = {r["video_id"]: r for r in ds.read("videos").to_pylist()}
        root_s = ds.meta.get("video_root")
        root = (
            Path(root_s)
            if root_s
            else (Path(os.path.commonpath([str(f.resolve().parent) for f in files])) if files else None)
        )
        ids = _checked_ids(files, known, root)
        todo = [(v, f) for v, f in sorted(ids.items()) if v not in known]
        res.unchanged = len(ids) - len(todo)
        rep = reporter("add-videos", progress, unit="videos")
        rep.start(len(todo))
        for vid, f in todo:
            job = VideoJob(
                vid, str(f.resolve()), _stored(f, root), ADDED_LAYOUT, str(ds.root.resolve()), (), SegmentOptions()
            )
            row = process_video(job)["video"]
            res.videos.append(row)
            rep.advance(item=vid)
        rep.finish()
        if todo:
            ds.write_table_if_changed("videos", [*known.values(), *res.videos])
        if root is not None and not root_s:
            ds.meta["video_root"] = str(root)
            ds.save_meta()
        res.added, res.video_root = len(todo), str(root) if root else root_s
    return res


__all__ = ["add_videos", "AddVideosResult", "video_files", "ADDED_LAYOUT"]
