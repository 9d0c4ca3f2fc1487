"""segment --write-clips by packet copy (video/cut.py): exact frames on real files of every codec.

Every source is a frame-index pattern video (each frame shows its own index as a bar code,
v2c_data.synthetic.indexed), so a clip's frames are checked by what they show, not only by
how many there are. Clip files are read back with OpenCV (what torch.py and the review page
use) and with PyAV (an FFmpeg player): both must see exactly the source's [start, end).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from conftest import read_video_frames, run_cli, write_iit
from v2c_data import Dataset
from v2c_data.annotations.validate import validate_dataset
from v2c_data.synthetic.indexed import decode_index, index_frame
from v2c_data.video.cut import CutRequest, clip_file_frames, cut_clips
from v2c_data.video.segment import segment

N = 62  # frames per source: five GOPs of 12 and a short last one
# (start, end): from a keyframe, mid-GOP to mid-GOP, inside one GOP, shared boundaries,
# two frames, a whole-GOP clip, one running past the end (clamped), an overlap.
CLIPS = [(0, 12), (5, 30), (30, 37), (36, 48), (47, 49), (12, 24), (50, 70), (20, 40)]


def _write_cv(path: Path, fourcc: str, n: int = N, fps: float = 15.0) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (320, 240))
    assert w.isOpened(), fourcc
    for i in range(n):
        w.write(index_frame(i))
    w.release()


def _write_h264(path: Path, n: int = N, rate: Fraction = Fraction(981, 50)) -> None:
    """H.264 MP4 with B-frames (x264 b-pyramid), a keyframe every 12 frames, 19.62 fps."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as ct:
        st = ct.add_stream("libx264", rate=rate)
        st.width, st.height, st.pix_fmt = 320, 240, "yuv420p"
        st.codec_context.options = {
            "bf": "3",
            "preset": "veryfast",
            "crf": "20",
            "x264-params": "keyint=12:min-keyint=12:scenecut=0",
        }
        for i in range(n):
            for p in st.encode(av.VideoFrame.from_ndarray(index_frame(i), format="bgr24")):
                ct.mux(p)
        for p in st.encode(None):
            ct.mux(p)


def _write_h264_open_gop(path: Path, n: int = N) -> None:
    """H.264 whose keyframes are non-IDR I-frames with B-frames before them: open GOPs."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as ct:
        st = ct.add_stream("libx264", rate=15)
        st.width, st.height, st.pix_fmt = 320, 240, "yuv420p"
        st.codec_context.options = {
            "bf": "3",
            "preset": "veryfast",
            "crf": "20",
            "x264-params": "keyint=12:min-keyint=12:scenecut=0:open-gop=1",
        }
        for i in range(n):
            for p in st.encode(av.VideoFrame.from_ndarray(index_frame(i), format="bgr24")):
                ct.mux(p)
        for p in st.encode(None):
            ct.mux(p)


def _has_encoder(name: str) -> bool:
    try:
        av.codec.Codec(name, "w")
        return True
    except Exception:  # noqa: BLE001 - UnknownCodecError: this FFmpeg build lacks it
        return False


SOURCES = {  # name -> (writer, file name, modes the cut must use)
    "mjpg": (lambda p: _write_cv(p, "MJPG"), "v.avi", {"copy"}),
    "huffyuv": (lambda p: _write_cv(p, "HFYU"), "v.avi", {"copy"}),
    "xvid": (lambda p: _write_cv(p, "XVID"), "v.avi", {"copy", "smart"}),
    "ffv1": (lambda p: _write_cv(p, "FFV1"), "v.avi", {"copy", "smart"}),
    "mp4v-mp4": (lambda p: _write_cv(p, "mp4v"), "v.mp4", {"copy", "smart"}),
    "h264-bframes-19.62fps": (_write_h264, "v.mp4", {"copy", "smart"}),
}
LOSSLESS = ("mjpg", "huffyuv", "ffv1")  # re-encoded FFV1 frames are exact too


def _keyframes(path: Path) -> list[int]:
    """Display indices of the source's keyframes (independently of video/cut.py)."""
    with av.open(str(path)) as ct:
        pts = sorted((p.pts, p.is_keyframe) for p in ct.demux(ct.streams.video[0]) if p.size)
    return [i for i, (_, k) in enumerate(pts) if k]


def _whole_gop_frames(keys: list[int], start: int, end: int, n: int) -> set[int]:
    """Frames of the GOPs lying wholly inside [start, end): the ones a smart cut copies."""
    bounds = keys + [n]
    out: set[int] = set()
    for a, b in zip(bounds, bounds[1:]):
        if start <= a and b <= end:
            out.update(range(a, b))
    return out


def _pyav_indices(path: Path) -> list[int]:
    with av.open(str(path)) as ct:
        return [decode_index(f.to_ndarray(format="bgr24")) for f in ct.decode(video=0)]


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_cut_gives_the_source_frames(tmp_path, name):
    write, fname, modes = SOURCES[name]
    if name.startswith("h264") and not _has_encoder("libx264"):
        pytest.skip("this FFmpeg build has no H.264 encoder to make the source with")
    src = tmp_path / fname
    write(src)
    ref = read_video_frames(src)
    assert [decode_index(f) for f in ref] == list(range(N))  # the source itself reads right
    keys = _keyframes(src)
    reqs = [CutRequest(f"c{k}", s, e, tmp_path / "clips" / f"c{k}{src.suffix}") for k, (s, e) in enumerate(CLIPS)]
    res = cut_clips(src, reqs)
    assert {r.mode for r in res.values()} == modes
    for r in reqs:
        e = min(r.end, N)
        got = read_video_frames(r.path)
        assert [decode_index(f) for f in got] == list(range(r.start, e)), (name, r)
        assert _pyav_indices(r.path) == list(range(r.start, e)), (name, r)
        assert res[r.clip_id].frames == e - r.start == clip_file_frames(r.path)
        cap = cv2.VideoCapture(str(r.path))  # what a seeking or counting OpenCV reader is told
        assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == e - r.start, (name, r)
        assert abs(cap.get(cv2.CAP_PROP_FPS) - (19.62 if name.startswith("h264") else 15.0)) < 0.01, (name, r)
        cap.release()
        exact = (
            set(range(r.start, e))
            if (res[r.clip_id].mode == "copy" or name in LOSSLESS)
            else _whole_gop_frames(keys, r.start, e, N)
        )
        if res[r.clip_id].mode == "smart":
            assert res[r.clip_id].copied == len(_whole_gop_frames(keys, r.start, e, N))
        for i, f in zip(range(r.start, e), got):
            if i in exact:  # copied packets: bit-identical to the source's frame
                assert np.array_equal(f, ref[i]), (name, r, i)
            else:  # a re-encoded end: the same picture within the codec's loss
                assert np.abs(f.astype(int) - ref[i]).mean() < 3.0, (name, r, i)
    assert not list((tmp_path / "clips").glob(".*incomplete*"))


def _segment_ds(tmp_path: Path, fourcc: str, n_videos: int = 2, **kw):
    root = tmp_path / "videos"
    rows = []
    for v in range(n_videos):
        vid = f"P{3 + v:02d}_cam01_P{3 + v:02d}_tea"
        _write_cv(root / f"{vid}.avi", fourcc)
        rows += [(f"{vid}_{k + 1}", s, e, "righthand take cup") for k, (s, e) in enumerate(CLIPS)]
    ann = write_iit(tmp_path / "train.txt", rows)
    r = segment(tmp_path / "ds", root, layout="flat", write_clips=True, annotations=[ann], fmt="iit-v2c", **kw)
    return r, Dataset.open(tmp_path / "ds").read_df("clips").set_index("clip_id")


def test_segment_records_mode_and_frames_and_validate_checks_them(tmp_path):
    r, c = _segment_ds(tmp_path, "XVID", n_videos=1)
    assert r.failed_videos == [] and r.notices == []
    assert r.clip_files == c["clip_write_mode"].value_counts().to_dict()
    assert set(c["clip_write_mode"]) == {"copy", "smart"}
    assert c.loc["P03_cam01_P03_tea_1", "clip_write_mode"] == "copy"  # 0-12: one whole GOP
    assert c.loc["P03_cam01_P03_tea_2", "clip_write_mode"] == "smart"  # 5-30: both ends re-encoded
    clamped = c.loc["P03_cam01_P03_tea_7"]  # 50-70 in a 62-frame video
    assert (clamped["clip_status"], clamped["end_frame"], clamped["clip_frames"]) == ("clamped", N, N - 50)
    for cid, row in c.iterrows():
        got = [decode_index(f) for f in read_video_frames(tmp_path / "ds" / row["clip_path"])]
        assert got == list(range(row["start_frame"], row["end_frame"])) and row["clip_frames"] == len(got), cid
    rep = validate_dataset(tmp_path / "ds")
    assert rep.ok() and not [p for p in rep.problems if p.code.startswith("clip-")]  # (past-end, overlap: warnings)
    # validate notices a clip file that does not hold what the manifest says
    bad = tmp_path / "ds" / c.loc["P03_cam01_P03_tea_2", "clip_path"]
    bad.write_bytes((tmp_path / "ds" / c.loc["P03_cam01_P03_tea_5", "clip_path"]).read_bytes())  # 2 frames
    (tmp_path / "ds" / c.loc["P03_cam01_P03_tea_3", "clip_path"]).unlink()
    probs = {(p.code, p.clip_id) for p in validate_dataset(tmp_path / "ds").problems}
    assert ("clip-frames", "P03_cam01_P03_tea_2") in probs and ("clip-file", "P03_cam01_P03_tea_3") in probs
    p = run_cli("validate", tmp_path / "ds")
    assert p.returncode == 1 and "holds 2 frames" in p.stdout + p.stderr


def test_uncuttable_codec_is_encoded_and_said_once(tmp_path):
    r, c = _segment_ds(tmp_path, "WMV2", n_videos=2)  # no smart cut for WMV2: decode + encode (MJPG)
    assert r.failed_videos == []
    assert len(r.notices) == 1 and "2 video(s)" in r.notices[0] and "wmv2" in r.notices[0]
    assert set(c["clip_write_mode"]) == {"encode"}
    row = c.loc["P04_cam01_P04_tea_2"]
    got = read_video_frames(tmp_path / "ds" / row["clip_path"])
    assert [decode_index(f) for f in got] == list(range(5, 30)) == list(range(row["start_frame"], row["end_frame"]))
    rep = validate_dataset(tmp_path / "ds")
    assert rep.ok() and not [p for p in rep.problems if p.code.startswith("clip-")]
    p = run_cli("segment", tmp_path / "ds", "--videos", tmp_path / "videos", "--layout", "flat", "--write-clips")
    assert p.returncode == 0 and p.stderr.count("note:") == 1 and "2 video(s)" in p.stderr
    assert "16 encode" in p.stdout  # the clip files row


def test_open_gop_source_is_encoded_exactly_and_leaves_no_copied_file(tmp_path):
    if not _has_encoder("libx264"):
        pytest.skip("this FFmpeg build has no H.264 encoder to make the source with")
    root = tmp_path / "videos"
    _write_h264_open_gop(root / "vid.mp4")
    ann = write_iit(
        tmp_path / "train.txt", [("vid_1", 0, 12, "wait"), ("vid_2", 12, 24, "wait"), ("vid_3", 24, 50, "wait")]
    )
    r = segment(tmp_path / "ds", root, layout="flat", write_clips=True, annotations=[ann], fmt="iit-v2c")
    assert len(r.notices) == 1 and "open GOP" in r.notices[0]
    c = Dataset.open(tmp_path / "ds").read_df("clips").set_index("clip_id")
    assert set(c["clip_write_mode"]) == {"encode"} and all(p.endswith(".avi") for p in c["clip_path"])
    for cid, row in c.iterrows():
        got = [decode_index(f) for f in read_video_frames(tmp_path / "ds" / row["clip_path"])]
        assert got == list(range(row["start_frame"], row["end_frame"])), cid
    assert not list((tmp_path / "ds" / "clips").rglob("*.mp4"))  # the copies made before the open GOP are gone


def test_truncated_source_clip_ends_where_opencv_stops(tmp_path):
    root = tmp_path / "videos"
    _write_cv(root / "vid.avi", "MJPG", n=100)
    data = (root / "vid.avi").read_bytes()
    (root / "vid.avi").write_bytes(data[: len(data) // 2])
    ann = write_iit(tmp_path / "train.txt", [("vid_1", 0, 20, "wait"), ("vid_2", 20, 100, "wait")])
    segment(tmp_path / "ds", root, layout="flat", write_clips=True, annotations=[ann], fmt="iit-v2c")
    v = Dataset.open(tmp_path / "ds").read_df("videos").set_index("video_id")
    dec = int(v.loc["vid", "frames_decodable"])
    c = Dataset.open(tmp_path / "ds").read_df("clips").set_index("clip_id")
    assert c.loc["vid_2", "end_frame"] == dec and c.loc["vid_2", "clip_frames"] == dec - 20
    got = [decode_index(f) for f in read_video_frames(tmp_path / "ds" / c.loc["vid_2", "clip_path"])]
    assert got == list(range(20, dec))


def test_older_clips_manifest_reads_with_the_new_column_empty(tmp_path):
    _segment_ds(tmp_path, "MJPG", n_videos=1)
    ds = Dataset.open(tmp_path / "ds")
    path = ds.path("clips")
    t = pq.read_table(path)
    v1 = t.drop_columns(["clip_write_mode"]).replace_schema_metadata(
        {b"v2c_data.schema": b"clips", b"v2c_data.schema_version": b"1"}
    )
    pq.write_table(v1, path)
    for f in (ds.root / "log").rglob("*"):  # the log would replay the modes: read the v1 snapshot alone
        if f.is_file():
            f.unlink()
    back = Dataset.open(tmp_path / "ds").read("clips")
    assert back.column("clip_write_mode").null_count == back.num_rows
    assert back.column("clip_frames").to_pylist() == t.column("clip_frames").to_pylist()
    assert isinstance(back, pa.Table)


def test_a_counted_clip_file_is_counted_again_once_rewritten(tmp_path):
    """The checks remember a clip file's frame count while the file is unchanged; a file
    rewritten in place of it (a rename, as segment and cut write) is counted again."""
    from v2c_data.errors import VideoError
    from v2c_data.video.cut import clip_file_frames_once

    def write(path: Path, n: int) -> None:
        w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (32, 24))
        for i in range(n):
            w.write(np.full((24, 32, 3), i * 20 % 256, np.uint8))
        w.release()

    clip = tmp_path / "c.avi"
    write(clip, 5)
    assert clip_file_frames_once(clip) == clip_file_frames(clip) == 5
    assert clip_file_frames_once(clip) == 5
    write(tmp_path / "new.avi", 9)
    (tmp_path / "new.avi").replace(clip)
    assert clip_file_frames_once(clip) == 9
    clip.unlink()
    with pytest.raises(VideoError, match="c.avi"):
        clip_file_frames_once(clip)
