"""Label Studio, ELAN and VIA 3, both ways (issue #16, point 4): round trips give the same
clips, foreign files are read, rounding of times to frames is as documented, bad input is
reported with its location, and each importer is fuzzed."""

from __future__ import annotations

import json
import os
import re
import tempfile
import xml.dom.minidom
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from v2c_data import Dataset
from v2c_data.annotations import parse_file
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.annotations.timecode import frame_to_ms, frame_to_seconds, ms_to_frame, seconds_to_frame
from v2c_data.errors import AnnotationError, ConfigError
from v2c_data.synthetic.features import make_command_dataset, tag_actions_simply

from conftest import check_parsed, run_cli, write_iit

TOOLS = ("label-studio", "elan", "via")
KEY = ("clip_id", "video_id", "start_frame", "end_frame", "command", "split")


def clips_of(root) -> list[tuple]:
    return sorted(tuple(r[k] for k in KEY) for r in Dataset.open(root).read("clips").to_pylist())


def importable(files: list[Path]) -> list[Path]:
    return [f for f in files if f.suffix != ".xml"]  # label_config.xml is the project's interface


@pytest.fixture(scope="module")
def src(tmp_path_factory) -> Dataset:
    return make_command_dataset(tmp_path_factory.mktemp("tools") / "src", n_train=30, n_test=12, seed=2)


# -- round trips ---------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", TOOLS)
def test_round_trip_gives_the_same_clips(src, tmp_path, fmt):
    files = export_dataset(src, fmt, tmp_path / "out")
    r = import_annotations(tmp_path / "back", importable(files), fmt)
    assert r.added == 42 and not r.problems
    assert clips_of(tmp_path / "back") == clips_of(src.root)
    # and once more: with the actions derived again, the second generation's export is the first's
    tag_actions_simply(Dataset.open(tmp_path / "back"))
    files2 = export_dataset(tmp_path / "back", fmt, tmp_path / "out2")

    def undated(f: Path) -> bytes:  # ELAN's DATE is the dataset's creation time
        return re.sub(rb' DATE="[^"]*"', b"", f.read_bytes())

    assert [undated(f) for f in files] == [undated(f) for f in files2]


def test_round_trip_keeps_the_annotated_end_of_a_clamped_clip(tmp_path):
    write_iit(tmp_path / "train.txt", [("v1_1", 0, 20, "righthand take cup"), ("v1_2", 20, 45, "wait")])
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    t = ds.read("clips").to_pandas()
    t.loc[t.clip_id == "v1_2", ["end_frame", "end_frame_original"]] = [40, 45]  # as segment leaves it
    ds.write("clips", t)
    for fmt in TOOLS:
        files = export_dataset(ds, fmt, tmp_path / fmt)
        import_annotations(tmp_path / f"back-{fmt}", importable(files), fmt)
        ends = {r[0]: r[3] for r in clips_of(tmp_path / f"back-{fmt}")}
        assert ends == {"v1_1": 20, "v1_2": 45}, fmt


def test_exports_are_what_the_tools_read(src, tmp_path):
    ls = json.loads(export_dataset(src, "label-studio", tmp_path)[0].read_text())
    task = ls[0]
    assert set(task) == {"data", "predictions"} and task["data"]["fps"] == 15.0
    res = task["predictions"][0]["result"]
    tl = [r for r in res if r["type"] == "timelinelabels"][0]
    first = min(
        (r for r in src.read("clips").to_pylist() if r["video_id"] == task["data"]["video_id"]),
        key=lambda r: r["start_frame"],
    )
    # 1-based, end included: [s, e) is {start: s + 1, end: e}
    assert tl["value"]["ranges"] == [{"start": first["start_frame"] + 1, "end": first["end_frame"]}]
    assert tl["value"]["timelinelabels"] == [first["action"]] and tl["id"] == first["clip_id"]
    conf = xml.dom.minidom.parse(str(tmp_path / "label-studio" / "label_config.xml"))
    assert conf.getElementsByTagName("TimelineLabels")[0].getAttribute("toName") == "video"
    eaf = export_dataset(src, "elan", tmp_path)[0]
    doc = xml.dom.minidom.parse(str(eaf))
    assert doc.documentElement.tagName == "ANNOTATION_DOCUMENT"
    values = [int(s.getAttribute("TIME_VALUE")) for s in doc.getElementsByTagName("TIME_SLOT")]
    assert values == sorted(values) and all(v == frame_to_ms(ms_to_frame(v, 15), 15) for v in values)
    via = [p for p in export_dataset(src, "via", tmp_path) if p.suffix == ".csv"][0].read_text().splitlines()
    assert via[6] == "# CSV_HEADER = metadata_id,file_list,flags,temporal_coordinates,spatial_coordinates,metadata"
    assert via[7].split(",")[2] == "0" and '"[]"' in via[7]


# -- rounding of times to frames -------------------------------------------------------------------
def test_times_round_to_the_nearest_frame_boundary_halves_up():
    assert [seconds_to_frame(t, 15) for t in ("1.0", "1.0333", "1.0334", "0.1", "0.0999")] == [15, 15, 16, 2, 1]
    assert [ms_to_frame(ms, 15) for ms in (1033, 1034, 100, 99)] == [15, 16, 2, 1]
    assert seconds_to_frame(0.1, 15) == 2  # the decimal written, not float's 0.1000000000000000055
    for fps in (15, 25, 29.97, 30, 59.94, 12.5):
        assert all(seconds_to_frame(frame_to_seconds(k, fps), fps) == k for k in range(0, 20000, 13))
        assert all(ms_to_frame(frame_to_ms(k, fps), fps) == k for k in range(0, 20000, 13))


def eaf(slots: dict[str, int | None], anns: list[tuple[str, str, str, str]], props: str = "", tier="righthand") -> str:
    ts = "".join(
        f'<TIME_SLOT TIME_SLOT_ID="{k}"' + (f' TIME_VALUE="{v}"' if v is not None else "") + "/>"
        for k, v in slots.items()
    )
    an = "".join(
        f'<ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="{a}" TIME_SLOT_REF1="{t1}" TIME_SLOT_REF2="{t2}">'
        f"<ANNOTATION_VALUE>{v}</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION>"
        for a, t1, t2, v in anns
    )
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ANNOTATION_DOCUMENT FORMAT="3.0" VERSION="3.0">\n'
        f'<HEADER MEDIA_FILE="" TIME_UNITS="milliseconds"><MEDIA_DESCRIPTOR '
        f'MEDIA_URL="file:///data/P03_cam01_P03_coffee.avi" MIME_TYPE="video/x-msvideo"/>{props}</HEADER>\n'
        f"<TIME_ORDER>{ts}</TIME_ORDER>\n"
        f'<TIER LINGUISTIC_TYPE_REF="default-lt" TIER_ID="{tier}">\n{an}\n</TIER>\n'
        '<LINGUISTIC_TYPE LINGUISTIC_TYPE_ID="default-lt" TIME_ALIGNABLE="true"/>\n</ANNOTATION_DOCUMENT>\n'
    )


def test_foreign_elan_file_hand_drawn_times_and_other_frame_rates(tmp_path):
    p = tmp_path / "session.eaf"
    p.write_text(
        eaf(
            {"ts1": 0, "ts2": 1033, "ts3": 1034, "ts4": 2500, "ts5": 2500},
            [
                ("a1", "ts1", "ts2", "righthand take cup"),
                ("a2", "ts3", "ts4", "righthand carry cup"),
                ("a9", "ts4", "ts5", ""),
            ],
        )
    )  # an empty annotation is a placeholder, not a clip
    res = parse_file(p, "elan")
    assert not res.problems
    got = [(r.clip_id, r.start_frame, r.end_frame, r.command) for r in res.records]
    # 15 fps: 1033 ms = frame 15.495 → 15; 1034 ms = 15.51 → 16; 2500 ms = 37.5 → 38 (halves up)
    assert got == [
        ("P03_cam01_P03_coffee_1", 0, 15, "righthand take cup"),
        ("P03_cam01_P03_coffee_2", 16, 38, "righthand carry cup"),
    ]
    assert [r.start_frame for r in parse_file(p, "elan", fps=30).records] == [0, 31]
    p.write_text(
        eaf(
            {"ts1": 0, "ts2": 1000}, [("a1", "ts1", "ts2", "wait")], props='<PROPERTY NAME="v2c_data.fps">25</PROPERTY>'
        )
    )
    assert parse_file(p, "elan").records[0].end_frame == 25  # the file's own rate
    assert parse_file(p, "elan", fps=50).records[0].end_frame == 50  # the asked rate wins
    with pytest.raises(ConfigError, match="fps"):
        parse_file(p, "elan", fps=0)


def test_foreign_via_csv_as_via_writes_it(tmp_path):
    p = tmp_path / "via_export.csv"
    p.write_text(
        "# Exported using VGG Image Annotator (http://www.robots.ox.ac.uk/~vgg/software/via)\n"
        '# SHAPE_ID = {"POINT":1,"RECTANGLE":2}\n# FLAG_ID = {"RESERVED_FOR_FUTURE":1}\n'
        '# ATTRIBUTE = {"1":{"aname":"action","anchor_id":"FILE1_Z2_XY0","type":4,"desc":"",'
        '"options":{"0":"righthand take cup","1":"wait"},"default_option_id":""}}\n'
        "# CSV_HEADER = metadata_id,file_list,flags,temporal_coordinates,spatial_coordinates,metadata\n"
        '"1_j5sJvB9h","[""P03_cam01_P03_coffee.mp4""]",0,"[0.1,2.5]","[]","{""1"":""0""}"\n'
        '"1_zYQJk2sM","[""P03_cam01_P03_coffee.mp4""]",0,"[2.5,4.0333]","[]","{""1"":""1""}"\n'
    )
    res = parse_file(p, "via")
    assert not res.problems
    assert [(r.clip_id, r.start_frame, r.end_frame, r.command) for r in res.records] == [
        ("P03_cam01_P03_coffee_1", 2, 38, "righthand take cup"),
        ("P03_cam01_P03_coffee_2", 38, 60, "wait"),
    ]
    assert res.records[0].source_line == 6
    assert [r.end_frame for r in parse_file(p, "via", fps=30).records] == [75, 121]


def ls_task(result, **data) -> dict:
    return {
        "id": 17,
        "data": {"video": "/data/local-files/?d=videos/P03_cam01_P03_coffee.mp4", **data},
        "annotations": [{"id": 3, "was_cancelled": False, "completed_by": 1, "result": result}],
        "predictions": [],
    }


def region(rid, start, end, label, text=None):
    out = [
        {
            "id": rid,
            "from_name": "tl",
            "to_name": "video",
            "type": "timelinelabels",
            "origin": "manual",
            "value": {"ranges": [{"start": start, "end": end}], "timelinelabels": [label]},
        }
    ]
    if text is not None:
        out.append({"id": rid, "from_name": "cmd", "to_name": "video", "type": "textarea", "value": {"text": [text]}})
    return out


def test_foreign_label_studio_export(tmp_path):
    task = ls_task(
        region("wE3r_x", 1, 30, "take", "righthand take cup")
        + region("Yu8", 31, 31, "wait")
        + [
            {
                "id": "box1",
                "type": "videorectangle",
                "from_name": "box",
                "to_name": "video",
                "value": {"sequence": [{"frame": 1, "x": 1, "y": 2, "width": 3, "height": 4}]},
            }
        ]
    )
    task["annotations"].insert(0, {"id": 9, "was_cancelled": True, "result": region("c", 1, 99, "junk")})
    task["annotations"].insert(0, {"id": 1, "result": region("old", 1, 5, "older")})
    p = tmp_path / "project-1.json"
    p.write_text(json.dumps([task]))
    res = parse_file(p, "label-studio")
    assert not res.problems
    # the newest annotation that was not cancelled; 1-based inclusive ranges; a 1-frame region
    assert [(r.clip_id, r.start_frame, r.end_frame, r.command) for r in res.records] == [
        ("P03_cam01_P03_coffee_1", 0, 30, "righthand take cup"),
        ("P03_cam01_P03_coffee_2", 30, 31, "wait"),
    ]
    task2 = ls_task(region("a", 1, 30, "x", "wait"), fps=30)
    p.write_text(json.dumps(task2))
    assert [(r.start_frame, r.end_frame) for r in parse_file(p, "label-studio", fps=15).records] == [(0, 15)]
    assert [(r.start_frame, r.end_frame) for r in parse_file(p, "label-studio").records] == [(0, 30)]


# -- bad input: located errors ------------------------------------------------------------------
def problems(tmp_path, name: str, text: str, fmt: str) -> list[str]:
    p = tmp_path / name
    p.write_text(text)
    res = parse_file(p, fmt)
    assert not res.records
    return [f"{loc}: {msg}" for loc, msg in res.problems]


def test_label_studio_bad_input(tmp_path):
    P = lambda obj: problems(tmp_path, "t.json", json.dumps(obj), "label-studio")  # noqa: E731
    assert P([{"annotations": []}]) == ["t.json: task 1: no 'data' object (the task's video)"]
    assert "no data.video_id" in P([{"data": {}}])[0]
    assert "exactly one" in P([ls_task([{"id": "r", "type": "timelinelabels", "value": {"timelinelabels": ["a"]}}])])[0]
    assert "numbered from 1" in P([ls_task(region("r", 0, 4, "wait"))])[0]
    assert "whole frame numbers" in P([ls_task(region("r", 1.5, 4, "wait"))])[0]
    assert P([ls_task(region("r", 1, 4, "wait"), fps=-5)])[0].startswith("t.json: task 1 (id 17): data.fps: frame rate")
    hostile = P([ls_task(region("r", 1, 4, "wait"), video_id="../../etc/passwd")])
    assert hostile and "contains characters other than" in hostile[0] and hostile[0].startswith("t.json: task 1")
    assert "not valid JSON" in problems(tmp_path, "t.json", '[{"data": ', "label-studio")[0]


def test_elan_bad_input(tmp_path):
    P = lambda text: problems(tmp_path, "x.eaf", text, "elan")  # noqa: E731
    assert P(eaf({"ts1": 0}, [("a1", "ts1", "ts7", "wait")]))[0].startswith("x.eaf:6: tier righthand annotation a1:")
    assert "unaligned" in P(eaf({"ts1": 0, "ts2": None}, [("a1", "ts1", "ts2", "wait")]))[0]
    assert "holds no frame" in P(eaf({"ts1": 0, "ts2": 20}, [("a1", "ts1", "ts2", "wait")]))[0]  # < half a frame
    assert "not a whole number" in P(eaf({"ts1": "0.5", "ts2": 20}, [("a1", "ts1", "ts2", "wait")]))[0]
    assert "only milliseconds" in P(eaf({}, []).replace("milliseconds", "PAL-frames"))[0]
    assert "not an ELAN file" in P("<html/>")[0]
    assert P("<ANNOTATION_DOCUMENT><HEADER>")[0].startswith("x.eaf:1: not well-formed XML")
    bomb = (
        '<?xml version="1.0"?><!DOCTYPE d [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]>'
        "<ANNOTATION_DOCUMENT>&b;</ANNOTATION_DOCUMENT>"
    )
    assert "DOCTYPE" in P(bomb)[0]
    hostile = eaf(
        {"ts1": 0, "ts2": 1000},
        [("a1", "ts1", "ts2", "wait")],
        props='<PROPERTY NAME="v2c_data.video_id">a/../../b</PROPERTY>',
    )
    assert "contains characters other than" in P(hostile)[0]


def test_via_bad_input(tmp_path):
    head = "# CSV_HEADER = metadata_id,file_list,flags,temporal_coordinates,spatial_coordinates,metadata\n"
    P = lambda rows: problems(tmp_path, "v.csv", head + rows, "via")  # noqa: E731
    assert "still frame" in P('"1_a","[""v.mp4""]",0,"[2.4]","[]","{""1"":""wait""}"\n')[0]
    assert "spatial coordinates" in P('"1_a","[""v.mp4""]",0,"[2.4]","[2,1,1,5,5]","{""1"":""x""}"\n')[0]
    assert P('"1_a","[""v.mp4""]",0,"[2.4,3]","[]","{}"\n')[0].startswith("v.csv:2: no 'command' attribute")
    assert "names no video" in P('"1_a","[]",0,"[1,2]","[]","{""1"":""x""}"\n')[0]
    bad_id = (
        '# ATTRIBUTE = {"1":{"aname":"command"},"2":{"aname":"clip_id"}}\n'
        '"1_a","[""v.mp4""]",0,"[1,2]","[]","{""1"":""wait"",""2"":""../x""}"\n'
    )
    assert "contains" in P(bad_id)[0]
    assert "starts before" in P('"1_a","[""v.mp4""]",0,"[-1,2]","[]","{""1"":""x""}"\n')[0]


def test_cli_import_and_export_report_what_a_format_cannot_carry(src, tmp_path):
    r = run_cli("export", src.root, "--format", "elan", "--out", tmp_path / "e", check=True)
    assert "not in a elan export" in r.stderr and "tag-actions" in r.stderr
    files = sorted((tmp_path / "e" / "elan").glob("*.eaf"))
    r = run_cli("import", tmp_path / "back", "--format", "elan", "--fps", "15", *files, check=True)
    assert "imported 42 new clip(s)" in r.stdout
    assert clips_of(tmp_path / "back") == clips_of(src.root)
    bad = tmp_path / "bad.eaf"
    bad.write_text(eaf({"ts1": 0}, [("a1", "ts1", "nope", "wait")]))
    r = run_cli("import", tmp_path / "back", "--format", "elan", bad)
    assert r.returncode == 1 and "bad.eaf:6" in r.stderr


def test_import_refuses_everything_when_one_segment_is_bad(tmp_path):
    p = tmp_path / "x.eaf"
    p.write_text(eaf({"ts1": 0, "ts2": 1000, "ts3": 1010}, [("a1", "ts1", "ts2", "wait"), ("a2", "ts2", "ts3", "x")]))
    with pytest.raises(AnnotationError, match="x.eaf:"):
        import_annotations(tmp_path / "ds", [p], "elan")
    assert not (tmp_path / "ds" / "clips.parquet").exists()


# -- fuzzing (FUZZ_EXAMPLES=5000 for a long run) -----------------------------------------------
FUZZ_EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", 120))


def _check(fmt: str, name: str, data: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / name
        p.write_bytes(data)
        check_parsed(p, fmt)


scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 2**65),
    st.floats(allow_nan=True),
    st.sampled_from(["", "wait", "righthand take cup", "../x", "v_1", "a b", "é", "1", "0.5"]),
)
json_values = st.recursive(
    scalars,
    lambda c: st.one_of(
        st.lists(c, max_size=3),
        st.dictionaries(
            st.sampled_from(
                ["start", "end", "ranges", "timelinelabels", "text", "choices", "labels", "value", "id", "type"]
            ),
            c,
            max_size=4,
        ),
    ),
    max_leaves=12,
)
ls_results = st.lists(
    st.fixed_dictionaries(
        {
            "id": st.sampled_from(["r1", "r2", "P03_cam01_P03_coffee_4", 5, None]),
            "type": st.sampled_from(["timelinelabels", "textarea", "choices", "labels", "videorectangle"]),
            "value": st.one_of(
                json_values,
                st.fixed_dictionaries(
                    {
                        "ranges": st.lists(
                            st.fixed_dictionaries({"start": st.integers(-2, 60), "end": st.integers(-2, 60)}),
                            max_size=2,
                        ),
                        "timelinelabels": st.lists(st.sampled_from(["wait", "", " x", "take"]), max_size=2),
                        "text": st.lists(scalars, max_size=2),
                    }
                ),
            ),
        }
    ),
    max_size=6,
)
ls_tasks = st.lists(
    st.fixed_dictionaries(
        {
            "data": st.one_of(
                json_values, st.fixed_dictionaries({"video": scalars, "video_id": scalars, "fps": scalars})
            ),
            "annotations": st.lists(
                st.fixed_dictionaries({"id": scalars, "was_cancelled": scalars, "result": ls_results}), max_size=2
            ),
            "predictions": st.one_of(st.just([]), json_values),
        }
    ),
    max_size=3,
)


# near-valid inputs, so the fuzzer also reaches the segment checks and the naming of clips
videos = st.sampled_from(["P03_cam01_P03_coffee", "v1", "../x", "", "a b"])
commands = st.sampled_from(["wait", "righthand take cup", "", " wait", "a  b", "garbage"])
frames = st.integers(-2, 80)
ls_near = st.builds(
    lambda vid, fps, regs: {"data": {"video_id": vid, "fps": fps}, "annotations": [{"id": 1, "result": sum(regs, [])}]},
    videos,
    st.sampled_from([15, 30, None, 0, "x", 12.5]),
    st.lists(
        st.builds(
            region,
            st.sampled_from(["r1", "r2", "v1_3", "P03_cam01_P03_coffee_1"]),
            frames,
            frames,
            commands,
            st.one_of(st.none(), commands),
        ),
        max_size=5,
    ),
)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    doc=st.one_of(ls_near, ls_near.map(lambda t: [t, t]), ls_tasks, json_values),
    raw=st.binary(max_size=200),
    as_raw=st.booleans(),
)
def test_fuzz_label_studio(doc, raw, as_raw):
    _check("label-studio", "tasks.json", raw if as_raw else json.dumps(doc).encode())


xml_pieces = st.sampled_from(
    [
        '<?xml version="1.0"?>',
        "<ANNOTATION_DOCUMENT>",
        "</ANNOTATION_DOCUMENT>",
        '<HEADER TIME_UNITS="milliseconds">',
        "</HEADER>",
        '<PROPERTY NAME="v2c_data.fps">',
        '<PROPERTY NAME="v2c_data.video_id">',
        "</PROPERTY>",
        "0",
        "-3",
        "nan",
        "../x",
        "<TIME_ORDER>",
        "</TIME_ORDER>",
        '<TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="0"/>',
        '<TIME_SLOT TIME_SLOT_ID="ts2" TIME_VALUE="99999999999999999999999"/>',
        '<TIME_SLOT TIME_SLOT_ID="ts3"/>',
        '<TIER TIER_ID="t">',
        '<TIER TIER_ID="clip_id@t">',
        "</TIER>",
        "<ANNOTATION>",
        "</ANNOTATION>",
        '<ALIGNABLE_ANNOTATION ANNOTATION_ID="a1" TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2">',
        '<ALIGNABLE_ANNOTATION ANNOTATION_ID="a2" TIME_SLOT_REF1="ts2" TIME_SLOT_REF2="ts1">',
        "</ALIGNABLE_ANNOTATION>",
        '<REF_ANNOTATION ANNOTATION_ID="r" ANNOTATION_REF="a1">',
        "</REF_ANNOTATION>",
        "<ANNOTATION_VALUE>",
        "</ANNOTATION_VALUE>",
        "wait",
        "righthand take cup",
        "&amp;",
        "&bogus;",
        "<!-- c -->",
    ]
)


slot_names = st.sampled_from(["ts1", "ts2", "ts3", "ts1", "ts2", "ts3", "ts9"])
elan_near = st.builds(
    eaf,
    st.fixed_dictionaries(
        {
            k: st.one_of(st.integers(0, 5000), st.integers(0, 5000), st.none(), st.integers(-5, 10**22))
            for k in ("ts1", "ts2", "ts3")
        }
    ),
    st.lists(st.tuples(st.sampled_from(["a1", "a2", "a3"]), slot_names, slot_names, commands), max_size=4),
    st.sampled_from(
        [
            "",
            '<PROPERTY NAME="v2c_data.fps">30</PROPERTY>',
            '<PROPERTY NAME="v2c_data.fps">0</PROPERTY>',
            '<PROPERTY NAME="v2c_data.video_id">../x</PROPERTY>',
        ]
    ),
)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    text=st.one_of(elan_near, st.lists(xml_pieces, max_size=30).map("".join)),
    raw=st.binary(max_size=200),
    as_raw=st.booleans(),
)
def test_fuzz_elan(text, raw, as_raw):
    _check("elan", "x.eaf", raw if as_raw else text.encode())


via_cells = st.sampled_from(
    [
        '"1_a"',
        '"[""v.mp4""]"',
        '"[]"',
        "0",
        '"[1.5,2.5]"',
        '"[2.5]"',
        '"[-1,1e400]"',
        '"{""1"":""wait""}"',
        '"{""2"":""../x""}"',
        '"[2,1,1,5,5]"',
        '"nan"',
        "",
        '"',
        ",",
    ]
)
via_lines = st.one_of(
    st.lists(via_cells, min_size=1, max_size=7).map(",".join),
    st.sampled_from(
        [
            '# ATTRIBUTE = {"1":{"aname":"command"},"2":{"aname":"clip_id"}}',
            '# V2C_FPS = {"v": 0}',
            '# V2C_FPS = {"v": 30}',
            "# ATTRIBUTE = [",
            '# ATTRIBUTES = {"1":"command"}',
        ]
    ),
)


times = st.one_of(st.floats(-1, 10, allow_nan=False).map(lambda t: f"{t:.4f}"), st.sampled_from(["1e400", "nan", "x"]))
via_rows = st.builds(
    lambda k, vid, a, b, cmd, cid: f'"1_{k}","[""{vid}.mp4""]",0,"[{a},{b}]","[]","{{""1"":""{cmd}""{cid}}}"',
    st.integers(0, 3),
    videos,
    times,
    times,
    commands,
    st.sampled_from(["", ',""2"":""v1_7""', ',""2"":""../x""', ',""3"":""train""']),
)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines=st.lists(st.one_of(via_rows, via_lines), max_size=8), raw=st.binary(max_size=200), as_raw=st.booleans())
def test_fuzz_via(lines, raw, as_raw):
    _check("via", "clips.csv", raw if as_raw else "\n".join(lines).encode())


# -- Label Studio's own export of a project that holds only our pre-annotations (issue 21) -------------
def ls_1_23_export_of_predictions_only() -> list[dict]:
    """What ``GET /api/projects/ID/export?exportType=JSON`` of Label Studio 1.23.2 returns for a
    project whose tasks hold only the pre-annotations we exported: every field of a task, and
    ``predictions`` as ids (no results)."""

    def task(tid: int, vid: str, path: str) -> dict:
        return {
            "id": tid,
            "annotations": [],
            "file_upload": "tasks.json",
            "drafts": [],
            "predictions": [tid],
            "data": {"video": path, "video_id": vid, "fps": 15.0},
            "meta": {},
            "created_at": "2026-12-16T10:04:31.512331Z",
            "updated_at": "2026-12-16T10:04:31.512360Z",
            "inner_id": tid,
            "total_annotations": 0,
            "cancelled_annotations": 0,
            "total_predictions": 1,
            "comment_count": 0,
            "unresolved_comment_count": 0,
            "last_comment_updated_at": None,
            "project": 3,
            "updated_by": None,
            "comment_authors": [],
        }

    return [
        task(1, "P03_cam01_P03_coffee", "BreakfastII_15fps_qvga_sync/P03/cam01/P03_coffee.avi"),
        task(2, "P04_webcam02_P04_tea", "BreakfastII_15fps_qvga_sync/P04/webcam02/P04_tea.avi"),
    ]


def test_a_predictions_only_label_studio_export_is_refused_with_what_to_do(tmp_path):
    e = tmp_path / "e.json"
    e.write_text(json.dumps(ls_1_23_export_of_predictions_only()))
    p = run_cli("import", tmp_path / "RT", "--format", "label-studio", e)
    assert p.returncode == 1 and "imported 0" not in p.stdout + p.stderr
    assert "predictions are ids only" in p.stderr and "only_id" in p.stderr and "annotate" in p.stderr
    assert "task 1 (id 1)" in p.stderr and "task 2 (id 2)" in p.stderr
    assert not (tmp_path / "RT" / "dataset.json").exists()  # no empty dataset left behind
    with pytest.raises(AnnotationError, match="ids only"):  # skip_bad too: nothing would be imported
        import_annotations(tmp_path / "RT", [e], "label-studio", skip_bad=True)


def test_an_import_that_makes_no_clip_says_so_and_fails(tmp_path):
    empty = [{"id": 7, "annotations": [], "predictions": [], "data": {"video": "v/P03_coffee.avi", "fps": 15}}]
    e = tmp_path / "empty.json"
    e.write_text(json.dumps(empty))
    p = run_cli("import", tmp_path / "RT", "--format", "label-studio", e)
    assert p.returncode == 1 and "no clips found" in p.stderr and "empty.json" in p.stderr
    assert not (tmp_path / "RT" / "dataset.json").exists()
    # every record bad, with skip_bad: 0 clips is still a failure, with the reasons
    bad = write_iit(tmp_path / "bad.txt", [("v_1", 9, 3, "wait")])
    with pytest.raises(AnnotationError, match="v_1|start"):
        import_annotations(tmp_path / "RT", [bad], "iit-v2c", skip_bad=True)


# -- a Label Studio / ELAN export that the tool can play (issue 21) ------------------------------------
def test_export_points_the_tools_at_playable_videos(tmp_path):
    from conftest import read_video_frames
    from review_helpers import make_review_dataset
    from v2c_data.synthetic.indexed import decode_index

    ds = Dataset.open(make_review_dataset(tmp_path, clips=(12, 18), n_videos=1, tag=False))
    root = Path(ds.meta["video_root"])
    vid, path = next((v["video_id"], v["path"]) for v in ds.read("videos").to_pylist())
    # the original videos, served from the video root at PREFIX
    p = run_cli(
        "export",
        ds.root,
        "--format",
        "label-studio",
        "--out",
        tmp_path / "a",
        "--media-url",
        "http://media.example:8081/videos",
    )
    assert p.returncode == 0, p.stderr
    task = json.loads((tmp_path / "a" / "label-studio" / "tasks.json").read_text())[0]
    assert task["data"]["video"] == f"http://media.example:8081/videos/{path}" and (root / path).is_file()
    # browser-playable copies (VP8 WebM), their frames the source's, the offsets recorded
    out = tmp_path / "b"
    files = export_dataset(ds, "label-studio", out, media_url="/data/local-files/?d=", playable=True)
    task = json.loads((out / "label-studio" / "tasks.json").read_text())[0]
    copy = out / "media" / f"{vid}.webm"
    assert task["data"]["video"] == f"/data/local-files/?d=media/{vid}.webm" and copy.is_file()
    side = json.loads(copy.with_suffix(".json").read_text())
    assert task["data"]["frame_offset"] == side["frames"][0] == 0
    seen = [decode_index(img) for img in read_video_frames(copy)]
    assert seen == side["frames"] == list(range(len(seen))) and len(seen) >= 30  # frame i of the copy = source i
    assert files and all(f.is_file() for f in files)
    # ELAN: MEDIA_URL is the URL, RELATIVE_MEDIA_URL reaches the copy from the .eaf
    export_dataset(ds, "elan", out, media_url="http://media.example/x", playable=True)
    doc = xml.dom.minidom.parse(str(out / "elan" / f"{vid}.eaf"))
    md = doc.getElementsByTagName("MEDIA_DESCRIPTOR")[0]
    assert md.getAttribute("MEDIA_URL") == f"http://media.example/x/media/{vid}.webm"
    assert md.getAttribute("MIME_TYPE") == "video/webm"
    assert (out / "elan" / md.getAttribute("RELATIVE_MEDIA_URL")).resolve() == copy.resolve()
    # the export still imports as the same clips
    back = parse_file(out / "label-studio" / "tasks.json", "label-studio")
    assert not back.problems and len(back.records) == 2
    with pytest.raises(ConfigError, match="media_url"):
        export_dataset(ds, "csv", out, media_url="http://x")


# -- VIA: the ids and frame rates of the export come back (issue 30 item 7) ------------------------------


def test_via_round_trip_keeps_breakfast_video_ids_and_each_videos_frame_rate(tmp_path):
    """Two cameras of one recording (``P03/cam01/P03_coffee.avi`` at 15 fps, ``cam02`` at 30 fps) share
    a file name: they stay two videos, with their own ids and frames (were merged, 30 fps halved)."""
    from v2c_data import Dataset
    from v2c_data.schemas import get_schema

    recs = [
        ("P03_cam01_P03_coffee_1", 0, 40, "righthand take cup"),
        ("P03_cam01_P03_coffee_2", 40, 90, "wait"),
        ("P03_cam02_P03_coffee_1", 10, 50, "righthand take cup"),
        ("P03_cam02_P03_coffee_2", 50, 97, "wait"),
    ]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", recs)], "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    ds.write(
        "videos",
        get_schema("videos").table_from_rows(
            [
                {"video_id": "P03_cam01_P03_coffee", "path": "P03/cam01/P03_coffee.avi", "fps": 15.0, "status": "ok"},
                {"video_id": "P03_cam02_P03_coffee", "path": "P03/cam02/P03_coffee.avi", "fps": 30.0, "status": "ok"},
            ]
        ),
    )
    csv_path = tmp_path / "out" / "via" / "clips.csv"
    assert csv_path in export_dataset(ds, "via", tmp_path / "out")
    back = parse_file(csv_path, "via")
    assert not back.problems
    assert sorted((r.clip_id, r.video_id, r.start_frame, r.end_frame) for r in back.records) == sorted(
        (c, c.rsplit("_", 1)[0], s, e) for c, s, e, _ in recs
    )
    # a segment drawn in VIA (no clip id) in the cam02 file belongs to cam02, at 30 fps
    text = csv_path.read_text()
    text += '"1_new","[""P03/cam02/P03_coffee.avi""]",0,"[4,5]","[]","{""1"":""righthand put cup""}"\n'
    csv_path.write_text(text)
    new = [r for r in parse_file(csv_path, "via").records if r.command == "righthand put cup"]
    assert [(r.video_id, r.start_frame, r.end_frame) for r in new] == [("P03_cam02_P03_coffee", 120, 150)]


def test_via_files_that_would_merge_into_one_video_are_refused(tmp_path):
    p = tmp_path / "foreign.csv"
    p.write_text(
        "# CSV_HEADER = metadata_id,file_list,flags,temporal_coordinates,spatial_coordinates,metadata\n"
        '"1_a","[""a/coffee.mp4""]",0,"[0,1]","[]","{""1"":""wait""}"\n'
        '"2_b","[""b/coffee.mp4""]",0,"[0,2]","[]","{""1"":""wait""}"\n'
        '"3_c","[""P04/cam01/P04_tea.avi""]",0,"[0,2]","[]","{""1"":""wait""}"\n'
    )
    res = parse_file(p, "via")
    assert [r.video_id for r in res.records] == ["P04_cam01_P04_tea"]  # the Breakfast layout gives the id
    msgs = [m for _, m in res.problems]
    assert (
        len(msgs) == 2
        and all("'a/coffee.mp4' and 'b/coffee.mp4'" in m or "'b/coffee.mp4' and 'a/coffee.mp4'" in m for m in msgs)
        and all("both read as video coffee" in m for m in msgs)
    )


# -- VIA 3 project JSON: what "Open a VIA Project" loads (issue 30 item 6) ---------------------------


def _via3_loads(doc: dict) -> list[str]:
    """What VIA 3.0.10's project load reads (``_via_data.project_load_json``, the view manager's
    ``_on_event_project_loaded``, ``_view_init``, the temporal segmenter), and how it fails: a missing
    key throws inside its try ("Failed to load project!"), a type compared with === shows nothing."""
    bad = []
    p = doc.get("project")
    if not isinstance(p, dict) or "data_format_version" not in p or not isinstance(p.get("vid_list"), list):
        return ["project, project.data_format_version, project.vid_list"]
    if (p.get("pid"), p.get("rev"), p.get("rev_timestamp")) != (
        "__VIA_PROJECT_ID__",
        "__VIA_PROJECT_REV_ID__",
        "__VIA_PROJECT_REV_TIMESTAMP__",
    ):
        bad.append("not a local project: VIA would look for it on its server")
    if not isinstance(doc.get("config", {}).get("ui"), dict) or "loc_prefix" not in doc["config"].get("file", {}):
        bad.append("config.ui / config.file.loc_prefix")
    anchored = [k for k, a in doc.get("attribute", {}).items() if a.get("anchor_id") == "FILE1_Z2_XY0"]
    if not anchored or any(not isinstance(doc["attribute"][k]["type"], int) for k in anchored):
        bad.append("a temporal-segment attribute with a numeric type")
    for vid in p["vid_list"]:
        fids = doc.get("view", {}).get(vid, {}).get("fid_list")
        if not fids:
            bad.append(f"view {vid}")
            continue
        f = doc.get("file", {}).get(str(fids[0]), {})
        if not (
            f.get("fid") == str(fids[0])
            and isinstance(f.get("fname"), str)
            and f.get("type") == 4
            and isinstance(f.get("loc"), int)
            and isinstance(f.get("src"), str)
        ):
            bad.append(f"file {fids[0]}: fid, fname, type 4 (video), numeric loc, src")
        try:
            from urllib.parse import unquote

            unquote(f.get("fname", ""), errors="strict")
        except UnicodeDecodeError:
            bad.append(f"file {fids[0]}: fname does not decodeURI")
    first = anchored[0] if anchored else None
    for mid, m in doc.get("metadata", {}).items():
        if not (
            m.get("vid") in p["vid_list"]
            and m.get("flg") == 0
            and m.get("xy") == []
            and len(m.get("z", [])) == 2
            and all(isinstance(t, float) for t in m["z"])
            and first in m.get("av", {})
        ):
            bad.append(f"metadata {mid}: vid, flg 0, xy [], z two numbers, the first attribute set")
    return bad


def test_via_project_json_is_what_via_3_opens_and_comes_back(tmp_path):
    from v2c_data import Dataset
    from v2c_data.schemas import get_schema

    recs = [
        ("P03_cam01_P03_coffee_1", 0, 40, "righthand take cup"),
        ("P03_cam01_P03_coffee_2", 40, 90, "wait"),
        ("P03_cam02_P03_coffee_1", 10, 50, "righthand take cup"),
    ]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", recs)], "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    ds.write(
        "videos",
        get_schema("videos").table_from_rows(
            [
                {"video_id": "P03_cam01_P03_coffee", "path": "P03/cam01/P03_coffee.avi", "fps": 15.0, "status": "ok"},
                {"video_id": "P03_cam02_P03_coffee", "path": "P03/cam02/P03_coffee.avi", "fps": 30.0, "status": "ok"},
            ]
        ),
    )
    files = export_dataset(ds, "via", tmp_path / "out", media_url="http://127.0.0.1:8081")
    project = tmp_path / "out" / "via" / "project.json"
    assert project in files
    doc = json.loads(project.read_text())
    assert _via3_loads(doc) == []
    assert {f["src"] for f in doc["file"].values()} == {
        "http://127.0.0.1:8081/P03/cam01/P03_coffee.avi",
        "http://127.0.0.1:8081/P03/cam02/P03_coffee.avi",
    }
    back = parse_file(project, "via")
    assert not back.problems
    assert sorted((r.clip_id, r.video_id, r.start_frame, r.end_frame, r.command) for r in back.records) == sorted(
        (c, c.rsplit("_", 1)[0], s, e, cmd) for c, s, e, cmd in recs
    )
    # a segment drawn in VIA and saved (Project → Save): VIA's own id, no clip id, VIA's rounding
    fid = next(k for k, f in doc["file"].items() if "cam02" in f["fname"])
    doc["metadata"]["2_Ab-d3F9x"] = {
        "vid": fid,
        "flg": 0,
        "z": [3.33333, 4.0],
        "xy": [],
        "av": {"1": "clips", "2": "righthand put cup"},
    }
    project.write_text(json.dumps(doc))
    new = [r for r in parse_file(project, "via").records if r.command == "righthand put cup"]
    assert [(r.video_id, r.start_frame, r.end_frame) for r in new] == [("P03_cam02_P03_coffee", 100, 120)]
    # and into the dataset: a new clip with a fresh id
    r = import_annotations(ds, [project], "via")
    assert r.added == 1 and r.unchanged == 3


def test_via_project_with_playable_copies_times_them_on_the_copy(tmp_path):
    from review_helpers import make_review_dataset

    ds = make_review_dataset(tmp_path, clips=(20, 30), n_videos=1, tag=False)
    export_dataset(ds, "via", tmp_path / "out", playable=True, media_url="http://127.0.0.1:8081")
    doc = json.loads((tmp_path / "out" / "via" / "project.json").read_text())
    assert _via3_loads(doc) == []
    (f,) = doc["file"].values()
    assert f["src"].startswith("http://127.0.0.1:8081/media/") and f["src"].endswith(".webm")
    assert (tmp_path / "out" / f["src"].split("8081/", 1)[1]).exists()
    back = parse_file(tmp_path / "out" / "via" / "project.json", "via")
    assert [(r.start_frame, r.end_frame) for r in back.records] == [(0, 20), (20, 50)]
