"""A person's write is never refused for a lock (issue 32): a running server's writes wait
behind another writer's commits (up to 120 s) where a command gives up after 10 s."""

from __future__ import annotations

import subprocess
import sys
import time

from starlette.testclient import TestClient

from v2c_data import annotate as an
from v2c_data import fsutil
from v2c_data.examples import example_dataset
from v2c_data.review.app import TokenAuth, create_app
from v2c_data.review.service import ReviewService

HOST = "testserver"


def _hold_lock(root, seconds: float) -> subprocess.Popen:
    code = (
        "import time\nfrom v2c_data.fsutil import dataset_lock\n"
        f"with dataset_lock({str(root)!r}):\n    print('locked', flush=True)\n    time.sleep({seconds})\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_server_write_waits_for_another_writer_instead_of_being_refused(monkeypatch):
    monkeypatch.delenv("V2C_LOCK_WAIT", raising=False)
    monkeypatch.setattr(fsutil, "LOCK_WAIT_S", 1.0)  # a command gives up after 1 s here
    root = example_dataset("v_1\n0 9\nrighthand carry spatula\n\n")
    with fsutil.dataset_lock(root, wait=True):
        pass
    holder = _hold_lock(root, 2.5)
    try:  # outside a server: refused after the wait
        v = an.current_version(root)
        t0 = time.monotonic()
        try:
            an.edit_clip(root, "v_1", end=8, base_version=v, actor="cli", reason="x")
            raise AssertionError("a command's write should give up after the lock wait")
        except Exception as e:  # noqa: BLE001
            assert "another v2c-data command is writing" in str(e) and time.monotonic() - t0 < 2.0
    finally:
        holder.wait()
    holder = _hold_lock(root, 2.5)
    try:  # a running server's write queues behind the holder and lands
        svc = ReviewService(root, actor="rev")
        app = create_app(svc, TokenAuth("t", actor="rev"), hosts={HOST})
        with TestClient(app, base_url=f"http://{HOST}", cookies={"v2c_review": "t"}) as c:
            v = c.get("/api/clip/v_1").json()["version"]
            t0 = time.monotonic()
            r = c.post(
                "/api/clip/v_1/edit",
                json={"base_version": v, "end": 8, "reason": "late end"},
                headers={"origin": f"http://{HOST}"},
            )
            waited = time.monotonic() - t0
        assert r.status_code == 200, r.text
        assert waited > 1.0  # it waited past a command's limit ...
        assert an.history(root, "v_1")[-1].actor == "rev"  # ... and was written
    finally:
        holder.wait()
    assert fsutil.lock_wait_seconds() == 1.0  # the server's longer wait ended with it
