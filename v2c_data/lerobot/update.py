"""``export --format lerobot --update DIR``: write the clips' commands back into a LeRobot dataset.

Only the language changes: the per-frame column the commands came from (``task_index``, or
``subtask_index`` where the dataset has subtasks) in the ``data/`` files whose frames now say
something else, the text list (``meta/tasks.parquet`` / ``meta/subtasks.parquet``: existing
texts keep their index, new ones are appended, unused ones stay), and the metadata that
follows from it (each changed episode's ``tasks`` and that column's stats in
``meta/episodes/``, ``total_tasks`` in ``info.json``, ``meta/stats.json``). Every other column
of every file is rewritten as it was; videos are never opened. A frame no clip covers gets
the empty text ``""``. Files are replaced atomically, one by one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..annotations.lerobot import INFO, SUBTASKS, TASKS, episode_video_id, read_source, read_texts
from ..dataset import Dataset
from ..errors import ConfigError
from ..fsutil import atomic_write_with
from ..records import ClipRecord
from .meta import feature_stats, frame_texts, read_v2c_meta, write_json, write_texts


def episode_map(ds: Dataset, root: Path) -> dict[int, str]:
    """episode_index -> video id, from the export's ``meta/v2c.json`` or the import's record."""
    meta = read_v2c_meta(root)
    if meta is not None:
        return {int(e): v for v, e in meta["episodes"].items()}
    rec = ds.meta.get("lerobot") or {}
    if rec.get("source") and Path(rec["source"]).resolve() == root.resolve():
        return {int(e): v for v, e in rec["episodes"].items()}
    raise ConfigError(
        f"{root}: this dataset was not imported from it (`import --format lerobot {root}`) nor exported to it; "
        "nothing says which episode is which video"
    )


def update_lerobot(ds: Dataset, rows: list[ClipRecord], root: Path) -> list[Path]:
    """Rewrite the language of the LeRobot dataset in ``root`` from ``rows`` (module docs);
    returns the files rewritten (none when nothing changed)."""
    import pyarrow.parquet as pq

    src = read_source(root)
    videos = episode_map(ds, root)
    lengths = {ep["episode_index"]: ep["length"] for ep in src.episodes}
    unknown = sorted(set(videos) - set(lengths))
    if unknown:
        raise ConfigError(f"{root}: episode(s) {unknown[:5]} are not in this LeRobot dataset")
    by_video: dict[str, list[ClipRecord]] = {}
    for r in rows:
        by_video.setdefault(r.video_id, []).append(r)
    texts = list(src.texts)
    index_of = {t: i for i, t in reversed(list(enumerate(texts)))}
    wanted: dict[int, np.ndarray] = {}
    for e, vid in videos.items():
        values = []
        for t in frame_texts(by_video.get(vid, []), lengths[e]):
            if t not in index_of:
                index_of[t] = len(texts)
                texts.append(t)
            values.append(index_of[t])
        wanted[e] = np.array(values, dtype=np.int64)
    written: list[Path] = []
    changed: dict[int, np.ndarray] = {}
    for f in src.data_files():
        table = pq.read_table(f)
        ep = table.column("episode_index").to_numpy()
        fi = table.column("frame_index").to_numpy()
        old = table.column(src.language).to_numpy()
        new = old.copy()
        for e in np.unique(ep):
            if int(e) in wanted:
                m = ep == e
                new[m] = wanted[int(e)][fi[m]]
        if not np.array_equal(old, new):
            for e in np.unique(ep[old != new]):
                changed[int(e)] = wanted[int(e)]
            col = table.schema.get_field_index(src.language)
            table = table.set_column(col, table.schema.field(col), [new.astype(old.dtype)])
            atomic_write_with(f, lambda p, t=table: pq.write_table(t, p, compression="snappy"), suffix=".parquet")
            written.append(f)
    if not changed:
        return written
    if len(texts) > len(src.texts):
        path = root / (SUBTASKS if src.language == "subtask_index" else TASKS)
        write_texts(path, texts, src.language)
        written.append(path)
    written += _episodes_meta(src, changed, texts)
    written += _info_and_stats(src, root, len(texts))
    return written


def _episodes_meta(src: Any, changed: dict[int, np.ndarray], texts: list[str]) -> list[Path]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    written = []
    for f in sorted((src.root / "meta/episodes").glob("*/*.parquet")):
        table = pq.read_table(f)
        rows = table.to_pylist()
        touched = False
        for row in rows:
            values = changed.get(row["episode_index"])
            if values is None:
                continue
            touched = True
            if src.language == "task_index" and "tasks" in row:
                row["tasks"] = list(dict.fromkeys(texts[v] for v in values.tolist()))
            for stat, v in feature_stats(values).items():
                if f"stats/{src.language}/{stat}" in row:
                    row[f"stats/{src.language}/{stat}"] = v
        if touched:
            new = pa.Table.from_pylist(rows, schema=table.schema)
            atomic_write_with(f, lambda p, t=new: pq.write_table(t, p, compression="snappy"), suffix=".parquet")
            written.append(f)
    return written


def _info_and_stats(src: Any, root: Path, n_texts: int) -> list[Path]:
    import pyarrow.parquet as pq

    written = []
    if src.language == "task_index":
        info = dict(src.info, total_tasks=n_texts)
        write_json(root / INFO, info)
        written.append(root / INFO)
    stats_path = root / "meta/stats.json"
    if stats_path.is_file():
        stats = json.loads(stats_path.read_text())
        if src.language in stats:
            values = np.concatenate(
                [pq.read_table(f, columns=[src.language]).column(0).to_numpy() for f in src.data_files()]
            )
            stats[src.language] = feature_stats(values)
            write_json(stats_path, stats)
            written.append(stats_path)
    return written


__all__ = ["update_lerobot", "episode_map", "episode_video_id", "read_texts"]
