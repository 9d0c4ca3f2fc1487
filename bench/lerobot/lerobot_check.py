"""Does LeRobot load what v2c-data wrote? Expectations from our side, the check in LeRobot's.

``expectations(ds, root, work)`` says what LeRobot must find in the LeRobot folder ``root``
(written by ``export --format lerobot`` or updated by ``--update``): each frame's task (the
command of the clip that covers it) and, at the first and last frame of every clip, the frame
itself as v2c-data decodes it from the dataset's own video. ``run_check(python, root, expect)``
runs ``check_with_lerobot.py`` with the LeRobot virtualenv's ``python`` (make it with
``make_venv.sh``) and returns its result. Used by tests/test_lerobot.py and bench_lerobot.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

HERE = Path(__file__).resolve().parent
SCRIPT = HERE / "check_with_lerobot.py"


def lerobot_python() -> str | None:
    """The LeRobot virtualenv's python: $V2C_LEROBOT_PYTHON, else the default venv if made."""
    p = os.environ.get("V2C_LEROBOT_PYTHON")
    if p:
        return p
    default = Path.home() / ".cache/v2c-data/lerobot-venv/bin/python"
    return str(default) if default.exists() else None


def expectations(ds: Any, root: Path, work: Path, *, repo_id: str = "v2c/check", backend: str | None = None) -> dict:
    from v2c_data.annotations.export import _ordered_rows
    from v2c_data.features.plan import video_paths
    from v2c_data.lerobot.meta import frame_texts, read_v2c_meta
    from v2c_data.lerobot.update import episode_map
    from v2c_data.video.reader import iter_frames

    import cv2

    info = json.loads((root / "meta/info.json").read_text())
    eps = sorted(
        (r for f in sorted((root / "meta/episodes").glob("*/*.parquet")) for r in pq.read_table(
            f, columns=["episode_index", "length", "dataset_from_index"]).to_pylist()),
        key=lambda r: r["episode_index"],
    )  # fmt: skip
    videos = episode_map(ds, root)
    v2c = read_v2c_meta(root) or {}  # our export's record (episodes, cameras, language); None for LeRobot's own
    cams = v2c.get("cameras", {})
    by_video: dict[str, list] = {}
    for r in _ordered_rows(ds):
        by_video.setdefault(r.video_id, []).append(r)
    tasks: list[str] = []
    probes = []
    paths = video_paths(ds, list(videos.values()), None, "auto", "ch0")
    work.mkdir(parents=True, exist_ok=True)
    for ep in eps:
        vid = videos[ep["episode_index"]]
        clips = by_video.get(vid, [])
        tasks += frame_texts(clips, ep["length"])
        want = sorted({f for c in clips for f in (c.start_frame, min(c.end_frame, ep["length"]) - 1)})
        got = dict(iter_frames(paths[vid][0], wanted=np.array(want), stop=max(want) + 1)) if want else {}
        key = next((k for k, v in cams.get(str(ep["episode_index"]), {}).items() if v == vid), None)
        for f in want:
            npy = work / f"{vid}_{f}.npy"
            np.save(npy, cv2.cvtColor(got[f], cv2.COLOR_BGR2RGB))
            probes.append({"index": ep["dataset_from_index"] + f, "npy": str(npy), "key": key})
    rec = ds.meta.get("lerobot") or {}
    language = v2c.get("language") or (rec.get("language") if rec.get("source") else None) or "task_index"
    return {
        "language": language,
        "repo_id": repo_id,
        "fps": info["fps"],
        "episodes": len(eps),
        "frames": sum(e["length"] for e in eps),
        "tasks": tasks,
        "probes": probes,
        "backend": backend,
    }


def run_check(python: str, root: Path, expect: dict, work: Path, timeout: float = 900) -> dict:
    """Run the check in the LeRobot virtualenv; the result (``problems`` empty when LeRobot agrees)."""
    work.mkdir(parents=True, exist_ok=True)
    e, r = work / "expect.json", work / "result.json"
    e.write_text(json.dumps(expect))
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", HF_HOME=str(work / "hf-home"))
    p = subprocess.run([python, str(SCRIPT), str(root), str(e), str(r)], capture_output=True, text=True,
                       timeout=timeout, env=env)  # fmt: skip
    if not r.exists():
        raise RuntimeError(
            f"the LeRobot check did not run (exit {p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
        )
    return json.loads(r.read_text())


if __name__ == "__main__":  # python bench/lerobot/lerobot_check.py DATASET LEROBOT_DIR
    from v2c_data import Dataset

    py = lerobot_python() or sys.exit("no LeRobot virtualenv: run bench/lerobot/make_venv.sh")
    d, root = Dataset.open(sys.argv[1]), Path(sys.argv[2])
    print(
        json.dumps(
            run_check(py, root, expectations(d, root, root.parent / "lerobot-check"), root.parent / "lerobot-check"),
            indent=1,
        )
    )
