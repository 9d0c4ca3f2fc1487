"""ClipRecord: the typed clips.parquet row matches schemas/clips.json and round-trips through Parquet."""

from __future__ import annotations

import dataclasses

import pytest

from v2c_data import Dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.records import ClipRecord
from v2c_data.schemas import get_schema


def test_fields_are_the_schema_columns_in_order():
    assert list(ClipRecord.columns()) == get_schema("clips").names
    # a field without a default is exactly a column clips.parquet never leaves empty, or an importer's
    importer_fills = {"clip_index", "person", "camera", "activity", "split", "released_split"}
    no_default = {f.name for f in dataclasses.fields(ClipRecord) if f.default is dataclasses.MISSING}
    assert no_default == {c.name for c in get_schema("clips").columns if not c.nullable} | importer_fills


def test_rows_round_trip_through_parquet(tmp_path, iit_files):
    import_annotations(tmp_path / "ds", iit_files, "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")
    rows = ds.read("clips").to_pylist()
    recs = [ClipRecord.from_row(r) for r in rows]
    assert [r.to_row() for r in recs] == rows
    assert recs[0].where == f"train.txt:{recs[0].source_line}" and recs[0].person == "P03"
    ds.write("clips", get_schema("clips").table_from_rows([dataclasses.replace(r, verb="x").to_row() for r in recs]))
    assert {r["verb"] for r in ds.read("clips").to_pylist()} == {"x"}
    with pytest.raises(KeyError):
        ClipRecord.from_row({"clip_id": "v_1"})  # a required column is missing
    clamped = dataclasses.replace(recs[0], end_frame=recs[0].end_frame - 5, end_frame_original=recs[0].end_frame)
    assert clamped.annotated_end == recs[0].end_frame
