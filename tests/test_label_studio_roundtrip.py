"""Label Studio round trip into the same dataset (issue #30, point 8): a label-only change made in
Label Studio comes back on import (refused with what differs, applied as audited edits with
--update), a JSON_MIN export is named with what it lacks, and refusals name the task and the
region rather than ``tasks.json:1``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.actions.tag import action_ids
from v2c_data.annotations import parse_file
from v2c_data.annotations.export import export_dataset
from v2c_data.annotate.imports import import_with_updates
from v2c_data.annotations.importer import import_annotations
from v2c_data.errors import AnnotationError
from v2c_data.synthetic.features import make_command_dataset

from conftest import run_cli


@pytest.fixture
def ls(tmp_path) -> tuple[Dataset, Path, list]:
    """A tagged dataset, its Label Studio export, and the export's tasks."""
    ds = make_command_dataset(tmp_path / "ds", n_train=16, n_test=6, seed=5, videos=3)
    files = export_dataset(ds, "label-studio", tmp_path / "out")
    path = next(f for f in files if f.suffix == ".json")
    return ds, path, json.loads(path.read_text())


def _regions(tasks: list, kind: str) -> list[tuple[int, dict]]:
    return [(i, r) for i, t in enumerate(tasks, start=1) for r in t["predictions"][0]["result"] if r["type"] == kind]


def _row(ds: Dataset, cid: str) -> dict:
    return next(r for r in Dataset.open(ds.root).read("clips").to_pylist() if r["clip_id"] == cid)


def _relabel_one(ds: Dataset, tasks: list) -> tuple[int, str, str, str]:
    """Give one region another action class (command unchanged); (task, clip, old, new)."""
    classes = sorted(action_ids(ds))
    for i, r in _regions(tasks, "timelinelabels"):
        old = r["value"]["timelinelabels"][0]
        new = next(c for c in classes if c != old)
        r["value"]["timelinelabels"] = [new]
        return i, r["id"], old, new
    raise AssertionError("no region")


def test_a_label_only_change_is_refused_naming_task_region_and_field_then_applied_with_update(ls, tmp_path):
    ds, path, tasks = ls
    task, cid, old, new = _relabel_one(ds, tasks)
    assert _row(ds, cid)["action"] == old
    path.write_text(json.dumps(tasks))
    before = an.current_version(ds)
    with pytest.raises(AnnotationError) as e:
        import_annotations(ds, [path], "label-studio")
    msg = str(e.value)
    assert f"task {task}" in msg and f"region {cid}" in msg and f"action: {old!r} vs {new!r}" in msg, msg
    assert "--update" in msg and "tasks.json:1" not in msg, msg
    assert an.current_version(ds) == before and _row(ds, cid)["action"] == old  # nothing written

    p = run_cli(
        "import",
        ds.root,
        "--format",
        "label-studio",
        path,
        "--update",
        "--actor",
        "alice",
        "--why",
        "relabelled in Label Studio",
    )
    assert p.returncode == 0, p.stderr
    assert "1 updated" in p.stdout, p.stdout
    row = _row(ds, cid)
    assert row["action"] == new and row["action_id"] == action_ids(ds)[new]
    ev = [e for e in an.history(ds, cid) if e.field == "action"]
    assert ev and ev[-1].actor == "alice" and ev[-1].old == old and ev[-1].new == new
    # the same file again: nothing left to change
    again = import_with_updates(ds, [path], "label-studio")
    assert again.updated == 0 and again.added == 0


def test_update_applies_frames_command_and_split_and_checks_them_as_edit_does(ls, tmp_path):
    ds, path, tasks = ls
    text = _regions(tasks, "textarea")
    _, first = text[0]
    cid = first["id"]
    first["value"]["text"] = ["lefthand stir pot"]
    for _, r in _regions(tasks, "choices"):
        if r["id"] == cid:
            r["value"]["choices"] = ["test" if _row(ds, cid)["split"] == "train" else "train"]
    row = _row(ds, cid)
    for _, r in _regions(tasks, "timelinelabels"):
        if r["id"] == cid:
            r["value"]["ranges"] = [{"start": row["start_frame"] + 2, "end": row["end_frame"] - 1}]
    path.write_text(json.dumps(tasks))
    r = import_with_updates(ds, [path], "label-studio", actor="bob", reason="fixed in LS")
    assert r.updated == 1
    new = _row(ds, cid)
    assert (new["start_frame"], new["end_frame"]) == (row["start_frame"] + 1, row["end_frame"] - 1)
    assert new["command"] == "lefthand stir pot" and new["split"] != row["split"]
    assert {e.actor for e in an.history(ds, cid) if e.command == "import" and e.operation == "update"} == {"bob"}

    # a change edit would refuse (overlap with a neighbour) is refused, naming the task and region
    tasks = json.loads(path.read_text())
    same_video = [(i, r) for i, r in _regions(tasks, "timelinelabels")]
    (ti, a), (_, b) = next(((x, y) for x, y in zip(same_video, same_video[1:]) if x[0] == y[0]))
    a["value"]["ranges"] = [{"start": a["value"]["ranges"][0]["start"], "end": b["value"]["ranges"][0]["end"] + 3}]
    path.write_text(json.dumps(tasks))
    v = an.current_version(ds)
    with pytest.raises(AnnotationError) as e:
        import_with_updates(ds, [path], "label-studio")
    assert f"task {ti}" in str(e.value) and f"region {a['id']}" in str(e.value) and "overlap" in str(e.value)
    assert an.current_version(ds) == v


def test_an_unknown_label_is_refused_with_update_and_a_new_region_keeps_a_known_one(ls, tmp_path):
    ds, path, tasks = ls
    _, r = _regions(tasks, "timelinelabels")[0]
    r["value"]["timelinelabels"] = ["juggle"]
    path.write_text(json.dumps(tasks))
    with pytest.raises(AnnotationError, match=r"region .*unknown action class 'juggle'"):
        import_with_updates(ds, [path], "label-studio")
    # a region drawn in Label Studio with a class of ours: the new clip has that class
    tasks = json.loads(path.read_text())
    res = tasks[0]["predictions"][0]["result"]
    last = max(x["value"]["ranges"][0]["end"] for x in res if x["type"] == "timelinelabels")
    known = sorted(action_ids(ds))[0]
    res[:] = [x for x in res if x["id"] != r["id"]] + [
        {
            "id": "LSnew1",
            "from_name": "action",
            "to_name": "video",
            "type": "timelinelabels",
            "value": {"ranges": [{"start": last + 1, "end": last + 9}], "timelinelabels": [known]},
        },
        {
            "id": "LSnew1",
            "from_name": "command",
            "to_name": "video",
            "type": "textarea",
            "value": {"text": ["righthand take knife"]},
        },
    ]
    path.write_text(json.dumps(tasks))
    out = import_annotations(ds, [path], "label-studio")
    assert out.added == 1
    added = [x for x in Dataset.open(ds.root).read("clips").to_pylist() if x["command"] == "righthand take knife"]
    assert [(x["action"], x["action_id"]) for x in added] == [(known, action_ids(ds)[known])]


def test_a_json_min_export_is_named_with_what_it_lacks(tmp_path):
    rows = [
        {
            "video": "/data/upload/1/P03_cam01_P03_coffee.mp4",
            "id": 7,
            "annotator": 1,
            "annotation_id": 3,
            "created_at": "2026-01-01T00:00:00Z",
            "lead_time": 4.2,
            "action": [{"ranges": [{"start": 1, "end": 30}], "timelinelabels": ["take"]}],
            "command": "righthand take cup",
        }
    ]
    p = tmp_path / "min.json"
    p.write_text(json.dumps(rows))
    probs = parse_file(p, "label-studio").problems
    assert len(probs) == 1 and "JSON_MIN" in probs[0][1] and "export the project as JSON" in probs[0][1], probs
    assert "no 'data' object" not in probs[0][1]
    r = run_cli("import", tmp_path / "ds", "--format", "label-studio", p)
    assert r.returncode != 0 and "JSON_MIN" in r.stderr and "min.json" in r.stderr
    # JSON_MIN of tasks nobody annotated: the data fields alone
    p.write_text(json.dumps([{"id": 8, "video": "/data/upload/1/P03_cam01_P03_coffee.mp4", "fps": 15}]))
    assert "JSON_MIN" in parse_file(p, "label-studio").problems[0][1]
    # a task that merely lacks data (not JSON_MIN) keeps the precise message
    p.write_text(json.dumps([{"id": 1, "predictions": []}]))
    assert "no 'data' object" in parse_file(p, "label-studio").problems[0][1]


def test_a_bad_region_names_task_and_region_not_a_line(ls, tmp_path):
    ds, path, tasks = ls
    i, r = _regions(tasks, "timelinelabels")[1]
    r["value"]["ranges"] = [{"start": 0, "end": 5}]
    path.write_text(json.dumps(tasks))
    with pytest.raises(AnnotationError) as e:
        import_annotations(tmp_path / "other", [path], "label-studio")
    msg = str(e.value)
    assert f"task {i}" in msg and f"region {r['id']}" in msg and "tasks.json:1" not in msg, msg
