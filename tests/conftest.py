"""Shared test helpers: small annotation files and datasets made in tmp_path."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# The fixtures (real excerpts of the IIT-V2C and Breakfast annotation files), resolved once
# here (tests use ``FIXTURES`` or the ``fixtures_dir`` fixture, never a path of their own):
# $V2C_FIXTURES, else ``tests/fixtures`` in this repository, so a clone in any folder runs
# the suite (their provenance: ``tests/fixtures/README.md``).
FIXTURES = Path(os.environ.get("V2C_FIXTURES") or Path(__file__).resolve().parent / "fixtures")


def iit_text(records: list[tuple[str, int, int, str]]) -> str:
    return "".join(f"{c}\n{s} {e}\n{cmd}\n\n" for c, s, e, cmd in records)


def write_iit(path: Path, records: list[tuple[str, int, int, str]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(iit_text(records))
    return path


def run_cli(*args: str, cwd: str | os.PathLike | None = None, check: bool = False) -> subprocess.CompletedProcess:
    """Run the real ``v2c-data`` entry point in a subprocess."""
    p = subprocess.run(
        [sys.executable, "-m", "v2c_data.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={**os.environ, "COLUMNS": "200"},
    )
    if check and p.returncode != 0:
        raise AssertionError(f"v2c-data {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return p


@pytest.fixture
def fixtures_dir() -> Path:
    if not FIXTURES.exists():
        pytest.fail(f"test fixtures not found at {FIXTURES} (tests/fixtures, or $V2C_FIXTURES)")
    return FIXTURES


@pytest.fixture
def iit_files(tmp_path: Path) -> list[Path]:
    """A small IIT-V2C pair: 2 videos, shared boundaries, train and test."""
    train = write_iit(
        tmp_path / "ann" / "train.txt",
        [
            ("P03_cam01_P03_coffee_2", 40, 90, "righthand carry cup"),
            ("P03_cam01_P03_coffee_1", 0, 40, "lefthand take spatula"),
            ("P04_webcam02_P04_tea_1", 0, 25, "wait"),
        ],
    )
    test = write_iit(
        tmp_path / "ann" / "test.txt",
        [
            ("P03_cam01_P03_coffee_3", 90, 130, "bothhand pour milk to cup"),
            ("P04_webcam02_P04_tea_2", 25, 60, "garbage"),
        ],
    )
    return [train, test]


def read_video_frames(path: str | os.PathLike) -> list:
    """Every frame of a video, read with a plain cv2 loop (independent of the library's reader)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(f)
    cap.release()
    return out


@pytest.fixture(scope="module")
def one_torch_thread():
    """Small models run fastest, and steadily on a shared machine, on one thread."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def check_parsed(path: Path, fmt: str, *, source_lines: bool = False) -> None:
    """What every parser must give for any input: valid clips or located problems, nothing else."""
    from v2c_data.annotations import parse_file
    from v2c_data.errors import Location
    from v2c_data.ids import id_problem

    res = parse_file(path, fmt)  # must not raise
    for loc, msg in res.problems:
        assert isinstance(loc, Location) and loc.file and isinstance(msg, str) and msg
        assert loc.line is None or loc.line >= 1
    ids = set()
    for r in res.records:
        assert id_problem(r.clip_id) is None and id_problem(r.video_id) is None
        assert 0 <= r.start_frame < r.end_frame < 2**63
        assert r.command.strip() and r.clip_id not in ids
        assert not source_lines or r.source_line >= 1
        ids.add(r.clip_id)


def sigkill_when(args: list[str], ready, *, stderr_path: Path, timeout: float, poll: float = 0.01) -> subprocess.Popen:
    """Start ``args``, SIGKILL it as soon as ``ready()`` holds; fails if it ends first or times out."""
    import signal
    import time

    with open(stderr_path, "wb") as err:
        p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err)
        try:
            deadline = time.monotonic() + timeout
            while not ready():
                assert p.poll() is None, f"ended before it could be killed: {stderr_path.read_text()}"
                assert time.monotonic() < deadline
                time.sleep(poll)
            p.send_signal(signal.SIGKILL)
            p.wait()
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
    return p
