"""``import --format lerobot DIR``: a LeRobotDataset v3.0 as videos and clips.

Each episode becomes a video ``episode_NNNNNN``: its stretch of the camera's MP4 file
(LeRobot keeps many episodes in one file, each from its ``from_timestamp``) is copied by
packets into ``DATASET/media/lerobot/<camera>/episode_NNNNNN.mp4`` (an episode starts at a
keyframe, so nothing is re-encoded; see :func:`v2c_data.video.mp4.write_mp4`) and registered
as ``add-videos`` registers a file. The clips are :mod:`v2c_data.annotations.lerobot`'s
(runs of one task or subtask). The LeRobot folder is only read; ``dataset.json`` records it
(``lerobot``: source, camera, the language column, episode -> video) for
``export --format lerobot --update``. An interrupted import copies again only the episodes
whose file is missing or short.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..annotations.importer import ImportResult, import_annotations
from ..annotations.lerobot import FORMAT_NAME, episode_video_id, read_source
from ..dataset import Dataset
from ..errors import ConfigError, VideoError
from ..progress import ProgressFn, reporter
from ..video.mp4 import on_grid, write_mp4
from ..video.register import add_videos

MEDIA_DIR = "media/lerobot"


@dataclass
class LeRobotImport:
    """What :func:`import_lerobot` did: the clips' import, and the episodes' videos."""

    clips: ImportResult
    videos_copied: int
    videos_kept: int
    camera: str
    notes: list[str] = field(default_factory=list)


def pick_camera(keys: list[str], camera: str | None, root: Path) -> str:
    if not keys:
        raise ConfigError(f"{root}: this LeRobot dataset has no video feature: nothing to annotate on")
    if camera is None:
        if len(keys) > 1:
            raise ConfigError(f"{root}: cameras {', '.join(keys)}; pick one with --camera")
        return keys[0]
    if camera not in keys:
        raise ConfigError(f"{root}: no camera {camera!r}; it has {', '.join(keys)}")
    return camera


def import_lerobot(
    dataset: Dataset | str | os.PathLike,
    source: str | os.PathLike,
    *,
    camera: str | None = None,
    split: str | None = None,
    skip_bad: bool = False,
    progress: ProgressFn | None = None,
) -> LeRobotImport:
    """Import the LeRobot v3 folder ``source`` into ``dataset`` (module docs); ``camera``: the
    video feature to annotate on (needed when there are several). Raises
    :class:`~v2c_data.annotations.lerobot.NotLeRobot` for a folder that is no LeRobot v3 dataset.
    """
    root = Path(source)
    src = read_source(root)
    key = pick_camera(src.video_keys, camera, root)
    ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset, create=True)
    media = ds.root / MEDIA_DIR / key
    rep = reporter("import lerobot", progress, unit="episodes")
    rep.start(len(src.episodes))
    copied = kept = 0
    files = []
    for ep in src.episodes:
        e, n = ep["episode_index"], ep["length"]
        out = media / f"{episode_video_id(e)}.mp4"
        if out.is_file() and on_grid(out, src.fps, n):
            kept += 1
        else:
            first = round(ep[f"videos/{key}/from_timestamp"] * src.fps)
            w = write_mp4(src.video_file(ep, key), out, fps=src.fps, start=first, end=first + n)
            if w.frames != n:
                out.unlink(missing_ok=True)
                raise VideoError(f"{root}: episode {e} has {n} frames but its video holds {w.frames}")
            copied += 1
        files.append(out)
        rep.advance(item=episode_video_id(e))
    rep.finish()
    add_videos(ds, files)
    clips = import_annotations(ds, [root], FORMAT_NAME, split=split, skip_bad=skip_bad)
    notes = off_grid(src)
    ds.meta["lerobot"] = {
        "source": str(root.resolve()),
        "camera": key,
        "language": src.language,
        "episodes": {episode_video_id(ep["episode_index"]): ep["episode_index"] for ep in src.episodes},
    }
    ds.save_meta()
    return LeRobotImport(clips, copied, kept, key, notes)


def off_grid(src: Any, tolerance_s: float = 1e-4) -> list[str]:
    """Episodes whose frames' ``timestamp`` is not ``frame_index / fps`` (LeRobot's tolerance):
    their clips are in frames, as everywhere here; the LeRobot data keeps its timestamps."""
    import numpy as np
    import pyarrow.parquet as pq

    bad: dict[int, float] = {}
    for f in src.data_files():
        t = pq.read_table(f, columns=["episode_index", "frame_index", "timestamp"])
        ep, fi, ts = (t.column(c).to_numpy() for c in ("episode_index", "frame_index", "timestamp"))
        off = np.abs(ts.astype(np.float64) - fi / src.fps)
        for e in np.unique(ep[off > tolerance_s]):
            bad[int(e)] = max(bad.get(int(e), 0.0), float(off[ep == e].max()))
    return [
        f"episode {e}: timestamps up to {d * 1000:.1f} ms off frame_index / fps; clips count frames, "
        "the LeRobot data keeps its own timestamps"
        for e, d in sorted(bad.items())
    ]


__all__ = ["import_lerobot", "LeRobotImport", "MEDIA_DIR"]
