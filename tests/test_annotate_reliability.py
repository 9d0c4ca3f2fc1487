"""Annotation log under stress: concurrent writers, SIGKILL during edits, relabel, compaction."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotate.bulk import commit_clips
from v2c_data.annotations.validate import validate_dataset
from v2c_data.schemas import get_schema

WORKER = r"""
import os, sys
from v2c_data import Dataset, annotate as an
ds = Dataset.open(sys.argv[1]); clips = sys.argv[2].split(","); n = int(sys.argv[3]); mode = sys.argv[4]
off = int(sys.argv[5])
print("READY", flush=True)
for i in range(n):
    cid = clips[i % len(clips)]
    if mode == "mixed" and i % 7 == 3:
        r = an.relabel(ds, {f"righthand take thing{i % 3}": f"righthand take thing{(i + 1) % 3}"}, reason=f"r{i}")
        print("RELABEL", r.version, flush=True)
        continue
    if mode == "mixed" and i % 11 == 5:
        an.compact(ds)
        continue
    end = 10 + (i * 7 + off * 13) % 41
    r = an.edit_clip(ds, cid, end=end, base_version=an.current_version(ds), actor=f"w{os.getpid()}", reason=f"e{i}")
    if r.events:  # an edit to the value the clip already has changes nothing and has no version
        print("ACK", r.version, cid, end, flush=True)
"""


def _dataset(root: Path, n: int = 3000) -> Dataset:
    ds = Dataset.create(root)
    rows = [
        {
            "clip_id": f"P03_cam01_P03_coffee_{k}",
            "video_id": "P03_cam01_P03_coffee",
            "start_frame": 0,
            "end_frame": 60,
            "command": f"righthand take thing{k % 3}",
            "split": "train",
            "source_format": "csv",
            "source_file": "a.csv",
            "source_line": k + 1,
        }
        for k in range(1, n + 1)
    ]
    commit_clips(ds, get_schema("clips").table_from_rows(rows), command="import")
    return ds


def _worker(
    root: Path, clips: list[str], n: int, mode: str = "edit", env: dict | None = None, offset: int = 0
) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", WORKER, str(root), ",".join(clips), str(n), mode, str(offset)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **(env or {})},
    )


def _acks(out: str) -> list[tuple[int, str, int]]:
    """The acknowledgements a worker printed whole (a SIGKILL can cut its last line short:
    that edit was committed but never acknowledged, so it is not counted)."""
    lines = out.split("\n")[:-1]  # the text after the last newline is not a whole line
    return [
        (int(f[1]), f[2], int(f[3]))
        for f in (ln.split() for ln in lines)
        if len(f) == 4 and f[0] == "ACK" and f[1].isdigit() and f[3].isdigit()
    ]


def test_two_processes_editing_different_clips_both_succeed(tmp_path):
    ds = _dataset(tmp_path / "ds", n=50)
    a = _worker(ds.root, ["P03_cam01_P03_coffee_1"], 15)
    b = _worker(ds.root, ["P03_cam01_P03_coffee_2"], 15)
    outs = [p.communicate(timeout=120) for p in (a, b)]
    assert a.returncode == 0 and b.returncode == 0, outs
    acks = _acks(outs[0][0]) + _acks(outs[1][0])
    assert len(acks) == 30 and sorted(v for v, _, _ in acks) == list(range(2, 32))  # no version given twice
    assert an.current_version(ds) == 31
    edits = [e for e in an.history(ds) if e.command == "edit"]
    assert len(edits) == 30 and len({e.seq for e in an.history(ds)}) == len(an.history(ds))
    assert validate_dataset(ds.root).ok()


def _check_after_kill(ds_root: Path, acked: list[tuple[int, str, int]]) -> None:
    ds = Dataset.open(ds_root)  # opens
    rep = validate_dataset(ds_root)
    assert rep.ok(), [p.message for p in rep.problems if p.level == "error"]
    by_version = {e.version: e for e in an.history(ds) if e.command == "edit"}
    for v, cid, end in acked:  # every acknowledged edit is in the log, exactly as acknowledged
        assert v in by_version and (by_version[v].clip_id, by_version[v].new) == (cid, end), v
    rows = {r["clip_id"]: r for r in ds.read("clips").to_pylist()}
    last: dict[str, tuple[int, int]] = {}
    for e in an.history(ds):
        if e.field == "end_frame":
            last[e.clip_id] = (e.version, e.new)
    for cid, (_, end) in last.items():
        assert rows[cid]["end_frame"] == end
    versions = [e.version for e in an.history(ds)]
    assert sorted(set(versions)) == list(range(1, an.current_version(ds) + 1))


def test_sigkill_during_edits_relabel_and_compaction_loses_no_acknowledged_edit(tmp_path):
    ds = _dataset(tmp_path / "ds")
    rng = random.Random(12)
    acked: list[tuple[int, str, int]] = []
    clips = [f"P03_cam01_P03_coffee_{k}" for k in (1, 2, 3, 500, 2999)]
    for round_ in range(6):
        # a small compaction limit: compaction runs (and is killed) often
        p = _worker(ds.root, clips, 400, mode="mixed", env={"V2C_COMPACT_BYTES": "4000"}, offset=round_)
        assert p.stdout.readline().strip() == "READY"
        time.sleep(0.1 + rng.random() * 1.0)  # then kill it at a random moment
        p.send_signal(signal.SIGKILL)
        out, _ = p.communicate(timeout=60)
        acked += _acks(out)
        _check_after_kill(ds.root, acked)
    assert len(acked) > 10  # the workers really did work between kills
    # a fresh writer continues normally on the repaired log
    r = an.edit_clip(ds, clips[0], end=33, base_version=an.current_version(ds), reason="after the storm")
    assert r.version == an.current_version(ds)
    _check_after_kill(ds.root, acked + [(r.version, clips[0], 33)])
