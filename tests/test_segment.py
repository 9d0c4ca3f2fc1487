"""segment: layouts, stereo naming, bad videos, clamping, clip pixels, sampling, resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import read_video_frames, run_cli, write_iit
from v2c_data import Dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.sampling import IMAGENET_MEAN_BGR, sample_frame_indices
from v2c_data.video.segment import segment
from v2c_data.synthetic.videos import make_synthetic


def _write_video(path: Path, n: int, seed: int = 0, fourcc: str = "FFV1") -> np.ndarray:
    """A video whose frame i is recognisable: value pattern depends on i. Returns frames."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 255, (n, 48, 64, 3), dtype=np.uint8)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 15, (64, 48))
    for f in frames:
        w.write(f)
    w.release()
    return frames


def _read_all(path: Path) -> np.ndarray:
    frames = read_video_frames(path)
    return np.stack(frames) if frames else np.empty((0,))


def _clips(ds_path: Path):
    return Dataset.open(ds_path).read_df("clips").set_index("clip_id")


# -- sampling ----------------------------------------------------------------------------
def test_sampling_long_clip_uniform_excludes_end():
    s = sample_frame_indices(100, 400, 30)
    idx = s.indices
    assert len(idx) == 30 and s.real == 30 and s.mask.all()
    assert idx.min() >= 100 and idx.max() < 400
    assert np.all(np.diff(idx) == 10)  # 300 frames / 30: evenly spaced
    assert idx[0] == 105


def test_sampling_exact_and_short_and_boundary():
    assert sample_frame_indices(7, 37, 30).indices.tolist() == list(range(7, 37))
    s = sample_frame_indices(10, 12, 5)
    assert s.indices.tolist() == [10, 11, -1, -1, -1] and s.mask.tolist() == [True, True, False, False, False]
    s = sample_frame_indices(0, 31, 30)
    assert s.indices.max() == 30 - 0 or s.indices.max() <= 30  # never reaches end (31)
    assert len(set(s.indices.tolist())) == 30
    with pytest.raises(ValueError):
        sample_frame_indices(5, 5, 30)


def test_sampling_is_deterministic_and_ordered():
    for start, end in [(0, 2), (3, 3000), (17, 4001), (0, 59)]:
        a = sample_frame_indices(start, end).indices
        assert np.array_equal(a, sample_frame_indices(start, end).indices)
        real = a[a >= 0]
        assert np.all(np.diff(real) > 0)


# -- layouts and bad files -----------------------------------------------------------------
def test_both_layouts_and_stereo_naming(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=5, clips_per_video=2, layouts=("breakfast", "flat"))
    for layout, root in (("breakfast", s.breakfast_root), ("flat", s.flat_root)):
        ds = tmp_path / f"ds_{layout}"
        r = segment(ds, root, layout=layout, annotations=s.annotation_files, fmt="iit-v2c")
        assert r.failed_videos == []
        v = Dataset.open(ds).read_df("videos").set_index("video_id")
        assert set(v.layout) == {layout}
        assert (v.status == "ok").all() and (v.frames_decodable == v.frames_reported).all()
        stereo = [x for x in v.index if "_stereo01_" in x][0]
        if layout == "breakfast":
            person, _, _, act = stereo.split("_", 3)
            assert v.loc[stereo, "path"] == f"{person}/stereo/{person}_{act}_ch0.avi"
        else:
            assert v.loc[stereo, "path"] == f"{stereo}.avi"
    # ch1 picks the other file
    r = segment(
        tmp_path / "ds_ch1", s.breakfast_root, stereo_channel="ch1", annotations=s.annotation_files, fmt="iit-v2c"
    )
    v = Dataset.open(tmp_path / "ds_ch1").read_df("videos").set_index("video_id")
    assert v.loc[stereo, "path"].endswith("_ch1.avi")
    # auto finds the Breakfast layout below the top folder
    r = segment(tmp_path / "ds_auto", tmp_path / "raw", annotations=s.annotation_files, fmt="iit-v2c")
    assert r.failed_videos == []


def test_missing_zero_byte_truncated_nonvideo(tmp_path):
    root = tmp_path / "videos"
    _write_video(root / "good_v.avi", 40)
    _write_video(root / "trunc_v.avi", 100, seed=1, fourcc="MJPG")
    data = (root / "trunc_v.avi").read_bytes()
    (root / "trunc_v.avi").write_bytes(data[: len(data) // 2])
    (root / "empty_v.avi").write_bytes(b"")
    (root / "text_v.avi").write_text("this is not a video\n")
    write_iit(
        tmp_path / "train.txt",
        [
            ("good_v_1", 0, 20, "wait"),
            ("good_v_2", 20, 45, "wait"),
            ("trunc_v_1", 0, 10, "wait"),
            ("trunc_v_2", 10, 100, "wait"),
            ("trunc_v_3", 99, 100, "wait"),
            ("empty_v_1", 0, 10, "wait"),
            ("text_v_1", 0, 10, "wait"),
            ("gone_v_1", 0, 10, "wait"),
        ],
    )
    r = segment(tmp_path / "ds", root, layout="flat", annotations=[tmp_path / "train.txt"], fmt="iit-v2c")
    assert sorted(v for v, _ in r.failed_videos) == ["empty_v", "gone_v", "text_v"]
    v = Dataset.open(tmp_path / "ds").read_df("videos").set_index("video_id")
    assert v.loc["gone_v", "status"] == "missing"
    assert v.loc["empty_v", "status"] == "unreadable" and "empty" in v.loc["empty_v", "reason"]
    assert v.loc["text_v", "status"] == "unreadable"
    assert v.loc["trunc_v", "status"] == "truncated" and v.loc["trunc_v", "frames_reported"] == 100
    dec = int(v.loc["trunc_v", "frames_decodable"])
    assert 10 < dec < 100 and "reports 100" in v.loc["trunc_v", "reason"]
    c = _clips(tmp_path / "ds")
    assert c.loc["good_v_2", "clip_status"] == "clamped"
    assert (c.loc["good_v_2", "end_frame"], c.loc["good_v_2", "end_frame_original"]) == (40, 45)
    assert c.loc["trunc_v_1", "clip_status"] == "ok"
    assert c.loc["trunc_v_2", "end_frame"] == dec and c.loc["trunc_v_2", "end_frame_original"] == 100
    assert c.loc["trunc_v_3", "clip_status"] == "empty"
    assert c.loc["empty_v_1", "clip_status"] == "video_unreadable"
    assert c.loc["gone_v_1", "clip_status"] == "video_missing"
    # the CLI says some failed
    p = run_cli("segment", tmp_path / "ds", "--videos", root, "--layout", "flat")
    assert p.returncode == 1 and "gone_v" in p.stderr and "Traceback" not in p.stderr
    # rerunning after clamping keeps the original end (idempotent)
    segment(tmp_path / "ds", root, layout="flat")
    assert _clips(tmp_path / "ds").loc["good_v_2", "end_frame_original"] == 45


def test_clip_files_equal_source_frames_lossless(tmp_path):
    root = tmp_path / "videos"
    frames = _write_video(root / "vid.avi", 60)
    write_iit(
        tmp_path / "train.txt",
        [("vid_1", 0, 25, "wait"), ("vid_2", 25, 40, "wait"), ("vid_3", 39, 60, "wait"), ("vid_4", 45, 50, "wait")],
    )
    segment(tmp_path / "ds", root, write_clips=True, codec="ffv1", annotations=[tmp_path / "train.txt"], fmt="iit-v2c")
    c = _clips(tmp_path / "ds")
    for cid, (s, e) in {"vid_1": (0, 25), "vid_2": (25, 40), "vid_3": (39, 60), "vid_4": (45, 50)}.items():
        p = tmp_path / "ds" / c.loc[cid, "clip_path"]
        got = _read_all(p)
        assert c.loc[cid, "clip_frames"] == e - s == len(got)
        assert np.array_equal(got, frames[s:e]), cid  # lossless: exact pixels, shared boundary frame 39
    assert not list((tmp_path / "ds" / "clips").rglob("*.incomplete*"))


def test_clip_files_mjpg_within_tolerance(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=1, clips_per_video=3, layouts=("flat",))
    segment(tmp_path / "ds", s.flat_root, write_clips=True, annotations=s.annotation_files, fmt="iit-v2c")
    src = _read_all(next(iter(s.videos.values())))
    c = _clips(tmp_path / "ds")
    for sc in s.clips:
        got = _read_all(tmp_path / "ds" / c.loc[sc.clip_id, "clip_path"]).astype(int)
        ref = src[sc.start : sc.end].astype(int)
        assert got.shape == ref.shape
        assert np.abs(got - ref).mean() < 4.0  # MJPG re-encode is lossy but close


def test_sample_frames_are_the_sampled_source_frames(tmp_path):
    root = tmp_path / "videos"
    frames = _write_video(root / "vid.avi", 80)
    write_iit(tmp_path / "train.txt", [("vid_1", 0, 70, "wait"), ("vid_2", 70, 75, "wait")])
    segment(tmp_path / "ds", root, sample_frames=8, annotations=[tmp_path / "train.txt"], fmt="iit-v2c")
    long = np.load(tmp_path / "ds" / "samples" / "vid" / "vid_1.npz", allow_pickle=False)
    idx = sample_frame_indices(0, 70, 8).indices
    assert long["indices"].tolist() == idx.tolist()
    assert np.array_equal(long["frames"], frames[idx])
    short = np.load(tmp_path / "ds" / "samples" / "vid" / "vid_2.npz", allow_pickle=False)
    assert short["mask"].tolist() == [True] * 5 + [False] * 3
    assert np.array_equal(short["frames"][:5], frames[70:75])
    assert (short["frames"][5:] == np.array(IMAGENET_MEAN_BGR, np.uint8)).all()


def test_rerun_does_nothing_and_jobs_give_same_result(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=3, clips_per_video=4, layouts=("flat",))
    r1 = segment(tmp_path / "ds1", s.flat_root, write_clips=True, annotations=s.annotation_files, fmt="iit-v2c")
    assert r1.videos_done == 3
    before = {p: p.stat().st_mtime_ns for p in (tmp_path / "ds1").rglob("*") if p.is_file()}
    r2 = segment(tmp_path / "ds1", s.flat_root, write_clips=True)
    assert (r2.videos_done, r2.videos_skipped, r2.frames_decoded, r2.wrote_manifests) == (0, 3, 0, False)
    after = {p: p.stat().st_mtime_ns for p in (tmp_path / "ds1").rglob("*") if p.is_file() and ".lock" not in p.name}
    assert all(before[p] == t for p, t in after.items())
    segment(tmp_path / "ds2", s.flat_root, write_clips=True, jobs=2, annotations=s.annotation_files, fmt="iit-v2c")
    assert (tmp_path / "ds1/clips.parquet").read_bytes() == (tmp_path / "ds2/clips.parquet").read_bytes()
    # a changed video file is probed again
    vid = sorted(s.videos)[0]
    os.utime(s.videos[vid], ns=(time.time_ns(), time.time_ns()))
    r3 = segment(tmp_path / "ds1", s.flat_root, write_clips=True)
    assert r3.videos_done == 1


def test_resume_after_sigkill_equals_uninterrupted(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=6, clips_per_video=6, min_len=30, max_len=90, layouts=("flat",))
    import_annotations(tmp_path / "ref", s.annotation_files, "iit-v2c")
    segment(tmp_path / "ref", s.flat_root, write_clips=True)
    for seed, delay in enumerate((0.8, 1.6)):
        ds = tmp_path / f"killed{seed}"
        import_annotations(ds, s.annotation_files, "iit-v2c")
        p = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "v2c_data.cli.main",
                "segment",
                str(ds),
                "--videos",
                str(s.flat_root),
                "--write-clips",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        done_before = len(list((ds / ".v2c" / "segment").glob("*.json"))) if (ds / ".v2c").exists() else 0
        r = segment(ds, s.flat_root, write_clips=True)
        assert r.videos_done + r.videos_skipped == 6 and r.videos_skipped == done_before
        got, want = ds / "clips.parquet", tmp_path / "ref" / "clips.parquet"
        assert got.read_bytes() == want.read_bytes(), _parquet_difference(got, want)
        for f in (tmp_path / "ref" / "clips").rglob("*.avi"):
            g = ds / f.relative_to(tmp_path / "ref")
            assert np.array_equal(_read_all(f), _read_all(g))
        assert not list(ds.rglob("*.incomplete*"))


def test_a_resumed_run_with_nothing_left_makes_a_stale_snapshot_current(tmp_path):
    """A killed run's last commit can reach the log but not clips.parquet (killed between the
    append and the rename); when the run that resumes has nothing left to commit, the file was
    left one version behind (the resume-after-SIGKILL test saw its version tag differ by a byte)."""
    from v2c_data import annotate as an
    from v2c_data.journal.snapshot import snapshot_version

    s = make_synthetic(tmp_path / "raw", n_videos=2, clips_per_video=3, min_len=30, max_len=40, layouts=("flat",))
    ds = tmp_path / "ds"
    import_annotations(ds, s.annotation_files, "iit-v2c")
    segment(ds, s.flat_root)
    stale = (ds / "clips.parquet").read_bytes()
    cid = an.read_clips(ds).column("clip_id")[0].as_py()
    an.edit_clip(ds, cid, command="righthand take cup", base_version=an.current_version(ds), actor="a", reason="r")
    (ds / "clips.parquet").write_bytes(stale)  # as a writer killed before the rename leaves it
    assert snapshot_version(ds / "clips.parquet") < an.current_version(ds)
    r = segment(ds, s.flat_root)
    assert r.videos_skipped == 2 and r.videos_done == 0  # nothing to redo, nothing to commit
    assert snapshot_version(ds / "clips.parquet") == an.current_version(ds)
    assert pq.read_table(ds / "clips.parquet").equals(Dataset.open(ds).read("clips"))


def test_reimport_and_export_after_clamping(tmp_path):
    """segment clamps end_frame; the same annotations still import as unchanged and export as released."""
    root = tmp_path / "videos"
    _write_video(root / "vid.avi", 20)
    ann = write_iit(tmp_path / "train.txt", [("vid_1", 0, 10, "wait"), ("vid_2", 10, 30, "wait")])
    for _ in range(2):  # the one-command path, twice
        segment(tmp_path / "ds", root, annotations=[ann], fmt="iit-v2c")
    assert _clips(tmp_path / "ds").loc["vid_2", "end_frame"] == 20
    r = import_annotations(tmp_path / "ds", [ann], "iit-v2c")
    assert (r.added, r.unchanged) == (0, 2)
    from v2c_data.annotations.export import export_dataset

    export_dataset(tmp_path / "ds", "iit-v2c", tmp_path / "out")
    assert (tmp_path / "out" / "train.txt").read_bytes() == ann.read_bytes()


def test_write_failure_is_not_remembered_as_done(tmp_path):
    root = tmp_path / "videos"
    _write_video(root / "vid.avi", 20)
    ann = write_iit(tmp_path / "train.txt", [("vid_1", 0, 10, "wait")])
    import_annotations(tmp_path / "ds", [ann], "iit-v2c")
    (tmp_path / "ds" / "clips").mkdir()
    (tmp_path / "ds" / "clips" / "vid").write_text("a file where the clip folder should be")
    r = segment(tmp_path / "ds", root, write_clips=True)
    assert r.failed_videos and "decoding failed" in r.failed_videos[0][1]
    (tmp_path / "ds" / "clips" / "vid").unlink()
    r = segment(tmp_path / "ds", root, write_clips=True)
    assert r.failed_videos == [] and r.videos_done == 1
    assert _clips(tmp_path / "ds").loc["vid_1", "clip_frames"] == 10


def test_segment_without_clips_says_so(tmp_path):
    (tmp_path / "videos").mkdir()
    Dataset.create(tmp_path / "ds")
    p = run_cli("segment", tmp_path / "ds", "--videos", tmp_path / "videos")
    assert p.returncode == 1 and "no clips" in p.stderr


def _parquet_difference(a: Path, b: Path) -> str:
    """What differs between two Parquet files (rows, then key-value metadata), for a failure message."""
    import pyarrow.parquet as pq

    ra, rb = pq.read_table(a).to_pylist(), pq.read_table(b).to_pylist()
    rows = [(x.get("clip_id"), k, x[k], y.get(k)) for x, y in zip(ra, rb) for k in x if x[k] != y.get(k)]
    ma, mb = pq.read_metadata(a).metadata or {}, pq.read_metadata(b).metadata or {}
    meta = {k: (ma.get(k), mb.get(k)) for k in set(ma) | set(mb) if ma.get(k) != mb.get(k)}
    return f"rows {len(ra)} vs {len(rb)}, differing fields {rows[:5]}, differing metadata {meta}"
