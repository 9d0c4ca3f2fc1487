"""LeRobot export / update and LeRobot's own check of them (issue #34).

Breakfast-like videos (320x240, 15 fps, XVID in AVI as the release ships, 3 min each by
default), ~26 clips a video tiling it with a few gaps. Measures:

- ``export --format lerobot`` (packets copied into MP4) against re-encoding the same videos
  to H.264 MP4 (libx264 veryfast, what a re-encoding converter does at the least): seconds
  and the ratio;
- three commands and one boundary edited, then ``--update``: seconds and the bytes rewritten
  against the dataset's size (videos untouched, checked by hash);
- when the LeRobot virtualenv is there (bench/lerobot/make_venv.sh): LeRobot 0.4.4 opens the
  export and the updated copy and agrees (tasks of every frame, decoded frames at every clip's
  ends), with the seconds it took.

Run:  python bench/bench_lerobot.py [--videos 12] [--minutes 3]
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "lerobot"))


def _tree_hashes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()
    }


def make_dataset(d: Path, videos: int, frames: int, seed: int = 0) -> Path:
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.synthetic.indexed import index_frame
    from v2c_data.synthetic.videos import random_command
    from v2c_data.video.register import add_videos

    rng = np.random.default_rng(seed)
    raw = d / "videos"
    raw.mkdir(parents=True)
    lines = ["clip_id,video_id,start_frame,end_frame,command,split"]
    noise = rng.integers(0, 40, (240, 320, 3), dtype=np.uint8)
    for v in range(videos):
        vid = f"P{3 + v:02d}_cam01_P{3 + v:02d}_coffee"
        w = cv2.VideoWriter(str(raw / f"{vid}.avi"), cv2.VideoWriter_fourcc(*"XVID"), 15, (320, 240))
        for i in range(frames):
            w.write(cv2.add(index_frame(i), np.roll(noise, i, axis=1)))
        w.release()
        pos, k = 0, 0
        split = "train" if v % 4 else "test"
        while pos < frames - 2:
            k += 1
            n = int(rng.integers(2, 100))
            end = min(pos + n, frames)
            lines.append(f"{vid}_{k},{vid},{pos},{end},{random_command(rng)},{split}")
            pos = end + (int(rng.integers(1, 10)) if rng.random() < 0.1 else 0)
    (d / "clips.csv").write_text("\n".join(lines) + "\n")
    ds = d / "ds"
    add_videos(ds, [raw])
    import_annotations(ds, [d / "clips.csv"], "csv")
    return ds


def main() -> None:
    from machine import print_machine

    ap = argparse.ArgumentParser()
    ap.add_argument("--videos", type=int, default=12)
    ap.add_argument("--minutes", type=float, default=3.0)
    a = ap.parse_args()
    print_machine()
    frames = int(a.minutes * 60 * 15)
    d = Path(tempfile.mkdtemp(prefix="v2c-bench-lerobot-"))
    try:
        run(d, a.videos, frames)
    finally:
        shutil.rmtree(d, ignore_errors=True)  # ~1.5 GB of videos at the defaults


def run(d: Path, videos: int, frames: int) -> None:
    from v2c_data import Dataset
    from v2c_data.annotate.ops import edit_clip
    from v2c_data.annotations.export import _ordered_rows
    from v2c_data.features.plan import video_paths
    from v2c_data.lerobot import export_lerobot, update_lerobot
    from v2c_data.video.mp4 import _reencode

    dsp = make_dataset(d, videos, frames)
    ds = Dataset.open(dsp)
    rows = _ordered_rows(ds)
    print(f"{videos} videos x {frames} frames (XVID AVI 320x240, 15 fps), {len(rows)} clips")
    exported_at = ds.current_version()
    t = time.perf_counter()
    export_lerobot(ds, rows, d / "lr")
    t_export = time.perf_counter() - t
    paths = video_paths(ds, sorted({r.video_id for r in rows}), None, "auto", "ch0")
    t = time.perf_counter()
    for i, (p, _) in enumerate(paths.values()):
        _reencode(p, d / "reenc" / f"{i}.mp4", 15, 0, None)
    t_reenc = time.perf_counter() - t
    total = videos * frames
    print(f"export --format lerobot (packet copy): {t_export:.1f} s ({total / t_export:.0f} frames/s)")
    print(f"re-encode to H.264 MP4 (baseline):     {t_reenc:.1f} s ({total / t_reenc:.0f} frames/s)")
    print(f"RESULT lerobot_export_vs_reencode {t_reenc / t_export:.1f} x")

    shutil.copytree(d / "lr", d / "lr-updated")
    before = _tree_hashes(d / "lr-updated")
    for r, change in zip(rows[:4], ({"command": "righthand open fridge"}, {"command": "lefthand take cup"},
                                     {"command": "bothhand stir tea"}, {"start": rows[3].start_frame + 1})):  # fmt: skip
        edit_clip(ds, r.clip_id, **change, base_version=ds.current_version(), actor="bench", reason="bench")
    t = time.perf_counter()
    written = update_lerobot(ds, _ordered_rows(ds), d / "lr-updated")
    t_update = time.perf_counter() - t
    after = _tree_hashes(d / "lr-updated")
    changed = sorted(k for k in after if before.get(k) != after[k])
    size = sum(p.stat().st_size for p in (d / "lr-updated").rglob("*") if p.is_file())
    rewritten = sum((d / "lr-updated" / k).stat().st_size for k in changed)
    assert not [k for k in changed if k.startswith("videos/")], "a video changed"
    print(f"--update after 3 command edits and 1 boundary: {t_update:.2f} s, {len(written)} files, "
          f"{rewritten / 1e3:.0f} kB of {size / 1e6:.1f} MB rewritten: {', '.join(changed)}")  # fmt: skip
    print(f"RESULT lerobot_update_s {t_update:.2f} s")

    from lerobot_check import expectations, lerobot_python, run_check

    py = lerobot_python()
    if py is None:
        print("no LeRobot virtualenv (bench/lerobot/make_venv.sh): LeRobot's check not run")
        return
    for name, root in (("export", d / "lr"), ("updated", d / "lr-updated")):
        dv = Dataset.open(dsp)
        if name == "export":  # the export holds the clips as they were before the edits
            from v2c_data.annotate.versions import at_version

            dv = at_version(dsp, exported_at)
        t = time.perf_counter()
        r = run_check(py, root, expectations(dv, root, d / f"chk-{name}"), d / f"chk-{name}")
        print(f"LeRobot {r['versions']['lerobot']} ({r['backend']}) on the {name}: problems {r['problems']}, "
              f"{r['frames']} frames, {r['probes']} frames compared (max mean |diff| {r['mean_abs_diff_max']}), "
              f"{time.perf_counter() - t:.1f} s in all; {r['seconds']}")  # fmt: skip
        print(f"RESULT lerobot_check_{name} {len(r['problems'])} problems")


if __name__ == "__main__":
    main()
