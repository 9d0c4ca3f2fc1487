"""Consequences of edits: re-tagging, stale cut files and features, bulk commands in the log."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from conftest import write_iit
from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.actions import tag_actions
from v2c_data.annotations.importer import import_annotations
from v2c_data.annotations.validate import validate_dataset
from v2c_data.features.store import FeatureWriter
from v2c_data.split import split_dataset
from v2c_data.video.segment import segment

V = "P03_cam01_P03_coffee"


def _rows(ds):
    return {r["clip_id"]: r for r in Dataset.open(ds.root).read("clips").to_pylist()}


def _tagged(tmp_path: Path) -> Dataset:
    f = write_iit(
        tmp_path / "train.txt",
        [
            (f"{V}_1", 0, 30, "righthand carry spatula"),
            (f"{V}_2", 30, 60, "lefthand pour milk"),
            (f"{V}_3", 60, 90, "righthand carry cup"),
            (f"{V}_4", 90, 120, "garbage"),
        ],
    )
    import_annotations(tmp_path / "ds", [f], "iit-v2c")
    tag_actions(tmp_path / "ds", tagger="spacy")
    return Dataset.open(tmp_path / "ds")


def test_changed_command_is_retagged_and_bulk_commands_are_in_history(tmp_path):
    ds = _tagged(tmp_path)
    hist = an.history(ds, f"{V}_1")
    assert [e.command for e in hist] == ["import"] + ["tag-actions"] * (len(hist) - 1)
    assert {e.field for e in hist[1:]} >= {"verb", "action", "action_id"}
    ids = {r["action"]: r["action_id"] for r in _rows(ds).values()}
    an.edit_clip(ds, f"{V}_1", command="righthand pour water", base_version=an.current_version(ds), reason="misheard")
    r = _rows(ds)[f"{V}_1"]
    assert (r["verb"], r["action"], r["action_id"]) == ("pour", "pour", ids["pour"])
    an.relabel(ds, {"righthand carry cup": "lefthand pour cup"}, reason="wrong verb")
    assert _rows(ds)[f"{V}_3"]["action"] == "pour"
    an.edit_clip(ds, f"{V}_2", action="garbage", base_version=an.current_version(ds), reason="no real action")
    assert (_rows(ds)[f"{V}_2"]["action"], _rows(ds)[f"{V}_2"]["command"]) == ("garbage", "lefthand pour milk")
    # split (a bulk command) is one batch; the clips keep their edits
    split_dataset(ds.root, ratio=0.5, seed=1)
    last = an.history(ds, since=an.current_version(ds) - 1)
    assert {e.command for e in last} == {"split"} and len({e.batch_id for e in last}) == 1
    assert _rows(ds)[f"{V}_1"]["command"] == "righthand pour water"
    # relabelling actions moves clips between existing classes only
    an.relabel(ds, {"pour": "carry"}, field="action", reason="merge classes")
    assert {r["action"] for r in _rows(ds).values()} == {"carry", "garbage"}


def _video(path: Path, n: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (64, 48))
    rng = np.random.default_rng(0)
    for _ in range(n):
        w.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    w.release()


def test_range_edit_marks_cut_file_and_features_stale_and_segment_redoes_it(tmp_path):
    vids = tmp_path / "videos"
    _video(vids / "avi_video" / f"{V}.avi", 50)
    _video(vids / "avi_video" / "P04_cam01_P04_tea.avi", 30)
    f = write_iit(
        tmp_path / "train.txt",
        [
            (f"{V}_1", 0, 20, "righthand take cup"),
            (f"{V}_2", 20, 55, "righthand carry cup"),  # past the 50 frames
            ("P04_cam01_P04_tea_1", 0, 30, "wait"),
        ],
    )
    import_annotations(tmp_path / "ds", [f], "iit-v2c")
    segment(tmp_path / "ds", vids, write_clips=True)
    ds = Dataset.open(tmp_path / "ds")
    r = _rows(ds)
    assert r[f"{V}_2"]["clip_status"] == "clamped" and r[f"{V}_2"]["end_frame_original"] == 55
    assert [e.command for e in an.history(ds, f"{V}_2")][-1] == "segment"
    with FeatureWriter(ds, "toy", {"frames": 2, "dim": 3}) as w:
        for cid, row in r.items():
            w.add(cid, np.zeros((2, 3), np.float32), 2, frame_range=(row["start_frame"], row["end_frame"]))
    assert validate_dataset(ds.root).ok(strict=False)
    # frames outside the decodable video are refused; inside them the clip becomes stale
    v = an.current_version(ds)
    try:
        an.edit_clip(ds, f"{V}_2", end=51, base_version=v, reason="x")
        raise AssertionError("an end past the video was accepted")
    except an.EditRefused as e:
        assert "50 decodable frames" in str(e)
    an.edit_clip(ds, f"{V}_1", end=18, base_version=v, reason="hand leaves at 18")
    an.edit_clip(ds, f"{V}_2", start=18, base_version=an.current_version(ds), reason="follows")
    r = _rows(ds)
    assert r[f"{V}_1"]["clip_status"] == "stale" and r[f"{V}_2"]["end_frame_original"] is None
    rep = validate_dataset(ds.root)
    codes = {(p.code, p.clip_id) for p in rep.problems}
    assert {("stale-clip", f"{V}_1"), ("stale-features", f"{V}_1"), ("stale-features", f"{V}_2")} <= codes
    assert ("stale-features", "P04_cam01_P04_tea_1") not in codes
    with FeatureWriter(ds, "toy", {"frames": 2, "dim": 3}) as w:
        assert not w.has(f"{V}_1", (0, 18)) and w.has("P04_cam01_P04_tea_1", (0, 30))
    # segment redoes only the edited video and the clip is fresh again
    res = segment(ds.root, vids, write_clips=True)
    assert (res.videos_done, res.videos_skipped) == (1, 1)
    r = _rows(ds)
    assert r[f"{V}_1"]["clip_status"] == "ok" and r[f"{V}_1"]["clip_frames"] == 18
    assert "stale-clip" not in {p.code for p in validate_dataset(ds.root).problems}
