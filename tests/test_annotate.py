"""Annotation manager: audited edits, versions, tags, diff, revert, reviews, replay invariant."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import run_cli, write_iit
from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotate.errors import EditRefused, StaleEditError
from v2c_data.journal.log import read_events
from v2c_data.journal.snapshot import read_snapshot
from v2c_data.journal.replay import apply_events
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.annotations.validate import validate_dataset
from v2c_data.schemas import get_schema

V = "P03_cam01_P03_coffee"
W = "P04_webcam02_P04_tea"
RECORDS_TRAIN = [
    (f"{V}_1", 0, 40, "lefthand take spatula"),
    (f"{V}_2", 40, 90, "righthand carry cup"),
    (f"{W}_1", 0, 25, "wait"),
]
RECORDS_TEST = [(f"{V}_3", 90, 130, "bothhand pour milk to cup"), (f"{W}_2", 25, 60, "garbage")]


def make_ds(root: Path) -> Dataset:
    train = write_iit(root / "ann" / "train.txt", RECORDS_TRAIN)
    test = write_iit(root / "ann" / "test.txt", RECORDS_TEST)
    import_annotations(root / "ds", [train, test], "iit-v2c")
    return Dataset.open(root / "ds")


@pytest.fixture
def ds(tmp_path) -> Dataset:
    return make_ds(tmp_path)


def row(ds: Dataset, cid: str) -> dict | None:
    rows = [r for r in ds.read("clips").to_pylist() if r["clip_id"] == cid]
    return rows[0] if rows else None


def files_of(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".v2c.lock"
    }


def exported(ds, out: Path) -> dict[str, bytes]:
    export_dataset(ds, "iit-v2c", out)
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


# -- operations -------------------------------------------------------------------------------
def test_import_is_version_one_with_history(ds):
    assert an.current_version(ds) == 1
    ev = an.history(ds, f"{V}_2")
    assert [(e.command, e.operation, e.field, e.version) for e in ev] == [("import", "import", None, 1)]
    assert ev[0].new["end_frame"] == 90 and ev[0].actor and ev[0].tool_version


def test_edit_frames_and_command_are_logged_and_the_file_is_current(ds, monkeypatch):
    monkeypatch.setenv("V2C_ACTOR", "carol")
    r = an.edit_clip(ds, f"{V}_2", end=88, command="  Righthand   CARRY mug ", base_version=1, reason="late end")
    assert r.version == 2 and r.events == 2
    # the file any outside reader opens holds the edit once edit_clip returns
    plain = pq.read_table(ds.root / "clips.parquet").to_pylist()
    assert [(c["end_frame"], c["command"]) for c in plain if c["clip_id"] == f"{V}_2"] == [(88, "righthand carry mug")]
    got = row(Dataset.open(ds.root), f"{V}_2")
    assert (got["end_frame"], got["command"]) == (88, "righthand carry mug")
    ev = an.history(ds, f"{V}_2", since=1)
    assert {(e.field, e.old, e.new) for e in ev} == {
        ("end_frame", 90, 88),
        ("command", "righthand carry cup", "righthand carry mug"),
    }
    assert all(
        e.actor == "carol" and e.reason == "late end" and e.base_version == 1 and e.batch_id == r.batch_id for e in ev
    )
    assert [e.seq for e in an.history(ds)] == list(range(1, len(an.history(ds)) + 1))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"start": 50}, "start frame 50 is not before end frame 40"),
        ({"end": -1}, "end frame -1 is negative"),
        ({"command": "   "}, "command is empty"),
        ({"command": "take\ncup"}, "control character"),
        ({"command": "take \x1b[31mcup"}, "control character"),
        ({"command": "x" * 1_000_000}, "characters long"),
        ({"command": "prendre café"}, "not ASCII"),
    ],
)
def test_bad_edits_are_refused_and_change_nothing(ds, kwargs, message):
    before = files_of(ds.root)
    with pytest.raises(EditRefused, match=message) as e:
        an.edit_clip(ds, f"{V}_1", base_version=1, reason="x", **kwargs)
    assert "\n" not in str(e.value)
    assert files_of(ds.root) == before


@pytest.mark.parametrize("reason", ["a\nb", "tab\there", "\u2028", "r" * 1_000_000, ""])
def test_hostile_reasons_are_refused(ds, reason):
    with pytest.raises(EditRefused):
        an.edit_clip(ds, f"{V}_1", end=39, base_version=1, reason=reason)
    assert an.current_version(ds) == 1


def test_unknown_clip_and_frames_past_the_video(ds):
    with pytest.raises(EditRefused, match="unknown clip 'nope_1'"):
        an.edit_clip(ds, "nope_1", end=3, base_version=1, reason="x")
    ds.write("videos", get_schema("videos").table_from_rows([{"video_id": V, "status": "ok", "frames_decodable": 120}]))
    with pytest.raises(EditRefused, match="past the 120 decodable frames"):
        an.edit_clip(ds, f"{V}_2", end=121, base_version=1, reason="x")
    an.edit_clip(ds, f"{V}_3", end=120, base_version=1, reason="x")
    with pytest.raises(EditRefused, match="unsafe|characters other than"):
        an.add_clip(ds, video_id="../etc", start=0, end=5, command="wait", reason="x")


def test_add_delete_split_merge(ds):
    r = an.add_clip(ds, video_id=W, start=60, end=80, command="righthand stir tea", reason="missing")
    assert r.clip_ids == [f"{W}_3"] and row(ds, f"{W}_3")["split"] == "test"  # split of the clip before it
    v = an.current_version(ds)
    r = an.split_clip(ds, f"{V}_3", at=100, base_version=v, reason="two actions")
    a, b = row(ds, f"{V}_3"), row(ds, f"{V}_4")
    assert (a["start_frame"], a["end_frame"], b["start_frame"], b["end_frame"]) == (90, 100, 100, 130)
    assert a["split"] == b["split"] == "test" and b["command"] == a["command"] and b["clip_index"] == 4
    with pytest.raises(EditRefused, match="not inside"):
        an.split_clip(ds, f"{V}_3", at=90, base_version=an.current_version(ds), reason="x")
    r = an.merge_clips(ds, f"{V}_3", f"{V}_4", base_version=an.current_version(ds), reason="one action")
    assert row(ds, f"{V}_4") is None and (row(ds, f"{V}_3")["start_frame"], row(ds, f"{V}_3")["end_frame"]) == (90, 130)
    with pytest.raises(EditRefused, match="different splits"):
        an.merge_clips(ds, f"{V}_2", f"{V}_3", base_version=an.current_version(ds), reason="x")
    # _4 was merged away: its id is never given to another clip
    assert an.add_clip(ds, video_id=V, start=130, end=135, command="wait", split="test", reason="x").clip_ids == [
        f"{V}_5"
    ]
    far = an.add_clip(ds, video_id=V, start=140, end=150, command="wait", split="test", reason="x").clip_ids[0]
    with pytest.raises(EditRefused, match=f"not neighbours: {V}_5 lies between"):
        an.merge_clips(ds, f"{V}_3", far, base_version=an.current_version(ds), reason="x")
    with pytest.raises(EditRefused, match="different videos"):
        an.merge_clips(ds, f"{V}_1", f"{W}_1", base_version=an.current_version(ds), reason="x")
    an.delete_clip(ds, f"{W}_1", base_version=an.current_version(ds), reason="dup")
    assert row(ds, f"{W}_1") is None
    assert validate_dataset(ds.root).ok()
    assert len(an.history(ds, f"{W}_1")) == 2 and an.history(ds, f"{W}_1")[-1].old["command"] == "wait"


def test_relabel_exact_whole_word_and_map_files(ds, tmp_path):
    r = an.relabel(ds, {"garbage": "wait"}, reason="same thing")
    assert r.clip_ids == [f"{W}_2"] and row(ds, f"{W}_2")["command"] == "wait"
    r = an.relabel(ds, [("cup", "mug")], whole_word=True, reason="spelling")
    assert sorted(r.clip_ids) == [f"{V}_2", f"{V}_3"]
    assert (
        row(ds, f"{V}_3")["command"] == "bothhand pour milk to mug"
        and len({e.batch_id for e in an.history(ds, since=r.version - 1)}) == 1
    )
    r = an.relabel(ds, {"carry": "lift"}, whole_word=False, reason="exact only")  # no command equals "carry"
    assert r.events == 0
    bad = tmp_path / "cycle.txt"
    bad.write_text("# merge\ntake=grab\ngrab=take\n")
    with pytest.raises(EditRefused, match="cycle.txt.*chains and cycles"):
        an.parse_map_file(bad)
    bad.write_text("take=grab\ntake=hold\n")
    with pytest.raises(EditRefused, match="mapped twice"):
        an.parse_map_file(bad)
    bad.write_text("take grab\n")
    with pytest.raises(EditRefused, match="cycle.txt:1: expected OLD=NEW"):
        an.parse_map_file(bad)
    with pytest.raises(EditRefused, match="no action classes"):
        an.relabel(ds, {"carry": "pour"}, field="action", reason="x")


# -- versions, tags, diff, revert -------------------------------------------------------------
def test_tags_diff_and_revert(ds, tmp_path):
    assert an.tag(ds, "imported") == 1
    an.edit_clip(ds, f"{V}_1", end=38, base_version=1, reason="a")
    r2 = an.edit_clip(ds, f"{V}_2", command="righthand carry mug", base_version=2, reason="b")
    an.delete_clip(ds, f"{W}_1", base_version=3, reason="c")
    an.add_clip(ds, video_id=W, start=60, end=70, command="wait", reason="d")
    d = an.diff(ds, "imported", an.current_version(ds))
    assert d.added == [f"{W}_3"] and d.removed == [f"{W}_1"]
    assert d.changed == {
        f"{V}_1": {"end_frame": (40, 38)},
        f"{V}_2": {"command": ("righthand carry cup", "righthand carry mug")},
    }
    back = an.diff(ds, an.current_version(ds), "imported")
    assert back.added == [f"{W}_1"] and back.removed == [f"{W}_3"]
    with pytest.raises(Exception, match="never moved"):
        an.tag(ds, "imported", 3)
    # undo one batch
    an.undo_batch(ds, r2.batch_id, reason="oops")
    assert row(ds, f"{V}_2")["command"] == "righthand carry cup"
    # undoing a batch whose field was changed since is refused
    r = an.edit_clip(ds, f"{V}_1", end=37, base_version=an.current_version(ds), reason="e")
    an.edit_clip(ds, f"{V}_1", end=36, base_version=an.current_version(ds), reason="f")
    with pytest.raises(StaleEditError, match="end_frame is 36"):
        an.undo_batch(ds, r.batch_id)
    # revert to the tag == export at the tag, byte for byte
    at_tag = exported(an.versions.at_version(ds, "imported"), tmp_path / "at")
    an.revert(ds, to="imported", reason="start over")
    assert exported(ds, tmp_path / "now") == at_tag
    assert at_tag == {
        "test.txt": (tmp_path / "ann" / "test.txt").read_bytes(),
        "train.txt": (tmp_path / "ann" / "train.txt").read_bytes(),
    }


def test_stale_edit_is_refused_with_both_values(ds):
    base = an.current_version(ds)
    an.edit_clip(ds, f"{V}_2", end=85, base_version=base, actor="bob", reason="bob's fix")
    with pytest.raises(StaleEditError) as e:
        an.edit_clip(ds, f"{V}_2", end=80, base_version=base, actor="ann", reason="ann's fix")
    assert (e.value.yours, e.value.theirs, e.value.field, e.value.changed_by) == (80, 85, "end_frame", "bob")
    assert "85" in str(e.value) and "80" in str(e.value)
    # another clip, same old base: no conflict
    an.edit_clip(ds, f"{V}_1", end=39, base_version=base, actor="ann", reason="other clip")
    # a reviewer who looked before the change is refused too
    with pytest.raises(StaleEditError):
        an.accept(ds, f"{V}_2", base_version=base, actor="rev")
    assert row(ds, f"{V}_2")["end_frame"] == 85
    # the conflict names the field both asked for, not a side effect of the range change
    base, s = an.current_version(ds), row(ds, f"{V}_2")["start_frame"]
    an.edit_clip(ds, f"{V}_2", start=s + 2, base_version=base, actor="bob", reason="later start")
    with pytest.raises(StaleEditError) as e:
        an.edit_clip(ds, f"{V}_2", start=s + 1, base_version=base, actor="ann", reason="mine")
    assert (e.value.field, e.value.yours, e.value.theirs) == ("start_frame", s + 1, s + 2)


def test_compaction_keeps_state_and_log(ds, monkeypatch):
    monkeypatch.setenv("V2C_COMPACT_BYTES", "3000")  # compact after a few edits
    for i in range(12):
        an.edit_clip(ds, f"{V}_2", end=60 + i, base_version=an.current_version(ds), reason=f"n{i}")
    segs = sorted(p.name for p in (ds.root / "log").iterdir())
    assert any(n.startswith("seg-") for n in segs)
    table, version = read_snapshot(ds.root, "clips")
    assert 1 < version <= 13 and row(ds, f"{V}_2")["end_frame"] == 71
    assert [e.new for e in an.history(ds, f"{V}_2") if e.field == "end_frame"] == list(range(60, 72))
    an.compact(ds)
    assert read_snapshot(ds.root, "clips")[1] == 13 and not (ds.root / "log" / "active.jsonl").exists()
    assert row(Dataset.open(ds.root), f"{V}_2")["end_frame"] == 71
    # old versions stay reachable after compaction
    assert [r["end_frame"] for r in an.read_clips(ds, 1).to_pylist() if r["clip_id"] == f"{V}_2"] == [90]


# -- reviews ----------------------------------------------------------------------------------
def test_review_states_queue_and_info(ds):
    an.accept(ds, f"{V}_1", base_version=1, actor="rev")
    an.reject(ds, f"{V}_2", base_version=2, actor="rev", comment="end is late")
    q = an.review_queue(ds)
    assert [it["clip_id"] for it in q][0] == f"{V}_2" and f"{V}_1" not in {it["clip_id"] for it in q}
    an.edit_clip(ds, f"{V}_2", end=80, base_version=an.current_version(ds), actor="ann", reason="fix")
    rv = {r["clip_id"]: r for r in an.read_reviews(ds).to_pylist()}
    assert rv[f"{V}_2"]["status"] == "fixed" and rv[f"{V}_1"]["status"] == "accepted"
    assert [it["clip_id"] for it in an.review_queue(ds, status="accepted")] == [f"{V}_1"]
    p = an.review_progress(ds)
    assert (p["accepted"], p["fixed"], p["unreviewed"], p["reviewed_share"]) == (1, 1, 3, 0.4)
    info = json.loads(run_cli("info", ds.root, "--json", check=True).stdout)
    assert info["review"]["accepted"] == 1 and info["version"] == an.current_version(ds)


# -- CLI -------------------------------------------------------------------------------------
def test_cli_edit_history_diff_tag_export_version(ds, tmp_path):
    p = run_cli("edit", ds.root, f"{V}_2", "--end", "88", "--why", "late", "--actor", "dave", "--json", check=True)
    assert json.loads(p.stdout)["version"] == 2
    run_cli("tag", ds.root, "fixed", check=True)
    run_cli("edit", ds.root, f"{V}_2", "--end", "87", "--why", "later", check=True)
    h = json.loads(run_cli("history", ds.root, f"{V}_2", "--json", check=True).stdout)
    assert [(e["actor"], e["new"]) for e in h if e["field"] == "end_frame"][0] == ("dave", 88)
    d = json.loads(run_cli("diff", ds.root, "fixed", "3", "--json", check=True).stdout)
    assert d["changed"] == {f"{V}_2": {"end_frame": [88, 87]}}
    run_cli("export", ds.root, "--format", "iit-v2c", "--out", tmp_path / "x", "--version", "fixed", check=True)
    assert "40 88\n" in (tmp_path / "x" / "train.txt").read_text()
    bad = run_cli("edit", ds.root, f"{V}_2", "--command", "a\x07b", "--why", "x")
    assert bad.returncode == 1 and "control character" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    stale = run_cli("edit", ds.root, f"{V}_2", "--end", "86", "--why", "x", "--base-version", "2")
    assert stale.returncode == 1 and "changed since version 2" in stale.stderr
    q = json.loads(run_cli("review-queue", ds.root, "--json", check=True).stdout)
    assert len(q) == 5
    for cmd in (
        "edit",
        "add",
        "delete",
        "split-clip",
        "merge-clips",
        "relabel",
        "history",
        "diff",
        "tag",
        "revert",
        "accept",
        "reject",
        "review-queue",
        "compact",
    ):
        assert "Example" in run_cli(cmd, "--help", check=True).stdout


# -- the replay invariant ---------------------------------------------------------------------
_ops = st.lists(
    st.tuples(
        st.sampled_from(
            ["end", "start", "command", "delete", "add", "split", "merge", "accept", "undo", "compact", "tag"]
        ),
        st.integers(0, 10),
        st.integers(0, 200),
    ),
    min_size=1,
    max_size=14,
)


def _apply(ds: Dataset, op: str, i: int, n: int, log: list) -> None:
    clips = sorted(ds.read("clips").to_pylist(), key=lambda r: r["clip_id"])
    if not clips:
        return
    c = clips[i % len(clips)]
    v = an.current_version(ds)
    try:
        if op == "end":
            r = an.edit_clip(ds, c["clip_id"], end=c["start_frame"] + 1 + n, base_version=v, reason="e")
        elif op == "start":
            r = an.edit_clip(ds, c["clip_id"], start=min(n, c["end_frame"] - 1), base_version=v, reason="s")
        elif op == "command":
            r = an.edit_clip(ds, c["clip_id"], command=f"righthand take thing{n % 5}", base_version=v, reason="c")
        elif op == "delete":
            r = an.delete_clip(ds, c["clip_id"], base_version=v, reason="d")
        elif op == "add":
            r = an.add_clip(ds, video_id=c["video_id"], start=n, end=n + 7, command="wait", reason="a")
        elif op == "split":
            r = an.split_clip(
                ds,
                c["clip_id"],
                at=c["start_frame"] + 1 + n % max(1, c["end_frame"] - c["start_frame"] - 1),
                base_version=v,
                reason="p",
            )
        elif op == "merge":
            other = [
                o
                for o in clips
                if o["video_id"] == c["video_id"] and o["split"] == c["split"] and o["clip_id"] != c["clip_id"]
            ]
            if not other:
                return
            r = an.merge_clips(ds, c["clip_id"], other[n % len(other)]["clip_id"], base_version=v, reason="m")
        elif op == "accept":
            r = an.accept(ds, c["clip_id"], base_version=v)
        elif op == "undo":
            if not log:
                return
            r = an.undo_batch(ds, log[n % len(log)])
        elif op == "compact":
            an.compact(ds)
            return
        else:
            an.tag(ds, f"t{v}")
            return
    except (EditRefused, StaleEditError):
        return
    if r.batch_id:
        log.append(r.batch_id)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_ops)
def test_manifests_equal_import_snapshot_plus_replayed_log(ops):
    with tempfile.TemporaryDirectory() as d:
        ds = make_ds(Path(d))
        imported, _ = read_snapshot(ds.root, "clips")
        log: list[str] = []
        for op, i, n in ops:
            _apply(ds, op, i, n, log)
            current = ds.read("clips")
            replayed = apply_events(imported, read_events(ds.root, after=1), "clips")
            key = lambda t: sorted(t.to_pylist(), key=lambda r: r["clip_id"])  # noqa: E731
            assert key(current) == key(replayed)
            assert key(Dataset.open(ds.root).read("clips")) == key(current)
        assert validate_dataset(ds.root).count("error") == 0
        for name in sorted(an.tags(ds)):
            want = exported(an.versions.at_version(ds, name), Path(d) / f"at-{name}")
            an.revert(ds, to=name)
            assert exported(ds, Path(d) / f"rev-{name}") == want


def test_export_at_version_is_read_only_view(ds, tmp_path):
    view = an.versions.at_version(ds, 1)
    with pytest.raises(Exception, match="read-only"):
        view.write("clips", pa.table({}))


def test_writing_reviews_directly_is_logged_as_review_events(ds):
    t = get_schema("reviews").table_from_rows([{"clip_id": f"{V}_1", "status": "accepted", "reviewer": "x"}])
    ds.write("reviews", t)
    ev = an.history(ds, f"{V}_1", since=1)
    assert [e.operation for e in ev] == ["review"] and ev[0].new["status"] == "accepted"
    assert row(ds, f"{V}_1")["end_frame"] == 40  # the clip itself is untouched
    assert an.read_reviews(ds).to_pylist()[0]["status"] == "accepted"
