"""LeRobot v3 in and out: a dataset LeRobot wrote imported, edited on the page, updated in place;
our exports loaded by LeRobot itself (in its own virtualenv, bench/lerobot/make_venv.sh).

``tests/fixtures/lerobot-written`` was written by LeRobot 0.4.4's own API
(``bench/lerobot/write_with_lerobot.py``: ``LeRobotDataset.create``, ``add_frame``,
``save_episode``; AV1 video, three episodes, one of them with two tasks). The tests that run
LeRobot need ``$V2C_LEROBOT_PYTHON`` (CI makes the virtualenv and sets it, and sets
``V2C_REQUIRE_LEROBOT=1`` so that they cannot be skipped there).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from starlette.testclient import TestClient

from v2c_data import Dataset
from v2c_data.annotations import parse_file
from v2c_data.annotations.importer import import_annotations
from v2c_data.cli.main import cli
from v2c_data.errors import ConfigError
from v2c_data.lerobot import export_lerobot, import_lerobot, update_lerobot
from v2c_data.annotations.export import _ordered_rows
from v2c_data.review.server import create_app
from v2c_data.review.service import ReviewService
from v2c_data.synthetic.indexed import decode_index, index_frame
from v2c_data.video.mp4 import frame_times, write_mp4
from v2c_data.video.register import add_videos

HERE = Path(__file__).parent
WRITTEN = HERE / "fixtures" / "lerobot-written"
BENCH = HERE.parent / "bench" / "lerobot"
sys.path.insert(0, str(BENCH))
from lerobot_check import expectations, lerobot_python, run_check  # noqa: E402

HOST = "127.0.0.1:8124"


def decoded(path: Path) -> list[int]:
    """The index each frame of ``path`` shows (index-frame videos), decoded by OpenCV."""
    cap = cv2.VideoCapture(str(path))
    got = []
    while (f := cap.read())[0]:
        got.append(decode_index(f[1]))
    cap.release()
    return got


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def files_of(root: Path, sub: str) -> dict[str, str]:
    return {str(p.relative_to(root)): sha(p) for p in sorted((root / sub).rglob("*")) if p.is_file()}


def write_x264(path: Path, n: int, fps: int = 15) -> None:
    """An H.264 MP4 with B-frames (frames reordered: PTS order is not decode order)."""
    import av

    with av.open(str(path), "w") as ct:
        st = ct.add_stream("libx264", rate=fps, options={"bf": "2", "g": "12", "crf": "18"})
        st.width, st.height, st.pix_fmt = 320, 240, "yuv420p"
        for i in range(n):
            f = av.VideoFrame.from_ndarray(cv2.cvtColor(index_frame(i), cv2.COLOR_BGR2RGB), format="rgb24")
            f.pts, f.time_base = i, Fraction(1, fps)
            ct.mux(st.encode(f))
        ct.mux(st.encode(None))


def dataset_of_two_codecs(tmp: Path) -> Path:
    """XVID in AVI and H.264 (B-frames) in MP4, 15 fps, clips with gaps between some of them."""
    vids = tmp / "videos"
    vids.mkdir(parents=True)
    w = cv2.VideoWriter(str(vids / "P03_cam01_P03_tea.avi"), cv2.VideoWriter_fourcc(*"XVID"), 15, (320, 240))
    for i in range(70):
        w.write(index_frame(i))
    w.release()
    write_x264(vids / "P04_cam01_P04_tea.mp4", 60)
    (tmp / "clips.csv").write_text(
        "clip_id,video_id,start_frame,end_frame,command,split\n"
        "P03_cam01_P03_tea_1,P03_cam01_P03_tea,0,20,righthand carry spatula,train\n"
        "P03_cam01_P03_tea_2,P03_cam01_P03_tea,20,45,lefthand reach cup,train\n"
        "P03_cam01_P03_tea_3,P03_cam01_P03_tea,50,66,righthand pour milk,train\n"
        "P04_cam01_P04_tea_1,P04_cam01_P04_tea,3,31,righthand carry spatula,test\n"
        "P04_cam01_P04_tea_2,P04_cam01_P04_tea,31,60,bothhand stir tea,test\n"
    )
    ds = tmp / "ds"
    add_videos(ds, [vids])
    import_annotations(ds, [tmp / "clips.csv"], "csv")
    return ds


def test_mp4_copies_packets_and_keeps_the_frame_grid(tmp_path):
    write_x264(tmp_path / "b.mp4", 50)
    w = write_mp4(tmp_path / "b.mp4", tmp_path / "o.mp4", fps=15)
    assert (w.frames, w.mode, w.info["video.codec"]) == (50, "copy", "h264")
    assert frame_times(tmp_path / "o.mp4") == pytest.approx([k / 15 for k in range(50)], abs=1e-6)
    part = write_mp4(tmp_path / "b.mp4", tmp_path / "p.mp4", fps=15, start=12, end=36)  # starts at a keyframe
    got = decoded(tmp_path / "p.mp4")
    assert (part.frames, got) == (24, list(range(12, 36)))


def test_mp4_re_encodes_what_mp4_cannot_carry_by_copy(tmp_path):
    import av

    src = tmp_path / "annexb.avi"  # H.264 in AVI: Annex B packets, no avcC for MP4
    with av.open(str(src), "w") as ct:
        st = ct.add_stream("libx264", rate=15, options={"crf": "12"})
        st.width, st.height, st.pix_fmt = 320, 240, "yuv420p"
        for i in range(30):
            f = av.VideoFrame.from_ndarray(cv2.cvtColor(index_frame(i), cv2.COLOR_BGR2RGB), format="rgb24")
            f.pts, f.time_base = i, Fraction(1, 15)
            ct.mux(st.encode(f))
        ct.mux(st.encode(None))
    w = write_mp4(src, tmp_path / "o.mp4", fps=15, start=4)
    assert (w.frames, w.mode, w.info["video.codec"]) == (26, "encode", "h264")
    assert frame_times(tmp_path / "o.mp4") == pytest.approx([k / 15 for k in range(26)], abs=1e-6)
    got = decoded(tmp_path / "o.mp4")
    assert got == list(range(4, 30))


def test_image_stats_sample_the_frames_they_say(tmp_path):
    from v2c_data.lerobot.export import _image_sample

    write_x264(tmp_path / "b.mp4", 90)  # B-frames, a keyframe every 12: each sample is a seek
    write_mp4(tmp_path / "b.mp4", tmp_path / "o.mp4", fps=15)
    frames = _image_sample(tmp_path / "o.mp4", 90)
    got = [decode_index((f.transpose(1, 2, 0) * 255).round().astype(np.uint8), rgb=True) for f in frames]
    assert got == np.linspace(0, 89, 20).round().astype(int).tolist()


def test_lerobot_written_dataset_imports_as_videos_and_clips(tmp_path):
    r = import_lerobot(tmp_path / "ds", WRITTEN)
    assert (r.camera, r.videos_copied, r.clips.added) == ("observation.images.front", 3, 4)
    ds = Dataset.open(tmp_path / "ds")
    clips = {(c["video_id"], c["start_frame"], c["end_frame"], c["command"]) for c in ds.read("clips").to_pylist()}
    assert clips == {
        ("episode_000000", 0, 40, "pick up the red cup"),
        ("episode_000001", 0, 25, "open the drawer"),
        ("episode_000001", 25, 55, "close the drawer"),
        ("episode_000002", 0, 30, "wipe the table"),
    }
    videos = {v["video_id"]: v for v in ds.read("videos").to_pylist()}
    assert {v: (x["frames_decodable"], x["fps"]) for v, x in videos.items()} == {
        "episode_000000": (40, 10.0),
        "episode_000001": (55, 10.0),
        "episode_000002": (30, 10.0),
    }
    # the copies are the episodes' own packets: LeRobot's file, cut at episode 1's from_timestamp (4.0 s)
    import av

    def packets(p: Path, lo: float, hi: float) -> list[bytes]:
        with av.open(str(p)) as ct:
            st = ct.streams.video[0]
            return [bytes(k) for k in ct.demux(st) if k.size and lo - 1e-6 <= float(k.pts * st.time_base) < hi - 1e-6]

    src = WRITTEN / "videos/observation.images.front/chunk-000/file-000.mp4"
    ours = tmp_path / "ds/media/lerobot/observation.images.front/episode_000001.mp4"
    assert packets(ours, 0, 99) == packets(src, 4.0, 9.5)
    again = import_lerobot(tmp_path / "ds", WRITTEN)  # nothing redone
    assert (again.videos_copied, again.videos_kept, again.clips.added) == (0, 3, 0)
    with pytest.raises(ConfigError, match="no camera 'top'"):
        import_lerobot(tmp_path / "ds2", WRITTEN, camera="top")


def test_not_a_lerobot_folder_is_a_located_problem(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta/info.json").write_text(json.dumps({"codebase_version": "v2.1", "fps": 10}))
    r = parse_file(tmp_path, "lerobot")
    assert not r.records and "v2.1" in r.problems[0][1] and "convert" in r.problems[0][1]
    res = CliRunner().invoke(cli, ["import", str(tmp_path / "ds"), "--format", "lerobot", str(tmp_path)])
    assert res.exit_code != 0 and "v2.1" in res.output


def test_export_writes_episodes_tasks_and_copied_videos(tmp_path):
    ds = dataset_of_two_codecs(tmp_path)
    out = tmp_path / "lr"
    res = CliRunner().invoke(cli, ["export", str(ds), "--format", "lerobot", "--out", str(out)])
    assert res.exit_code == 0, res.output
    info = json.loads((out / "meta/info.json").read_text())
    assert (info["codebase_version"], info["fps"], info["total_episodes"], info["total_frames"]) == ("v3.0", 15, 2, 130)
    assert info["splits"] == {"test": "0:1", "train": "1:2"}  # by split, then video id
    key = info["features"]["observation.images.camera"]
    assert key["info"]["video.codec"] == "h264" and key["shape"] == [240, 320, 3]
    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pandas()
    text = [tasks.iloc[i].name for i in data["task_index"]]
    ep1 = data["episode_index"] == 1  # the XVID video (train)
    frames = data.loc[ep1, "frame_index"].tolist()
    assert frames == list(range(70)) and data["index"].tolist() == list(range(130))
    want = ["righthand carry spatula"] * 20 + ["lefthand reach cup"] * 25 + [""] * 5 + ["righthand pour milk"] * 16
    assert [t for t, e in zip(text, ep1) if e] == want + [""] * 4
    assert data["timestamp"].tolist() == pytest.approx([i / 15 for i in range(60)] + [i / 15 for i in range(70)])
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert eps[1]["tasks"] == ["righthand carry spatula", "lefthand reach cup", "", "righthand pour milk"]
    assert eps[1]["stats/task_index/count"] == [70] and len(eps[1]["stats/observation.images.camera/mean"]) == 3
    assert (eps[1]["dataset_from_index"], eps[1]["dataset_to_index"]) == (60, 130)
    # both videos were copied (no re-encode): every decoded frame is the source's frame
    for e, n in ((0, 60), (1, 70)):
        got = decoded(out / f"videos/observation.images.camera/chunk-000/file-00{e}.mp4")
        assert got == list(range(n))
    clips = pq.read_table(out / "meta/v2c_clips.parquet").to_pylist()
    assert {c["clip_id"] for c in clips} == {c["clip_id"] for c in Dataset.open(ds).read("clips").to_pylist()}
    again = CliRunner().invoke(cli, ["export", str(ds), "--format", "lerobot", "--out", str(out)])
    assert again.exit_code != 0 and "--update" in again.output


def dataset_of_two_cameras(tmp: Path, *, drop: str | None = None) -> Path:
    """Breakfast ids: recordings P03_tea and P04_tea, cameras cam01 and cam02 (MJPG, 15 fps); the
    clips of P03 on cam01, of P04 on cam02; cam02 of P03 two frames short."""
    vids = tmp / "videos"
    vids.mkdir(parents=True)
    lengths = {"P03_cam01_P03_tea": 50, "P03_cam02_P03_tea": 48, "P04_cam01_P04_tea": 40, "P04_cam02_P04_tea": 40}
    for vid, n in lengths.items():
        if vid == drop:
            continue
        w = cv2.VideoWriter(str(vids / f"{vid}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240))
        for i in range(n):
            w.write(index_frame(i + (100 if "cam02" in vid else 0)))  # the cameras show other frames
        w.release()
    (tmp / "clips.csv").write_text(
        "clip_id,video_id,start_frame,end_frame,command\n"
        "P03_cam01_P03_tea_1,P03_cam01_P03_tea,0,30,righthand carry spatula\n"
        "P03_cam01_P03_tea_2,P03_cam01_P03_tea,30,50,lefthand reach cup\n"
        "P04_cam02_P04_tea_1,P04_cam02_P04_tea,5,40,bothhand stir tea\n"
    )
    ds = tmp / "ds"
    add_videos(ds, [vids])
    import_annotations(ds, [tmp / "clips.csv"], "csv")
    return ds


def test_export_by_recording_has_a_camera_key_per_camera(tmp_path):
    ds = dataset_of_two_cameras(tmp_path)
    out = tmp_path / "lr"
    res = CliRunner().invoke(
        cli, ["export", str(ds), "--format", "lerobot", "--cameras", "recording", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    info = json.loads((out / "meta/info.json").read_text())
    assert [k for k, f in info["features"].items() if f["dtype"] == "video"] == [
        "observation.images.cam01",
        "observation.images.cam02",
    ]
    assert (info["total_episodes"], info["total_frames"]) == (2, 48 + 40)  # P03 cut to the frames both cameras have
    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pandas()
    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    text = [tasks.iloc[i].name for i in data["task_index"]]
    assert text[:48] == ["righthand carry spatula"] * 30 + ["lefthand reach cup"] * 18
    assert text[48:] == [""] * 5 + ["bothhand stir tea"] * 35  # P04's clips are on cam02
    for key, first in (("cam01", 0), ("cam02", 100)):
        got = decoded(out / f"videos/observation.images.{key}/chunk-000/file-000.mp4")
        assert got == list(range(first, first + 48))
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").column_names
    assert "videos/observation.images.cam02/from_timestamp" in eps and "stats/observation.images.cam01/mean" in eps
    missing = dataset_of_two_cameras(tmp_path / "missing", drop="P04_cam01_P04_tea")
    with pytest.raises(ConfigError, match="no video of camera cam01"):
        export_lerobot(Dataset.open(missing), _ordered_rows(Dataset.open(missing)), tmp_path / "x", cameras="recording")


def test_an_interrupted_export_keeps_the_videos_it_wrote(tmp_path):
    ds = Dataset.open(dataset_of_two_codecs(tmp_path))
    out = tmp_path / "lr"
    export_lerobot(ds, _ordered_rows(ds), out)
    assert not (out / ".v2c-export-progress.json").exists()  # complete: nothing left to resume
    first = out / "videos/observation.images.camera/chunk-000/file-000.mp4"
    second = out / "videos/observation.images.camera/chunk-000/file-001.mp4"
    # as if killed after the first video: its record kept, the second video and the meta not written
    import v2c_data.lerobot.export as lx

    rec = {"videos/observation.images.camera/chunk-000/file-000.mp4": {}}
    shutil.rmtree(out / "meta")
    shutil.rmtree(out / "data")
    second.unlink()
    src = {v: p for v, (p, _) in lx.video_paths(ds, ["P04_cam01_P04_tea"], None, "auto", "ch0").items()}
    rec["videos/observation.images.camera/chunk-000/file-000.mp4"] = {
        **lx._stamp(src["P04_cam01_P04_tea"], None),
        "frames": 60,
    }
    (out / ".v2c-export-progress.json").write_text(json.dumps(rec))
    kept = first.stat().st_mtime_ns
    export_lerobot(ds, _ordered_rows(ds), out)
    assert first.stat().st_mtime_ns == kept and second.exists()  # the first kept, the second written
    assert json.loads((out / "meta/info.json").read_text())["total_frames"] == 130
    os.utime(src["P04_cam01_P04_tea"], ns=(1, 1))  # the source changed since: written again
    shutil.rmtree(out / "meta")
    (out / ".v2c-export-progress.json").write_text(json.dumps({**rec, "x": 1}))
    export_lerobot(ds, _ordered_rows(ds), out)
    assert first.stat().st_mtime_ns != kept


def _edit_on_the_page(ds: Path) -> None:
    """Three commands and one boundary, through the review app's own routes."""
    page = TestClient(
        create_app(ReviewService(ds, actor="alice"), token="tok", hosts={HOST}), base_url=f"http://{HOST}"
    )
    page.get("/?token=tok")
    hdr = {"origin": f"http://{HOST}"}

    def edit(cid: str, **change) -> None:
        base = page.get(f"/api/clip/{cid}").json()["version"]
        r = page.post(f"/api/clip/{cid}/edit", json={"base_version": base, "reason": "fix", **change}, headers=hdr)
        assert r.status_code == 200, r.text

    edit("episode_000000_1", command="pick up the blue cup")
    edit("episode_000001_1", command="pull the drawer open")
    edit("episode_000002_1", command="wipe the table clean")
    edit("episode_000001_2", start=30)  # frames 25-29 of episode 1 now in no clip


def imported_copy(tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the LeRobot-written fixture, imported: (LeRobot folder, dataset)."""
    lr = tmp_path / "lr"
    shutil.copytree(WRITTEN, lr)
    ds = tmp_path / "ds"
    res = CliRunner().invoke(cli, ["import", str(ds), "--format", "lerobot", str(lr)])
    assert res.exit_code == 0, res.output
    return lr, ds


def check_update_in_place(lr: Path, ds: Path) -> None:
    """After :func:`_edit_on_the_page`'s edits: ``--update``, and only those frames' tasks differ."""
    before_videos, before = files_of(lr, "videos"), pq.read_table(lr / "data/chunk-000/file-000.parquet")
    res = CliRunner().invoke(cli, ["export", str(ds), "--format", "lerobot", "--update", "--out", str(lr)])
    assert res.exit_code == 0, res.output
    assert files_of(lr, "videos") == before_videos  # videos byte-identical
    after = pq.read_table(lr / "data/chunk-000/file-000.parquet")
    assert after.schema == before.schema and after.schema.metadata == before.schema.metadata
    for col in before.column_names:
        if col != "task_index":
            assert after.column(col).equals(before.column(col)), col
    tasks = pd.read_parquet(lr / "meta/tasks.parquet")
    old_t, new_t = before.column("task_index").to_pylist(), after.column("task_index").to_pylist()
    ep, fi = before.column("episode_index").to_pylist(), before.column("frame_index").to_pylist()
    changed = {(e, f) for e, f, a, b in zip(ep, fi, old_t, new_t) if a != b}
    assert changed == {(0, f) for f in range(40)} | {(1, f) for f in range(30)} | {(2, f) for f in range(30)}
    text = {(e, f): tasks.iloc[t].name for e, f, t in zip(ep, fi, new_t)}
    assert (text[(0, 5)], text[(1, 24)], text[(1, 27)], text[(1, 30)], text[(2, 0)]) == (
        "pick up the blue cup",
        "pull the drawer open",
        "",
        "close the drawer",
        "wipe the table clean",
    )
    assert tasks.loc["close the drawer", "task_index"] == 1  # existing texts keep their index
    eps = pq.read_table(lr / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert eps[1]["tasks"] == ["pull the drawer open", "", "close the drawer"]
    assert json.loads((lr / "meta/info.json").read_text())["total_tasks"] == len(tasks)
    again = CliRunner().invoke(cli, ["export", str(ds), "--format", "lerobot", "--update", "--out", str(lr)])
    assert again.exit_code == 0 and "nothing to update" in again.output


def test_round_trip_edit_on_the_page_and_update_in_place(tmp_path):
    lr, ds = imported_copy(tmp_path)
    _edit_on_the_page(ds)
    check_update_in_place(lr, ds)
    with pytest.raises(ConfigError, match="nothing says which episode"):
        update_lerobot(Dataset.open(dataset_of_two_codecs(tmp_path / "other")), [], lr)


def _lerobot() -> str:
    py = lerobot_python()
    if py is None:
        if os.environ.get("V2C_REQUIRE_LEROBOT") == "1":
            pytest.fail("V2C_REQUIRE_LEROBOT=1 but no LeRobot virtualenv: run bench/lerobot/make_venv.sh")
        pytest.skip("no LeRobot virtualenv (bench/lerobot/make_venv.sh; $V2C_LEROBOT_PYTHON)")
    return py


@pytest.mark.lerobot
@pytest.mark.parametrize("backend", ["pyav", None])
def test_lerobot_loads_our_export(tmp_path, backend):
    py = _lerobot()
    ds = dataset_of_two_codecs(tmp_path)
    out = tmp_path / "lr"
    export_lerobot(Dataset.open(ds), _ordered_rows(Dataset.open(ds)), out)
    r = run_check(py, out, expectations(Dataset.open(ds), out, tmp_path / "chk", backend=backend), tmp_path / "chk")
    assert r["problems"] == [] and (r["frames"], r["episodes"], r["fps"]) == (130, 2, 15)
    assert r["probes"] == 10 and r["mean_abs_diff_max"] < 1.0


@pytest.mark.lerobot
def test_lerobot_loads_our_export_with_a_key_per_camera(tmp_path):
    py = _lerobot()
    ds = Dataset.open(dataset_of_two_cameras(tmp_path))
    out = tmp_path / "lr"
    export_lerobot(ds, _ordered_rows(ds), out, cameras="recording")
    r = run_check(py, out, expectations(ds, out, tmp_path / "chk"), tmp_path / "chk")
    assert r["problems"] == [] and (r["frames"], r["episodes"]) == (88, 2)


@pytest.mark.lerobot
def test_lerobot_written_then_edited_and_updated_still_loads_in_lerobot(tmp_path):
    py = _lerobot()
    lr = tmp_path / "lr"
    import subprocess

    subprocess.run([py, str(BENCH / "write_with_lerobot.py"), str(lr)], check=True, capture_output=True)
    ds = tmp_path / "ds"
    import_lerobot(ds, lr)
    _edit_on_the_page(ds)
    update_lerobot(Dataset.open(ds), _ordered_rows(Dataset.open(ds)), lr)
    r = run_check(py, lr, expectations(Dataset.open(ds), lr, tmp_path / "chk"), tmp_path / "chk")
    assert r["problems"] == [] and (r["frames"], r["episodes"]) == (125, 3)


def test_timestamps_off_the_frame_grid_are_said_on_import(tmp_path):
    import pyarrow as pa

    lr = tmp_path / "lr"
    shutil.copytree(WRITTEN, lr)
    f = lr / "data/chunk-000/file-000.parquet"
    t = pq.read_table(f)
    ts = t.column("timestamp").to_numpy().copy()
    ts[t.column("episode_index").to_numpy() == 2] += 0.005  # episode 2 recorded 5 ms late
    pq.write_table(t.set_column(t.schema.get_field_index("timestamp"), "timestamp", pa.array(ts, pa.float32())), f)
    r = import_lerobot(tmp_path / "ds", lr)
    assert len(r.notes) == 1 and r.notes[0].startswith("episode 2: timestamps up to 5.0 ms off")
    assert r.clips.added == 4  # still imported: clips count frames


def with_subtasks(lr: Path) -> None:
    """Give the LeRobot-written copy in ``lr`` subtasks (LeRobot 0.4.4 reads ``subtask_index`` and
    ``meta/subtasks.parquet``): episode 0 split into reach / lift, the others one subtask each."""
    import pyarrow as pa

    f = lr / "data/chunk-000/file-000.parquet"
    t = pq.read_table(f)
    ep, fi = t.column("episode_index").to_numpy(), t.column("frame_index").to_numpy()
    sub = np.where(ep == 0, np.where(fi < 20, 0, 1), np.where(ep == 1, 2, 3)).astype(np.int64)
    pq.write_table(t.append_column("subtask_index", pa.array(sub)), f)
    texts = ["reach for the cup", "lift the cup", "work the drawer", "wipe the table"]
    pd.DataFrame({"subtask_index": range(4)}, index=texts).to_parquet(lr / "meta/subtasks.parquet")
    info = json.loads((lr / "meta/info.json").read_text())
    info["features"]["subtask_index"] = {"dtype": "int64", "shape": [1], "names": None}
    (lr / "meta/info.json").write_text(json.dumps(info, indent=4))


def test_subtasks_become_the_clips_and_take_the_commands_back(tmp_path):
    lr = tmp_path / "lr"
    shutil.copytree(WRITTEN, lr)
    with_subtasks(lr)
    import_lerobot(tmp_path / "ds", lr)
    ds = Dataset.open(tmp_path / "ds")
    assert ds.meta["lerobot"]["language"] == "subtask_index"
    got = sorted((c["video_id"], c["start_frame"], c["end_frame"], c["command"]) for c in ds.read("clips").to_pylist())
    assert got[:2] == [("episode_000000", 0, 20, "reach for the cup"), ("episode_000000", 20, 40, "lift the cup")]
    assert len(got) == 4  # episode 1's two tasks are one subtask
    tasks_before, before = sha(lr / "meta/tasks.parquet"), pq.read_table(lr / "data/chunk-000/file-000.parquet")
    cid = next(c["clip_id"] for c in ds.read("clips").to_pylist() if c["command"] == "lift the cup")
    from v2c_data.annotate.ops import edit_clip

    edit_clip(ds, cid, command="raise the cup", base_version=ds.current_version(), actor="a", reason="r")
    update_lerobot(Dataset.open(tmp_path / "ds"), _ordered_rows(Dataset.open(tmp_path / "ds")), lr)
    after = pq.read_table(lr / "data/chunk-000/file-000.parquet")
    assert after.column("task_index").equals(before.column("task_index"))  # the tasks are not the commands here
    assert sha(lr / "meta/tasks.parquet") == tasks_before
    subs = pd.read_parquet(lr / "meta/subtasks.parquet")
    changed = [
        i
        for i, (a, b) in enumerate(
            zip(before.column("subtask_index").to_pylist(), after.column("subtask_index").to_pylist())
        )
        if a != b
    ]
    assert (
        changed == list(range(20, 40)) and subs.iloc[after.column("subtask_index")[25].as_py()].name == "raise the cup"
    )


@pytest.mark.lerobot
def test_lerobot_reads_the_subtasks_we_wrote_back(tmp_path):
    py = _lerobot()
    lr = tmp_path / "lr"
    shutil.copytree(WRITTEN, lr)
    with_subtasks(lr)
    import_lerobot(tmp_path / "ds", lr)
    ds = Dataset.open(tmp_path / "ds")
    cid = next(c["clip_id"] for c in ds.read("clips").to_pylist() if c["command"] == "lift the cup")
    from v2c_data.annotate.ops import edit_clip

    edit_clip(ds, cid, command="raise the cup", base_version=ds.current_version(), actor="a", reason="r")
    update_lerobot(Dataset.open(tmp_path / "ds"), _ordered_rows(Dataset.open(tmp_path / "ds")), lr)
    exp = expectations(Dataset.open(tmp_path / "ds"), lr, tmp_path / "chk")
    assert exp["language"] == "subtask_index" and exp["tasks"][25] == "raise the cup"
    r = run_check(py, lr, exp, tmp_path / "chk")
    assert r["problems"] == []


@pytest.mark.lerobot
def test_the_lerobot_check_fails_when_a_frame_or_a_task_is_wrong(tmp_path):
    py = _lerobot()
    ds = Dataset.open(dataset_of_two_codecs(tmp_path))
    out = tmp_path / "lr"
    export_lerobot(ds, _ordered_rows(ds), out)
    exp = expectations(ds, out, tmp_path / "chk")
    exp["probes"][2]["index"] += 1  # LeRobot is asked for the frame after the one we decoded
    exp["tasks"][5] = "something else"
    r = run_check(py, out, exp, tmp_path / "chk")
    assert any("frame differs" in p for p in r["problems"]) and any(
        "1 frame(s) with another task" in p for p in r["problems"]
    )
