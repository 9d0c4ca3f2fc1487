"""The review server without a browser: previews, the guard, queues, writes through the annotate API."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import cv2
import httpx
import pytest
from starlette.testclient import TestClient

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.errors import ConfigError
from v2c_data.review.previews import ensure_preview
from v2c_data.review.queues import parse_queue
from v2c_data.review.server import create_app
from v2c_data.review.service import ReviewService
from v2c_data.synthetic.indexed import decode_index

from review_helpers import make_review_dataset, start_server

HOST = "127.0.0.1:8123"


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    return make_review_dataset(tmp_path_factory.mktemp("review"), tag=False)


def client(svc: ReviewService, token: str = "tok") -> TestClient:
    return TestClient(create_app(svc, token=token, hosts={HOST}), base_url=f"http://{HOST}")


def decoded_frames(path: Path) -> list[int]:
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        out.append(decode_index(img))
    cap.release()
    return out


def test_preview_frames_are_the_source_frames_and_cached(ds):
    clips = {r["clip_id"]: r for r in an.read_clips(ds).to_pylist()}
    c = clips["P03_cam01_P03_coffee_2"]  # frames 20..50
    p = ensure_preview(ds, c["clip_id"], context=5)
    assert not p.cached and p.source == "video"
    assert p.frames == list(range(15, 55))
    assert decoded_frames(p.path) == p.frames  # frame i of the WebM is source frame p.frames[i]
    assert p.pts == sorted(p.pts) and len(set(p.pts)) == len(p.pts) and p.pts[0] == 0.0
    again = ensure_preview(ds, c["clip_id"], context=5)
    assert again.cached and again.frames == p.frames
    side = json.loads(p.path.with_suffix(".json").read_text())
    assert side["frames"] == p.frames and side["pts"] == p.pts
    # the first clip has no frames before it: the context is cut at frame 0
    assert ensure_preview(ds, "P03_cam01_P03_coffee_1", context=5).frames[0] == 0


def test_preview_is_made_again_when_the_source_changes(ds):
    p = ensure_preview(ds, "P03_cam01_P03_coffee_3", context=2)
    src = Path(p.meta["source_path"])
    st = src.stat()
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    q = ensure_preview(ds, "P03_cam01_P03_coffee_3", context=2)
    assert not q.cached and decoded_frames(q.path) == q.frames


def test_preview_falls_back_to_the_clip_file(tmp_path):
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.synthetic.indexed import make_indexed
    from v2c_data.video.segment import segment

    s = make_indexed(tmp_path / "raw", clips=[12, 18], tail=4)
    import_annotations(tmp_path / "ds", s.annotation_files, "iit-v2c")
    segment(tmp_path / "ds", videos=s.root, write_clips=True)
    for v in s.videos.values():
        v.unlink()  # the raw video is gone; the cut clip remains
    p = ensure_preview(tmp_path / "ds", "P03_cam01_P03_coffee_2", context=5)
    assert p.source == "clip" and p.frames == list(range(12, 30)) and "no context" in p.meta["note"]
    assert decoded_frames(p.path) == p.frames


def test_guard_token_host_origin_and_cross_site(ds):
    c = client(ReviewService(ds, actor="rev"))
    assert c.get("/api/session").status_code == 403
    assert c.get("/", headers={"cookie": "v2c_review=wrong"}).status_code == 403
    r = c.get("/?token=tok", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    ok = c.get("/api/session")  # the client now holds the cookie
    assert ok.status_code == 200 and "script-src 'self'" in ok.headers["content-security-policy"]
    assert ok.headers["x-content-type-options"] == "nosniff"
    assert c.get("/api/session", headers={"host": "evil.example:8123"}).status_code == 403  # DNS rebinding
    assert c.get("/api/session", headers={"origin": "http://evil.example"}).status_code == 403
    body = {"command": "righthand carry cup"}
    assert c.post("/api/implied-action", json=body).status_code == 403  # no Origin
    assert (
        c.post(
            "/api/implied-action", json=body, headers={"origin": f"http://{HOST}", "sec-fetch-site": "cross-site"}
        ).status_code
        == 403
    )
    assert (
        c.post(
            "/api/implied-action", content="x", headers={"origin": f"http://{HOST}", "content-type": "text/plain"}
        ).status_code
        == 415
    )
    assert c.get("/media/../../dataset.json").status_code == 404


def test_queues_filters_and_counts(ds):
    svc = ReviewService(ds, actor="rev")
    q = svc.queue("all")
    assert len(q["ids"]) == 8 and q["ids"][0] == "P03_cam01_P03_coffee_1"
    assert dict(q["facets"]["person"]) == {"P03": 4, "P04": 4}
    assert svc.queue("person:P04")["ids"] == [f"P04_cam01_P04_coffee_{k}" for k in range(1, 5)]
    assert svc.queue("flagged")["ids"] == []
    with pytest.raises(ConfigError):
        parse_queue("colour:red")
    with pytest.raises(ConfigError):
        parse_queue("status:maybe")


def test_unannotated_queue_holds_gaps_with_the_video_terms_only(ds):
    svc = ReviewService(ds, actor="rev")
    lengths = {v["video_id"]: v["frames_decodable"] for v in Dataset.open(ds).read("videos").to_pylist()}
    q = svc.queue("unannotated,person:P04,action:carry")
    assert q["spec"] == "unannotated,person:P04" and q["menu"] == "unannotated"  # no clip term on frames without clips
    gid = "gap:P04_cam01_P04_coffee:165"
    assert q["ids"] == [gid] and q["gaps"][gid]["end"] == lengths["P04_cam01_P04_coffee"]
    assert dict(q["facets"]["person"]) == {"P03": 1, "P04": 1} and q["queue_counts"]["unannotated"] == 1
    assert svc.queue("all")["queue_counts"]["unannotated"] == 2
    assert [e[0] for e in svc.queue("all")["queues"]][-1] == "unannotated"  # no run compared: no disagreement entry
    with pytest.raises(ConfigError, match="choose one"):
        parse_queue("unannotated,disagreement:r1")
    with pytest.raises(ConfigError, match="no training run"):
        svc.queue("disagreement:r1")


def test_edits_go_through_the_log_and_stale_edits_are_refused(tmp_path):
    ds = make_review_dataset(tmp_path, clips=(20, 30), n_videos=1, tag=False)
    page_a, page_b = client(ReviewService(ds, actor="alice")), client(ReviewService(ds, actor="bob"))
    for c in (page_a, page_b):
        c.get("/?token=tok")
    cid = "P03_cam01_P03_coffee_2"
    hdr = {"origin": f"http://{HOST}"}
    base = page_a.get(f"/api/clip/{cid}").json()["version"]
    assert page_b.get(f"/api/clip/{cid}").json()["version"] == base
    r = page_a.post(f"/api/clip/{cid}/edit", json={"base_version": base, "start": 22, "reason": "late"}, headers=hdr)
    assert r.status_code == 200 and r.json()["clip"]["start_frame"] == 22
    r = page_b.post(f"/api/clip/{cid}/edit", json={"base_version": base, "start": 18, "reason": "early"}, headers=hdr)
    assert r.status_code == 409
    d = r.json()
    rows = {c["field"]: c for c in d["conflicts"]}
    assert d["stale"] and set(rows) == {"start_frame"}  # both values, and who made the other one
    assert rows["start_frame"] == {
        "field": "start_frame",
        "base": 20,
        "current": 22,
        "yours": 18,
        "changed_by": "alice",
        "version": base + 1,
    }
    assert an.read_clips(ds).to_pylist()[1]["start_frame"] == 22  # nothing of bob's got in
    ev = [e for e in an.history(ds, cid) if e.field == "start_frame"]
    assert [(e.actor, e.old, e.new, e.reason) for e in ev] == [("alice", 20, 22, "late")]
    bad = page_a.post(
        f"/api/clip/{cid}/edit",
        json={"base_version": r.json()["current_version"], "start": 60, "reason": "x"},
        headers=hdr,
    )
    assert bad.status_code == 422 and "start" in bad.json()["error"]


def test_cli_binds_loopback_and_refuses_without_token(ds):
    srv = start_server(ds)
    try:
        assert srv.base.startswith("http://127.0.0.1:")
        assert httpx.get(f"{srv.base}/api/session").status_code == 403
        assert httpx.get(f"{srv.base}/").status_code == 403
        r = httpx.get(srv.url, follow_redirects=True)
        assert r.status_code == 200 and "<title>v2c-data review</title>" in r.text
        assert httpx.get(f"{srv.base}/api/session", cookies=srv.cookies).json()["actor"] == "reviewer-1"
        assert httpx.get(f"{srv.base}/api/session", cookies={"v2c_review": srv.token}).status_code == 403
    finally:
        srv.kill()


def test_cli_warns_for_another_host_and_rejects_bad_queue(ds):
    from conftest import run_cli

    p = run_cli("review", str(ds), "--queue", "colour:red")
    assert p.returncode == 1 and "unknown key 'colour'" in p.stderr
    p = run_cli("review", str(ds), "--queue", "disagreement:nope")  # no such run compared: before anything listens
    assert p.returncode == 1 and "no training run 'nope'" in p.stderr and "http" not in p.stdout
    p = run_cli("review", str(ds), "--host", "0.0.0.0")  # refused before any warning (tests/test_review_probes.py)
    assert p.returncode == 1 and "wildcard" in p.stderr and "warning" not in p.stderr


def test_changed_since_and_uncertain_queues(tmp_path):
    from conftest import write_iit
    from v2c_data.actions.tag import tag_actions
    from v2c_data.annotations.importer import import_annotations

    f = write_iit(
        tmp_path / "train.txt",
        [
            ("v_1", 0, 10, "righthand carry cup"),
            ("v_2", 10, 20, "righthand juice orange"),
            ("v_3", 20, 30, "lefthand take spatula"),
        ],
    )
    import_annotations(tmp_path / "ds", [f], "iit-v2c")
    tag_actions(tmp_path / "ds", tagger="spacy")  # flags 'juice' (a noun taken as the verb) for review
    svc = ReviewService(tmp_path / "ds", actor="rev")
    assert svc.queue("uncertain")["ids"] == ["v_2"]
    an.tag(tmp_path / "ds", "checked")
    v = svc.clip_view("v_3")["version"]
    svc.edit("v_3", base_version=v, reason="shorter", end=28)
    q = svc.queue("since:checked")
    assert q["ids"] == ["v_3"] and q["queue_counts"]["all"] == 1 and "checked" in q["tags"]
    assert svc.queue("all")["queue_counts"]["uncertain"] == 1
    r = svc.implied_action("Lefthand  POUR milk")
    assert (r["command"], r["action"], r["flags"]) == ("lefthand pour milk", "pour", [])


def test_followed_state_equals_a_fresh_read(tmp_path):
    import random

    from v2c_data.review.state import StateCache

    ds = make_review_dataset(tmp_path, clips=(20, 30, 25), n_videos=2, tag=False)
    followed = ReviewService(ds, actor="a")
    other = ReviewService(ds, actor="b")  # another writer: its changes reach the first one through the log
    rng = random.Random(0)
    ids = followed.queue("all")["ids"]
    for i in range(12):
        cid = rng.choice(ids)
        row = followed.clip_view(cid)
        w = rng.choice([followed, other])
        c, v = row["clip"], row["version"]
        k = i % 3
        if k == 0:
            w.edit(cid, base_version=v, reason="r", end=c["end_frame"] - 1)
        elif k == 1:
            w.review(cid, status=rng.choice(["accepted", "rejected"]), base_version=v, comment=f"c{i}")
        else:
            w.edit(cid, base_version=v, reason="r", command=rng.choice(["wait", "garbage"]))
        fresh = StateCache(Dataset.open(ds)).get()
        got = followed.state()
        assert got.version == fresh.version
        assert {
            k: {f: r[f] for f in ("start_frame", "end_frame", "command", "status")} for k, r in got.by_id.items()
        } == {k: {f: r[f] for f in ("start_frame", "end_frame", "command", "status")} for k, r in fresh.by_id.items()}
        assert [[r["clip_id"] for r in lst] for lst in got.by_video.values()] == [
            [r["clip_id"] for r in fresh.by_video[v]] for v in got.by_video
        ]
    assert followed._states.rebuilds == 1


def test_validate_flags_are_checked_one_at_a_time(tmp_path):
    """A run of commits (segment commits once per video) starts one background check at a
    time, not one per version; the newest version is checked once the running check ends."""
    from conftest import write_iit
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.review.state import FlagCache

    records = [
        (f"v{i // 25}_{i % 25 + 1}", (i % 25) * 20, (i % 25) * 20 + 20, "righthand carry spatula") for i in range(3000)
    ]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", records)], "iit-v2c")
    ds = tmp_path / "ds"
    cache = FlagCache(Dataset.open(ds))
    cache.REST = 0.0  # no rest between checks here (test_background_checks_rest_between_runs has it)
    cache.MIN_GAP = 0.0
    cache.get(an.current_version(ds), wait=True)
    peak = 0
    for i in range(12):
        an.edit_clip(
            ds,
            records[i][0],
            command=f"lefthand take cup {i}",
            base_version=an.current_version(ds),
            reason="run of commits",
        )
        cache.get(an.current_version(ds))
        peak = max(peak, sum(t.name == "v2c-validate" for t in threading.enumerate()))
    assert peak == 1
    newest, deadline = an.current_version(ds), time.monotonic() + 60
    while cache.get(newest)[0] != newest:
        assert time.monotonic() < deadline, "the newest version was never checked"
        time.sleep(0.05)
    # a fresh cache (a restarted server) asked by many requests at once makes one check
    fresh = FlagCache(Dataset.open(ds))
    got: list = []
    threads = [threading.Thread(target=lambda: got.append(fresh.get(newest))) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(got) == 8 and {g[0] for g in got} == {newest} and fresh.checks == 1


def test_background_checks_rest_between_runs(tmp_path):
    """After a check of d seconds the next background check waits REST * d: a stream of edits
    (20 users, segment's commits) no longer keeps validate running in the page's process all
    the time. Requests meanwhile get the newest finished result, never wait."""
    from conftest import write_iit
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.review.state import FlagCache

    records = [(f"v_{i + 1}", i * 10, i * 10 + 10, "righthand carry spatula") for i in range(200)]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", records)], "iit-v2c")
    ds = tmp_path / "ds"
    cache = FlagCache(Dataset.open(ds))
    cache.REST = 10_000.0  # a rest that cannot end during the test
    first = an.current_version(ds)
    assert cache.get(first, wait=True)[0] == first and cache.checks == 1
    an.edit_clip(ds, "v_1", command="lefthand take cup", base_version=first, reason="a new version")
    newer = an.current_version(ds)
    for _ in range(5):
        assert cache.get(newer)[0] == first  # resting: the old result, at once
    time.sleep(0.2)
    assert cache.checks == 1 and cache._running is None  # no check was started while resting
    cache._next_at = 0.0  # the rest is over
    deadline = time.monotonic() + 60
    while cache.get(newer)[0] != newer:
        assert time.monotonic() < deadline, "the newer version was never checked"
        time.sleep(0.05)
    assert cache.checks == 2


def test_background_checks_look_again_only_at_the_videos_edits_touched(tmp_path):
    """After the first (full) check, a check re-validates only the videos the log's events
    since touched and keeps the others' problems (issue 32: a full check of 11,000 clips after
    each edit slowed every request); its flags equal a full validate's."""
    from conftest import write_iit
    from v2c_data.annotations.importer import import_annotations
    from v2c_data.annotations.validate import validate_dataset
    from v2c_data.journal.events import Change
    from v2c_data.review.state import FlagCache

    records = [
        (f"v{i // 10}_{i % 10 + 1}", (i % 10) * 10, (i % 10) * 10 + 10, "righthand carry spatula") for i in range(60)
    ]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", records)], "iit-v2c")
    ds = Dataset.open(tmp_path / "ds")

    def markup(cid: str) -> None:  # a problem only validate reports (the edit API refuses it)
        old = next(r["command"] for r in ds.read("clips").to_pylist() if r["clip_id"] == cid)
        ds.commit([Change(cid, "update", "command", old, "righthand take <b>cup</b>")], command="edit", actor="t")

    def full() -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for p in validate_dataset(ds).problems:
            if p.clip_id:
                out.setdefault(p.clip_id, []).append(f"{p.level} {p.code}: {p.message}")
        return out

    markup("v0_3")
    cache = FlagCache(ds)
    cache.REST = 0.0
    cache.MIN_GAP = 0.0
    first = cache.get(an.current_version(ds), wait=True)[1]
    assert cache.full_checks == 1 and set(first) == {"v0_3"}
    markup("v4_7")  # another video
    got = cache.get(an.current_version(ds), wait=True)
    assert got[0] == an.current_version(ds) and got[1] == full() and set(got[1]) == {"v0_3", "v4_7"}
    assert cache.checks == 2 and cache.full_checks == 1  # the second looked at video v4 only
    an.edit_clip(ds, "v0_3", command="righthand take cup", base_version=an.current_version(ds), reason="fixed")
    assert cache.get(an.current_version(ds), wait=True)[1] == full() and set(full()) == {"v4_7"}
    assert cache.full_checks == 1
