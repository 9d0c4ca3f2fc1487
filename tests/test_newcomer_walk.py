"""What a newcomer walking the README hit (issue 24, issue 21 item 13), each checked directly.

The README's own snippets run in ``tests/test_readme.py``; here are the cases behind them:
frame-wise ground truth as released (label names), feature-set names, the ``history``
table in 80 columns, the command functions at the top level, downloads switched off,
``doctor --bench`` within its time, and ``import-features`` blaming the odd file.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import FIXTURES, run_cli, write_iit
from v2c_data import Dataset, FeatureError, open_features
from v2c_data.annotations import parse_file
from v2c_data.annotations.breakfast import parse_breakfast_framewise, parse_breakfast_segments, read_mapping
from v2c_data.annotations.importer import import_annotations
from v2c_data.features.store import FeatureWriter, list_feature_sets, resolve_feature_set


# -- Breakfast frame-wise ground truth as released -----------------------------------------


def _released_mapping(tmp_path: Path) -> Path:
    """``mapping.txt`` as the MS-TCN release ships it: ``id label``, 0-based, names of the files' labels."""
    labels: set[str] = set()
    for f in (FIXTURES / "breakfast").glob("*.txt"):
        labels |= set(f.read_text().split())
    p = tmp_path / "mapping.txt"
    p.write_text("".join(f"{i} {lab}\n" for i, lab in enumerate(["SIL"] + sorted(labels - {"SIL"}))))
    return p


def test_released_framewise_files_with_names_import_with_their_mapping(tmp_path, fixtures_dir):
    mapping = _released_mapping(tmp_path)
    gt = sorted((fixtures_dir / "breakfast").glob("*.txt"))
    with_map = [parse_breakfast_framewise(f, mapping=read_mapping(mapping)) for f in gt]
    without = [parse_breakfast_framewise(f) for f in gt]
    for a, b in zip(with_map, without):
        assert not a.problems and a.records
        assert [(r.start_frame, r.end_frame, r.command) for r in a.records] == [
            (r.start_frame, r.end_frame, r.command) for r in b.records
        ]
    assert "take cup" in {r.command for r in with_map[0].records}
    p = run_cli("import", tmp_path / "ds", "--format", "breakfast-framewise", *gt, "--mapping", mapping)
    assert p.returncode == 0, p.stderr


def test_framewise_ids_and_names_mix_and_an_unknown_label_is_located(tmp_path):
    mapping = tmp_path / "mapping.txt"
    mapping.write_text("0 SIL\n1 take_cup\n2 pour_milk\n")
    f = tmp_path / "P03_cam01_P03_coffee.txt"
    f.write_text("SIL\nSIL\n1\n1\ntake_cup\npour_milk\n2\nstir_milk\n")
    r = parse_breakfast_framewise(f, mapping=read_mapping(mapping))
    assert [(x.start_frame, x.end_frame, x.command) for x in r.records] == [(2, 5, "take cup"), (5, 7, "pour milk")]
    assert len(r.problems) == 1
    loc, msg = r.problems[0]
    assert (loc.file, loc.line) == ("P03_cam01_P03_coffee.txt", 8) and "'stir_milk'" in msg and "mapping" in msg


def test_keep_silence_gives_lower_case_commands(tmp_path):
    f = tmp_path / "P03_cam01_P03_coffee.txt"
    f.write_text("SIL\nSIL\ntake_cup\n")
    r = parse_breakfast_framewise(f, keep_silence=True)
    assert [x.command for x in r.records] == ["sil", "take cup"]


def test_segments_without_a_video_id_say_what_the_name_must_be(tmp_path):
    f = tmp_path / "labels.txt"
    f.write_text("1-30 SIL\n31-60 take_cup\n")
    r = parse_breakfast_segments(f)
    assert not r.records and "P03_cam01_P03_coffee.txt" in r.problems[0][1]
    assert "video_id=" not in r.problems[0][1]


# -- feature-set names --------------------------------------------------------------------


def _store(ds: Dataset, name: str, frames: int = 4, dim: int = 3) -> None:
    with FeatureWriter(ds, name, {"frames": frames, "dim": dim}) as w:
        w.add("P03_cam01_P03_coffee_1", np.ones((frames, dim), np.float32), real_frames=frames)


@pytest.fixture
def small_ds(tmp_path) -> Dataset:
    ann = write_iit(tmp_path / "train.txt", [("P03_cam01_P03_coffee_1", 0, 40, "righthand take cup")])
    import_annotations(tmp_path / "ds", [ann], "iit-v2c")
    return Dataset.open(tmp_path / "ds")


def test_a_bare_cnn_name_picks_its_only_set_and_an_ambiguous_one_lists_them(small_ds):
    _store(small_ds, "resnet50-f8-random-112px")
    _store(small_ds, "vgg16")
    assert resolve_feature_set(small_ds, "resnet50") == "resnet50-f8-random-112px"
    assert open_features(small_ds, "resnet50").dir.name == "resnet50-f8-random-112px"
    assert resolve_feature_set(small_ds, "vgg16") == "vgg16"  # an exact name wins
    _store(small_ds, "resnet50-bf16")
    with pytest.raises(FeatureError, match=r"2 feature sets of resnet50: resnet50-bf16, resnet50-f8-random-112px"):
        open_features(small_ds, "resnet50")


def test_every_missing_set_error_lists_the_sets(small_ds, tmp_path):
    from v2c_data.features.store import FeatureStore
    from v2c_data.torch import ClipDataset

    with pytest.raises(FeatureError, match="has none yet"):
        open_features(small_ds, "resnet50")
    _store(small_ds, "resnet50-f8-random")
    _store(small_ds, "synth")
    for call in (
        lambda: open_features(small_ds, "inception_v3"),
        lambda: open_features(small_ds, "resnet50-f30"),
        lambda: ClipDataset(small_ds, features="vgg16"),
        lambda: FeatureStore(small_ds.root / "features" / "nope"),
    ):
        with pytest.raises(FeatureError, match=r"feature sets here: resnet50-f8-random, synth"):
            call()
    assert list_feature_sets(small_ds) == ["resnet50-f8-random", "synth"]
    p = run_cli("train-baseline", small_ds.root, "--features", "vgg16", "--epochs", "1")
    assert p.returncode == 1 and "feature sets here: resnet50-f8-random, synth" in p.stderr


def test_train_baseline_records_the_set_a_bare_name_picked(tmp_path):
    from v2c_data.model.train import TrainConfig, train_baseline
    from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

    ds = make_command_dataset(tmp_path / "ds", n_train=12, n_test=4, seed=1)
    write_synthetic_features(ds, "resnet50-f6-random", frames=6, dim=8)
    r = train_baseline(
        ds,
        TrainConfig(
            features="resnet50", epochs=1, hidden=8, tcn_channels=(8, 8, 8), fc=8, device="cpu", amp="off", threads=1
        ),
    )
    assert r.run_dir.name == "v2cnet-resnet50-f6-random-lstm-s0"
    import json

    assert json.loads((r.run_dir / "config.json").read_text())["train"]["features"] == "resnet50-f6-random"


# -- history in an 80-column terminal -------------------------------------------------------


def test_history_shows_whole_batch_ids_in_80_columns(tmp_path, fixtures_dir):
    from v2c_data import annotate

    ds = tmp_path / "ds"
    import_annotations(ds, [fixtures_dir / "iit-v2c-sample" / "train.txt"], "iit-v2c")
    annotate.edit_clip(
        ds, "P03_cam01_P03_coffee_2", end=140, base_version=annotate.current_version(ds), reason="a long reason " * 4
    )
    ids = {e.batch_id for e in annotate.history(ds)}
    for args in (["P03_cam01_P03_coffee_2"], []):
        p = subprocess.run(
            [sys.executable, "-m", "v2c_data.cli.main", "history", str(ds), *args],
            capture_output=True,
            text=True,
            env={**os.environ, "COLUMNS": "80"},
        )
        assert p.returncode == 0, p.stderr
        assert max(map(len, p.stdout.splitlines())) <= 80
        shown = set(re.findall(r"\b[0-9a-f]{12}\b", p.stdout))
        assert shown and shown <= ids and (not args or shown == ids)


# -- the library's top level, downloads, doctor --bench, import-features ----------------------


def test_every_command_function_is_importable_from_the_top_level():
    code = (
        "import sys, v2c_data; assert 'torch' not in sys.modules; "
        "from v2c_data import import_annotations, extract_features, train_baseline, segment, tag_actions; "
        "print(extract_features.__module__, import_annotations.__module__)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["v2c_data.features.extract", "v2c_data.annotations.importer"]
    import v2c_data

    for name in v2c_data._COMMANDS:
        assert callable(getattr(v2c_data, name)) and name in v2c_data.__all__
    with pytest.raises(AttributeError):
        v2c_data.no_such_command  # noqa: B018


def test_v2c_offline_stops_a_named_taggers_download(monkeypatch):
    from v2c_data.actions.tag import _may_download

    monkeypatch.delenv("V2C_OFFLINE", raising=False)
    assert _may_download("stanza", None) and not _may_download("auto", None) and not _may_download("stanza", False)
    monkeypatch.setenv("V2C_OFFLINE", "1")
    assert not _may_download("stanza", None) and _may_download("stanza", True)


def test_doctor_bench_keeps_its_time_when_a_precision_is_slow():
    """A share too short for one frame: each precision is timed by its warm-up frame alone."""
    from v2c_data.doctor import bench_cnn

    rows = bench_cnn(["fp32", "bf16"], seconds=0.002, size=64, emulated=("bf16",))
    assert [(r["precision"], r["batch"], r["rough"], r["emulated"]) for r in rows] == [
        ("fp32", 1, True, False),
        ("bf16", 1, True, True),
    ]
    t0 = time.perf_counter()
    rows = bench_cnn(["fp32"], seconds=3.0, size=32)
    took = time.perf_counter() - t0
    assert rows[0]["frames_per_s"] > 0 and 1 <= rows[0]["batch"] <= 8
    assert took < 3.0 + 30  # building ResNet50 is the rest; the old loop ran 2 batches of 8 at least


def test_import_features_blames_the_transposed_file_not_a_correct_one(tmp_path):
    from v2c_data.features.import_npy import import_npy_features

    ann = write_iit(
        tmp_path / "train.txt",
        [(f"P03_cam01_P03_coffee_{k}", 40 * k, 40 * k + 40, "righthand take cup") for k in (1, 2, 3, 4)],
    )
    import_annotations(tmp_path / "ds", [ann], "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    src = tmp_path / "released"
    src.mkdir()
    rng = np.random.default_rng(0)
    for k in (2, 3, 4):
        np.save(src / f"P03_cam01_P03_coffee_{k}.npy", rng.normal(size=(30, 16)).astype(np.float32))
    np.save(src / "P03_cam01_P03_coffee_1.npy", rng.normal(size=(16, 30)).astype(np.float32))  # sorts first
    with pytest.raises(FeatureError, match=r"coffee_1\.npy: shape \(16, 30\) differs from \(30, 16\) of the other 3"):
        import_npy_features(ds, src)
    assert not list_feature_sets(ds)


def test_parse_file_still_reads_the_fixture_ground_truth(fixtures_dir):
    res = parse_file(fixtures_dir / "breakfast" / "P28_cam02_P28_sandwich.txt", "breakfast-framewise")
    assert not res.problems and all(r.command == r.command.lower() for r in res.records)
