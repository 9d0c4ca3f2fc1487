"""An id once in a dataset's log names that clip forever (issue 30 item 1).

A clip made after a delete, a merge, or a split never gets an old id, so it starts with no
review state and no history: on the command line, through the page's create-on-a-gap, in a
split after a merge, in an import of another tool's new region, in any commit (the journal
refuses it), across processes (the deleted ids travel in ``clips.parquet``'s metadata, and a
snapshot written before that is read from the log).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import run_cli, write_iit
from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotate.errors import EditRefused, StaleEditError
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.errors import DatasetError, V2CError
from v2c_data.gaps import create_in_gap
from v2c_data.journal.events import Change
from v2c_data.journal.live import forget, live
from v2c_data.journal.snapshot import META_RETIRED, snapshot_path

V = "P03_cam01_P03_cereals"
RECORDS = [
    (f"{V}_{k}", 20 * (k - 1), 20 * k, cmd)
    for k, cmd in enumerate(
        [
            "righthand take bowl",
            "righthand pour cereals",
            "righthand take milk",
            "righthand pour milk",
            "righthand take spoon",
            "righthand stir cereals",
            "bothhand carry bowl",
        ],
        start=1,
    )
]


def make_ds(root: Path) -> Dataset:
    import_annotations(root / "ds", [write_iit(root / "train.txt", RECORDS)], "iit-v2c")
    return Dataset.open(root / "ds")


def review_of(ds: Dataset, cid: str) -> dict | None:
    rows = [r for r in ds.read("reviews").to_pylist() if r["clip_id"] == cid]
    return rows[0] if rows else None


def ids(ds: Dataset) -> set[str]:
    return set(ds.read("clips").column("clip_id").to_pylist())


def test_the_issue_probe_on_the_command_line(tmp_path):
    """reject, delete, add: the new clip is not the deleted one, in reviews or in history."""
    ds = make_ds(tmp_path)
    old = f"{V}_6"
    run_cli("reject", ds.root, old, "--comment", "wrong boundaries", "--actor", "reviewer1", check=True)
    run_cli("delete", ds.root, old, "--why", "bad", "--actor", "annotator1", check=True)
    p = run_cli(
        "add",
        ds.root,
        "--video",
        V,
        "--start",
        "100",
        "--end",
        "120",
        "--command",
        "righthand take cup",
        "--why",
        "new",
        "--actor",
        "annotator1",
        check=True,
    )
    forget()
    new = sorted(ids(ds) - {r[0] for r in RECORDS})
    assert new == [f"{V}_8"] and new[0] in p.stdout
    assert review_of(ds, new[0]) is None or review_of(ds, new[0])["status"] == "unreviewed"
    history = json.loads(run_cli("history", ds.root, new[0], "--json", check=True).stdout)
    assert {e["batch_id"] for e in history} == {history[0]["batch_id"]}  # its own creation only
    assert all(e["actor"] == "annotator1" for e in history)
    # the old clip's history is still its own
    old_history = json.loads(run_cli("history", ds.root, old, "--json", check=True).stdout)
    assert any(e.get("new") == "rejected" for e in old_history) and old_history[-1]["operation"] == "delete"
    # naming the deleted id explicitly is refused, with the way out
    p = run_cli(
        "add",
        ds.root,
        "--video",
        V,
        "--start",
        "150",
        "--end",
        "160",
        "--command",
        "wait",
        "--clip-id",
        old,
        "--why",
        "again",
    )
    assert p.returncode != 0 and "never reused" in p.stderr + p.stdout and "Traceback" not in p.stderr


def test_create_on_a_gap_split_and_merge_take_fresh_ids(tmp_path):
    ds = make_ds(tmp_path)
    an.reject(ds, f"{V}_7", base_version=an.current_version(ds), actor="rita")
    an.delete_clip(ds, f"{V}_7", base_version=an.current_version(ds), reason="bad")
    r = create_in_gap(ds, video_id=V, start=120, end=140, command="wait", base_version=an.current_version(ds))
    assert r.clip_ids == [f"{V}_8"] and review_of(ds, f"{V}_8") is None
    # merge _5 into _4 (deletes _5), then split _4: the new half is _9, not _5
    an.merge_clips(ds, f"{V}_4", f"{V}_5", base_version=an.current_version(ds), reason="one")
    r = an.split_clip(ds, f"{V}_4", at=70, base_version=an.current_version(ds), reason="two")
    assert set(r.clip_ids) == {f"{V}_4", f"{V}_9"}
    assert {e.clip_id for e in an.history(ds, f"{V}_9")} == {f"{V}_9"} and len(
        {e.batch_id for e in an.history(ds, f"{V}_9")}
    ) == 1
    # undoing the delete brings the same clip back, under its own id, with its history; not while
    # the clip made on its frames since is there (an undo keeps the clip rules, as an edit does)
    batch = [e for e in an.history(ds, f"{V}_7") if e.kind == "delete"][0].batch_id
    with pytest.raises(an.EditRefused, match="overlap"):
        an.undo_batch(ds, batch, reason="was fine")
    an.delete_clip(ds, f"{V}_8", base_version=an.current_version(ds), reason="made on the wrong frames")
    an.undo_batch(ds, batch, reason="was fine")
    assert f"{V}_7" in ids(ds) and review_of(ds, f"{V}_7")["status"] == "rejected"


def test_the_journal_refuses_a_used_id_on_any_path(tmp_path):
    ds = make_ds(tmp_path)
    an.delete_clip(ds, f"{V}_3", base_version=an.current_version(ds), reason="x")
    row = {
        **[r for r in an.versions.at_version(ds, 1).read("clips").to_pylist() if r["clip_id"] == f"{V}_3"][0],
        "start_frame": 150,
        "end_frame": 160,
    }
    with pytest.raises(DatasetError, match="never reused"):
        ds.commit([Change(f"{V}_3", "create", None, None, row)], command="add", actor="x", reason="x")
    # a whole-table write (an import, a bulk edit) cannot bring it back either
    t = ds.read("clips")
    from v2c_data.schemas import get_schema

    with pytest.raises(DatasetError, match="never reused"):
        ds.commit_table("clips", get_schema("clips").table_from_rows(t.to_pylist() + [row]), command="relabel")


def test_deleted_ids_survive_a_restart_and_old_snapshots_read_them_from_the_log(tmp_path):
    ds = make_ds(tmp_path)
    an.delete_clip(ds, f"{V}_7", base_version=an.current_version(ds), reason="x")
    meta = pq.read_schema(snapshot_path(ds.root, "clips")).metadata
    assert json.loads(meta[META_RETIRED]) == [f"{V}_7"]
    forget()
    assert live(ds.root).fresh_clip_ids(V) == [f"{V}_8"]
    # a snapshot written before deleted ids were recorded: they come from the log
    t = pq.read_table(snapshot_path(ds.root, "clips"))
    pq.write_table(
        t.replace_schema_metadata({k: v for k, v in meta.items() if k != META_RETIRED}), snapshot_path(ds.root, "clips")
    )
    forget()
    assert live(ds.root).retired == {f"{V}_7"} and live(ds.root).fresh_clip_ids(V) == [f"{V}_8"]


def test_an_import_gives_another_tools_new_region_a_fresh_id_and_does_not_revive_a_deleted_clip(tmp_path):
    """A Label Studio round trip: the region added there is a new clip, never the deleted one."""
    ds = make_ds(tmp_path)
    out = tmp_path / "ls"
    export_dataset(ds, "label-studio", out)
    path = next(out.rglob("*.json"))
    tasks = json.loads(path.read_text())
    pred = tasks[0].get("annotations") or tasks[0]["predictions"]
    results = pred[0]["result"]
    # a region drawn in Label Studio: its own id, new frames, the command typed in
    fresh = [json.loads(json.dumps(r)) for r in results if r["id"] == f"{V}_7"]
    assert fresh, "the export carries clip ids as region ids"
    for r in fresh:
        r["id"] = "Xy12abC"
        if "ranges" in r["value"]:
            r["value"]["ranges"] = [{"start": 141, "end": 150}]
        if "text" in r["value"]:
            r["value"]["text"] = ["righthand put bowl"]
        r["value"].pop("start", None), r["value"].pop("end", None)
        if "timelinelabels" not in r["value"] and "start" in json.dumps(results[0]["value"]):
            r["value"]["start"], r["value"]["end"] = 141 / 15, 150 / 15
    results.extend(fresh)
    path.write_text(json.dumps(tasks))
    an.delete_clip(ds, f"{V}_7", base_version=an.current_version(ds), reason="bad")
    r = import_annotations(ds, [path], "label-studio", fps=15)
    assert f"{V}_7" not in ids(ds) and r.deleted == [f"{V}_7"]
    new = ids(ds) - {c for c, *_ in RECORDS}
    assert len(new) == 1 and new != {f"{V}_7"}, new
    assert [x for x in ds.read("clips").to_pylist() if x["clip_id"] in new][0]["command"] == "righthand put bowl"
    # importing the same file again changes nothing
    again = import_annotations(ds, [path], "label-studio", fps=15)
    assert again.added == 0 and ids(ds) - {c for c, *_ in RECORDS} == new


# -- random sequences --------------------------------------------------------------------------------
_ops = st.lists(
    st.tuples(
        st.sampled_from(["add", "delete", "split", "merge", "undo", "create", "reject"]),
        st.integers(0, 20),
        st.integers(0, 200),
    ),
    min_size=1,
    max_size=16,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_ops)
def test_random_edits_never_reuse_an_id_nor_hand_over_review_state_or_history(ops):
    with tempfile.TemporaryDirectory() as d:
        ds = make_ds(Path(d))
        ever = set(ids(ds))
        batches: list[str] = []
        for op, i, n in ops:
            clips = sorted(ds.read("clips").to_pylist(), key=lambda r: r["clip_id"])
            before = set(ids(ds))
            v = an.current_version(ds)
            c = clips[i % len(clips)] if clips else None
            try:
                if op == "add":
                    r = an.add_clip(ds, video_id=V, start=200 + n, end=205 + n, command="wait", reason="a")
                elif op == "create":
                    r = create_in_gap(ds, video_id=V, start=400 + n, end=402 + n, command="wait", base_version=v)
                elif c is None:
                    continue
                elif op == "delete":
                    r = an.delete_clip(ds, c["clip_id"], base_version=v, reason="d")
                elif op == "reject":
                    r = an.reject(ds, c["clip_id"], base_version=v, actor="rita")
                elif op == "split":
                    if c["end_frame"] - c["start_frame"] < 2:
                        continue
                    r = an.split_clip(ds, c["clip_id"], at=c["start_frame"] + 1, base_version=v, reason="s")
                elif op == "merge":
                    nxt = [o for o in clips if o["start_frame"] == c["end_frame"] and o["split"] == c["split"]]
                    if not nxt:
                        continue
                    r = an.merge_clips(ds, c["clip_id"], nxt[0]["clip_id"], base_version=v, reason="m")
                else:
                    if not batches:
                        continue
                    r = an.undo_batch(ds, batches[n % len(batches)], reason="u")
            except (EditRefused, StaleEditError, V2CError):
                continue
            if r.batch_id:
                batches.append(r.batch_id)
            made = ids(ds) - before
            if op != "undo":  # an undo of a delete brings that very clip back; nothing else may reuse
                assert not made & ever, (op, made & ever)
                for cid in made:
                    assert review_of(ds, cid) is None or review_of(ds, cid)["status"] == "unreviewed", cid
                    assert {e.batch_id for e in an.history(ds, cid)} == {r.batch_id}, cid
            ever |= made
