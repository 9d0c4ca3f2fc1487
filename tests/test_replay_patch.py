"""Replaying events one write at a time (a server's path: cells patched by slicing, row
positions from the view's index, new rows as chunks of their own) gives exactly the table
that one bulk replay gives (the copy path), and a view's cached rows never go stale."""

from __future__ import annotations

import random

import pyarrow as pa

from v2c_data import annotate as an
from v2c_data.annotations.importer import import_annotations
from v2c_data.journal import replay
from v2c_data.journal.events import Event
from v2c_data.journal.live import forget, live
from v2c_data.journal.snapshot import read_snapshot
from v2c_data.schemas import get_schema


def _event(seq: int, clip_id: str, field: str | None, new, *, operation: str = "update", old=None) -> Event:
    return Event(f"e{seq}", seq, "t", "a", "0", f"b{seq}", seq, "edit", clip_id, operation, field, old, new, 0, None)


SOURCE = {"source_format": "iit-v2c", "source_file": "train.txt", "source_line": 1}


def _rows(n: int) -> list[dict]:
    return [
        {
            "clip_id": f"v_{i}",
            "video_id": "v",
            "start_frame": i * 10,
            "end_frame": i * 10 + 10,
            "command": "wait",
            **SOURCE,
        }
        for i in range(1, n + 1)
    ]


def _random_events(rng: random.Random, n_rows: int, n: int) -> list[Event]:
    ids = [f"v_{i}" for i in range(1, n_rows + 1)]
    out, seq = [], 0
    for _ in range(n):
        seq += 1
        k = rng.random()
        if k < 0.08 and ids:  # delete
            cid = ids.pop(rng.randrange(len(ids)))
            out.append(_event(seq, cid, None, None, operation="delete", old={"clip_id": cid}))
        elif k < 0.16:  # create
            cid = f"v_{1000 + seq}"
            ids.append(cid)
            row = {
                "clip_id": cid,
                "video_id": "v",
                "start_frame": 5000 + seq,
                "end_frame": 5001 + seq,
                "command": "go",
                **SOURCE,
            }
            out.append(_event(seq, cid, None, row, operation="create"))
        elif ids:
            cid = rng.choice(ids)
            field = rng.choice(["command", "end_frame", "verb"])
            value = {"command": f"take lid {seq}", "end_frame": 9000 + seq, "verb": rng.choice([None, "take"])}[field]
            out.append(_event(seq, cid, field, value))
    return out


def test_one_write_at_a_time_with_the_index_equals_one_bulk_replay():
    sch = get_schema("clips")
    for seed in range(6):
        rng = random.Random(seed)
        base = sch.table_from_rows(_rows(30))
        events = _random_events(rng, 30, 400)
        bulk = replay.apply_events(base, events, "clips")
        step, index = base, None
        for e in events:
            index = {c: i for i, c in enumerate(step.column(0).to_pylist())} if rng.random() < 0.7 else None
            step = replay.apply_events(step, [e], "clips", index=index)
        assert step.to_pylist() == bulk.to_pylist()
        assert step.schema == bulk.schema
        # the slices never pile up past the bound: a column is copied into one chunk again
        assert max(step.column(i).num_chunks for i in range(step.num_columns)) <= replay.MAX_CHUNKS + 1


def test_a_patched_cell_is_written_where_the_index_says_and_nowhere_else():
    sch = get_schema("clips")
    t = sch.table_from_rows(_rows(5))
    index = {f"v_{i}": i - 1 for i in range(1, 6)}
    out = replay.apply_events(t, [_event(1, "v_3", "command", "open lid")], "clips", index=index)
    assert out.column("command").to_pylist() == ["wait", "wait", "open lid", "wait", "wait"]
    assert t.column("command").to_pylist() == ["wait"] * 5  # the table it was given is unchanged


def test_patching_by_slices_keeps_the_column_type_and_nulls():
    col = pa.chunked_array([pa.array(["a", None, "c", "d"])])
    got = replay._patched(col, [0, 3], pa.array([None, "z"]))
    assert got.to_pylist() == [None, None, "c", "z"] and got.type == pa.string()


def test_a_views_cached_row_follows_every_write_and_is_the_callers_to_change(tmp_path):
    (tmp_path / "train.txt").write_text("".join(f"v_{k}\n{k * 10} {k * 10 + 10}\nwait\n\n" for k in range(1, 6)))
    import_annotations(tmp_path / "ds", [tmp_path / "train.txt"], "iit-v2c")
    ds = tmp_path / "ds"
    forget()
    lv = live(ds)
    row = lv.row("v_2")
    row["command"] = "scribbled on by the caller"
    assert lv.row("v_2")["command"] == "wait"  # a copy was handed out
    an.edit_clip(ds, "v_2", command="open lid", base_version=an.current_version(ds), reason="r")
    assert live(ds).row("v_2")["command"] == "open lid"  # the cached row was dropped by the write
    an.edit_clip(ds, "v_2", end=25, base_version=an.current_version(ds), reason="r")
    assert live(ds).row("v_2")["end_frame"] == 25
    an.delete_clip(ds, "v_2", base_version=an.current_version(ds), reason="r")
    assert live(ds).row("v_2") is None
    # and what the view holds is what a fresh reader replays from the files
    fresh_table, _ = read_snapshot(ds, "clips")
    fresh = replay.apply_events(fresh_table, an.history(ds, since=0), "clips")
    assert sorted(live(ds).table().to_pylist(), key=lambda r: r["clip_id"]) == sorted(
        fresh.to_pylist(), key=lambda r: r["clip_id"]
    )
    forget()
