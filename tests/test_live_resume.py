"""The team server's event stream misses nothing across a reconnect or a restart (issue #32):
each change carries its version as the event id; ``Last-Event-ID`` (what EventSource sends when
it reconnects) or ``?since=`` replays every batch after it from the log, then goes on live."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from v2c_data import annotate as an
from v2c_data.team.db import TeamDB
from v2c_data.team.service import assign_queue
from v2c_data.team.users import add_user

from conftest import write_iit
from team_helpers import PASSWORD, login, post, start_team, weak_hashing

weak_hashing()


@pytest.fixture
def team_ds(tmp_path: Path) -> Path:
    from v2c_data.annotations.importer import import_annotations

    recs = [("v_1", 0, 10, "righthand carry spatula"), ("v_2", 10, 20, "lefthand open lid"), ("w_1", 0, 12, "wait")]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", recs)], "iit-v2c")
    db = TeamDB(tmp_path / "ds")
    add_user(db, "ann", "annotator", PASSWORD)
    add_user(db, "rita", "reviewer", PASSWORD)
    assign_queue(tmp_path / "ds", db, "ann", spec="all", by="ann")
    return tmp_path / "ds"


def listen(
    c, *, want: int, headers: dict | None = None, params: dict | None = None
) -> list[tuple[str, str | None, dict]]:
    """``(event, id, data)`` of a stream until ``want`` changes came (or 20 s)."""
    got: list[tuple[str, str | None, dict]] = []
    name, eid = None, None
    with c.stream("GET", "/api/events", params={"video": "v", **(params or {})}, headers=headers, timeout=20) as r:
        for line in r.iter_lines():
            if line.startswith("event: "):
                name = line[7:]
            elif line.startswith("id: "):
                eid = line[4:]
            elif line.startswith("data: "):
                got.append((name, eid, json.loads(line[6:])))
                name, eid = None, None
                if sum(1 for g in got if g[0] == "change") >= want:
                    break
    return got


def edit(ds: Path, cid: str, end: int, who: str = "ann") -> int:
    r = an.edit_clip(ds, cid, end=end, base_version=an.current_version(ds), actor=who, reason="r")
    return r.version


def test_since_replays_the_batches_after_it_then_goes_on_live(team_ds):
    srv = start_team(team_ds)
    try:
        rita, _ = login(srv.base, "rita")
        v0 = an.current_version(team_ds)
        a, b = edit(team_ds, "v_1", 9), edit(team_ds, "v_2", 19)  # committed before the page listens
        edit(team_ds, "w_1", 11)  # another video: not sent
        got: list = []
        t = threading.Thread(target=lambda: got.extend(listen(rita, want=3, params={"since": str(v0)})), daemon=True)
        t.start()
        deadline = time.monotonic() + 10
        while sum(1 for g in got if g[0] == "change") < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        c = edit(team_ds, "v_1", 8)  # live, after the replay
        t.join(15)
        changes = [(eid, m["version"], m["clips"]) for name, eid, m in got if name == "change"]
        assert got[0][0] == "hello" and got[0][2]["since"] == v0
        assert changes == [(str(a), a, ["v_1"]), (str(b), b, ["v_2"]), (str(c), c, ["v_1"])]  # no gap, no repeat
    finally:
        srv.stop()


def test_a_reconnect_after_a_restart_gets_what_was_committed_while_it_was_down(team_ds):
    srv = start_team(team_ds)
    try:
        ann, sa = login(srv.base, "ann")
        rita, _ = login(srv.base, "rita")
        got: list = []
        t = threading.Thread(target=lambda: got.extend(listen(rita, want=1)), daemon=True)
        t.start()
        time.sleep(0.5)
        r = post(ann, sa, "/api/clip/v_1/edit", {"base_version": an.current_version(team_ds), "end": 9, "reason": "x"})
        assert r.status_code == 200
        t.join(15)
        last_id = next(eid for name, eid, _ in got if name == "change")
        assert last_id == str(r.json()["version"])
    finally:
        srv.stop()  # the server goes away ...
    down = edit(team_ds, "v_2", 18, who="rita")  # ... someone edits meanwhile (a terminal, another server) ...
    srv = start_team(team_ds)  # ... and it comes back
    try:
        rita, _ = login(srv.base, "rita")
        again = listen(rita, want=1, headers={"last-event-id": last_id})  # as EventSource reconnects
        changes = [(eid, m["clips"], m["actor"]) for name, eid, m in again if name == "change"]
        assert changes == [(str(down), ["v_2"], "rita")]
    finally:
        srv.stop()
