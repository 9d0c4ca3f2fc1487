"""The three-way, field-level merge of work done against a base version (issue #20)."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from conftest import write_iit
from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotations.importer import import_annotations
from v2c_data.errors import StaleEditError
from v2c_data.journal.snapshot import snapshot_version


@pytest.fixture
def ds(tmp_path):
    write_iit(
        tmp_path / "train.txt",
        [
            ("v_1", 0, 10, "righthand take cup"),
            ("v_2", 10, 20, "righthand pour milk"),
            ("v_3", 20, 30, "righthand stir tea"),
        ],
    )
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    return Dataset.open(tmp_path / "ds")


def with_column(t: pa.Table, name: str, values: list) -> pa.Table:
    i = t.schema.get_field_index(name)
    return t.set_column(i, t.schema.field(name), pa.array(values, t.schema.field(name).type))


def rows(ds: Dataset) -> dict[str, dict]:
    return {r["clip_id"]: r for r in pq.read_table(ds.path("clips")).to_pylist()}


def test_stage_result_merges_with_an_edit_made_meanwhile(ds):
    base, v = ds.read_versioned("clips")
    # meanwhile: a person edits v_1's command and v_2's end frame
    an.edit_clip(ds, "v_1", command="righthand open lid", base_version=v, reason="typo")
    an.edit_clip(ds, "v_2", end=18, base_version=v, reason="late")
    # the stage derived clip_frames for every clip from the base
    ours = with_column(base, "clip_frames", [10, 10, 10])
    done = ds.commit_table(
        "clips",
        ours,
        command="segment",
        base=base,
        base_version=v,
        derived=("clip_frames",),
        inputs=("start_frame", "end_frame"),
    )
    now = rows(ds)
    assert now["v_1"]["command"] == "righthand open lid" and now["v_1"]["clip_frames"] == 10  # both kept
    assert now["v_2"]["end_frame"] == 18 and now["v_2"]["clip_frames"] is None  # input moved: not written
    assert done.merged.recompute == {"v_2"} and now["v_3"]["clip_frames"] == 10
    assert snapshot_version(ds.path("clips")) == done.result.version  # the file is current


def test_derived_field_set_by_someone_else_is_kept_and_other_fields_conflict(ds):
    base, v = ds.read_versioned("clips")
    an.edit_clip(ds, "v_3", command="righthand crack egg", base_version=v, reason="x")
    # a derived field another writer changed keeps their value
    ours = with_column(base, "command", ["righthand take cup", "righthand pour milk", "righthand fry egg"])
    with pytest.raises(StaleEditError) as e:  # command is not derived here: both changed it
        ds.commit_table("clips", ours, command="import", base=base, base_version=v)
    assert (e.value.clip_id, e.value.field, e.value.theirs, e.value.yours) == (
        "v_3",
        "command",
        "righthand crack egg",
        "righthand fry egg",
    )
    assert rows(ds)["v_3"]["command"] == "righthand crack egg"  # nothing of the refused commit written
    done = ds.commit_table("clips", ours, command="relabel", base=base, base_version=v, derived=("command",))
    assert rows(ds)["v_3"]["command"] == "righthand crack egg" and done.merged.kept == [("v_3", "command")]


def test_edit_conflicts_only_on_the_same_field(ds):
    v = an.current_version(ds)
    an.edit_clip(ds, "v_1", end=9, base_version=v, actor="bob", reason="b")
    an.edit_clip(ds, "v_1", command="righthand take mug", base_version=v, actor="ann", reason="other field")
    with pytest.raises(StaleEditError) as e:
        an.edit_clip(ds, "v_1", end=8, base_version=v, actor="ann", reason="same field")
    assert (e.value.field, e.value.theirs, e.value.yours) == ("end_frame", 9, 8)
    an.edit_clip(ds, "v_1", end=9, base_version=v, actor="cy", reason="same value: no conflict")
    assert (rows(ds)["v_1"]["end_frame"], rows(ds)["v_1"]["command"]) == (9, "righthand take mug")


def test_clips_added_since_the_base_are_not_deleted_by_a_stage(ds):
    base, v = ds.read_versioned("clips")
    an.add_clip(ds, video_id="v", start=40, end=50, command="wait", reason="missing")
    ds.commit_table(
        "clips",
        with_column(base, "split", ["test"] * 3),
        command="split",
        base=base,
        base_version=v,
        derived=("split",),
    )
    now = rows(ds)
    assert len(now) == 4 and {now[c]["split"] for c in ("v_1", "v_2", "v_3")} == {"test"}
    added = next(r for c, r in now.items() if c not in ("v_1", "v_2", "v_3"))
    assert added["source_format"] == "annotate" and added["source_file"].startswith("annotate:")
    assert added["source_line"] == v + 1 and added["command"] == "wait"  # who added it, in which version
