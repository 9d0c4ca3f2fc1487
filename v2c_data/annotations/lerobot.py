"""LeRobotDataset v3.0 folders (``meta/info.json``, ``data/``, ``meta/episodes/``, ``videos/``).

Each episode is a video (``episode_000007``); its language becomes clips: every run of
frames with the same subtask (``subtask_index`` and ``meta/subtasks.parquet``, where the
dataset has them) or else the same task (``task_index`` and ``meta/tasks.parquet``) is one
clip whose command is that text. Frames whose text is empty are in no clip (a gap). Only
pyarrow is needed to read such a folder; the episodes' videos are copied into a dataset by
:func:`v2c_data.lerobot.import_lerobot`, which also runs this parser.

>>> episode_video_id(7)
'episode_000007'
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import Location, V2CError
from .common import AnnotationFormat, ParseOptions, ParseResult
from .segments import Segment, runs, segments_to_records

INFO = "meta/info.json"
TASKS = "meta/tasks.parquet"
SUBTASKS = "meta/subtasks.parquet"
EPISODES_DIR = "meta/episodes"
FORMAT_NAME = "lerobot"


def episode_video_id(episode_index: int) -> str:
    """The video id an episode gets (LeRobot's own episode naming)."""
    return f"episode_{episode_index:06d}"


@dataclass
class LeRobotSource:
    """What a LeRobot v3 folder holds, as far as clips and videos go."""

    root: Path
    info: dict[str, Any]
    episodes: list[dict[str, Any]]  # the episodes' rows (no stats/ columns), by episode_index
    language: str  # the per-frame column the clips come from: subtask_index or task_index
    texts: list[str]  # that column's strings, by index
    video_keys: list[str] = field(default_factory=list)

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    def video_file(self, episode: dict[str, Any], key: str) -> Path:
        """The MP4 file holding ``episode``'s frames of camera ``key``."""
        rel = self.info["video_path"].format(
            video_key=key,
            chunk_index=episode[f"videos/{key}/chunk_index"],
            file_index=episode[f"videos/{key}/file_index"],
        )
        return self.root / rel

    def data_files(self) -> list[Path]:
        return sorted((self.root / "data").glob("*/*.parquet"))


class NotLeRobot(V2CError, ValueError):
    """The folder is no LeRobot v3 dataset (the message says why)."""


def read_texts(path: Path, column: str) -> list[str]:
    """A tasks / subtasks parquet's strings by index (LeRobot keeps the text as the pandas index)."""
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    index_col = next((c for c in t.column_names if c != column), None)
    if column not in t.column_names or index_col is None:
        raise NotLeRobot(f"{path}: expected a {column} column and the text as index")
    texts = t.column(index_col).to_pylist()
    idx = t.column(column).to_pylist()
    out = [""] * (max(idx) + 1 if idx else 0)
    for i, s in zip(idx, texts):
        out[i] = "" if s is None else str(s)
    return out


def read_source(root: str | Path) -> LeRobotSource:
    """Read a LeRobot v3 folder's metadata; raises :class:`NotLeRobot` naming what is missing."""
    import pyarrow.parquet as pq

    root = Path(root)
    if not (root / INFO).is_file():
        raise NotLeRobot(f"{root}: no {INFO}: not a LeRobotDataset folder")
    try:
        info = json.loads((root / INFO).read_text())
    except (OSError, ValueError) as e:
        raise NotLeRobot(f"{root / INFO}: not JSON ({e})") from None
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise NotLeRobot(
            f"{root / INFO}: codebase_version {version or '(none)'}; this reads LeRobotDataset v3.0 "
            "(convert older ones with LeRobot's lerobot/datasets/v30/convert_dataset_v21_to_v30.py)"
        )
    features = info.get("features") or {}
    if "fps" not in info or "task_index" not in features:
        raise NotLeRobot(f"{root / INFO}: no fps or no task_index feature")
    files = sorted((root / EPISODES_DIR).glob("*/*.parquet"))
    if not files:
        raise NotLeRobot(f"{root}: no {EPISODES_DIR}/*/*.parquet")
    episodes: list[dict[str, Any]] = []
    for f in files:
        t = pq.read_table(f)
        episodes.extend(t.select([c for c in t.column_names if not c.startswith("stats/")]).to_pylist())
    episodes.sort(key=lambda e: e["episode_index"])
    sub = "subtask_index" in features and (root / SUBTASKS).is_file()
    language = "subtask_index" if sub else "task_index"
    texts = read_texts(root / (SUBTASKS if sub else TASKS), language)
    keys = [k for k, ft in features.items() if ft.get("dtype") == "video"]
    return LeRobotSource(root, info, episodes, language, texts, keys)


def frame_language(src: LeRobotSource) -> dict[int, list[int]]:
    """episode_index -> the language column's value of each of its frames, by frame_index."""
    import pyarrow.parquet as pq

    out: dict[int, dict[int, int]] = {}
    for f in src.data_files():
        t = pq.read_table(f, columns=["episode_index", "frame_index", src.language])
        for e, i, v in zip(*(t.column(c).to_pylist() for c in ("episode_index", "frame_index", src.language))):
            out.setdefault(e, {})[i] = v
    return {e: [d[i] for i in sorted(d)] for e, d in out.items()}


def parse_lerobot(path: Path, opts: ParseOptions) -> ParseResult:
    """Clips of a LeRobot v3 folder (module docs); problems are located at the episode."""
    res = ParseResult()
    name = Path(path).name
    try:
        src = read_source(path)
        per_frame = frame_language(src)
    except (NotLeRobot, OSError, KeyError, ValueError) as e:
        res.problems.append((Location(name), str(e)))
        return res
    segs: list[Segment] = []
    for ep in src.episodes:
        e = ep["episode_index"]
        for start, end, v in runs(per_frame.get(e, [])):
            text = src.texts[v] if 0 <= v < len(src.texts) else None
            if text is None:
                res.problems.append((Location(name), f"episode {e}: {src.language} {v} is not in the dataset's list"))
            elif text:
                segs.append(Segment(episode_video_id(e), start, end, text, line=e + 1, where=f"episode {e}"))
    segments_to_records(segs, FORMAT_NAME, name, opts.split, res)
    return res


ANNOTATION_FORMATS = (
    AnnotationFormat(
        FORMAT_NAME,
        parse_lerobot,
        "a LeRobotDataset v3.0 folder: each episode a video, each run of one task (or subtask) a clip",
    ),
)
