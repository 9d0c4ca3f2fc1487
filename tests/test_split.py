"""v2c-data split: ratios, stratification, groups, determinism, the released split."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from click.testing import CliRunner

from v2c_data.cli.main import cli
from v2c_data.dataset import Dataset
from v2c_data.errors import ConfigError
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.schemas import get_schema
from v2c_data.split import (
    MissingReleasedSplit,
    SplitCounts,
    SplitOptionsConflict,
    SplitWarning,
    assign_split,
    split_dataset,
    split_summary,
)

ACTIVITIES = ["coffee", "tea", "juice", "salat", "cereals"]


def clips_table(
    class_sizes: dict[str, int] | None = None,
    n: int | None = None,
    videos: int = 20,
    people: int = 5,
    seed: int = 0,
    video_sizes: list[int] | None = None,
) -> pa.Table:
    """A schema-conforming clips table; actions from ``class_sizes`` (shuffled over videos)."""
    rng = np.random.default_rng(seed)
    if class_sizes is not None:
        actions = np.array([a for a, k in class_sizes.items() for _ in range(k)], dtype=object)
        rng.shuffle(actions)
        n = len(actions)
    assert n is not None
    if video_sizes is not None:
        assert sum(video_sizes) == n
        vid = np.repeat(np.arange(len(video_sizes)), video_sizes)
    else:
        vid = rng.integers(0, videos, n)
    person = [f"P{10 + v % people:02d}" for v in vid]
    video_id = [f"{p}_cam01_{p}_{ACTIVITIES[v % len(ACTIVITIES)]}{v}" for p, v in zip(person, vid)]
    counter: dict[str, int] = {}
    clip_id = []
    for v in video_id:
        counter[v] = counter.get(v, 0) + 1
        clip_id.append(f"{v}_{counter[v]}")
    cols = {
        "clip_id": clip_id,
        "video_id": video_id,
        "person": person,
        "camera": ["cam01"] * n,
        "start_frame": pa.array(np.zeros(n, dtype=np.int64)),
        "end_frame": pa.array(np.full(n, 40, dtype=np.int64)),
        "command": ["righthand take cup"] * n,
        "split": ["train"] * n,
        "released_split": ["train"] * n,
        "source_format": ["csv"] * n,
        "source_file": ["x.csv"] * n,
        "source_line": pa.array(np.arange(1, n + 1, dtype=np.int64)),
    }
    if class_sizes is not None:
        cols["action"] = list(actions)
    return get_schema("clips").conform(pa.table(cols))


def make_ds(root: Path, table: pa.Table) -> Dataset:
    ds = Dataset.create(root)
    ds.write("clips", table)
    return ds


def counts_by(table: pa.Table, key: str) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for k, s in zip(table.column(key).to_pylist(), table.column("split").to_pylist()):
        out.setdefault(k, {}).setdefault(s, 0)
        out[k][s] += 1
    return out


# -- ratio and stratification ----------------------------------------------------------


@pytest.mark.parametrize("ratio", [0.7, 0.5, 0.33, 0.9])
def test_unstratified_ratio_is_exact(tmp_path, ratio):
    ds = make_ds(tmp_path / "ds", clips_table(n=1001))
    r = split_dataset(ds, ratio=ratio, seed=4)
    t = ds.read("clips")
    n_train = t.column("split").to_pylist().count("train")
    assert r.stratify == "none" and r.method == "random"
    assert n_train == math.floor(ratio * 1001 + 0.5) == r.train
    assert n_train + t.column("split").to_pylist().count("test") == 1001
    assert abs(r.achieved_ratio - ratio) < 1 / 1001


SIZES = {
    "take": 251,
    "carry": 100,
    "place": 33,
    "pour": 10,
    "open": 7,
    "close": 5,
    "stir": 3,
    "cut": 2,
    "crack": 1,
    "flip": 1,
}


@pytest.mark.parametrize("ratio,seed", [(0.7, 0), (0.7, 1), (0.5, 2), (0.8, 3), (0.25, 4)])
def test_stratified_classes_within_one_clip(tmp_path, ratio, seed):
    ds = make_ds(tmp_path / "ds", clips_table(SIZES, videos=40))
    with pytest.warns(SplitWarning, match="2 action classes have a single clip"):
        r = split_dataset(ds, ratio=ratio, seed=seed)
    assert r.stratify == "action"
    per = counts_by(ds.read("clips"), "action")
    for action, n in SIZES.items():
        tr, te = per[action].get("train", 0), per[action].get("test", 0)
        assert tr + te == n
        if n == 1:
            assert tr == 1, "the documented rule: a single-clip class goes to train"
        else:
            assert abs(tr - ratio * n) < 1, (action, tr, ratio * n)
            assert tr >= 1 and te >= 1, "a class of 2+ clips is on both sides"
    total = sum(SIZES.values())
    assert abs(r.train - ratio * total) <= 1
    assert any("crack" in w and "flip" in w for w in r.warnings)
    dev = r.summary.max_class_deviation
    assert abs(dev.clips) < 1
    # the reported deviation is the real largest one
    real = max(abs(per[a].get("train", 0) - ratio * n) for a, n in SIZES.items())
    assert abs(abs(dev.clips) - real) < 1e-9


def test_stratified_result_does_not_depend_on_row_order(tmp_path):
    t = clips_table(SIZES, videos=40)
    a = assign_split(t, 0.7, seed=9)
    perm = np.random.default_rng(1).permutation(t.num_rows)
    b = assign_split(t.take(perm), 0.7, seed=9)
    assert dict(zip(t.column("clip_id").to_pylist(), a.is_train)) == dict(
        zip(t.take(perm).column("clip_id").to_pylist(), b.is_train)
    )


def test_seed_changes_assignment_but_not_counts():
    t = clips_table(SIZES, videos=40)
    a, b = assign_split(t, 0.7, seed=0), assign_split(t, 0.7, seed=1)
    assert not np.array_equal(a.is_train, b.is_train)
    assert abs(int(a.is_train.sum()) - int(b.is_train.sum())) <= 1


def test_untagged_clips_are_one_class_with_warning():
    t = clips_table({"take": 20, "pour": 10})
    actions = t.column("action").to_pylist()
    actions[:6] = [None] * 6
    t = t.set_column(t.schema.get_field_index("action"), "action", pa.array(actions, pa.string()))
    a = assign_split(t, 0.5, seed=0)
    assert a.stratify == "action"
    assert any("6 clip(s) have no action" in w for w in a.warnings)
    untagged = np.array([x is None for x in actions])
    assert a.is_train[untagged].sum() == 3


def test_stratify_none_ignores_actions():
    t = clips_table({"take": 9, "pour": 1})
    a = assign_split(t, 0.7, seed=0, stratify="none")
    assert a.stratify == "none" and a.warnings == [] and a.is_train.sum() == 7


# -- groups ----------------------------------------------------------------------------


def test_group_video_no_leakage_and_ratio_close(tmp_path):
    rng = np.random.default_rng(5)
    sizes = rng.integers(5, 40, 60).tolist()
    t = clips_table(n=sum(sizes), video_sizes=sizes)
    t = t.set_column(
        t.schema.get_field_index("action"),
        "action",
        pa.array(rng.choice(["take", "pour", "stir", "cut"], t.num_rows).tolist()),
    )
    ds = make_ds(tmp_path / "ds", t)
    r = split_dataset(ds, ratio=0.7, seed=0, group="video")
    out = ds.read("clips")
    for video, splits in counts_by(out, "video_id").items():
        assert len(splits) == 1, f"video {video} is on both sides: {splits}"
    assert r.summary.videos_in_several_splits == 0
    n = t.num_rows
    # as close as the groups allow: within half the smallest video of the target
    assert abs(r.train - 0.7 * n) <= min(sizes) / 2 + 1
    assert r.method == "grouped" and r.group == "video"


def test_group_person_no_leakage(tmp_path):
    t = clips_table({"take": 300, "pour": 150, "stir": 50}, videos=60, people=12, seed=3)
    ds = make_ds(tmp_path / "ds", t)
    r = split_dataset(ds, ratio=0.7, seed=2, group="person")
    for person, splits in counts_by(ds.read("clips"), "person").items():
        assert len(splits) == 1, person
    assert r.summary.people_in_several_splits == 0
    assert r.summary.videos_in_several_splits == 0
    assert abs(r.achieved_ratio - 0.7) < 0.06
    # stratified as well as the groups allow
    for c in r.summary.classes:
        assert abs(c.train_share - 0.7) < 0.15, c


def test_group_exact_when_groups_allow():
    t = clips_table(n=100, video_sizes=[10] * 10)
    a = assign_split(t, 0.7, seed=11, group="video")
    assert a.is_train.sum() == 70


def test_group_uneven_groups_warn_with_achieved_ratio():
    t = clips_table(n=100, video_sizes=[90, 10])
    a = assign_split(t, 0.7, seed=0, group="video")
    assert a.is_train.sum() == 90
    assert any("train share of 0.900" in w for w in a.warnings)


def test_group_person_unknown_person_grouped_by_video():
    t = clips_table(n=60, video_sizes=[10] * 6, people=3)
    person = t.column("person").to_pylist()
    vids = t.column("video_id").to_pylist()
    unknown = {vids[0], vids[10]}
    person = [None if v in unknown else p for p, v in zip(person, vids)]
    t = t.set_column(t.schema.get_field_index("person"), "person", pa.array(person, pa.string()))
    a = assign_split(t, 0.5, seed=0, group="person")
    assert any("have no person" in w for w in a.warnings)
    by_video: dict[str, set] = {}
    for v, tr in zip(vids, a.is_train):
        by_video.setdefault(v, set()).add(bool(tr))
    assert all(len(s) == 1 for s in by_video.values())


def test_group_needs_two_groups():
    t = clips_table(n=10, video_sizes=[10])
    with pytest.raises(ConfigError, match="all clips belong to one video"):
        assign_split(t, 0.7, group="video")


# -- determinism -----------------------------------------------------------------------


def test_two_runs_byte_identical(tmp_path):
    t = clips_table(SIZES, videos=40)
    outs = []
    for name in ("a", "b"):
        ds = make_ds(tmp_path / name, t)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SplitWarning)
            split_dataset(ds, ratio=0.7, seed=7)
        outs.append((tmp_path / name / "clips.parquet").read_bytes())
    assert outs[0] == outs[1]


def _cli(args: list[str], env_extra: dict[str, str]) -> subprocess.CompletedProcess:
    env = {**os.environ, **env_extra}
    return subprocess.run(
        [sys.executable, "-m", "v2c_data.cli.main", *args], capture_output=True, text=True, env=env, timeout=120
    )


@pytest.mark.parametrize("group", ["none", "video"])
def test_two_processes_byte_identical(tmp_path, group):
    t = clips_table(SIZES, videos=40)
    for name in ("a", "b", "c"):
        make_ds(tmp_path / name, t)
    env_a = {"PYTHONHASHSEED": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    env_b = {"PYTHONHASHSEED": "12345", "OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2"}
    for name, env in (("a", env_a), ("b", env_b)):
        p = _cli(["split", str(tmp_path / name), "--seed", "3", "--group", group], env)
        assert p.returncode == 0, p.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SplitWarning)
        split_dataset(tmp_path / "c", seed=3, group=group)
    a, b, c = ((tmp_path / n / "clips.parquet").read_bytes() for n in "abc")
    assert a == b == c
    assert t.column("split").to_pylist() != Dataset.open(tmp_path / "a").read("clips").column("split").to_pylist()


def test_rerun_is_idempotent(tmp_path):
    ds = make_ds(tmp_path / "ds", clips_table(n=50))
    first = split_dataset(ds, seed=1)
    path = ds.path("clips")
    st = path.stat()
    again = split_dataset(ds, seed=1)
    assert first.written and not again.written and again.changed == 0
    assert path.stat().st_mtime_ns == st.st_mtime_ns and path.stat().st_ino == st.st_ino
    assert Dataset.open(ds.root).meta["split"]["seed"] == 1


# -- the released split ----------------------------------------------------------------


def _write_iit(path: Path, records: list[tuple[str, int, int, str]]) -> Path:
    path.write_text("".join(f"{cid}\n{s} {e}\n{cmd}\n\n" for cid, s, e, cmd in records))
    return path


def test_keep_released_round_trip(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    recs = [(f"P03_cam01_P03_coffee_{k}", 10 * k, 10 * k + 10, "righthand take cup") for k in range(1, 21)]
    train = _write_iit(src / "train.txt", recs[:14])
    test = _write_iit(src / "test.txt", recs[14:])
    import_annotations(tmp_path / "ds", [train, test], "iit-v2c")
    original = Dataset.open(tmp_path / "ds").read("clips")
    r = split_dataset(tmp_path / "ds", ratio=0.5, seed=0)
    assert r.changed > 0
    t = Dataset.open(tmp_path / "ds").read("clips")
    assert t.column("split").to_pylist() != t.column("released_split").to_pylist()

    res = CliRunner().invoke(cli, ["split", str(tmp_path / "ds"), "--keep-released"])
    assert res.exit_code == 0, res.output
    assert "released split" in res.output
    back = Dataset.open(tmp_path / "ds").read("clips")
    assert back.column("split").to_pylist() == back.column("released_split").to_pylist()
    assert back.equals(original)
    export_dataset(tmp_path / "ds", "iit-v2c", tmp_path / "out")
    assert (tmp_path / "out" / "train.txt").read_bytes() == train.read_bytes()
    assert (tmp_path / "out" / "test.txt").read_bytes() == test.read_bytes()
    assert Dataset.open(tmp_path / "ds").meta["split"]["method"] == "released"


def test_keep_released_needs_released_split(tmp_path):
    t = clips_table(n=10)
    t = t.set_column(t.schema.get_field_index("released_split"), "released_split", pa.nulls(10, pa.string()))
    ds = make_ds(tmp_path / "ds", t)
    with pytest.raises(MissingReleasedSplit, match="10 clip\\(s\\) have no released split") as e:
        split_dataset(ds, keep_released=True)
    assert e.value.missing == 10 and "--" not in str(e.value)


def test_keep_released_conflicts_are_a_library_rule(tmp_path):
    ds = make_ds(tmp_path / "ds", clips_table(n=10))
    before = ds.path("clips").read_bytes()
    with pytest.raises(SplitOptionsConflict) as e:
        split_dataset(ds, keep_released=True, ratio=0.7, group="video")
    assert e.value.options == ("ratio", "group") and "--" not in str(e.value)
    assert isinstance(e.value, ConfigError) and ds.path("clips").read_bytes() == before


# -- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize("ratio", [0, 1, -0.2, 1.5, float("nan")])
def test_bad_ratio(tmp_path, ratio):
    ds = make_ds(tmp_path / "ds", clips_table(n=10))
    before = ds.path("clips").read_bytes()
    with pytest.raises(ConfigError, match="ratio must be strictly between 0 and 1"):
        split_dataset(ds, ratio=ratio)
    assert ds.path("clips").read_bytes() == before


def test_no_clips(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    with pytest.raises(ConfigError, match="no clips to split"):
        split_dataset(ds)


def test_bad_seed_and_choices():
    t = clips_table(n=10)
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        assign_split(t, seed=-1)
    with pytest.raises(ConfigError, match="stratify must be one of"):
        assign_split(t, stratify="verb")
    with pytest.raises(ConfigError, match="needs action classes"):
        assign_split(t, stratify="action")


def test_cli_errors_are_clear(tmp_path):
    make_ds(tmp_path / "ds", clips_table(n=10))
    runner = CliRunner()
    res = runner.invoke(cli, ["split", str(tmp_path / "ds"), "--ratio", "1.2"])
    assert res.exit_code == 1 and "ratio must be strictly between 0 and 1" in res.output
    assert "Traceback" not in res.output
    res = runner.invoke(cli, ["split", str(tmp_path / "ds"), "--keep-released", "--group", "video"])
    assert res.exit_code == 1 and "cannot be combined with --group" in res.output
    res = runner.invoke(cli, ["split", str(tmp_path / "missing")])
    assert res.exit_code == 1 and "not a v2c-data dataset" in res.output


def test_cli_prints_table_and_deviation(tmp_path):
    make_ds(tmp_path / "ds", clips_table(SIZES, videos=40))
    res = CliRunner().invoke(cli, ["split", str(tmp_path / "ds"), "--seed", "2"])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "stratified" in out and "per action class" in out and "largest per-class deviation" in out
    assert "single clip" in out  # the small-class warning
    s = split_summary(Dataset.open(tmp_path / "ds").read("clips"), 0.7)
    assert f"{s.splits['train'].clips}" in out and "take" in out
    res = CliRunner().invoke(cli, ["split", "--help"])
    assert "leaks" in res.output and "Example" in res.output


def test_split_summary_counts():
    t = pa.table(
        {
            "clip_id": [f"c{i}" for i in range(8)],
            "video_id": ["v1", "v1", "v1", "v2", "v2", "v3", "v3", "v3"],
            "person": ["P1", "P1", "P1", "P1", "P1", "P2", "P2", "P2"],
            "split": ["train", "test", "train", "train", "train", "test", "test", None],
            "action": ["a", "a", "b", "a", "b", "b", "a", "a"],
        }
    )
    s = split_summary(t, 0.5)
    assert list(s.splits) == ["train", "test", "unsplit"]
    assert s.splits["train"] == SplitCounts(clips=4, share=0.5, videos=2, people=1)
    assert s.splits["test"].videos == 2 and s.splits["unsplit"].clips == 1
    assert s.videos_in_several_splits == 2  # v1 (train+test), v3 (test+unsplit)
    assert s.people_in_several_splits == 2
    by = {c.name: c for c in s.classes}
    assert by["a"].splits == {"train": 2, "test": 2, "unsplit": 1}
    assert by["b"].deviation == pytest.approx(2 - 0.5 * 3)
    assert s.max_class_deviation.name == "b"
    d = s.to_dict()  # the JSON form keeps the old keys
    assert d["splits"]["train"] == {"clips": 4, "share": 0.5, "videos": 2, "people": 1}
    assert d["max_class_deviation"]["class"] == "b" and d["classes"][0]["class"] in ("a", "b")
    assert s.ratio_achieved == pytest.approx(4 / 7)


def test_split_recounts_actions_parquet(tmp_path):
    """actions.parquet counts follow a new split; ids, names, verbs and kinds stay."""
    from v2c_data.actions.tag import tag_actions

    src = tmp_path / "src"
    src.mkdir()
    cmds = ["righthand carry cup", "righthand pour milk", "garbage"] * 6
    recs = [(f"P03_cam01_P03_coffee_{k + 1}", 10 * k, 10 * k + 10, c) for k, c in enumerate(cmds)]
    import_annotations(tmp_path / "ds", [_write_iit(src / "train.txt", recs)], "iit-v2c")
    tag_actions(tmp_path / "ds", tagger="spacy")
    before = Dataset.open(tmp_path / "ds").read("actions")
    assert before.column("count_test").to_pylist() == [0, 0, 0]
    split_dataset(tmp_path / "ds", ratio=0.5, seed=0)
    ds = Dataset.open(tmp_path / "ds")
    after = ds.read("actions")
    clips = ds.read("clips")
    expect = counts_by(clips, "action")
    for row in after.to_pylist():
        assert row["count_train"] == expect[row["name"]].get("train", 0)
        assert row["count_test"] == expect[row["name"]].get("test", 0) == 3
        assert row["count_other"] == 0 and row["count_total"] == 6
    for col in ("action_id", "name", "verb", "kind"):
        assert after.column(col).equals(before.column(col))


def test_group_warns_about_classes_on_one_side_only():
    # 'rare' lives in a single video and 'solo' has one clip: grouping puts each on one side.
    vids = [f"v{i // 4}" for i in range(40)]
    actions = ["carry" if i % 2 else "pour" for i in range(40)]
    actions[0:4] = ["rare"] * 4
    actions[5] = "solo"
    t = pa.table({"clip_id": [f"{v}_{i}" for i, v in enumerate(vids)], "video_id": vids, "action": actions})
    a = assign_split(t, 0.7, seed=0, group="video")
    on_one_side = [w for w in a.warnings if "missing from" in w]
    assert on_one_side, a.warnings
    named = " ".join(on_one_side)
    assert "rare" in named and "solo" in named
    assert "carry" not in named and "pour" not in named
    tr = {c for c, x in zip(actions, a.is_train) if x}
    te = {c for c, x in zip(actions, a.is_train) if not x}
    for w in on_one_side:
        side = "test" if "missing from test" in w else "train"
        for c in ("rare", "solo"):
            if c in w.split(":")[-1]:
                assert c not in (te if side == "test" else tr)
