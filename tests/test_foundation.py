"""Dataset directory, schemas, import / export / validate / info, CLI behaviour."""

from __future__ import annotations

import json

import pyarrow as pa
import pyarrow.parquet as pq
import threading

import pytest

from conftest import run_cli, write_iit
from v2c_data import AnnotationError, Dataset, DatasetError, SchemaError
from v2c_data.annotations import parse_file
from v2c_data.annotations.breakfast import label_to_command
from v2c_data.annotations.export import export_dataset
from v2c_data.fsutil import dataset_lock
from v2c_data.annotations.importer import import_annotations
from v2c_data.info import dataset_info
from v2c_data.schemas import get_schema
from v2c_data.annotations.validate import validate_dataset


# -- IIT-V2C fixtures ------------------------------------------------------------------
def test_real_fixture_import_and_byte_identical_export(tmp_path, fixtures_dir):
    files = sorted((fixtures_dir / "iit-v2c-sample").glob("*.txt"))
    r = import_annotations(tmp_path / "ds", files, "iit-v2c")
    assert r.added == 54
    clips = Dataset.open(tmp_path / "ds").read_df("clips")
    assert clips.video_id.nunique() == 3
    assert set(clips.video_id) == {"P03_cam01_P03_coffee", "P38_stereo01_P38_juice", "P53_webcam02_P53_friedegg"}
    n_train = sum(1 for line in (fixtures_dir / "iit-v2c-sample/train.txt").read_text().split("\n\n") if line.strip())
    assert (clips.split == "train").sum() == n_train
    assert (clips.split == "test").sum() == 54 - n_train
    row = clips[clips.clip_id == "P38_stereo01_P38_juice_4"].iloc[0]
    assert (row.start_frame, row.end_frame, row.command) == (153, 1154, "righthand squeeze fruit")
    assert (row.person, row.camera, row.activity, row.clip_index) == ("P38", "stereo01", "juice", 4)
    out = export_dataset(tmp_path / "ds", "iit-v2c", tmp_path / "out")
    assert sorted(p.name for p in out) == ["test.txt", "train.txt"]
    for f in files:
        assert (tmp_path / "out" / f.name).read_bytes() == f.read_bytes()


def test_dataset_json_records_sources_with_sha256(tmp_path, iit_files):
    import hashlib

    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert meta["schema_versions"]["clips"] == 3 and meta["tool_version"]
    shas = {s["file"]: s["sha256"] for s in meta["sources"]}
    assert shas["train.txt"] == hashlib.sha256(iit_files[0].read_bytes()).hexdigest()


def test_reimport_changes_nothing_and_more_files_add(tmp_path, iit_files):
    ds = tmp_path / "ds"
    import_annotations(ds, iit_files[:1], "iit-v2c")
    before = (ds / "clips.parquet").read_bytes()
    r = import_annotations(ds, iit_files[:1], "iit-v2c")
    assert (r.added, r.unchanged) == (0, 3)
    assert (ds / "clips.parquet").read_bytes() == before
    r = import_annotations(ds, iit_files[1:], "iit-v2c")
    assert r.added == 2 and r.total_clips == 5


def test_conflicting_clip_names_both_sources(tmp_path, iit_files):
    ds = tmp_path / "ds"
    import_annotations(ds, iit_files, "iit-v2c")
    other = write_iit(
        tmp_path / "more" / "train_extra.txt", [("P03_cam01_P03_coffee_1", 0, 41, "lefthand take spatula")]
    )
    before = (ds / "clips.parquet").read_bytes()
    with pytest.raises(AnnotationError) as e:
        import_annotations(ds, [other], "iit-v2c")
    msg = str(e.value)
    assert "train_extra.txt:1" in msg and "train.txt:5" in msg and "end_frame" in msg
    assert (ds / "clips.parquet").read_bytes() == before


BAD_CASES = [
    # (file bytes, expected line, words expected in the message)
    (b"v_1\n0 10\nwait\n\nv_2\n10 20\n", 5, "incomplete record"),
    (b"v_1\n0 ten\nwait\n\n", 2, "not a non-negative integer"),
    (b"v_1\n-5 10\nwait\n\n", 2, "not a non-negative integer"),
    (b"v_1\n10 10\nwait\n\n", 2, "not before end"),
    (b"v_1\n0 10\n\n\n", 3, "command is missing"),
    (b"v_1\r\n0 10\r\nwait\r\n\r\n", 1, "CRLF"),
    (b"\xef\xbb\xbfv_1\n0 10\nwait\n\n", 1, "byte-order mark"),
    (b"v_1\n0 10\nrighthand  take cup\n\n", 3, "stray whitespace"),
    (b"v_1\n0 10\nwait \n\n", 3, "stray whitespace"),
    (b"v_1\n0 10\nw\xffit\n\n", 3, "not valid UTF-8"),
    (b"v_1\n0 99999999999999999999\nwait\n\n", 2, "64 bits"),
    (b"v_1\n0\t10\nwait\n\n", 2, "tab"),
    (b"v_1\n0 10\nwait\n", 4, "blank line"),
    (b"../../etc/passwd_1\n0 10\nwait\n\n", 1, "characters other than"),
    (b"", 1, "empty"),
]


@pytest.mark.parametrize("data,line,words", BAD_CASES)
def test_bad_iit_input_is_rejected_with_location(tmp_path, data, line, words):
    f = tmp_path / "train.txt"
    f.write_bytes(data)
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [f], "iit-v2c")
    locs = [(loc.file, loc.line) for loc, _ in e.value.problems]
    assert ("train.txt", line) in locs, e.value.problems
    assert any(words in m for _, m in e.value.problems), e.value.problems
    assert not (tmp_path / "ds" / "clips.parquet").exists()


def test_bad_input_cli_exit_code_no_traceback(tmp_path):
    f = tmp_path / "test.txt"
    f.write_bytes(b"v_1\n0 ten\nwait\n\n")
    p = run_cli("import", tmp_path / "ds", "--format", "iit-v2c", f)
    assert p.returncode == 1
    assert "test.txt:2" in p.stderr and "Traceback" not in p.stderr


def test_skip_bad_keeps_good_records_and_writes_rejects(tmp_path):
    f = tmp_path / "train.txt"
    f.write_bytes(b"v_1\n0 10\nwait\n\nv_2\n20 x\nwait\n\nv_3\n30 40\nrighthand take cup\n\n")
    r = import_annotations(tmp_path / "ds", [f], "iit-v2c", skip_bad=True)
    assert r.added == 2 and r.rejected == 1
    rej = [json.loads(line) for line in (tmp_path / "ds" / "rejects.jsonl").read_text().splitlines()]
    assert rej[0]["line"] == 6 and "integer" in rej[0]["reason"] and "v_2" in rej[0]["text"]
    ids = Dataset.open(tmp_path / "ds").read_df("clips").clip_id.tolist()
    assert ids == ["v_1", "v_3"]


def test_split_override_and_unknown_split_name(tmp_path):
    f = write_iit(tmp_path / "clips.txt", [("v_1", 0, 10, "wait")])
    with pytest.raises(AnnotationError, match="give the split"):
        import_annotations(tmp_path / "ds", [f], "iit-v2c")
    import_annotations(tmp_path / "ds", [f], "iit-v2c", split="val")
    assert Dataset.open(tmp_path / "ds").read_df("clips").split.tolist() == ["val"]


# -- Breakfast -------------------------------------------------------------------------
def test_breakfast_segments_one_based_inclusive(tmp_path):
    f = tmp_path / "P03_cam01_P03_coffee.txt"
    f.write_text("1-30 SIL  \n31-150 take_cup\n151-428 pour_coffee \n429-500 SIL\n")
    import_annotations(tmp_path / "ds", [f], "breakfast-segments")
    df = Dataset.open(tmp_path / "ds").read_df("clips")
    assert df[["clip_id", "start_frame", "end_frame", "command"]].values.tolist() == [
        ["P03_cam01_P03_coffee_1", 30, 150, "take cup"],
        ["P03_cam01_P03_coffee_2", 150, 428, "pour coffee"],
    ]
    import_annotations(tmp_path / "ds2", [f], "breakfast-segments", keep_silence=True)
    df2 = Dataset.open(tmp_path / "ds2").read_df("clips")
    assert df2.command.tolist() == ["sil", "take cup", "pour coffee", "sil"]  # commands are lower-case
    assert df2.start_frame.tolist()[0] == 0 and df2.end_frame.tolist()[-1] == 500


def test_breakfast_avi_labels_in_video_folders(tmp_path):
    f = tmp_path / "P12" / "stereo" / "P12_tea.avi.labels"
    f.parent.mkdir(parents=True)
    f.write_text("1-10 SIL\n11-20 take_cup\n")
    import_annotations(tmp_path / "ds", [f], "breakfast-segments")
    assert Dataset.open(tmp_path / "ds").read_df("clips").video_id.tolist() == ["P12_stereo01_P12_tea"]


def test_breakfast_segments_bad_lines(tmp_path):
    f = tmp_path / "P03_cam01_P03_coffee.txt"
    f.write_text("1-30 SIL\n0-40 take_cup\nabc\n50-45 x\n")
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [f], "breakfast-segments")
    assert sorted(loc.line for loc, _ in e.value.problems) == [2, 3, 4]


def test_breakfast_framewise_fixtures(tmp_path, fixtures_dir):
    files = sorted((fixtures_dir / "breakfast").glob("*.txt"))
    import_annotations(tmp_path / "ds", files, "breakfast-framewise")
    df = Dataset.open(tmp_path / "ds").read_df("clips")
    for f in files:
        labels = f.read_text().split()
        sub = df[df.video_id == f.stem].sort_values("start_frame")
        # every non-SIL frame is covered by exactly one clip with its label
        covered = {}
        for r in sub.itertuples():
            for i in range(r.start_frame, r.end_frame):
                covered[i] = r.command
        expected = {i: label_to_command(lab) for i, lab in enumerate(labels) if lab != "SIL"}
        assert covered == expected


@pytest.mark.parametrize("base", [0, 1])
def test_breakfast_framewise_mapping(tmp_path, base):
    m = tmp_path / "mapping.txt"
    m.write_text(f"{base} SIL\n{base + 1} take_cup\n{base + 2} pour_milk\n")
    f = tmp_path / "P05_cam02_P05_milk.txt"
    f.write_text("\n".join(str(base + x) for x in [0, 0, 1, 1, 1, 2, 2, 0]) + "\n")
    import_annotations(tmp_path / "ds", [f], "breakfast-framewise", mapping=m)
    df = Dataset.open(tmp_path / "ds").read_df("clips")
    assert df[["start_frame", "end_frame", "command"]].values.tolist() == [[2, 5, "take cup"], [5, 7, "pour milk"]]
    f.write_text("0\n9\n")
    with pytest.raises(AnnotationError, match="neither an id nor a label name of the mapping"):
        import_annotations(tmp_path / "ds3", [f], "breakfast-framewise", mapping=m)


# -- CSV / JSONL / export ----------------------------------------------------------------
def test_csv_and_jsonl_round_trip(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    export_dataset(tmp_path / "ds", "csv", tmp_path / "out")
    export_dataset(tmp_path / "ds", "jsonl", tmp_path / "out")
    key = ["clip_id", "video_id", "start_frame", "end_frame", "command", "split"]
    orig = Dataset.open(tmp_path / "ds").read_df("clips")[key].sort_values("clip_id").values.tolist()
    for fmt, name in (("csv", "clips.csv"), ("jsonl", "clips.jsonl")):
        import_annotations(tmp_path / f"ds_{fmt}", [tmp_path / "out" / name], fmt)
        back = Dataset.open(tmp_path / f"ds_{fmt}").read_df("clips")[key].sort_values("clip_id").values.tolist()
        assert back == orig


def test_csv_bad_rows(tmp_path):
    f = tmp_path / "mine.csv"
    f.write_text("clip_id,start_frame,end_frame,command\nv_1,0,10,wait\nv_2,5,x,wait\nv/3_1,0,4,wait\nv_4,0,4\n")
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [f], "csv")
    assert sorted(loc.line for loc, _ in e.value.problems) == [3, 4, 5]


def test_csv_quoted_newlines_keep_line_numbers(tmp_path):
    """A quoted field may hold a newline (RFC 4180); errors still name the line a record starts on."""
    f = tmp_path / "mine.csv"
    f.write_text(
        "clip_id,start_frame,end_frame,command,action\n"
        'v_1,0,10,"righthand carry cup","carry, checked\nby hand"\n'  # lines 2-3: good
        "v_2,10,20,righthand take cup,\n"  # line 4: good
        "v_3,30,20,wait,\n"  # line 5: start >= end
        'v_4,0,5,"righthand\ncarry",\n'  # lines 6-7: command spans lines
        "v_5,0,5,wait,\n"
    )  # line 8: good
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [f], "csv")
    problems = sorted((loc.line, msg) for loc, msg in e.value.problems)
    assert [line for line, _ in problems] == [5, 6]
    assert "start frame 30 is not before end frame 20" in problems[0][1] and "spans lines" in problems[1][1]
    res = parse_file(f, "csv")
    assert [(r.clip_id, r.source_line) for r in res.records] == [("v_1", 2), ("v_2", 4), ("v_5", 8)]
    r = import_annotations(tmp_path / "ds", [f], "csv", skip_bad=True)
    assert (r.added, r.rejected) == (3, 2)


def test_jsonl_bad_rows(tmp_path):
    f = tmp_path / "mine.jsonl"
    f.write_text(
        '{"clip_id": "v_1", "start_frame": 0, "end_frame": 5, "command": "wait"}\n{"clip_id": "v_2"\n'
        '{"clip_id": "v_3", "start_frame": 1.5, "end_frame": 5, "command": "wait"}\n'
    )
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [f], "jsonl")
    assert sorted(loc.line for loc, _ in e.value.problems) == [2, 3]


def test_coco_captions_export(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    export_dataset(tmp_path / "ds", "coco-captions", tmp_path / "out")
    ref = json.loads((tmp_path / "out" / "captions_test.json").read_text())
    assert {a["image_id"]: a["caption"] for a in ref["annotations"]} == {
        "P03_cam01_P03_coffee_3": "bothhand pour milk to cup",
        "P04_webcam02_P04_tea_2": "garbage",
    }
    assert {i["id"] for i in ref["images"]} == {"P03_cam01_P03_coffee_3", "P04_webcam02_P04_tea_2"}


# -- Schemas and dataset directory --------------------------------------------------------
def test_manifest_written_with_exact_schema(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    s = pq.read_schema(tmp_path / "ds" / "clips.parquet")
    assert s.remove_metadata() == get_schema("clips").arrow.remove_metadata()
    assert s.metadata[b"v2c_data.schema"] == b"clips"


def test_foreign_newer_and_corrupt_parquet_refused(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    good = ds.read("clips")
    pq.write_table(pa.table({"a": [1]}), ds.path("clips"))
    with pytest.raises(SchemaError, match="not a v2c-data 'clips' manifest"):
        ds.read("clips")
    newer = good.replace_schema_metadata({b"v2c_data.schema": b"clips", b"v2c_data.schema_version": b"99"})
    pq.write_table(newer, ds.path("clips"))
    with pytest.raises(SchemaError, match="upgrade"):
        ds.read("clips")
    ds.path("clips").write_bytes(b"PAR1 nonsense")
    with pytest.raises(SchemaError, match="Parquet"):
        ds.read("clips")
    p = run_cli("info", tmp_path / "ds")
    assert p.returncode == 1 and "Traceback" not in p.stderr


def test_failed_write_leaves_previous_manifest(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    before = ds.path("clips").read_bytes()
    bad = ds.read("clips").to_pandas()
    bad.loc[0, "command"] = None  # not nullable
    with pytest.raises(SchemaError, match="command"):
        ds.write("clips", bad)
    assert ds.path("clips").read_bytes() == before
    assert not [p for p in ds.root.iterdir() if "incomplete" in p.name]


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="not a v2c-data dataset"):
        Dataset.open(tmp_path)


def test_lock_refuses_second_writer(tmp_path, iit_files, monkeypatch):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    monkeypatch.setenv("V2C_LOCK_WAIT", "0.3")  # a writer waits this long for another's commit
    held, release = threading.Event(), threading.Event()

    def other_writer():  # another thread is another writer (the lock is re-entrant per thread only)
        with dataset_lock(tmp_path / "ds"):
            held.set()
            release.wait(30)

    t = threading.Thread(target=other_writer)
    t.start()
    try:
        assert held.wait(10)
        with pytest.raises(DatasetError, match="another v2c-data command"):
            import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    finally:
        release.set()
        t.join()
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")  # released again


# -- validate / info ---------------------------------------------------------------------
def test_validate_clean_and_problem_dataset(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    assert validate_dataset(tmp_path / "ds").ok(strict=True)
    assert run_cli("validate", tmp_path / "ds").returncode == 0
    ds = Dataset.open(tmp_path / "ds")
    df = ds.read("clips").to_pandas()
    df.loc[0, "start_frame"] = 95  # overlaps its neighbour and start >= end
    df.loc[1, "command"] = "café"  # non-ASCII
    df.loc[2, "video_id"] = "P09_cam01_P09_tea"  # id does not match video
    df.loc[3, "start_frame"] = -3
    ds.write("clips", df)
    codes = {p.code for p in validate_dataset(ds).problems if p.level == "error"}
    assert {"empty-range", "non-ascii", "id-mismatch", "negative-frame"} <= codes
    p = run_cli("validate", tmp_path / "ds")
    assert p.returncode == 1 and "train.txt:1" in p.stdout


def test_validate_overlap_is_warning_unless_strict(tmp_path):
    f = write_iit(tmp_path / "train.txt", [("v_1", 0, 10, "wait"), ("v_2", 5, 20, "wait")])
    import_annotations(tmp_path / "ds", [f], "iit-v2c")
    rep = validate_dataset(tmp_path / "ds")
    assert [p.code for p in rep.problems] == ["overlap"] and rep.ok() and not rep.ok(strict=True)
    assert run_cli("validate", tmp_path / "ds").returncode == 0
    assert run_cli("validate", tmp_path / "ds", "--strict").returncode == 1


def test_validate_past_end_when_videos_indexed(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    ds.write("videos", pa.table({"video_id": ["P03_cam01_P03_coffee"], "status": ["ok"], "frames_decodable": [100]}))
    probs = [p for p in validate_dataset(ds).problems if p.code == "past-end"]
    assert [p.clip_id for p in probs] == ["P03_cam01_P03_coffee_3"]


def test_info_counts(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    info = dataset_info(tmp_path / "ds")
    assert info.clips == 5 and info.videos == 2 and info.people == 2
    assert info.splits == {"test": 2, "train": 3}
    assert info.cameras == {"cam01": 3, "webcam02": 2}
    # words: righthand carry cup lefthand take spatula wait bothhand pour milk to garbage
    assert info.vocabulary_size == 12 and info.to_dict()["vocabulary_size"] == 12
    p = run_cli("info", tmp_path / "ds", "--json", check=True)
    assert json.loads(p.stdout)["clips"] == 5


# -- CLI help ----------------------------------------------------------------------------
def test_every_command_has_help_with_example():
    from v2c_data.cli.main import cli

    assert cli.commands, "no commands registered"
    for name in cli.commands:
        p = run_cli(name, "--help")
        assert p.returncode == 0, name
        assert "Example" in p.stdout, f"{name} --help has no example"
    assert run_cli("--help").returncode == 0


# -- regressions found in review ------------------------------------------------------------
def test_failed_import_creates_no_dataset(tmp_path):
    f = tmp_path / "train.txt"
    f.write_bytes(b"v_1\n0 x\nwait\n\n")
    with pytest.raises(AnnotationError):
        import_annotations(tmp_path / "new", [f], "iit-v2c")
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("split", ["../../x", "/abs/path", "a/b"])
def test_split_values_cannot_become_paths(tmp_path, split):
    f = tmp_path / "mine.jsonl"
    f.write_text(
        json.dumps({"clip_id": "v_1", "start_frame": 0, "end_frame": 5, "command": "wait", "split": split}) + "\n"
    )
    with pytest.raises(AnnotationError, match="split"):
        import_annotations(tmp_path / "ds", [f], "jsonl")
    g = write_iit(tmp_path / "x.txt", [("v_1", 0, 5, "wait")])
    with pytest.raises(AnnotationError, match="split"):
        import_annotations(tmp_path / "ds", [g], "iit-v2c", split=split)


def test_non_string_split_and_bad_csv_line_are_located(tmp_path):
    f = tmp_path / "mine.jsonl"
    f.write_text(json.dumps({"clip_id": "v_1", "start_frame": 0, "end_frame": 5, "command": "wait", "split": 5}) + "\n")
    with pytest.raises(AnnotationError, match="not a string"):
        import_annotations(tmp_path / "ds", [f], "jsonl")
    g = tmp_path / "mine.csv"
    g.write_bytes(b"clip_id,start_frame,end_frame,command\nv_1,0,5,wait\nv_2,0,5,wa\rit\n")
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "ds", [g], "csv")
    assert [loc.line for loc, _ in e.value.problems] == [3]


def test_skip_bad_resyncs_after_a_missing_blank_line(tmp_path):
    f = tmp_path / "train.txt"
    f.write_bytes(b"v_1\n0 10\nwait\nv_2\n10 20\nwait\n\nv_3\n20 30\nwait\n\n")
    r = import_annotations(tmp_path / "ds", [f], "iit-v2c", skip_bad=True)
    ids = Dataset.open(tmp_path / "ds").read_df("clips").clip_id.tolist()
    assert ids == ["v_2", "v_3"] and r.rejected == 1


def test_validate_finds_overlap_with_a_non_neighbour(tmp_path):
    f = write_iit(tmp_path / "train.txt", [("v_1", 0, 100, "wait"), ("v_2", 10, 20, "wait"), ("v_3", 30, 40, "wait")])
    import_annotations(tmp_path / "ds", [f], "iit-v2c")
    assert sorted(p.clip_id for p in validate_dataset(tmp_path / "ds").problems if p.code == "overlap") == [
        "v_2",
        "v_3",
    ]


def test_manifests_follow_the_umask(tmp_path, iit_files):
    import stat as st

    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    for name in ("clips.parquet", "dataset.json"):
        mode = st.S_IMODE((tmp_path / "ds" / name).stat().st_mode)
        assert mode & 0o044, oct(mode)  # group/other can read (umask 022 here)


def test_broken_dataset_json_fields_get_messages(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    (tmp_path / "ds" / "dataset.json").write_text(json.dumps({**meta, "format_version": "1.0"}))
    with pytest.raises(DatasetError, match="format_version"):
        Dataset.open(tmp_path / "ds")
