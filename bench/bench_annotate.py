"""Annotation storage at scale (issues #12, #20): edits end to end, readers, history, diff.

Builds datasets of N clips (25 per video) through the real import path (one bulk batch in
the log, then the snapshot file) and measures, per size in ``--sizes``:

- ``edit``: ``edit_clip`` in a running process, **end to end with the file current**: when
  it returns, ``clips.parquet`` holds the edit (checked: the file's version is the edit's
  version after every edit — the outside reader's staleness, want 0);
- ``read``: the current clips in a fresh process view (``Dataset.read``) and with pandas
  straight from the file;
- ``history`` of one clip and the ``diff`` between the import version and the head;
- ``cli``: one ``v2c-data edit`` process end to end, and apart: the process start-up
  (``v2c-data --help``), the tagger's load (spaCy), reading and writing the snapshot at N
  (what of a CLI edit grows with the dataset).

``--formats`` adds the same workload on a Delta Lake table (``deltalake``; change data feed
on, for history and diff); ``--during-segment`` measures edits made from this process while
``segment --write-clips`` runs in another.

Run:  python bench/bench_annotate.py [--sizes 11000,100000,1000000] [--edits 50] [--formats]
                                     [--during-segment]
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute  # noqa: F401  (pa.compute)
import pyarrow.parquet as pq

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.journal.commit import _COALESCING, coalesce_snapshot_writes
from v2c_data.journal.live import forget
from v2c_data.journal.snapshot import snapshot_version
from v2c_data.parquet import write_parquet_checked
from v2c_data.schemas import get_schema

VERBS = ["take", "carry", "pour", "stir", "put", "open", "close", "cut", "crack", "fry", "spread", "wait"]
OBJS = ["cup", "milk", "spatula", "pan", "egg", "bowl", "knife", "bread", "butter", "tea", "sugar", "lid"]


def build_table(n: int, seed: int = 0) -> pa.Table:
    """N Breakfast-style clips, 25 per video, tiling each video with shared boundaries."""
    rng = np.random.default_rng(seed)
    per = 25
    k = np.arange(n) % per + 1
    v = np.arange(n) // per
    lengths = rng.integers(2, 120, n)
    starts = np.zeros(n, np.int64)
    ends = np.zeros(n, np.int64)
    for i in range(0, n, per):  # cumulative boundaries per video
        c = np.cumsum(lengths[i:i + per])
        ends[i:i + per] = c
        starts[i:i + per] = c - lengths[i:i + per]
    person = np.array([f"P{3 + p % 52:02d}" for p in range(52)])[v % 52]
    vids = np.char.add(np.char.add(np.char.add(person, "_cam01_"), person), np.char.add("_coffee", v.astype(str)))
    cids = np.char.add(np.char.add(vids, "_"), k.astype(str))
    cmds = np.char.add(np.char.add("righthand ", np.array(VERBS)[rng.integers(0, len(VERBS), n)]),
                       np.char.add(" ", np.array(OBJS)[rng.integers(0, len(OBJS), n)]))
    split = np.where(rng.random(n) < 0.7, "train", "test")
    cols = {
        "clip_id": pa.array(cids.tolist(), pa.string()), "video_id": pa.array(vids.tolist(), pa.string()),
        "clip_index": pa.array(k, pa.int32()), "person": pa.array(person.tolist(), pa.string()),
        "camera": pa.array(["cam01"] * n, pa.string()), "activity": pa.array(["coffee"] * n, pa.string()),
        "start_frame": pa.array(starts), "end_frame": pa.array(ends), "command": pa.array(cmds.tolist(), pa.string()),
        "split": pa.array(split.tolist(), pa.string()), "released_split": pa.array(split.tolist(), pa.string()),
        "source_format": pa.array(["iit-v2c"] * n, pa.string()),
        "source_file": pa.array(np.char.add(split, ".txt").tolist(), pa.string()),
        "source_line": pa.array(np.arange(n, dtype=np.int64) * 4 + 1),
    }
    return get_schema("clips").conform(pa.table(cols))


def timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def median_of(f, k: int = 3) -> float:
    return statistics.median(timed(f) for _ in range(k))


def edit_plan(table: pa.Table, edits: int, seed: int) -> list[tuple[str, int]]:
    """(clip id, new end frame) for ``edits`` random clips (an end inside the clip: always valid)."""
    rng = np.random.default_rng(seed)
    ids = table.column("clip_id").to_pylist()
    starts, ends = table.column("start_frame").to_numpy(), table.column("end_frame").to_numpy()
    out = []
    for j, i in enumerate(rng.integers(0, table.num_rows, edits)):
        span = max(1, int(ends[i] - starts[i]))
        out.append((ids[i], int(starts[i] + 1 + (span + j) % span)))
    return out


def bench_journal(d: Path, table: pa.Table, edits: int, seed: int) -> dict[str, float]:
    """The library on one size: import, edits end to end (file current), reads, history, diff."""
    n = table.num_rows
    ds = Dataset.create(d / "ds")
    out = {"import_s": timed(lambda: an.commit_clips(ds, table, command="import"))}
    plan = edit_plan(table, edits, seed)
    lat, stale = [], 0
    forget()
    for cid, end in plan:
        t = time.perf_counter()
        r = an.edit_clip(ds, cid, end=end, base_version=an.current_version(ds), actor="bench", reason="bench edit")
        lat.append(time.perf_counter() - t)
        stale += snapshot_version(ds.path("clips")) != r.version  # what an outside reader would miss
    cid, end = plan[-1]
    got = pd.read_parquet(ds.path("clips"), filters=[("clip_id", "=", cid)])["end_frame"].tolist()
    assert got == [end], (got, end)
    ms = np.array(lat[1:] or lat) * 1000
    out.update(edit_first_ms=lat[0] * 1000, edit_median_ms=float(np.median(ms)), edit_p95_ms=float(np.percentile(ms, 95)),
               edit_max_ms=float(ms.max()), reader_staleness_versions=float(stale))

    # the review server's mode: acknowledged once logged, the file rewritten after 0.5 s of quiet
    coalesce_snapshot_writes(ds.root, delay=0.5)
    ack = []
    for cid, end in edit_plan(table, edits, seed + 1):
        r = None
        t = time.perf_counter()
        r = an.edit_clip(ds, cid, end=end, base_version=an.current_version(ds), actor="bench", reason="coalesced")
        ack.append(time.perf_counter() - t)
    t = time.perf_counter()
    while snapshot_version(ds.path("clips")) != r.version:
        time.sleep(0.01)
    out.update(coalesced_ack_median_ms=float(np.median(ack) * 1000), coalesced_ack_max_ms=float(max(ack) * 1000),
               coalesced_file_current_after_s=time.perf_counter() - t)
    _COALESCING.pop(str(ds.root.resolve())).stop = True

    def cold() -> None:
        forget()
        ds.read("clips")

    out["read_cold_s"] = median_of(cold)
    out["read_pandas_s"] = median_of(lambda: pd.read_parquet(ds.path("clips")))
    hot = plan[0][0]
    out["history_one_clip_ms"] = median_of(lambda: (forget(), an.history(ds, hot))) * 1000
    out["diff_s"] = timed(lambda: an.diff(ds, 1, an.current_version(ds)))
    out["snapshot_write_s"] = median_of(lambda: write_parquet_checked(d / "rewrite.parquet", table, "clips"))
    out["snapshot_read_s"] = median_of(lambda: pq.read_table(ds.path("clips")))
    return out


def bench_cli(d: Path) -> dict[str, float]:
    """One CLI edit on the dataset ``d/ds`` end to end, the process start-up and the tagger's load."""
    ds = Dataset.open(d / "ds")
    cid = ds.read("clips").column("clip_id")[0].as_py()
    exe = [sys.executable, "-m", "v2c_data.cli.main"]
    startup = median_of(lambda: subprocess.run([*exe, "--help"], capture_output=True, check=True))
    edit = median_of(lambda: subprocess.run([*exe, "edit", str(d / "ds"), cid, "--command", "righthand take cup",
                                             "--why", "bench"], capture_output=True, check=True))
    code = ("import time; t = time.perf_counter(); from v2c_data.actions import get_tagger; "
            "get_tagger('spacy').tag(['righthand take cup']); print(time.perf_counter() - t)")
    tagger = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    return {"cli_startup_s": startup, "cli_edit_s": edit, "tagger_load_s": tagger}


def bench_delta(d: Path, table: pa.Table, edits: int, seed: int) -> dict[str, float]:
    """The same workload on a Delta Lake table (one ``update`` per edit; change data feed on)."""
    from deltalake import DeltaTable, write_deltalake

    p = str(d / "delta")
    out = {"import_s": timed(lambda: write_deltalake(p, table, configuration={"delta.enableChangeDataFeed": "true"}))}
    dt = DeltaTable(p)
    lat = []
    plan = edit_plan(table, edits, seed)
    for cid, end in plan:
        lat.append(timed(lambda: dt.update(updates={"end_frame": str(end)}, predicate=f"clip_id = '{cid}'")))
    ms = np.array(lat) * 1000
    out.update(edit_median_ms=float(np.median(ms)), edit_p95_ms=float(np.percentile(ms, 95)),
               edit_max_ms=float(ms.max()))
    out["read_cold_s"] = median_of(lambda: DeltaTable(p).to_pyarrow_dataset().to_table())
    hot = plan[0][0]

    def history() -> None:
        cdf = pa.table(DeltaTable(p).load_cdf(starting_version=0))
        ids = cdf.column("clip_id").cast(pa.string())
        assert pa.compute.sum(pa.compute.equal(ids, hot)).as_py() >= 2  # the insert and the edit

    out["history_one_clip_ms"] = median_of(history) * 1000

    def diff() -> None:
        cdf = pa.table(DeltaTable(p).load_cdf(starting_version=1))
        assert len(set(cdf.column("clip_id").cast(pa.string()).to_pylist())) > 0

    out["diff_s"] = timed(diff)
    out["files"] = float(len(list(Path(p).glob("*.parquet"))))
    return out


def bench_during_segment(d: Path) -> dict[str, float]:
    """Edits from this process while ``segment --write-clips`` runs in another (synthetic videos)."""
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.synthetic.videos import make_synthetic

    s = make_synthetic(d / "raw", n_videos=6, clips_per_video=10, layouts=("flat",), min_len=150, max_len=400)
    root = d / "seg"
    import_annotations(root, s.annotation_files, "iit-v2c")
    ids = Dataset.open(root).read("clips").column("clip_id").to_pylist()
    p = subprocess.Popen([sys.executable, "-m", "v2c_data.cli.main", "segment", str(root), "--videos", str(s.root),
                          "--write-clips"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    lat, k = [], 0
    while p.poll() is None:
        cid = ids[k % len(ids)]
        lat.append(timed(lambda: an.edit_clip(root, cid, command=f"righthand take cup {k}",
                                              base_version=an.current_version(root), reason="during segment")))
        k += 1
        time.sleep(0.2)
    assert p.returncode == 0
    now = {r["clip_id"]: r for r in pq.read_table(root / "clips.parquet").to_pylist()}
    kept = sum(now[ids[j % len(ids)]]["command"].startswith("righthand take cup") for j in range(k))
    ms = np.array(lat) * 1000
    return {"edits": float(len(lat)), "edit_median_ms": float(np.median(ms)), "edit_max_ms": float(ms.max()),
            "edits_kept": float(kept), "clips_cut": float(sum(bool(r["clip_path"]) for r in now.values()))}


def main() -> None:
    from machine import print_machine  # bench/machine.py (bench/ is on sys.path when run as a script)

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="11000,100000,1000000")
    ap.add_argument("--edits", type=int, default=50)
    ap.add_argument("--formats", action="store_true", help="also measure Delta Lake on the same workload")
    ap.add_argument("--format-size", type=int, default=100_000)
    ap.add_argument("--during-segment", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print_machine()
    for n in [int(x) for x in a.sizes.split(",") if x]:
        d = Path(tempfile.mkdtemp(prefix="v2c-bench-annotate-"))
        table = build_table(n, a.seed)
        res = bench_journal(d, table, a.edits, a.seed)
        res.update(bench_cli(d))
        for k, v in res.items():
            unit = "ms" if k.endswith("_ms") else ("s" if k.endswith("_s") else "")
            print(f"RESULT journal_{n}_{k} {v:.3f} {unit}".rstrip())
        if a.formats and n == a.format_size:
            for k, v in bench_delta(d, table, a.edits, a.seed).items():
                unit = "ms" if k.endswith("_ms") else ("s" if k.endswith("_s") else "")
                print(f"RESULT delta_{n}_{k} {v:.3f} {unit}".rstrip())
        shutil.rmtree(d, ignore_errors=True)
    if a.during_segment:
        d = Path(tempfile.mkdtemp(prefix="v2c-bench-annotate-seg-"))
        for k, v in bench_during_segment(d).items():
            print(f"RESULT during_segment_{k} {v:.3f}{' ms' if k.endswith('_ms') else ''}")
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    main()
