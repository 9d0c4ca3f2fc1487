"""Shared pieces of the review tests: an index-frame dataset and a real server process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from v2c_data.synthetic.indexed import make_indexed

CHROMIUM = os.environ.get("V2C_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def make_review_dataset(root: Path, *, clips=(20, 30, 25, 90), n_videos: int = 2, tag: bool = True) -> Path:
    """Import + segment (+ tag-actions) a dataset of index-frame videos; returns the dataset path."""
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.video.segment import segment

    s = make_indexed(root / "raw", n_videos=n_videos, clips=clips, tail=12)
    ds = root / "ds"
    import_annotations(ds, s.annotation_files, "iit-v2c")
    segment(ds, videos=s.root)
    if tag:
        from v2c_data.actions.tag import tag_actions

        tag_actions(ds, tagger="spacy")
    return ds


@dataclass
class Server:
    proc: subprocess.Popen
    url: str  # with the token

    @property
    def base(self) -> str:
        return self.url.split("/?")[0]

    @property
    def token(self) -> str:
        return self.url.split("token=", 1)[1]

    @property
    def cookies(self) -> dict[str, str]:
        """The login cookie the page gets (its name carries the port)."""
        return {f"v2c_review_{self.base.rsplit(':', 1)[1]}": self.token}

    def kill(self, sig: int = signal.SIGTERM) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def start_server(ds: Path, *extra: str, actor: str = "reviewer-1", timeout: float = 60) -> Server:
    """``v2c-data review DS --json`` in a subprocess; waits for its URL line."""
    env = {**os.environ, "COLUMNS": "200"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "v2c_data.cli.main", "review", str(ds), "--json", "--actor", actor, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + timeout
    line = proc.stdout.readline()
    while not line.strip() and time.monotonic() < deadline and proc.poll() is None:
        line = proc.stdout.readline()
    if not line.strip():
        proc.kill()
        raise AssertionError(f"server did not start: {proc.stderr.read()}")
    return Server(proc, json.loads(line)["url"])
