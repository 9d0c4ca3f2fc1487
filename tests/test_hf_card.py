"""Hugging Face export/import with the real ``datasets`` library, and the dataset card
(issue #16, points 2 and 5)."""

from __future__ import annotations

import json
import re
import os
import subprocess
import sys
from pathlib import Path

import datasets
import numpy as np
import pytest
import yaml

from v2c_data import Dataset
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.card import write_card
from v2c_data.errors import ConfigError
from v2c_data.features.store import open_features
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features
from v2c_data.synthetic.videos import make_synthetic
from v2c_data.video.segment import segment

from conftest import run_cli

KEY = ("clip_id", "video_id", "start_frame", "end_frame", "command", "split")


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Dataset:
    ds = make_command_dataset(tmp_path_factory.mktemp("hf") / "ds", n_train=24, n_test=9, seed=6)
    write_synthetic_features(ds, "synth", frames=5, dim=3, seed=6)
    return ds


@pytest.fixture(scope="module")
def exported(ds, tmp_path_factory):
    out = tmp_path_factory.mktemp("hfout")
    files = export_dataset(ds, "hf", out, features="synth", license="cc-by-4.0")
    return out / "hf", files


def header(readme) -> dict:
    text = readme.read_text()
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n")[1])


def test_load_from_disk_and_load_dataset_parquet_agree_with_the_manifests(ds, exported, tmp_path):
    d, files = exported
    clips = {r["clip_id"]: r for r in ds.read("clips").to_pylist()}
    for loaded in (
        datasets.load_from_disk(str(d)),
        datasets.load_dataset("parquet", data_dir=str(d / "data"), cache_dir=str(tmp_path / "c1")),
        datasets.load_dataset(str(d), cache_dir=str(tmp_path / "c2")),
    ):
        assert sorted(loaded) == ["test", "train"]
        assert {s: len(loaded[s]) for s in loaded} == {"train": 24, "test": 9}
        f = loaded["train"].features
        assert isinstance(f["action"], datasets.ClassLabel)
        assert isinstance(f["features"], datasets.Array2D) and f["features"].shape == (5, 3)
        names = f["action"].names
        for s in loaded:
            for row in loaded[s]:
                c = clips[row["clip_id"]]
                assert row["split"] == s == c["split"] and row["command"] == c["command"]
                assert (row["start_frame"], row["end_frame"]) == (c["start_frame"], c["end_frame"])
                assert names[row["action"]] == c["action"]
    store = open_features(ds, "synth")
    row = datasets.load_from_disk(str(d))["test"].with_format("numpy")[0]
    x, m = store.get(row["clip_id"])
    assert np.array_equal(row["features"], x) and row["real_frames"] == int(m.sum())


def test_dataset_card_header_is_what_the_hub_reads(ds, exported):
    d, _ = exported
    h = header(d / "README.md")
    assert h["license"] == "cc-by-4.0" and "video-to-command" in h["tags"]
    assert {s["name"]: s["num_examples"] for s in h["dataset_info"]["splits"]} == {"train": 24, "test": 9}
    feats = {f["name"]: f["dtype"] for f in h["dataset_info"]["features"]}
    classes = [a["name"] for a in sorted(ds.read("actions").to_pylist(), key=lambda a: a["action_id"])]
    assert list(feats["action"]["class_label"]["names"].values()) == classes
    assert h["configs"][0]["data_files"] == [
        {"split": "test", "path": "data/test-*"},
        {"split": "train", "path": "data/train-*"},
    ]
    body = (d / "README.md").read_text()
    assert "## Class distribution" in body and "(card/class_distribution.png)" in body
    assert (d / "card" / "class_distribution.png").read_bytes()[:4] == b"\x89PNG"


def test_import_hf_gives_the_same_clips(ds, exported, tmp_path):
    d, _ = exported
    r = import_annotations(tmp_path / "back", [d], "hf")
    assert r.added == 33 and not r.problems
    back = sorted(tuple(x[k] for k in KEY) for x in Dataset.open(tmp_path / "back").read("clips").to_pylist())
    assert back == sorted(tuple(x[k] for k in KEY) for x in ds.read("clips").to_pylist())
    # through the CLI, importing again changes nothing
    p = run_cli("import", tmp_path / "back", "--format", "hf", d, check=True)
    assert "imported 0 new clip(s), 33 unchanged" in p.stdout


def test_import_hf_reports_bad_rows_and_foreign_folders(tmp_path):
    bad = datasets.Dataset.from_dict(
        {
            "clip_id": ["v_1", "../x", "v_3"],
            "video_id": ["v", "v", "v"],
            "start_frame": [0, 0, 9],
            "end_frame": [5, 5, 3],
            "command": ["wait", "wait", "wait"],
        }
    )
    bad.save_to_disk(str(tmp_path / "bad"))
    from v2c_data.annotations import parse_file

    res = parse_file(tmp_path / "bad", "hf")
    msgs = [f"{loc}: {m}" for loc, m in res.problems]
    assert [r.clip_id for r in res.records] == ["v_1"] and len(msgs) == 2
    assert msgs[0].startswith("bad: split train row 2:") and "contains" in msgs[0]
    assert "row 3" in msgs[1] and "holds no frame" in msgs[1]
    datasets.Dataset.from_dict({"a": [1]}).save_to_disk(str(tmp_path / "foreign"))
    assert "column(s) clip_id, video_id" in parse_file(tmp_path / "foreign", "hf").problems[0][1]
    (tmp_path / "empty").mkdir()
    assert "not a Hugging Face dataset" in parse_file(tmp_path / "empty", "hf").problems[0][1]


def test_clip_files_are_video_paths(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=1, clips_per_video=2, layouts=("flat",))
    segment(tmp_path / "ds", s.flat_root, write_clips=True, annotations=s.annotation_files, fmt="iit-v2c")
    export_dataset(tmp_path / "ds", "hf", tmp_path / "out")
    rows = {r["clip_id"]: r for r in Dataset.open(tmp_path / "ds").read("clips").to_pylist()}
    parquet = datasets.load_dataset(
        "parquet", data_dir=str(tmp_path / "out" / "hf" / "data"), cache_dir=str(tmp_path / "cache")
    )
    arrow = datasets.load_from_disk(str(tmp_path / "out" / "hf"))
    for loaded in (parquet, arrow):
        part = next(iter(loaded.values()))
        assert isinstance(part.features["clip"], datasets.Video) and part.features["clip"].decode is False
    n = 0
    for name in parquet:
        for prow, arow in zip(parquet[name], arrow[name]):
            want = tmp_path / "ds" / rows[prow["clip_id"]]["clip_path"]
            assert Path(prow["clip"]["path"]) == want.resolve()  # Parquet: the path
            assert arow["clip"]["bytes"] == want.read_bytes()  # Arrow copy: the file, embedded
            n += 1
    assert n == len(rows) == 2


def test_hf_export_refuses_split_names_hf_cannot_hold(tmp_path):
    ds = make_command_dataset(tmp_path / "ds", n_train=3, n_test=1)
    t = ds.read("clips").to_pandas()
    t["split"] = "my-split"
    ds.write("clips", t)
    with pytest.raises(ConfigError, match="not a Hugging Face split name"):
        export_dataset(ds, "hf", tmp_path / "out")
    assert not (tmp_path / "out" / "hf").exists()


def test_missing_datasets_says_how_to_install(ds, tmp_path):
    code = (
        "import sys; sys.modules['datasets'] = None; from v2c_data.cli.main import main; "
        f"sys.argv = ['v2c-data', 'export', {str(ds.root)!r}, '--format', 'hf', '--out', {str(tmp_path)!r}]; "
        "main()"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"}
    )
    assert (
        p.returncode == 1
        and "needs the hf extra" in p.stderr
        and "pip install -c constraints.txt -e '.[hf]'" in p.stderr
        and "Traceback" not in p.stderr
    )


# -- v2c-data card ---------------------------------------------------------------------------------
def test_card_from_the_real_statistics(tmp_path):
    ds = make_command_dataset(tmp_path / "ds", n_train=14, n_test=6, seed=8)
    p = run_cli("card", ds.root, "--license", "cc-by-4.0", "--citation", "@misc{mine, title={Mine}}", check=True)
    text = (ds.root / "README.md").read_text()
    assert "wrote" in p.stdout
    clips = ds.read("clips").to_pylist()
    assert "| clips | 20 |" in text and "| train | 14 | 70.0% |" in text and "| test | 6 | 30.0% |" in text
    for a in ds.read("actions").to_pylist():
        n = sum(c["action"] == a["name"] for c in clips)
        assert f"| {a['name']} | {n} |" in text
    for s in Dataset.open(ds.root).meta["sources"]:
        assert s["sha256"] in text
    assert "cc-by-4.0" in text and "@misc{mine" in text and "Translating Videos to Commands" in text
    assert (ds.root / "card" / "class_distribution.png").stat().st_size > 1000
    # a rerun without the options keeps them
    write_card(ds.root)
    text2 = (ds.root / "README.md").read_text()
    assert "cc-by-4.0" in text2 and "@misc{mine" in text2
    assert json.loads((ds.root / "dataset.json").read_text())["card"]["license"] == "cc-by-4.0"


def test_card_lists_the_commands_of_the_annotation_log(tmp_path):
    from v2c_data import annotate

    ds = make_command_dataset(tmp_path / "ds", n_train=4, n_test=1)
    clip = ds.read("clips").column("clip_id")[0].as_py()
    annotate.edit_clip(
        ds, clip, command="righthand take cup", base_version=annotate.current_version(ds), actor="bob|x", reason="typo"
    )
    text = write_card(ds).read_text()
    assert re.search(r"\d+ change\(s\) in the annotation log: .*1 × edit", text)
    assert "× import" in text
    assert re.search(r"\| bob\\\|x \| edit \| \d+ \|", text)  # a '|' in user data does not break the table


def test_clips_without_features_are_null_not_dropped(tmp_path):
    ds = make_command_dataset(tmp_path / "ds", n_train=6, n_test=2, seed=9)
    some = sorted(r["clip_id"] for r in ds.read("clips").to_pylist())[:5]
    write_synthetic_features(ds, "part", frames=4, dim=2, clip_ids=some)
    export_dataset(ds, "hf", tmp_path / "out", features="part")
    loaded = datasets.load_from_disk(str(tmp_path / "out" / "hf"))
    rows = [r for s in loaded for r in loaded[s]]
    assert len(rows) == 8
    assert sorted(r["clip_id"] for r in rows if r["features"] is not None) == some
    assert all(r["real_frames"] is None for r in rows if r["features"] is None)
