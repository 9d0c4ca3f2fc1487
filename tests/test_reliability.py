"""Reliability: hostile ids, killed lock holders, failing writes (issue #8)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import run_cli, write_iit
from v2c_data import AnnotationError, Dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.video.segment import segment

HOSTILE = ["../escape_1", "a/b_1", "a\\b_1", "/etc/passwd_1", "x\x00y_1", "v" * 300 + "_1", "..", ".hidden_1"]


@pytest.mark.parametrize("bad", HOSTILE)
def test_hostile_clip_ids_are_rejected_in_every_tabular_format(tmp_path, bad):
    f = tmp_path / "mine.jsonl"
    f.write_text(json.dumps({"clip_id": bad, "start_frame": 0, "end_frame": 5, "command": "wait"}) + "\n")
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [f], "jsonl")
    assert e.value.problems[0][0].line == 1
    assert not (tmp_path / "ds" / "clips.parquet").exists()


@pytest.mark.parametrize("bad", ["../../outside", "/tmp/abs", "sub/dir"])
def test_hostile_video_ids_never_touch_paths_outside(tmp_path, bad):
    f = tmp_path / "mine.jsonl"
    f.write_text(
        json.dumps({"clip_id": "c_1", "video_id": bad, "start_frame": 0, "end_frame": 5, "command": "wait"}) + "\n"
    )
    with pytest.raises(AnnotationError, match="video id"):
        import_annotations(tmp_path / "ds", [f], "jsonl")


def test_segment_refuses_unsafe_ids_written_into_a_manifest(tmp_path):
    """Even a manifest edited by hand cannot make segment build a path from an id."""
    write_iit(tmp_path / "train.txt", [("v_1", 0, 5, "wait")])
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    df = ds.read("clips").to_pandas()
    df.loc[0, "video_id"] = "../../etc"
    ds.write("clips", df)
    (tmp_path / "videos").mkdir()
    p = run_cli("segment", tmp_path / "ds", "--videos", tmp_path / "videos", "--write-clips")
    assert p.returncode == 1 and "unsafe id" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "etc").exists()


def test_killed_lock_holder_does_not_block_forever(tmp_path, monkeypatch):
    monkeypatch.setenv("V2C_LOCK_WAIT", "0.5")  # commits hold the lock for ms; a writer waits this long
    write_iit(tmp_path / "train.txt", [("v_1", 0, 5, "wait")])
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    code = (
        "import time, sys\nfrom v2c_data.fsutil import dataset_lock\n"
        f"with dataset_lock({str(tmp_path / 'ds')!r}):\n    print('locked', flush=True)\n    time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    r = run_cli("import", tmp_path / "ds", "--format", "iit-v2c", tmp_path / "train.txt")
    assert r.returncode == 1 and "another v2c-data command" in r.stderr
    p.send_signal(signal.SIGKILL)
    p.wait()
    r = run_cli("import", tmp_path / "ds", "--format", "iit-v2c", tmp_path / "train.txt")
    assert r.returncode == 0, r.stderr


def test_failing_write_full_disk_keeps_manifest(tmp_path):
    """RLIMIT_FSIZE makes every write past a few KB fail with EFBIG, like a full disk."""
    small = write_iit(tmp_path / "train.txt", [("v_1", 0, 5, "wait")])
    import_annotations(tmp_path / "ds", [small], "iit-v2c")
    before = (tmp_path / "ds" / "clips.parquet").read_bytes()
    big = write_iit(
        tmp_path / "more" / "train.txt", [(f"w{i}_1", 0, 5, f"righthand carry thing{i}") for i in range(5000)]
    )
    code = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (8000, 8000))\n"
        "from v2c_data.cli.main import main\nsys.argv = ['v2c-data'] + sys.argv[1:]\nmain()\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, "import", str(tmp_path / "ds"), "--format", "iit-v2c", str(big)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 1, p.stderr
    assert "write failed" in p.stderr and "Traceback" not in p.stderr
    assert (tmp_path / "ds" / "clips.parquet").read_bytes() == before
    assert not [x for x in (tmp_path / "ds").iterdir() if "incomplete" in x.name]


def test_corrupt_manifest_gets_message_not_traceback(tmp_path):
    write_iit(tmp_path / "train.txt", [("v_1", 0, 5, "wait")])
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    data = (tmp_path / "ds" / "clips.parquet").read_bytes()
    (tmp_path / "ds" / "clips.parquet").write_bytes(data[: len(data) // 2])
    for args in (
        ["info", tmp_path / "ds"],
        ["export", tmp_path / "ds", "--format", "csv", "--out", tmp_path / "o"],
        ["import", tmp_path / "ds", "--format", "iit-v2c", tmp_path / "train.txt"],
    ):
        p = run_cli(*args)
        assert p.returncode == 1 and "clips.parquet" in p.stderr and "Traceback" not in p.stderr, args
    (tmp_path / "ds" / "dataset.json").write_text("{not json")
    p = run_cli("info", tmp_path / "ds")
    assert p.returncode == 1 and "dataset.json" in p.stderr


def test_huge_line_and_bad_encodings_do_not_crash(tmp_path):
    f = tmp_path / "train.txt"
    f.write_bytes(b"v_1\n0 10\n" + b"a" * (20 * 1024 * 1024) + b"\n\n")
    with pytest.raises(AnnotationError, match="bytes long"):
        import_annotations(tmp_path / "ds", [f], "iit-v2c")
    f.write_bytes("v_1\n0 10\nwait\n\n".encode("utf-16"))
    p = run_cli("import", tmp_path / "ds", "--format", "iit-v2c", f)
    assert p.returncode == 1 and "train.txt:1" in p.stderr and "Traceback" not in p.stderr


# -- workers that crash or hang (decoders can do both on broken files) -------------------
def _crash_or_hang_on_some(job):
    from v2c_data.video.segment import process_video

    if job.video_id.endswith("_crash"):
        os._exit(3)  # what a segfaulting decoder looks like from outside
    if job.video_id.endswith("_hang"):
        time.sleep(3600)
    return process_video(job)


def test_crashing_and_hanging_workers_are_recorded_and_the_run_goes_on(tmp_path):
    import cv2
    import numpy as np

    root = tmp_path / "videos"
    root.mkdir()
    names = ["a_ok", "b_crash", "c_hang", "d_ok"]
    for n in names:
        w = cv2.VideoWriter(str(root / f"{n}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (32, 24))
        for i in range(10):
            w.write(np.full((24, 32, 3), i * 20, np.uint8))
        w.release()
    write_iit(tmp_path / "train.txt", [(f"{n}_1", 0, 10, "wait") for n in names])
    t = time.monotonic()
    r = segment(
        tmp_path / "ds",
        root,
        jobs=2,
        video_timeout=3,
        worker=_crash_or_hang_on_some,
        annotations=[tmp_path / "train.txt"],
        fmt="iit-v2c",
    )
    assert time.monotonic() - t < 60
    failed = dict(r.failed_videos)
    assert set(failed) == {"b_crash", "c_hang"}
    assert "crashed" in failed["b_crash"] and "timed out" in failed["c_hang"]
    c = Dataset.open(tmp_path / "ds").read_df("clips").set_index("clip_id")
    assert c.loc["a_ok_1", "clip_status"] == "ok" and c.loc["d_ok_1", "clip_status"] == "ok"
    assert c.loc["c_hang_1", "clip_status"] == "video_unreadable"


def _buggy_worker(job):
    raise ZeroDivisionError("a bug in the worker")


def test_a_bug_in_a_worker_surfaces_and_is_not_recorded_as_an_unreadable_video(tmp_path):
    import cv2
    import numpy as np

    from v2c_data.video.workers import WorkerBug

    root = tmp_path / "videos"
    root.mkdir()
    w = cv2.VideoWriter(str(root / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (32, 24))
    for i in range(6):
        w.write(np.full((24, 32, 3), i * 30, np.uint8))
    w.release()
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", [("v_1", 0, 6, "wait")])], "iit-v2c")
    with pytest.raises(ZeroDivisionError, match="a bug in the worker"):
        segment(tmp_path / "ds", root, worker=_buggy_worker)
    with pytest.raises(WorkerBug, match="ZeroDivisionError: a bug in the worker"):
        segment(tmp_path / "ds", root, jobs=2, worker=_buggy_worker)
    assert not list((tmp_path / "ds").glob(".v2c/segment/*.json")) and not (tmp_path / "ds" / "videos.parquet").exists()
    r = segment(tmp_path / "ds", root)  # the real decoder: nothing was remembered from the failed runs
    assert (r.videos_done, r.failed_videos) == (1, [])


def test_fifo_is_not_opened(tmp_path):
    root = tmp_path / "videos"
    root.mkdir()
    os.mkfifo(root / "pipe_v.avi")
    write_iit(tmp_path / "train.txt", [("pipe_v_1", 0, 10, "wait")])
    r = segment(tmp_path / "ds", root, annotations=[tmp_path / "train.txt"], fmt="iit-v2c")
    assert r.failed_videos == [("pipe_v", "not a regular file")]


# -- train-baseline killed at random moments ----------------------------------------------
@pytest.mark.slow
def test_train_baseline_sigkill_then_resume_equals_uninterrupted(tmp_path):
    import random

    import torch

    from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

    ds = make_command_dataset(tmp_path / "ds", n_train=60, n_test=10, seed=5)
    write_synthetic_features(ds, "synth", frames=6, dim=12, seed=5)
    args = [
        "--features",
        "synth",
        "--epochs",
        "6",
        "--hidden",
        "16",
        "--tcn-channels",
        "16,16,8",
        "--fc",
        "8",
        "--dropout",
        "0.1",
        "--lr",
        "3e-3",
        "--threads",
        "1",
        "--checkpoint-every",
        "1",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = [sys.executable, "-m", "v2c_data.cli.main", "train-baseline", str(ds.root), *args]
    subprocess.run([*base, "--run", "full"], check=True, capture_output=True, env=env)
    rng = random.Random(0)
    for k in range(2):
        run = f"killed{k}"
        p = subprocess.Popen([*base, "--run", run], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        time.sleep(rng.uniform(2.0, 5.0))
        p.send_signal(signal.SIGKILL)
        p.wait()
        r = subprocess.run([*base, "--run", run, "--resume"], capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        a = torch.load(ds.root / "runs" / "full" / "checkpoints" / "last.pt", weights_only=True)
        b = torch.load(ds.root / "runs" / run / "checkpoints" / "last.pt", weights_only=True)
        assert a["epoch"] == b["epoch"] == 6
        assert all(torch.equal(a["model"][n], b["model"][n]) for n in a["model"])
        la = [
            json.loads(x)["train_loss"] for x in (ds.root / "runs" / "full" / "metrics.jsonl").read_text().splitlines()
        ]
        lb = [json.loads(x)["train_loss"] for x in (ds.root / "runs" / run / "metrics.jsonl").read_text().splitlines()]
        assert la == lb
        assert not list((ds.root / "runs" / run).rglob("*.incomplete*"))


def test_wrong_extension_video_is_found_and_decoded_by_content(tmp_path):
    import cv2
    import numpy as np

    root = tmp_path / "videos"
    root.mkdir()
    w = cv2.VideoWriter(str(root / "tmp.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (32, 24))
    for i in range(12):
        w.write(np.full((24, 32, 3), i * 20, np.uint8))
    w.release()
    (root / "tmp.avi").rename(root / "odd_v.mp4")  # an AVI file with an .mp4 name
    write_iit(tmp_path / "train.txt", [("odd_v_1", 0, 12, "wait")])
    r = segment(tmp_path / "ds", root, annotations=[tmp_path / "train.txt"], fmt="iit-v2c")
    assert r.failed_videos == []
    v = Dataset.open(tmp_path / "ds").read_df("videos").iloc[0]
    assert (v.path, v.container, v.status, v.frames_decodable) == ("odd_v.mp4", "mp4", "ok", 12)
