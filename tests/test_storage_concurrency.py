"""Storage that never blocks an edit and never shows a reader old data (issue #20).

A stage runs in one process while another process edits a clip: the edit is acknowledged
at once (< 1 s) and, when the stage ends, both the edit and the stage's results are there.
The stage's "long computation" is real work plus a pause right after it read its base
version (``V2C_TEST_PAUSE`` in the stage's process, see STAGE), so the edit always lands
while the stage works. A SIGKILL loop of segment with concurrent edits keeps every
acknowledged edit. Outside readers (pandas, DuckDB, polars, ``datasets``) see an edit as
soon as ``edit`` returns.
"""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from conftest import run_cli, write_iit
from v2c_data import Dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.annotations.validate import validate_dataset
from v2c_data.synthetic.videos import make_synthetic

# An editing process: imports the library first, then edits on request and reports the
# seconds the edit took (acknowledged = edit_clip returned).
EDITOR = r"""
import json, sys, time
from v2c_data import annotate as an
root = sys.argv[1]
print("ready", flush=True)
for line in sys.stdin:
    req = json.loads(line)
    t = time.perf_counter()
    r = an.edit_clip(root, req["clip"], command=req["command"], base_version=an.current_version(root),
                     actor="editor", reason="edited while a stage ran")
    print(json.dumps({"seconds": time.perf_counter() - t, "version": r.version}), flush=True)
"""

# A stage's process: the real stage, pausing once right after it read its base version.
STAGE = r"""
import sys, time
from v2c_data.dataset import Dataset
PAUSE = float(sys.argv[1])
real = Dataset.read_versioned
def paused(self, manifest="clips"):
    out = real(self, manifest)
    if not getattr(paused, "done", False):
        paused.done = True
        print("working", flush=True)
        time.sleep(PAUSE)
    return out
Dataset.read_versioned = paused
from v2c_data.cli.main import main
sys.argv = ["v2c-data", *sys.argv[2:]]
main()
"""


class Editor:
    def __init__(self, root: Path):
        self.p = subprocess.Popen(
            [sys.executable, "-c", EDITOR, str(root)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        assert self.p.stdout.readline().strip() == "ready"

    def edit(self, clip: str, command: str) -> dict:
        self.p.stdin.write(json.dumps({"clip": clip, "command": command}) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        assert line, "the editor died"
        return json.loads(line)

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait(30)


def run_stage_with_edit(root: Path, args: list[str], clip: str, command: str, pause: float = 1.2) -> dict:
    """Start the stage, edit ``clip`` while it works, wait for the stage; returns the edit's report."""
    ed = Editor(root)
    stage = subprocess.Popen(
        [sys.executable, "-c", STAGE, str(pause), *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert stage.stdout.readline().strip() == "working", stage.stderr.read()
        got = ed.edit(clip, command)
        out, err = stage.communicate(timeout=300)
        assert stage.returncode == 0, err
    finally:
        ed.close()
        if stage.poll() is None:
            stage.kill()
    return got


def row(root: Path, clip: str) -> dict:
    return next(r for r in pq.read_table(root / "clips.parquet").to_pylist() if r["clip_id"] == clip)


@pytest.fixture
def synth(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=3, clips_per_video=4, layouts=("flat",))
    import_annotations(tmp_path / "ds", s.annotation_files, "iit-v2c")
    return s


def first_clip(root: Path) -> str:
    return sorted(pq.read_table(root / "clips.parquet").column("clip_id").to_pylist())[0]


def test_edit_while_segment_cuts_clips(tmp_path, synth):
    root = tmp_path / "ds"
    clip = first_clip(root)
    got = run_stage_with_edit(
        root, ["segment", root, "--videos", synth.root, "--write-clips"], clip, "righthand stir tea"
    )
    assert got["seconds"] < 1.0
    r = row(root, clip)  # the edit and segment's results for that clip, both
    assert r["command"] == "righthand stir tea" and r["clip_status"] == "ok"
    assert r["clip_path"] and r["clip_frames"] == r["end_frame"] - r["start_frame"]
    assert all(c["clip_path"] for c in pq.read_table(root / "clips.parquet").to_pylist())
    assert validate_dataset(root).ok()


def test_edit_while_tag_actions_tags(tmp_path, synth):
    root = tmp_path / "ds"
    clip = first_clip(root)
    got = run_stage_with_edit(root, ["tag-actions", root, "--tagger", "spacy"], clip, "righthand pour milk")
    assert got["seconds"] < 1.0
    r = row(root, clip)  # the edited command was tagged again by the stage, not overwritten
    assert (r["command"], r["verb"], r["action"]) == ("righthand pour milk", "pour", "pour")
    assert all(c["verb"] or c["action"] == "garbage" for c in pq.read_table(root / "clips.parquet").to_pylist())


def test_edit_while_split_assigns(tmp_path, synth):
    root = tmp_path / "ds"
    clip = first_clip(root)
    got = run_stage_with_edit(root, ["split", root, "--ratio", "0.5", "--seed", "3"], clip, "righthand open lid")
    assert got["seconds"] < 1.0
    assert row(root, clip)["command"] == "righthand open lid"
    assert Dataset.open(root).meta["split"]["seed"] == 3


def test_edit_while_import_adds_clips(tmp_path, synth):
    root = tmp_path / "ds"
    clip = first_clip(root)
    extra = write_iit(
        tmp_path / "train.txt",
        [("P99_cam01_P99_tea_1", 0, 10, "righthand take cup"), ("P99_cam01_P99_tea_2", 10, 20, "righthand pour tea")],
    )
    got = run_stage_with_edit(root, ["import", root, "--format", "iit-v2c", extra], clip, "righthand take cup")
    assert got["seconds"] < 1.0
    assert row(root, clip)["command"] == "righthand take cup"
    assert row(root, "P99_cam01_P99_tea_2")["command"] == "righthand pour tea"


def test_edit_while_extract_features(tmp_path, synth):
    root = tmp_path / "ds"
    run_cli("segment", root, "--videos", synth.root, check=True)
    clip = first_clip(root)
    ed = Editor(root)
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "v2c_data.cli.main",
            "extract-features",
            str(root),
            "--cnn",
            "resnet50",
            "--weights",
            "none",
            "--frames",
            "2",
            "--videos",
            str(synth.root),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(1.0)  # loading torch and the backbone: the stage has started
        got = ed.edit(clip, "righthand carry bowl")
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    finally:
        ed.close()
    assert got["seconds"] < 1.0
    assert row(root, clip)["command"] == "righthand carry bowl"
    index = pq.read_table(next((root / "features").iterdir()) / "index.parquet")
    assert clip in index.column("clip_id").to_pylist()


def test_sigkill_loop_of_segment_keeps_every_acknowledged_edit(tmp_path):
    s = make_synthetic(tmp_path / "raw", n_videos=8, clips_per_video=5, layouts=("flat",), seed=4)
    root = tmp_path / "ds"
    import_annotations(root, s.annotation_files, "iit-v2c")
    clips = sorted(pq.read_table(root / "clips.parquet").column("clip_id").to_pylist())
    ed = Editor(root)
    acknowledged: dict[str, str] = {}
    rng = random.Random(7)
    try:
        for k in range(10):
            p = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "v2c_data.cli.main",
                    "segment",
                    str(root),
                    "--videos",
                    str(s.root),
                    "--write-clips",
                    "--codec",
                    "ffv1",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            deadline = time.monotonic() + rng.uniform(0.8, 2.5)
            while time.monotonic() < deadline:
                clip = clips[rng.randrange(len(clips))]
                command = f"righthand take cup {k}" if k % 2 else f"lefthand open lid {k}"
                got = ed.edit(clip, command)
                assert got["seconds"] < 1.0
                acknowledged[clip] = command
                time.sleep(0.1)
            p.send_signal(signal.SIGKILL)
            p.wait()
    finally:
        ed.close()
    run_cli("segment", root, "--videos", s.root, "--write-clips", "--codec", "ffv1", check=True)
    now = {r["clip_id"]: r for r in pq.read_table(root / "clips.parquet").to_pylist()}
    assert {c: now[c]["command"] for c in acknowledged} == acknowledged
    assert all(r["clip_status"] == "ok" and r["clip_path"] for r in now.values())
    assert validate_dataset(root).ok(strict=False)


def test_outside_readers_see_an_edit_once_it_returns(tmp_path, synth):
    import datasets
    import duckdb
    import pandas as pd
    import polars as pl

    root = tmp_path / "ds"
    clip = first_clip(root)
    run_cli("edit", root, clip, "--command", "righthand crack egg", "--base-version", "1", "--why", "typo", check=True)
    path = str(root / "clips.parquet")
    df = pd.read_parquet(path)
    assert df.loc[df.clip_id == clip, "command"].tolist() == ["righthand crack egg"]
    assert duckdb.sql(f"SELECT command FROM '{path}' WHERE clip_id = '{clip}'").fetchall() == [("righthand crack egg",)]
    assert pl.read_parquet(path).filter(pl.col("clip_id") == clip)["command"].to_list() == ["righthand crack egg"]
    hf = datasets.load_dataset("parquet", data_files=path, split="train", cache_dir=str(tmp_path / "hf"))
    assert [r["command"] for r in hf if r["clip_id"] == clip] == ["righthand crack egg"]
    # a second edit, read again at once: no stale cache anywhere
    run_cli("edit", root, clip, "--command", "righthand fry egg", "--base-version", "2", "--why", "typo", check=True)
    assert pd.read_parquet(path).set_index("clip_id").loc[clip, "command"] == "righthand fry egg"
    hf = datasets.load_dataset("parquet", data_files=path, split="train", cache_dir=str(tmp_path / "hf"))
    assert [r["command"] for r in hf if r["clip_id"] == clip] == ["righthand fry egg"]
