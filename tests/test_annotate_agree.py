"""Agreement between annotators on hand-made pairs with known IoU, boundary error and kappa."""

from __future__ import annotations

import json

import pytest

from conftest import run_cli, write_iit
from v2c_data import Dataset
from v2c_data.annotate import agreement, cohen_kappa
from v2c_data.annotate.bulk import commit_clips
from v2c_data.schemas import get_schema

V, W = "P03_cam01_P03_coffee", "P04_cam01_P04_tea"


def _ds(root, clips):
    ds = Dataset.create(root)
    rows = [
        {
            "clip_id": cid,
            "video_id": cid.rsplit("_", 1)[0],
            "start_frame": s,
            "end_frame": e,
            "command": c,
            "action": a,
            "source_format": "csv",
            "source_file": "a.csv",
            "source_line": i + 1,
        }
        for i, (cid, s, e, c, a) in enumerate(clips)
    ]
    commit_clips(ds, get_schema("clips").table_from_rows(rows), command="import")
    return ds


A = [
    (f"{V}_1", 0, 10, "righthand take cup", "take"),
    (f"{V}_2", 10, 20, "righthand pour milk", "take"),
    (f"{V}_3", 20, 30, "lefthand stir tea", "stir"),
    (f"{V}_4", 30, 40, "wait", "stir"),
    (f"{W}_1", 0, 10, "righthand take cup", "take"),
]
B = [
    (f"{V}_1", 0, 10, "righthand take cup", "take"),
    (f"{V}_2", 12, 20, "righthand pour water", "stir"),
    (f"{V}_3", 20, 30, "lefthand stir tea", "stir"),
    (f"{V}_4", 30, 40, "wait", "stir"),
    (f"{V}_5", 50, 60, "wait", "stir"),
    (f"{W}_1", 5, 15, "righthand take cup", "take"),
]


def test_known_agreement(tmp_path):
    a, b = _ds(tmp_path / "a", A), _ds(tmp_path / "b", B)
    rep = agreement(a, b.root)
    v = rep.videos[V]
    assert (v.clips_a, v.clips_b, v.matched) == (4, 5, 4)
    assert v.mean_iou == pytest.approx((1 + 0.8 + 1 + 1) / 4)
    assert (v.start_error, v.end_error, v.boundary_error) == (0.5, 0.0, 0.25)
    assert v.action_kappa == pytest.approx(0.5) and v.command_exact == 0.75
    assert 0 < v.bleu4 < 1 and v.bleu1 > v.bleu4
    assert rep.videos[W].matched == 0 and rep.videos[W].mean_iou is None  # IoU 1/3 < 0.5
    assert rep.overall.matched == 4 and rep.overall.clips_b == 6
    loose = agreement(a, b.root, min_iou=0.3)
    assert loose.videos[W].matched == 1 and loose.videos[W].mean_iou == pytest.approx(1 / 3)
    assert loose.videos[W].boundary_error == 5.0
    same = agreement(a, a.root)
    # (BLEU-4 of commands shorter than 4 words is near 0 by definition; BLEU-1 is exact)
    assert (same.overall.mean_iou, same.overall.action_kappa, same.overall.command_exact, same.overall.bleu1) == (
        1.0,
        1.0,
        1.0,
        pytest.approx(1.0),
    )


def test_kappa_by_hand():
    # 10 items, po = 0.7, pA(x)=0.5, pB(x)=0.6 -> pe = 0.5*0.6 + 0.5*0.4 = 0.5, kappa = 0.4
    x = ["x"] * 5 + ["y"] * 5
    y = ["x", "x", "x", "x", "y", "x", "x", "y", "y", "y"]
    assert cohen_kappa(x, y) == pytest.approx(0.4)
    assert cohen_kappa([], []) is None and cohen_kappa(["a"], ["a"]) == 1.0


def test_agree_with_a_file_and_cli(tmp_path):
    a = _ds(tmp_path / "a", A)
    f = write_iit(tmp_path / "second" / "train.txt", [(cid, s, e, c) for cid, s, e, c, _ in B])
    rep = agreement(a, f)
    assert rep.videos[V].matched == 4 and rep.videos[V].action_kappa is None  # the file has no actions
    out = json.loads(run_cli("agree", a.root, f, "--json", check=True).stdout)
    assert out["overall"]["matched"] == 4 and out["videos"][V]["command_exact"] == 0.75
    text = run_cli("agree", a.root, f, check=True).stdout
    assert "overall" in text and "0.950" in text
    bad = run_cli("agree", a.root, tmp_path)
    assert bad.returncode == 1 and "neither a v2c-data dataset" in bad.stderr
