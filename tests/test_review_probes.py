"""The review server against what probes found (issue 21): the address it binds, request
bodies too big or too deep, the login redirect, edits to a non-class, preview builds that
starved the page, undo of a pipeline batch, an edit without a reason."""

from __future__ import annotations

import contextlib
import resource
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from starlette.testclient import TestClient

from v2c_data import annotate as an
from v2c_data.errors import ConfigError
from v2c_data.review.routes import MAX_BODY, preview_workers
from v2c_data.review.server import bind, create_app, listen_address
from v2c_data.review.service import ReviewService

from conftest import run_cli
from review_helpers import make_review_dataset

HOST = "127.0.0.1:8124"
ORIGIN = {"origin": f"http://{HOST}"}


@pytest.fixture(scope="module")
def tagged(tmp_path_factory) -> Path:
    """Import + segment + tag-actions (the pipeline's batch touches every clip)."""
    return make_review_dataset(tmp_path_factory.mktemp("probes"), clips=(20, 30, 25), n_videos=2)


def logged_in(svc: ReviewService) -> TestClient:
    c = TestClient(create_app(svc, token="tok", hosts={HOST}), base_url=f"http://{HOST}")
    assert c.get("/?token=tok", follow_redirects=False).status_code == 303
    return c


# -- 3: the address is resolved first, then judged ----------------------------------------------
@pytest.mark.parametrize("spelling", ["0", "0.0.0.0", "::", "::0", "0x0", "[::]", "::ffff:0.0.0.0", ""])
def test_every_spelling_of_the_wildcard_is_refused(spelling):
    with pytest.raises(ConfigError, match="wildcard"):
        listen_address(spelling)


def test_loopback_spellings_are_loopback_and_others_are_not():
    for h in ("127.1", "127.0.0.1", "localhost", "::1", "[::1]", "::ffff:127.0.0.1"):
        assert listen_address(h).loopback, h
    assert listen_address("127.1").address == "127.0.0.1"
    assert not listen_address("192.0.2.7").loopback  # TEST-NET-1: another machine's address
    with pytest.raises(ConfigError) as e:
        listen_address("0.0.0.0.")
    assert "port" not in str(e.value)  # not a port problem


def test_cli_refuses_the_wildcard_before_any_warning_and_127_1_is_not_warned(tagged):
    for spelling in ("0", "::0", "0.0.0.0"):
        p = run_cli("review", str(tagged), "--host", spelling)
        assert p.returncode == 1 and "wildcard" in p.stderr and "warning" not in p.stderr, (spelling, p.stderr)
    p = run_cli("review", str(tagged), "--host", "0.0.0.0.")
    assert p.returncode == 1 and "another port" not in p.stderr and "Traceback" not in p.stderr
    from review_helpers import start_server

    srv = start_server(tagged, "--host", "127.1")
    try:
        assert srv.base.startswith("http://127.0.0.1:")
        assert httpx.get(f"{srv.base}/api/session", cookies=srv.cookies).status_code == 200
    finally:
        srv.kill()
    assert "warning" not in srv.proc.stderr.read()
    s = bind("127.0.0.1", 0)  # a taken port still says so
    try:
        with pytest.raises(ConfigError, match="choose another port"):
            bind("127.0.0.1", s.getsockname()[1])
    finally:
        s.close()


# -- 4, 5, 6: bodies and the login redirect, against a real uvicorn server ------------------------------
@contextlib.contextmanager
def serving(svc: ReviewService):
    """The app in a real uvicorn server, in a thread of this process (its memory can be
    measured, its service looked at); yields the base URL (the token is ``tok``)."""
    import uvicorn

    sock = bind("127.0.0.1", 0)
    port = sock.getsockname()[1]
    app = create_app(svc, token="tok", hosts={f"127.0.0.1:{port}"})
    server = uvicorn.Server(uvicorn.Config(app, log_level="error", access_log=False, lifespan="off"))
    t = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    t.start()
    deadline = time.monotonic() + 20
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        t.join(10)
        sock.close()
        svc.close()


@pytest.fixture(scope="module")
def live_server(tagged):
    svc = ReviewService(tagged, actor="probe")
    with serving(svc) as base:
        yield svc, base, {"cookie": "v2c_review=tok", "origin": base, "content-type": "application/json"}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def test_big_bodies_are_refused_by_length_and_a_chunked_one_is_not_read_past_the_limit(live_server):
    svc, base, hdr = live_server
    before = _peak_rss_mb()

    def chunks(total: int, size: int = 1 << 20):
        for _ in range(total // size):
            yield b" " * size

    # 200 MB, chunked (no Content-Length): the server stops at the limit, answers 413 and closes
    with httpx.Client(timeout=60) as c:
        try:
            r = c.post(f"{base}/api/implied-action", headers=hdr, content=chunks(200 << 20))
            assert r.status_code == 413
        except (httpx.RemoteProtocolError, httpx.WriteError, httpx.ReadError):
            pass  # the server closed the connection after refusing: fine, as long as it did not read it all
    # 300 MB announced by Content-Length: refused before a byte of it is sent
    port = int(base.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=30) as raw:
        raw.sendall(
            (
                f"POST /api/implied-action HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nCookie: v2c_review=tok\r\n"
                f"Origin: {base}\r\nContent-Type: application/json\r\nContent-Length: {300 << 20}\r\n\r\n"
            ).encode()
        )
        answer = raw.recv(65536).decode("latin-1")
    assert answer.startswith("HTTP/1.1 413"), answer[:200]
    assert _peak_rss_mb() - before < 100, (before, _peak_rss_mb())  # not 200 MB more: never held whole
    ok = httpx.post(f"{base}/api/implied-action", headers=hdr, json={"command": "x" * (MAX_BODY // 2)})
    assert ok.status_code == 200


def test_deeply_nested_json_is_a_400_not_a_500(live_server):
    svc, base, hdr = live_server
    deep = b"[" * 100_000 + b"]" * 100_000
    for body in (deep, b'{"command": ' + deep + b"}"):
        r = httpx.post(f"{base}/api/implied-action", headers=hdr, content=body)
        assert r.status_code == 400 and "JSON" in r.json()["error"]
    assert httpx.get(f"{base}/api/session", headers=hdr).status_code == 200  # the server is fine


def test_the_token_login_redirects_to_the_page_only(live_server):
    svc, base, hdr = live_server
    for path in ("//evil.example/", "/%2F%2Fevil.example", "/\\evil.example", "/api/session", "/x/../"):
        r = httpx.get(f"{base}{path}?token=tok", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/", (path, r.headers.get("location"))
    r = httpx.get(f"{base}//evil.example/?token=tok&q=1", follow_redirects=False)
    assert r.headers["location"] == "/?q=1"


# -- 7: an edit cannot set an action that is not a class ------------------------------------------
def test_a_command_that_implies_no_class_is_refused_and_the_page_says_so(tagged):
    svc = ReviewService(tagged, actor="probe")
    c = logged_in(svc)
    cid = svc.queue("all")["ids"][0]
    before = svc.clip_view(cid)
    assert "pick" not in svc.session()["actions"]
    hint = c.post("/api/implied-action", json={"command": "pick up the red cup"}, headers=ORIGIN).json()
    assert hint["action"] == "pick" and "not an action class" in hint["error"]
    r = c.post(
        f"/api/clip/{cid}/edit",
        json={"base_version": before["version"], "command": "pick up the red cup"},
        headers=ORIGIN,
    )
    assert r.status_code == 422 and "'pick'" in r.json()["error"] and "not an action class" in r.json()["error"]
    assert svc.clip_view(cid)["clip"] == before["clip"]  # nothing changed
    with pytest.raises(an.EditRefused, match="not an action class"):  # the edit command too
        an.edit_clip(tagged, cid, command="pick up the red cup", base_version=before["version"], reason="probe")
    p = run_cli("validate", str(tagged))
    assert p.returncode == 0, p.stdout + p.stderr
    # with a class given, the command is taken
    cls = before["clip"]["action"]
    r = c.post(
        f"/api/clip/{cid}/edit",
        json={"base_version": before["version"], "command": "pick up the red cup", "action": cls},
        headers=ORIGIN,
    )
    assert r.status_code == 200 and r.json()["clip"]["action"] == cls
    an.undo_batch(tagged, r.json()["batch_id"], actor="probe")


# -- 9: an edit without a reason ------------------------------------------------------------------
def test_an_edit_without_reason_is_an_edit(tagged):
    svc = ReviewService(tagged, actor="probe")
    c = logged_in(svc)
    cid = svc.queue("all")["ids"][1]
    v = svc.clip_view(cid)
    for body in ({"end": v["clip"]["end_frame"] - 1}, {"end": v["clip"]["end_frame"] - 2, "reason": None}):
        r = c.post(
            f"/api/clip/{cid}/edit", json={"base_version": svc.clip_view(cid)["version"], **body}, headers=ORIGIN
        )
        assert r.status_code == 200, r.json()
    last = [e for e in an.history(tagged, cid) if e.field == "end_frame"][-1]
    assert last.new == v["clip"]["end_frame"] - 2 and last.reason == "review page: edit"
    # a comment alone sets no reviewer on the page
    r = c.post(
        f"/api/clip/{cid}/comment",
        json={"base_version": svc.clip_view(cid)["version"], "comment": "hm"},
        headers=ORIGIN,
    )
    assert r.status_code == 200 and r.json()["view"]["review"] == {
        "status": "unreviewed",
        "comment": "hm",
        "reviewer": None,
    }


# -- 1: undo only what a person did here, for this clip --------------------------------------------
def test_undo_never_reverts_a_pipeline_batch(tmp_path):
    ds = make_review_dataset(tmp_path, clips=(20, 30, 25), n_videos=2)
    svc = ReviewService(ds, actor="probe")
    ids = svc.queue("all")["ids"]
    cid = ids[0]
    actions = {r["clip_id"]: r["action"] for r in an.read_clips(ds).to_pylist()}
    assert all(actions.values())
    h = svc.history(cid)
    assert h["undo"]["command"] == "tag-actions" and not h["undo"]["undoable"] and h["last_batch"] is None
    assert "v2c-data revert" in h["undo"]["why"]
    c = logged_in(svc)
    r = c.post(f"/api/clip/{cid}/undo", json={"base_version": svc.clip_view(cid)["version"]}, headers=ORIGIN)
    assert r.status_code == 422 and "tag-actions" in r.json()["error"]
    assert {r["clip_id"]: r["action"] for r in an.read_clips(ds).to_pylist()} == actions  # 0 of 6 clips changed
    # an edit made here is undone, and only it
    v = svc.clip_view(cid)
    svc.edit(cid, base_version=v["version"], reason="late", end=v["clip"]["end_frame"] - 3)
    h = svc.history(cid)
    assert h["undo"]["undoable"] and h["undo"]["command"] == "edit" and h["last_batch"] == h["undo"]["batch"]
    before = an.read_clips(ds).to_pylist()
    out = svc.undo_last(cid, base_version=svc.clip_view(cid)["version"])
    after = an.read_clips(ds).to_pylist()
    assert out["clip"]["end_frame"] == v["clip"]["end_frame"]
    changed = [a["clip_id"] for a, b in zip(after, before) if a != b]
    assert changed == [cid]
    # a batch that changed other clips too (a split makes a second clip) is not undone with one key
    v1 = svc.clip_view(ids[1])
    cut = an.split_clip(
        ds, ids[1], at=v1["clip"]["start_frame"] + 5, base_version=v1["version"], reason="two", actor="probe"
    )
    assert len({e.clip_id for e in an.history(ds, batch=cut.batch_id)}) == 2
    h = svc.history(ids[1])
    assert h["undo"]["command"] == "split-clip" and not h["undo"]["undoable"] and "1 other clip" in h["undo"]["why"]


# -- 8: preview builds do not starve the page ------------------------------------------------------
class CountingService(ReviewService):
    """The real service, counting the previews made at once (the page's bound on them)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.active = self.most = 0
        self._count_lock = threading.Lock()

    def preview(self, clip_id):
        with self._count_lock:
            self.active += 1
            self.most = max(self.most, self.active)
        try:
            return super().preview(clip_id)
        finally:
            with self._count_lock:
                self.active -= 1


def test_preview_builds_are_bounded_and_the_api_answers_meanwhile(tmp_path):
    ds = make_review_dataset(tmp_path, clips=(30, 40, 35, 30, 40, 35), n_videos=3, tag=False)
    svc = CountingService(ds, actor="probe", context=60)
    hdr = {"cookie": "v2c_review=tok"}
    ids = svc.queue("all")["ids"]
    with serving(svc) as base:
        with ThreadPoolExecutor(48) as pool:
            futs = [
                pool.submit(httpx.get, f"{base}/api/preview/{ids[i % len(ids)]}", headers=hdr, timeout=300)
                for i in range(48)
            ]
            while svc.most == 0:
                time.sleep(0.01)
            t0 = time.perf_counter()
            r = httpx.get(f"{base}/api/session", headers=hdr, timeout=60)
            waited = time.perf_counter() - t0
            busy = any(not f.done() for f in futs)
            assert all(f.result().status_code == 200 for f in futs)
        assert r.status_code == 200
        assert svc.most <= preview_workers(), svc.most  # bounded: not one thread per request
        assert busy and waited < 5.0, waited  # answered while previews were still being made (loaded CI: generous)
