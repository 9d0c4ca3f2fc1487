"""Consensus: what an agreement report costs at 11,000 clips, and keys and seconds per
adjudicated video on the page.

1. **Report.** A dataset of VIDEOS videos, each annotated by two people (tracks ``ana`` and
   ``ben``, CLIPS clips each; ben's boundaries moved by up to 15 frames, one command in
   five different): ``track_agreement`` (the library) and ``v2c-data agree DS --tracks
   --json`` (a fresh process, as a user runs it), timed; the baseline is ``agree`` of two
   whole datasets over the same clips, which a lab had to do before (one export per annotator).
2. **Page.** ``serve`` (the real command), a reviewer in Chromium adjudicates PAGE_VIDEOS
   videos of a small dataset of index-frame videos by keys alone: open the video, ``T``,
   ``Shift+2`` (ben's track whole), ``←`` to the first boundary, ``1`` (ana's segment there),
   ``Enter``. Printed: keys and seconds per adjudicated video (from the first key to the
   answer of the commit), and whether each video's clips came out as chosen.

Run: ``python bench/bench_consensus.py [--videos 400] [--clips 14] [--page-videos 6]``
(needs /usr/bin/chromium for part 2; ``--no-page`` skips it).
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import print_machine

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotate.consensus import track_agreement
from v2c_data.examples import example_dataset
from v2c_data.schemas import get_schema

WORDS = ["righthand take cup", "righthand pour milk", "lefthand stir coffee", "righthand carry spatula", "wait"]
CHROMIUM = "/usr/bin/chromium"


def build(root: Path, videos: int, clips: int, seed: int = 0) -> tuple[Path, Path]:
    """The two-track dataset (one commit) and, for the baseline, ben's track as a dataset of its own."""
    rng = random.Random(seed)
    ds = example_dataset("x_1\n0 10\nwait\n\n")
    d = Dataset.open(ds)
    vids = [f"P{10 + i % 40:02d}_cam01_P{10 + i % 40:02d}_v{i:04d}" for i in range(videos)]
    frames = clips * 60
    d.write("videos", get_schema("videos").table_from_rows(
        [{"video_id": v, "status": "ok", "frames_decodable": frames} for v in vids]))
    rows, ben_rows = [], []
    k = 0
    for v in vids:
        cuts = sorted(rng.sample(range(30, frames - 30), clips - 1))
        bounds = [0, *cuts, frames]
        ben_bounds = [0, *sorted({min(frames - 1, max(1, c + rng.randint(-15, 15))) for c in cuts}), frames]
        for who, bs in (("ana", bounds), ("ben", ben_bounds)):
            for j, (s, e) in enumerate(zip(bs, bs[1:])):
                cmd = WORDS[(j + (1 if who == "ben" and rng.random() < 0.2 else 0)) % len(WORDS)]
                k += 1
                r = {"clip_id": f"{v}_{k}", "video_id": v, "start_frame": s, "end_frame": e, "command": cmd,
                     "source_format": "csv", "source_file": "bench.csv", "source_line": k, "track": who}
                rows.append(r)
                if who == "ben":
                    ben_rows.append({**r, "track": None})
    an.commit_clips(d, get_schema("clips").table_from_rows(rows), command="import", actor="bench")
    other = Path(tempfile.mkdtemp()) / "ben"
    od = Dataset.create(other)
    od.write("videos", d.read("videos"))
    an.commit_clips(od, get_schema("clips").table_from_rows(ben_rows), command="import", actor="bench")
    return ds, other


def report_part(args) -> dict:
    ds, ben = build(Path(tempfile.mkdtemp()), args.videos, args.clips)
    n = Dataset.open(ds).read("clips").num_rows - 1
    print(f"dataset: {args.videos} videos x 2 tracks x ~{args.clips} clips = {n:,} track clips")
    t0 = time.perf_counter()
    rep = track_agreement(ds)
    lib = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "v2c_data.cli.main", "agree", str(ds), "--tracks", "--json"],
                         capture_output=True, text=True, check=True).stdout
    cli = time.perf_counter() - t0
    j = json.loads(out)
    # the baseline: two whole datasets compared (ana's clips as a dataset, ben's as another)
    ana_only = Path(tempfile.mkdtemp()) / "ana"
    ad = Dataset.create(ana_only)
    ad.write("videos", Dataset.open(ds).read("videos"))
    rows = [{**r, "track": None} for r in an.read_clips(ds).to_pylist() if r.get("track") == "ana"]
    an.commit_clips(ad, get_schema("clips").table_from_rows(rows), command="import", actor="bench")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "v2c_data.cli.main", "agree", str(ana_only), str(ben), "--json"],
                   capture_output=True, text=True, check=True)
    base = time.perf_counter() - t0
    f = rep.overall.to_json()
    print(f"RESULT report library {lib:.2f} s; agree --tracks (a new process) {cli:.2f} s; "
          f"agree of two exported datasets (baseline) {base:.2f} s: ratio {base / cli:.2f}x")
    print(f"RESULT overall F1@10/25/50 {f['f1@10']:.1f}/{f['f1@25']:.1f}/{f['f1@50']:.1f}, Edit {f['edit']:.1f}, "
          f"frames {f['frame_accuracy']:.1f}; lowest video {j['disagreement'][0]}")
    return {"clips": n, "library_s": lib, "cli_s": cli, "baseline_s": base}


def page_part(args) -> dict:
    import httpx
    from playwright.sync_api import sync_playwright

    from v2c_data.annotations.importer import import_annotations
    from v2c_data.synthetic.indexed import make_indexed
    from v2c_data.team.db import TeamDB
    from v2c_data.team.tracks import assign_overlap
    from v2c_data.team.users import add_user
    from v2c_data.video.segment import segment

    root = Path(tempfile.mkdtemp())
    s = make_indexed(root / "raw", n_videos=args.page_videos, clips=(40, 60, 50), tail=10)
    ds = root / "ds"
    import_annotations(ds, s.annotation_files, "iit-v2c")
    segment(ds, videos=s.root)
    clips = an.read_clips(ds).to_pylist()
    vids = sorted({c["video_id"] for c in clips})
    db = TeamDB(ds)
    add_user(db, "rita", "reviewer", "bench password 1")
    for n in ("ana", "ben"):
        add_user(db, n, "annotator", "bench password 1")
    assign_overlap(db, vids, ["ana", "ben"], 2, by="bench")
    expect = {}
    for v in vids:
        end = max(c["end_frame"] for c in clips if c["video_id"] == v)
        for who, cut in (("ana", 45), ("ben", 35)):
            for a, b, cmd in ((0, cut, WORDS[0]), (cut, end, WORDS[1 if who == "ana" else 2])):
                an.add_clip(ds, video_id=v, start=a, end=b, command=cmd, track=who, actor=who, reason="bench")
        expect[v] = [(0, 45, WORDS[0]), (45, end, WORDS[2])]  # ana's first segment, ben's (cut) second
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    p = subprocess.Popen([sys.executable, "-m", "v2c_data.cli.main", "serve", str(ds), "--port", str(port), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        base = json.loads(p.stdout.readline())["url"].rsplit("/login", 1)[0]
        httpx.get(base + "/login", timeout=30)
        per, keys_per = [], []
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            pg = b.new_context(viewport={"width": 1280, "height": 900}).new_page()
            pg.goto(base + "/login")
            pg.fill("input[name=username]", "rita")
            pg.fill("input[name=password]", "bench password 1")
            pg.click("button[type=submit]")
            pg.wait_for_selector("body[data-ready='1']", timeout=60000)
            for v in vids:
                pg.evaluate("(v) => v2c.openAt(v, 0)", v)
                pg.wait_for_function("(v) => document.getElementById('s-video').textContent === v", arg=v)
                keys = ["t", "Shift+Digit2", "ArrowLeft", "ArrowLeft", "ArrowLeft", "Digit1", "Enter"]
                t0 = time.perf_counter()
                for k in keys:
                    pg.keyboard.press(k)
                    if k == "t":
                        pg.wait_for_selector("#adjudicate:not([hidden])")
                pg.wait_for_function("(v) => document.getElementById('t-save').textContent.startsWith(`adjudicated ${v}`)",
                                     arg=v, timeout=30000)
                per.append(time.perf_counter() - t0)
                keys_per.append(len(keys))
            b.close()
    finally:
        p.terminate()
        p.wait(20)
    got = {v: [(c["start_frame"], c["end_frame"], c["command"]) for c in an.read_clips(ds).to_pylist()
               if c["video_id"] == v and c.get("track") is None] for v in vids}
    right = sum(got[v] == expect[v] for v in vids)
    print(f"RESULT page: {len(vids)} videos adjudicated by keys, {statistics.mean(keys_per):.0f} keys and "
          f"{statistics.median(per):.2f} s (median; max {max(per):.2f} s) per video; {right}/{len(vids)} as chosen")
    return {"videos": len(vids), "keys": statistics.mean(keys_per), "median_s": statistics.median(per), "right": right}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--videos", type=int, default=400)
    ap.add_argument("--clips", type=int, default=14, help="clips per track per video")
    ap.add_argument("--page-videos", type=int, default=6)
    ap.add_argument("--no-page", action="store_true")
    args = ap.parse_args()
    print_machine()
    report_part(args)
    if not args.no_page:
        page_part(args)


if __name__ == "__main__":
    main()
