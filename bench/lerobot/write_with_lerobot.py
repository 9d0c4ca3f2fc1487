"""Write a small LeRobotDataset v3.0 with LeRobot's own API (run in the LeRobot virtualenv).

    python bench/lerobot/write_with_lerobot.py OUT_DIR

Three episodes from one camera (``observation.images.front``), a 2-D state and action, at
10 fps. Episode 1 holds two tasks (frames 0-24 and 25-54), the others one each. Each frame
draws its episode and frame number as bars, so a frame read back at the wrong time shows.
This is what ``tests/test_lerobot.py`` imports: a dataset LeRobot wrote, not one we wrote.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

FPS = 10
H, W = 96, 128
EPISODES = [
    [("pick up the red cup", 40)],
    [("open the drawer", 25), ("close the drawer", 30)],
    [("wipe the table", 30)],
]


def frame(ep: int, i: int) -> np.ndarray:
    img = np.zeros((H, W, 3), dtype=np.uint8)
    img[:, :, 0] = 40 + 50 * ep
    img[: H // 2, : (i * 2) % W + 2, 1] = 255  # a bar as long as the frame number
    img[H // 2 :, : (ep * 30 + 10), 2] = 200  # the episode's own bar
    img[H // 2 :, W - 1 - (i % 16) * 8 : W - (i % 16) * 8 + 6, :] = 255  # moves every frame
    return img


def main(out: Path) -> None:
    features = {
        "observation.images.front": {"dtype": "video", "shape": (H, W, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["dx", "dy"]},
    }
    ds = LeRobotDataset.create("v2c/lerobot-written", fps=FPS, features=features, root=out, use_videos=True)
    for ep, tasks in enumerate(EPISODES):
        i = 0
        for task, n in tasks:
            for _ in range(n):
                ds.add_frame(
                    {
                        "observation.images.front": frame(ep, i),
                        "observation.state": np.array([ep, i], dtype=np.float32),
                        "action": np.array([0.1 * i, -0.1 * ep], dtype=np.float32),
                        "task": task,
                    }
                )
                i += 1
        ds.save_episode()
    ds.finalize()
    print(f"wrote {out}: {ds.meta.total_episodes} episodes, {ds.meta.total_frames} frames, {ds.meta.total_tasks} tasks")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
