"""add-videos: videos without clips are indexed, refused when their names are bad, and known
to info, validate, segment and the unannotated queue."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from v2c_data import Dataset
from v2c_data.annotate import add_clip, current_version
from v2c_data.annotations.validate import validate_dataset
from v2c_data.errors import AnnotationError
from v2c_data.gaps import find_gaps, unannotated_queue
from v2c_data.info import dataset_info
from v2c_data.synthetic.videos import make_synthetic
from v2c_data.team.assignments import assignment_counts, is_assigned
from v2c_data.team.db import TeamDB
from v2c_data.team.service import assign_queue
from v2c_data.team.users import add_user, get_user
from v2c_data.video.register import add_videos
from v2c_data.video.segment import segment

from conftest import run_cli


@pytest.fixture(scope="module")
def raw(tmp_path_factory) -> tuple[Path, object]:
    d = tmp_path_factory.mktemp("raw")
    s = make_synthetic(d, n_videos=3, clips_per_video=3, seed=5, layouts=("flat",), gap_prob=0.0)
    return d, s


def test_add_videos_indexes_without_clips_and_is_idempotent(raw, tmp_path):
    _, s = raw
    r = add_videos(tmp_path / "ds", [s.flat_root])
    assert r.added == 3 and r.unchanged == 0
    ds = Dataset.open(tmp_path / "ds")
    videos = {v["video_id"]: v for v in ds.read("videos").to_pylist()}
    assert set(videos) == set(s.videos)
    for vid, path in s.videos.items():
        clips = [c for c in s.clips if c.video_id == vid]
        assert videos[vid]["frames_decodable"] == clips[-1].end + 3  # the synthetic 3-frame tail
        assert videos[vid]["status"] == "ok" and videos[vid]["layout"] == "added"
        assert (Path(ds.meta["video_root"]) / videos[vid]["path"]).resolve() == path.resolve()
    assert ds.read("clips").num_rows == 0
    before = ds.path("videos").read_bytes()
    again = add_videos(ds, [s.flat_root])
    assert (again.added, again.unchanged) == (0, 3) and ds.path("videos").read_bytes() == before


def test_bad_names_and_collisions_refuse_everything(raw, tmp_path):
    _, s = raw
    src = next(iter(s.videos.values()))
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(src, other / src.name)  # same id, another file
    bad = tmp_path / "bad name (1).avi"
    shutil.copy(src, bad)
    with pytest.raises(AnnotationError) as e:
        add_videos(tmp_path / "ds", [s.flat_root, other / src.name, bad])
    msg = str(e.value)
    assert "bad name (1).avi" in msg and "letters, digits" in msg
    assert "also the name of" in msg and src.stem in msg
    assert not (tmp_path / "ds" / "videos.parquet").exists()
    add_videos(tmp_path / "ds", [s.flat_root])
    with pytest.raises(AnnotationError, match="already registered"):
        add_videos(tmp_path / "ds", [other / src.name])


def test_gaps_queue_info_validate_and_segment_keep_added_videos(raw, tmp_path):
    _, s = raw
    vids = sorted(s.videos)
    ds = Dataset.open(tmp_path / "ds", create=True)
    add_videos(ds, [s.flat_root])
    n0 = {v["video_id"]: v["frames_decodable"] for v in ds.read("videos").to_pylist()}
    add_clip(
        ds,
        video_id=vids[0],
        start=10,
        end=20,
        command="righthand take cup",
        reason="first clip",
        base_version=current_version(ds),
        actor="ann",
    )
    gaps = find_gaps(ds)
    assert [(g.video_id, g.start, g.end) for g in gaps if g.video_id == vids[0]] == [
        (vids[0], 0, 10),
        (vids[0], 20, n0[vids[0]]),
    ]
    q = unannotated_queue(ds)
    assert [it["frames"] for it in q] == sorted((it["frames"] for it in q), reverse=True)
    assert {it["video_id"] for it in q if it["kind"] == "video"} == set(vids[1:])
    info = dataset_info(ds)
    assert info.unannotated["videos_without_clips"] == 2 and info.unannotated["gaps"] == 2
    rep = validate_dataset(ds)
    assert sorted(p.message.split()[1] for p in rep.problems if p.code == "unannotated") == vids[1:]
    # segment indexes the clip's video and keeps the two videos without clips
    segment(ds, s.flat_root)
    assert {v["video_id"] for v in Dataset.open(ds.root).read("videos").to_pylist()} == set(vids)
    out = run_cli("review-queue", ds.root, "--unannotated", "--json", check=True)
    assert json.loads(out.stdout)[0]["frames"] == q[0]["frames"]


def test_cli_add_videos(raw, tmp_path):
    _, s = raw
    p = run_cli("add-videos", tmp_path / "ds", s.flat_root, check=True)
    assert "3 added" in p.stdout
    p = run_cli("add-videos", tmp_path / "ds", tmp_path / "nothing-here.avi")
    assert p.returncode != 0


def test_assigning_the_unannotated_queue_assigns_the_gaps_videos(raw, tmp_path):
    """Creating a clip in a gap needs its video assigned: `assign --queue unannotated` assigns
    the videos the gaps are in, never a gap id as if it were a clip."""
    _, s = raw
    vids = sorted(s.videos)
    ds = Dataset.open(tmp_path / "ds", create=True)
    add_videos(ds, [s.flat_root])
    add_clip(
        ds,
        video_id=vids[0],
        start=10,
        end=20,
        command="righthand take cup",
        reason="first clip",
        base_version=current_version(ds),
        actor="ann",
    )
    db = TeamDB(ds.root)
    add_user(db, "ann", "annotator", "a long enough password")
    got = assign_queue(ds, db, "ann", spec="unannotated", by="ann")
    assert got == {"clips": 0, "videos": 3}  # vids[0]'s two gaps and the two videos without clips
    uid = get_user(db, "ann").id
    assert all(is_assigned(db, uid, clip_id=None, video_id=v) for v in vids)
    assert assignment_counts(db) == {"ann": {"clips": 0, "videos": 3}}
