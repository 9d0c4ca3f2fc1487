"""Open a LeRobot dataset with LeRobot itself and compare it with what v2c-data expects
(run in the LeRobot virtualenv; ``v2c_data.lerobot.check`` writes EXPECT and runs this).

    python bench/lerobot/check_with_lerobot.py DIR EXPECT.json RESULT.json

EXPECT: ``repo_id``, ``fps``, ``episodes``, ``frames``, ``tasks`` (each frame's task, by
``index``; its subtask where ``language`` is ``subtask_index``), ``probes`` (``index``, ``key`` (the camera) and ``npy``: the RGB frame v2c-data decoded there,
H x W x 3 uint8; in frame order), ``backend``. RESULT: ``problems`` (empty when all agree), the figures, versions, times.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np


def main(root: Path, expect_path: Path, result_path: Path) -> int:
    t0 = time.perf_counter()
    import av
    import lerobot
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    exp = json.loads(expect_path.read_text())
    problems: list[str] = []
    t1 = time.perf_counter()
    ds = LeRobotDataset(exp["repo_id"], root=root, video_backend=exp.get("backend") or None)
    load_s = time.perf_counter() - t1
    if len(ds) != exp["frames"]:
        problems.append(f"len {len(ds)} != {exp['frames']}")
    if ds.fps != exp["fps"]:
        problems.append(f"fps {ds.fps} != {exp['fps']}")
    if ds.num_episodes != exp["episodes"]:
        problems.append(f"episodes {ds.num_episodes} != {exp['episodes']}")
    column = exp.get("language", "task_index")  # subtask_index: the commands are the subtasks
    texts = ds.meta.subtasks if column == "subtask_index" else ds.meta.tasks
    names = [texts.iloc[int(i)].name for i in ds.hf_dataset[column]]
    order = [int(i) for i in ds.hf_dataset["index"]]
    tasks = [t for _, t in sorted(zip(order, names))]
    bad = [i for i, (a, b) in enumerate(zip(tasks, exp["tasks"])) if a != b]
    if len(tasks) != len(exp["tasks"]) or bad:
        problems.append(f"{len(bad)} frame(s) with another task, first at index {bad[:3]}")
    t2 = time.perf_counter()
    probes = exp["probes"]
    refs = [np.load(p["npy"]).astype(np.float32) for p in probes]
    got, diffs = [], []
    for p in probes:
        item = ds[p["index"]]
        key = p.get("key") or ds.meta.video_keys[0]
        got.append(item[key].permute(1, 2, 0).numpy().astype(np.float32) * 255.0)
        said = item["subtask" if column == "subtask_index" else "task"]
        if said != exp["tasks"][p["index"]]:
            problems.append(f"index {p['index']}: {column} {said!r} != {exp['tasks'][p['index']]!r}")
    decode_s = time.perf_counter() - t2
    for i, (g, r) in enumerate(zip(got, refs)):
        own = float(np.abs(g - r).mean())
        # the probes next to it (the frame before or after, where two clips meet): a frame read at
        # the wrong time matches one of those better than its own
        others = [
            float(np.abs(g - refs[j]).mean()) for j in (i - 1, i + 1) if 0 <= j < len(refs) and refs[j].shape == r.shape
        ]
        diffs.append(own)
        # (a video that stands still has neighbours equal to the frame: only a clearly better one counts)
        if own > exp.get("max_mean_abs_diff", 3.0) or (others and min(others) + 0.5 < own):
            problems.append(
                f"index {probes[i]['index']}: frame differs from ours (mean |diff| {own:.2f}, nearest other {min(others) if others else None})"
            )
    result = {
        "problems": problems,
        "frames": len(ds),
        "episodes": ds.num_episodes,
        "fps": ds.fps,
        "probes": len(probes),
        "mean_abs_diff_max": max(diffs) if diffs else None,
        "backend": ds.video_backend,
        "versions": {"lerobot": getattr(lerobot, "__version__", "?"), "torch": torch.__version__, "av": av.__version__},
        "seconds": {"import": round(t1 - t0, 2), "open": round(load_s, 2), "decode_probes": round(decode_s, 2)},
    }
    result_path.write_text(json.dumps(result, indent=1))
    print(json.dumps(result))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])))
