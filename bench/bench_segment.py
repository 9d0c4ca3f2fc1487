"""Benchmark for `v2c-data segment` (issues #3, #15, #25).

Builds Breakfast-like synthetic videos (320x240, 15 fps, minutes long, clips tiling each
video as in IIT-V2C), once per source codec (``--sources``: mjpg = intra-only, xvid = MPEG-4
part 2 with a GOP of 12, as OpenCV writes it), and measures on the same files:
  (a) plain sequential OpenCV decode of every frame (the floor)
  (b) segment without writing clips
  (c) segment --write-clips (default --codec copy: packets copied, smart cut), one process
      (c2: --jobs 2; c3: --jobs auto, one worker per usable core)
  (c_enc) segment --write-clips --codec mjpg: every clip frame decoded and re-encoded (before #25)
  (d) per-clip seek-and-read (cap.set(POS_FRAMES) per clip), writing the same clip files
  (e) the public V2C pattern: every frame written to PNG, then read back per clip
and the peak memory of segment --write-clips on a short and a long (default 1 hour) video.

Run:  python bench/bench_segment.py [--videos 4 --minutes 3 --long-minutes 60] [--sources mjpg,xvid] [--skip-memory]

Targets (issue #25): intra-only sources (c3) >= 20x (e) and >= 1x (a); XVID (c3) >= 8x (e)
and >= 0.5x (a); memory flat in the video's length. The default of 4 videos lets 2 or 4
workers share the videos evenly (IIT-V2C has 419 videos; 3 on 2 workers leaves one alone).
"""
from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from public_baseline import dump_frames_to_png  # bench/ is on sys.path when run as a script
from v2c_data import Dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.video.segment import segment
from v2c_data.synthetic.videos import make_synthetic


def plain_decode(paths: list[Path]) -> int:
    n = 0
    for p in paths:
        cap = cv2.VideoCapture(str(p))
        while True:
            ok, _ = cap.read()
            if not ok:
                break
            n += 1
        cap.release()
    return n


def seek_per_clip(clips, videos: dict[str, Path], out: Path) -> None:
    for c in clips:
        cap = cv2.VideoCapture(str(videos[c.video_id]))
        cap.set(cv2.CAP_PROP_POS_FRAMES, c.start)
        w = cv2.VideoWriter(str(out / f"{c.clip_id}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240))
        for _ in range(c.end - c.start):
            ok, f = cap.read()
            if not ok:
                break
            w.write(f)
        w.release()
        cap.release()


def png_pipeline(clips, videos: dict[str, Path], out: Path) -> None:
    dump_frames_to_png(videos, out)
    for c in clips:  # then every clip reads its frames back
        for i in range(c.start, c.end):
            cv2.imread(str(out / c.video_id / f"{i:06d}.png"))


FOURCC = {"mjpg": "MJPG", "xvid": "XVID"}


def transcode(videos: dict[str, Path], fourcc: str, out: Path) -> dict[str, Path]:
    """The same videos written again with OpenCV in another codec (same names, under ``out``)."""
    done = {}
    for vid, p in videos.items():
        q = out / p.name
        out.mkdir(parents=True, exist_ok=True)
        cap = cv2.VideoCapture(str(p))
        w = cv2.VideoWriter(str(q), cv2.VideoWriter_fourcc(*fourcc), 15, (320, 240))
        while True:
            ok, f = cap.read()
            if not ok:
                break
            w.write(f)
        w.release()
        cap.release()
        done[vid] = q
    return done


def write_long_video(path: Path, minutes: float, fourcc: str = "MJPG") -> int:
    """A long video with cheap moving content (rendering must not dominate the benchmark)."""
    n = int(minutes * 60 * 15)
    path.parent.mkdir(parents=True, exist_ok=True)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 15, (320, 240))
    base = np.full((240, 320, 3), 120, np.uint8)
    for i in range(n):
        f = base.copy()
        x = (i * 3) % 300
        f[100:140, x:x + 20] = (40, 40, 220)
        w.write(f)
    w.release()
    return n


def peak_rss_mb_of_segment(ds: Path, root: Path, ann: Path) -> float:
    code = (
        "import sys\n"
        "from v2c_data.video.segment import segment\n"
        f"segment({str(ds)!r}, {str(root)!r}, layout='flat', write_clips=True, annotations=[{str(ann)!r}], fmt='iit-v2c')\n"
        # VmHWM, not ru_maxrss: Linux carries ru_maxrss across fork+exec from the parent
        "print([int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM')][0] / 1024)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def long_video_case(tmp: Path, minutes: float, fourcc: str = "MJPG") -> tuple[float, int]:
    root = tmp / f"long{minutes}{fourcc}"
    n = write_long_video(root / "P90_cam01_P90_tea.avi", minutes, fourcc)
    ann = tmp / f"long{minutes}{fourcc}_train.txt"
    recs, pos, k, rng = [], 0, 1, np.random.default_rng(0)
    while pos < n - 2:
        length = int(min(rng.integers(2, 400), n - pos))
        recs.append(f"P90_cam01_P90_tea_{k}\n{pos} {pos + length}\nrighthand carry cup\n\n")
        pos, k = pos + length, k + 1
    ann.write_text("".join(recs))
    return peak_rss_mb_of_segment(tmp / f"ds_long{minutes}{fourcc}", root, ann), n


def cpu_seconds() -> float:
    """CPU time of this process and its finished children (worker processes), all threads."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_approaches(s, videos: dict[str, Path], root: Path, tmp: Path, tag: str) -> dict[str, float]:
    """Frames/s of every approach on ``videos`` (all under ``root``), the same files for each;
    also CPU ms per frame (``cpu_<name>``), which other jobs on the machine disturb far less."""
    paths = list(videos.values())
    results: dict[str, float] = {}
    cpu: dict[str, float] = {}
    c0 = cpu_seconds()
    t = time.perf_counter(); n = plain_decode(paths); results["a_plain_decode"] = n / (time.perf_counter() - t)
    cpu["a_plain_decode"] = (cpu_seconds() - c0) * 1000 / n
    for name, kw in (("b_segment", {}), ("c_segment_write_clips", {"write_clips": True}),
                     ("c2_segment_write_clips_jobs2", {"write_clips": True, "jobs": 2}),
                     ("c3_segment_write_clips_jobs_auto", {"write_clips": True, "jobs": "auto"}),
                     ("c_enc_segment_write_clips_codec_mjpg", {"write_clips": True, "codec": "mjpg"})):
        ds = tmp / f"ds_{tag}_{name}"
        import_annotations(ds, s.annotation_files, "iit-v2c")
        c0 = cpu_seconds()
        t = time.perf_counter(); segment(ds, root, layout="flat", **kw)
        results[name] = n / (time.perf_counter() - t)
        cpu[name] = (cpu_seconds() - c0) * 1000 / n
        if name == "c_segment_write_clips":
            modes = Dataset.open(ds).read_df("clips")["clip_write_mode"].value_counts().to_dict()
            print(f"[{tag}] clip_write_mode: {modes}")
    out = tmp / f"seek_{tag}"; out.mkdir()
    c0 = cpu_seconds()
    t = time.perf_counter(); seek_per_clip(s.clips, videos, out)
    results["d_seek_per_clip"] = n / (time.perf_counter() - t)
    cpu["d_seek_per_clip"] = (cpu_seconds() - c0) * 1000 / n
    out = tmp / f"png_{tag}"; out.mkdir()
    c0 = cpu_seconds()
    t = time.perf_counter(); png_pipeline(s.clips, videos, out)
    results["e_png_pipeline"] = n / (time.perf_counter() - t)
    cpu["e_png_pipeline"] = (cpu_seconds() - c0) * 1000 / n
    shutil.rmtree(out)
    print(f"\n[{tag}] {n} frames decoded per approach")
    print(f"{'approach':38s} {'frames/s':>10s} {'x plain':>8s} {'x PNG':>8s} {'CPU ms/frame':>13s}")
    for k, v in results.items():
        print(f"{k:38s} {v:10.0f} {v / results['a_plain_decode']:8.2f} {v / results['e_png_pipeline']:8.2f} "
              f"{cpu[k]:13.3f}")
    results.update({f"cpu_{k}": v for k, v in cpu.items()})
    return results


def print_results(tag: str, results: dict[str, float]) -> None:
    a, e = results["a_plain_decode"], results["e_png_pipeline"]
    for k, v in results.items():
        if k.startswith("cpu_"):
            print(f"RESULT {tag}_{k}_ms_per_frame {v:.3f} ms")
        else:
            print(f"RESULT {tag}_{k}_fps {v:.0f} frames/s")
    cpu_e = results["cpu_e_png_pipeline"]
    print(f"RESULT {tag}_cpu_e_over_c {cpu_e / results['cpu_c_segment_write_clips']:.2f} x (CPU per frame, PNG / cut)")
    print(f"RESULT {tag}_cpu_a_over_c {results['cpu_a_plain_decode'] / results['cpu_c_segment_write_clips']:.2f} x")
    print(f"RESULT {tag}_b_over_a {results['b_segment'] / a:.2f} x")
    for k in ("c_segment_write_clips", "c3_segment_write_clips_jobs_auto", "c_enc_segment_write_clips_codec_mjpg"):
        print(f"RESULT {tag}_{k.split('_segment')[0]}_over_e {results[k] / e:.2f} x")
        print(f"RESULT {tag}_{k.split('_segment')[0]}_over_a {results[k] / a:.2f} x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--videos", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=3.0, help="length of each benchmark video")
    ap.add_argument("--long-minutes", type=float, default=60.0, help="length of the memory-test video")
    ap.add_argument("--sources", default="mjpg,xvid", help="source codecs to measure (mjpg, xvid)")
    ap.add_argument("--tmp", default=None)
    ap.add_argument("--skip-memory", action="store_true", help="skip the peak-memory runs (the long video)")
    a = ap.parse_args()
    from machine import print_machine  # bench/machine.py (bench/ is on sys.path when run as a script)

    print_machine()
    tmp = Path(a.tmp or tempfile.mkdtemp(prefix="v2c-bench-seg-"))
    frames_per_video = int(a.minutes * 60 * 15)
    clips_per_video = max(2, frames_per_video // 45)
    t = time.perf_counter()
    s = make_synthetic(tmp / "raw", n_videos=a.videos, clips_per_video=clips_per_video, min_len=2, max_len=88,
                       layouts=("flat",), gap_prob=0.05)
    print(f"built {a.videos} videos x ~{a.minutes} min, {len(s.clips)} clips in {time.perf_counter() - t:.1f} s")
    from v2c_data.video.segment import resolve_jobs

    print(f"--jobs auto = {resolve_jobs('auto', a.videos)} worker process(es) here")
    all_results = {}
    for src in a.sources.split(","):
        videos = s.videos if src == "mjpg" else transcode(s.videos, FOURCC[src], tmp / f"raw_{src}")
        root = s.flat_root if src == "mjpg" else tmp / f"raw_{src}"
        all_results[src] = run_approaches(s, videos, root, tmp, src)
    memory = {}
    if not a.skip_memory:
        for src in a.sources.split(","):
            memory[src] = (long_video_case(tmp, 1.0, FOURCC[src]), long_video_case(tmp, a.long_minutes, FOURCC[src]))
    for src, (short, long) in memory.items():
        print(f"[{src}] peak RSS segment --write-clips: {short[0]:.0f} MB ({short[1]} frames), "
              f"{long[0]:.0f} MB ({long[1]} frames)")
    for src, results in all_results.items():
        print_results(src, results)
    for src, (short, long) in memory.items():
        print(f"RESULT {src}_peak_rss_short_mb {short[0]:.0f} MB")
        print(f"RESULT {src}_peak_rss_long_mb {long[0]:.0f} MB")
    if not a.tmp:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
