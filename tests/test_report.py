"""v2c-data report: numbers from a known manifest, figure files, Markdown/HTML/JSON output."""

from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from click.testing import CliRunner

from v2c_data.cli.main import cli
from v2c_data.dataset import Dataset
from v2c_data.errors import ConfigError
from v2c_data.annotations.importer import import_annotations
from v2c_data.report import render_html, render_markdown, report_stats, write_report
from v2c_data.schemas import get_schema

# (clip id, start, end, command, split, action): 10 clips whose statistics are worked out
# by hand below.
KNOWN = [
    ("P03_cam01_P03_coffee_1", 0, 20, "righthand take cup", "train", "take"),
    ("P03_cam01_P03_coffee_2", 20, 50, "righthand pour milk", "train", "pour"),
    ("P03_cam01_P03_coffee_3", 50, 65, "lefthand take spoon", "test", "take"),
    ("P03_cam01_P03_coffee_4", 65, 200, "wait", "train", "wait"),
    ("P04_webcam02_P04_tea_1", 0, 10, "righthand take teabag", "train", "take"),
    ("P04_webcam02_P04_tea_2", 10, 100, "bothhand pour water", "test", "pour"),
    ("P04_webcam02_P04_tea_3", 100, 129, "righthand stir tea", "train", "stir"),
    ("P05_stereo01_P05_juice_1", 0, 45, "righthand squeeze fruit", "train", "squeeze"),
    ("P05_stereo01_P05_juice_2", 45, 60, "lefthand carry glass", "test", "carry"),
    ("P05_stereo01_P05_juice_3", 60, 450, "body walk away quickly now", "train", "walk"),
]


def known_dataset(root: Path, with_actions: bool = True) -> Dataset:
    src = root.parent / (root.name + "-src")
    src.mkdir(parents=True)
    files = []
    for split in ("train", "test"):
        p = src / f"{split}.txt"
        p.write_text("".join(f"{c}\n{s} {e}\n{cmd}\n\n" for c, s, e, cmd, sp, _ in KNOWN if sp == split))
        files.append(p)
    import_annotations(root, files, "iit-v2c")
    ds = Dataset.open(root)
    if with_actions:
        t = ds.read("clips")
        by_id = {c: a for c, *_, a in KNOWN}
        actions = pa.array([by_id[c] for c in t.column("clip_id").to_pylist()], pa.string())
        ds.write("clips", t.set_column(t.schema.get_field_index("action"), "action", actions))
    return ds


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()[:33]
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG file"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


@pytest.fixture
def ds(tmp_path) -> Dataset:
    return known_dataset(tmp_path / "ds")


def test_stats_of_known_manifest(ds):
    s = report_stats(ds).to_dict()
    assert s["clips"] == 10 and s["videos"] == 3
    assert s["splits"]["train"]["clips"] == 7 and s["splits"]["test"]["clips"] == 3
    assert s["splits"]["train"]["share"] == pytest.approx(0.7)
    assert s["videos_in_several_splits"] == 3 and s["people_in_several_splits"] == 3

    a = s["actions"]
    assert a["classes"] == 7 and a["tagged_clips"] == 10 and a["untagged_clips"] == 0
    assert [(d["action"], d["clips"]) for d in a["distribution"]] == [
        ("take", 3),
        ("pour", 2),
        ("carry", 1),
        ("squeeze", 1),
        ("stir", 1),
        ("wait", 1),
        ("walk", 1),
    ]
    assert a["distribution"][0]["splits"] == {"train": 2, "test": 1}
    assert a["only_in_test"] == ["carry"] and a["only_in_train"] == ["squeeze", "stir", "wait", "walk"]

    cl = s["command_length"]
    assert (cl["min"], cl["max"], cl["mean"]) == (1, 5, 3.0)
    assert {h["words"]: h["clips"] for h in cl["histogram"] if h["clips"]} == {1: 1, 3: 8, 5: 1}
    assert next(h for h in cl["histogram"] if h["words"] == 3)["splits"] == {"train": 5, "test": 3}

    d = s["duration"]
    assert d["frames"]["min"] == 10 and d["frames"]["max"] == 390
    assert d["frames"]["mean"] == pytest.approx(77.9) and d["frames"]["median"] == pytest.approx(29.5)
    assert d["seconds"]["max"] == pytest.approx(26.0) and d["seconds"]["min"] == pytest.approx(10 / 15)
    assert d["short_clips"] == 5 and d["short_share"] == pytest.approx(0.5)
    assert d["short_by_split"] == {
        "train": {"clips": 3, "share": pytest.approx(3 / 7, abs=1e-6)},
        "test": {"clips": 2, "share": pytest.approx(2 / 3, abs=1e-6)},
    }
    assert d["total_hours"] == pytest.approx(779 / 15 / 3600, abs=1e-6)
    h = d["histogram"]
    assert sum(h["counts"]) == 10 and 30 in h["edges_frames"]
    i30 = h["edges_frames"].index(30)
    assert sum(h["counts"][:i30]) == 5  # the bins left of the 30-frame edge hold the short clips

    v = s["vocabulary"]
    assert v["size"] == 22 and v["words"] == 30
    assert v["by_split"] == {"train": 16, "test": 8}
    assert v["test_only_words"] == ["bothhand", "carry", "glass", "lefthand", "spoon", "water"]
    assert v["test_only_count"] == 6 and v["test_clips_with_test_only_words"] == 3
    assert v["top_words"][0] == {"word": "righthand", "count": 5}
    assert v["distinct_commands"] == 10 and v["test_commands_unseen_in_train"] == 3

    b = s["breakdowns"]
    assert [(x["value"], x["clips"], x["videos"]) for x in b["person"]["items"]] == [
        ("P03", 4, 1),
        ("P04", 3, 1),
        ("P05", 3, 1),
    ]
    assert b["person"]["items"][0]["splits"] == {"train": 3, "test": 1}
    assert [x["value"] for x in b["camera"]["items"]] == ["cam01", "stereo01", "webcam02"]
    assert [(x["value"], x["clips"]) for x in b["activity"]["items"]] == [("coffee", 4), ("juice", 3), ("tea", 3)]
    json.dumps(s, allow_nan=False)  # plain, JSON-ready


def test_stats_from_table_path_and_dataset_agree(ds):
    from_ds = report_stats(ds)
    from_path = report_stats(str(ds.root))
    from_table = report_stats(ds.read("clips"))
    from_df = report_stats(ds.read_df("clips"))
    assert from_ds == from_path
    assert from_table.dataset is None and from_ds.dataset is not None
    for other in (from_table, from_df):
        assert dataclasses.replace(other, dataset=from_ds.dataset) == from_ds


def test_markdown_report_contains_known_counts(ds, tmp_path):
    r = write_report(ds)
    assert r.out_dir == ds.root / "reports"
    md = (ds.root / "reports" / "report.md").read_text()
    for needle in [
        "| clips | 10 |",
        "| videos | 3 |",
        "| vocabulary size | 22 |",
        "| words seen only in test | 6 |",
        "| train | 7 | 70.0% | 3 | 3 |",
        "| test | 3 | 30.0% | 3 | 3 |",
        "| take | 3 | 30.0% | 2 | 1 |",
        "| pour | 2 | 20.0% | 1 | 1 |",
        "| 3 | 8 | 5 | 3 |",
        "5 (50.0%)",
        "`bothhand`, `carry`, `glass`, `lefthand`, `spoon`, `water`",
        "| P03 | 4 | 1 | 3 | 1 |",
        "| frames | 10 | ",
        "| 29.5 | 77.9 |",
        "Classes only in test: carry.",
    ]:
        assert needle in md, needle
    for name in ("class_distribution", "command_length", "clip_duration", "by_person", "by_camera", "by_activity"):
        assert f"]({name}.png)" in md
        assert (ds.root / "reports" / f"{name}.png").is_file()
    assert not (ds.root / "reports" / "report.json").exists()


def test_png_files_are_png_of_the_right_size(ds, tmp_path):
    import matplotlib.image as mpimg

    r = write_report(ds, out=tmp_path / "rep", formats=["md"])
    assert set(r.figures) == {
        "class_distribution",
        "command_length",
        "clip_duration",
        "by_person",
        "by_camera",
        "by_activity",
    }
    for name, f in r.figures.items():
        path = tmp_path / "rep" / f["file"]
        w, h = png_size(path)
        assert (w, h) == (f["width"], f["height"]), name
        assert 600 <= w <= 6000 and 300 <= h <= 2000, (name, w, h)
        assert mpimg.imread(path).shape[:2] == (h, w)  # really decodes, to that size


def _fifty_class_table(n_people: int = 5) -> pa.Table:
    rng = np.random.default_rng(0)
    n = 2000
    actions = [f"verb{i:02d}" for i in rng.zipf(1.3, n) % 50]
    people = [f"P{i % n_people:03d}" for i in range(n)]
    vids = [f"{p}_cam01_{p}_tea" for p in people]
    return get_schema("clips").conform(
        pa.table(
            {
                "clip_id": [f"{v}_{i}" for i, v in enumerate(vids)],
                "video_id": vids,
                "person": people,
                "start_frame": pa.array(np.zeros(n, np.int64)),
                "end_frame": pa.array(rng.integers(2, 4000, n)),
                "command": [f"righthand {a} cup" for a in actions],
                "split": rng.choice(["train", "test"], n).tolist(),
                "source_format": ["csv"] * n,
                "source_file": ["x.csv"] * n,
                "source_line": pa.array(np.arange(1, n + 1, dtype=np.int64)),
                "action": actions,
            }
        )
    )


def test_class_figure_readable_for_fifty_classes(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    ds.write("clips", _fifty_class_table())
    r = write_report(ds, formats=["md"])
    assert r.stats.actions.classes == 50
    w, h = png_size(r.files["class_distribution"])
    assert w >= 50 * 25, "at least 25 px per class label"
    assert h >= 450


def test_many_people_are_limited_in_figures_and_tables(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    ds.write("clips", _fifty_class_table(n_people=400))
    r = write_report(ds, formats=["md", "json"], max_items=30)
    people = r.stats.to_dict()["breakdowns"]["person"]
    assert people["distinct"] == 400 and len(people["items"]) == 400
    md = r.files["md"].read_text()
    section = md.split("## By person")[1].split("## By camera")[0]
    assert sum(1 for line in section.splitlines() if line.startswith("| P")) == 30
    assert "Largest 30 of 400" in section
    w, _ = png_size(r.files["by_person"])
    assert w < 30 * 40 + 400  # 30 bars, not 400
    saved = json.loads(r.files["json"].read_text())
    assert len(saved["stats"]["breakdowns"]["person"]["items"]) == 400


def test_json_report_is_the_stats_dict(ds, tmp_path):
    write_report(ds, out=tmp_path / "j", formats=["json"])
    assert sorted(p.name for p in (tmp_path / "j").iterdir()) == ["report.json"]
    doc = json.loads((tmp_path / "j" / "report.json").read_text())
    assert doc["format"] == "v2c-data-report"
    assert doc["stats"] == json.loads(json.dumps(report_stats(ds).to_dict()))
    assert doc["stats"]["actions"]["distribution"][0] == {
        "action": "take",
        "clips": 3,
        "share": 0.3,
        "splits": {"train": 2, "test": 1},
    }


def test_html_report(ds, tmp_path):
    r = write_report(ds, out=tmp_path / "h", formats=["html"])
    page = r.files["html"].read_text()
    assert page.startswith("<!DOCTYPE html>") and "</html>" in page
    assert '<img src="class_distribution.png"' in page
    assert '<td>take</td><td class="n">3</td>' in page
    assert "<code>bothhand</code>" in page


def test_markdown_escapes_and_html_escapes_values():
    t = pa.table(
        {
            "clip_id": ["a_1", "a_2"],
            "video_id": ["a", "a"],
            "start_frame": [0, 0],
            "end_frame": [5, 50],
            "command": ["take <b>x</b>", "pour a|b"],
            "split": ["train", "test"],
            "action": ["a|b", "<i>"],
        }
    )
    s = report_stats(t)
    assert "| a\\|b |" in render_markdown(s)
    page = render_html(s)
    assert "&lt;i&gt;" in page and "<i>" not in page


def test_report_without_actions_or_people(tmp_path):
    t = pa.table(
        {
            "clip_id": ["x_1", "x_2", "y_1"],
            "video_id": ["x", "x", "y"],
            "start_frame": [0, 10, 0],
            "end_frame": [10, 100, 31],
            "command": ["wait", "take cup", "take cup"],
        }
    )
    s = report_stats(t).to_dict()
    assert s["actions"]["classes"] == 0 and s["breakdowns"]["person"]["distinct"] == 0
    assert list(s["splits"]) == ["unsplit"] and s["vocabulary"]["test_only_words"] == []
    assert s["duration"]["short_clips"] == 1
    md = render_markdown(s)
    assert "run `v2c-data tag-actions`" in md and "No person information" in md


def test_errors(tmp_path, ds):
    empty = Dataset.create(tmp_path / "empty")
    with pytest.raises(ConfigError, match="no clips to report on"):
        write_report(empty)
    with pytest.raises(ConfigError, match="unknown report format pdf"):
        write_report(ds, formats=["pdf"])
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a directory"):
        write_report(ds, out=tmp_path / "file")
    with pytest.raises(ConfigError, match="lacks column"):
        report_stats(pa.table({"clip_id": ["a"]}))
    res = CliRunner().invoke(cli, ["report", str(tmp_path / "empty")])
    assert res.exit_code == 1 and "no clips to report on" in res.output and "Traceback" not in res.output


def test_cli_report(ds, tmp_path):
    out = tmp_path / "card"
    res = CliRunner().invoke(cli, ["report", str(ds.root), "--out", str(out), "--format", "md", "--format", "json"])
    assert res.exit_code == 0, res.output
    assert (out / "report.md").is_file() and (out / "report.json").is_file()
    assert "vocabulary" in res.output and "22 words, 6 only in test" in res.output
    assert "5 (50.0%)" in res.output
    assert "Example" in CliRunner().invoke(cli, ["report", "--help"]).output


def test_garbage_is_not_counted_as_an_action_class(tmp_path):
    t = pa.table(
        {
            "clip_id": ["a_1", "a_2", "a_3"],
            "video_id": ["a", "a", "a"],
            "start_frame": [0, 0, 0],
            "end_frame": [20, 20, 20],
            "command": ["take cup", "garbage", "garbage"],
            "split": ["train", "test", "train"],
            "action": ["take", "garbage", "garbage"],
        }
    )
    a = report_stats(t).to_dict()["actions"]
    assert a["classes"] == 1 and a["garbage_clips"] == 2
    # with actions.parquet, its 'kind' column decides which class is garbage
    ds = known_dataset(tmp_path / "ds")
    clips = ds.read("clips")
    acts = ["noverb" if x == "wait" else x for x in clips.column("action").to_pylist()]
    ds.write("clips", clips.set_column(clips.schema.get_field_index("action"), "action", pa.array(acts, pa.string())))
    names = sorted(set(acts) - {"noverb"}) + ["noverb"]
    ds.write(
        "actions",
        pa.table(
            {
                "action_id": pa.array(range(len(names)), pa.int32()),
                "name": names,
                "verb": [None if n == "noverb" else n for n in names],
                "kind": ["garbage" if n == "noverb" else "verb" for n in names],
                "count_train": [0] * len(names),
                "count_test": [0] * len(names),
                "count_other": [0] * len(names),
                "count_total": [0] * len(names),
            }
        ),
    )
    r = write_report(ds, out=tmp_path / "r", formats=["md", "json"])
    assert r.stats.actions.classes == 6 and r.stats.actions.garbage_clips == 1
    md = r.files["md"].read_text()
    assert "| action classes (verbs) | 6 |" in md and "| garbage clips (no verb) | 1 |" in md


def test_out_under_a_regular_file_is_a_config_error(tmp_path, ds):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="cannot create the report directory"):
        write_report(ds, out=tmp_path / "file" / "sub")
    res = CliRunner().invoke(cli, ["report", str(ds.root), "--out", str(tmp_path / "file" / "sub")])
    assert res.exit_code == 1 and "Traceback" not in res.output and "file" in res.output
