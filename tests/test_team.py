"""The team server over real HTTP: SQLite users and sessions, Argon2 hashes, uvicorn, httpx.

Covers login / logout / idle expiry, CSRF, throttling, no user enumeration, role and
assignment refusals (403 with a reason), and the audit log's actor being the logged-in user.
"""

from __future__ import annotations

import json
import sqlite3
import statistics
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from v2c_data import annotate as an
from v2c_data.dataset import Dataset
from v2c_data.team.db import TeamDB
from v2c_data.team.errors import TeamError
from v2c_data.team.passwords import TEST_ENV
from v2c_data.team.service import assign_queue
from v2c_data.team.users import add_user, remove_user, set_role

from conftest import write_iit
from team_helpers import PASSWORD, client, login, post, start_team, weak_hashing

weak_hashing()
RECORDS = [
    ("v_1", 0, 10, "righthand carry spatula"),
    ("v_2", 10, 20, "lefthand open lid"),
    ("v_3", 20, 30, "wait"),
    ("w_1", 0, 12, "bothhand pour milk"),
]


@pytest.fixture(scope="module")
def team_ds(tmp_path_factory) -> Path:
    from v2c_data.annotations.importer import import_annotations

    d = tmp_path_factory.mktemp("team")
    import_annotations(d / "ds", [write_iit(d / "train.txt", RECORDS)], "iit-v2c")
    db = TeamDB(d / "ds")
    for name, role in (("ada", "admin"), ("ann", "annotator"), ("rita", "reviewer"), ("bob", "annotator")):
        add_user(db, name, role, PASSWORD)
    assign_queue(d / "ds", db, "ann", spec="all,video:v", by="ada")  # v_1..v_3
    assign_queue(d / "ds", db, "bob", videos=["w"], by="ada")
    return d / "ds"


@pytest.fixture(scope="module")
def server(team_ds):
    srv = start_team(team_ds)
    yield srv
    srv.stop()


def _version(ds: Path) -> int:
    return an.current_version(ds)


def _forget_failures(ds: Path) -> None:
    with TeamDB(ds).write() as c:
        c.execute("DELETE FROM login_failures")


def test_login_page_session_cookie_and_logout(server, team_ds):
    c = client(server.base)
    assert c.get("/api/session").status_code == 401
    r = c.get("/", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/login"
    page = c.get("/login")
    assert page.status_code == 200 and 'name="username"' in page.text and 'name="password"' in page.text
    assert "script" not in page.text  # the form works without any script (CSP forbids inline)
    r = c.post("/login", data={"username": "RITA", "password": PASSWORD})  # names are case-insensitive
    assert r.status_code == 303 and r.headers["location"] == "/"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Secure" not in cookie  # plain HTTP here
    s = c.get("/api/session").json()
    assert (s["user"], s["role"], s["team"]) == ("rita", "reviewer", True)
    assert "review" in s["permissions"] and "users" not in s["permissions"] and len(s["csrf"]) > 30
    assert c.get("/").status_code == 200
    # the database keeps a hash of the session id, never the cookie's id
    sid = c.cookies[next(iter(c.cookies.keys()))].split(".")[0]
    with sqlite3.connect(team_ds / "team.sqlite") as db:
        ids = [r[0] for r in db.execute("SELECT id_hash FROM sessions")]
    assert ids and sid not in ids
    assert post(c, s, "/logout", {}).status_code == 200
    assert c.get("/api/session").status_code == 401


def test_wrong_password_and_unknown_user_look_the_same(server, team_ds, monkeypatch):
    c = client(server.base)
    wrong = c.post("/login", data={"username": "rita", "password": "not her password"})
    unknown = c.post("/login", data={"username": "nobody-here", "password": "not her password"})
    assert wrong.status_code == unknown.status_code == 401
    assert wrong.text == unknown.text and "Wrong user name or password" in wrong.text
    assert "set-cookie" not in wrong.headers
    # the same work for both: with the real Argon2 parameters an unknown name costs one verification too
    monkeypatch.delenv(TEST_ENV)
    add_user(TeamDB(team_ds), "strong", "annotator", PASSWORD)  # hashed with the default parameters
    times = {"wrong": [], "unknown": []}
    for _ in range(3):
        for kind, name in (("wrong", "strong"), ("unknown", "ghost")):
            t0 = time.perf_counter()
            assert c.post("/login", data={"username": name, "password": "bad password"}).status_code == 401
            times[kind].append(time.perf_counter() - t0)
    remove_user(TeamDB(team_ds), "strong")
    _forget_failures(team_ds)
    w, u = statistics.median(times["wrong"]), statistics.median(times["unknown"])
    assert w > 0.02 and 1 / 3 < u / w < 3, times  # a lookup-only refusal would take ~1 ms (u / w ~ 0.01)


def test_idle_session_expires(team_ds):
    srv = start_team(team_ds, idle=1.5)
    try:
        c, s = login(srv.base, "ann")
        time.sleep(0.6)
        assert c.get("/api/session").status_code == 200  # a request restarts the idle clock
        time.sleep(2.0)
        assert c.get("/api/session").status_code == 401
        assert c.get("/", follow_redirects=False).headers["location"] == "/login"
    finally:
        srv.stop()


def test_a_session_read_without_writing_hands_the_writes_it_owes_to_lookup(tmp_path):
    """peek (what the server asks on its event loop) never writes: a session due to be
    touched, or expired, is left to lookup; a removed user's session is gone at once."""
    from v2c_data.team import sessions as sm

    db = TeamDB(tmp_path)
    store = sm.SessionStore(db, idle=60)
    cookie, made = store.create(add_user(db, "peeker", "annotator", PASSWORD))
    assert store.peek(cookie) == (made, False)
    assert store.peek(cookie + "0") == (None, False) and store.peek(None) == (None, False)

    def last_seen() -> float:
        with db.read() as c:
            return c.execute("SELECT last_seen FROM sessions WHERE id_hash = ?", (made.id_hash,)).fetchone()[0]

    with db.write() as c:  # 20 s without a request: the idle clock is due to be restarted
        c.execute("UPDATE sessions SET last_seen = last_seen - 20 WHERE id_hash = ?", (made.id_hash,))
    before = last_seen()
    assert store.peek(cookie) == (None, True) and last_seen() == before  # peek wrote nothing
    assert store.lookup(cookie) == made and last_seen() > before + 19  # lookup touched it
    assert store.peek(cookie) == (made, False)
    with db.write() as c:  # past the idle time: expired
        c.execute("UPDATE sessions SET last_seen = last_seen - 120 WHERE id_hash = ?", (made.id_hash,))
    assert store.peek(cookie) == (None, True)
    assert store.lookup(cookie) is None and store.peek(cookie) == (None, False)  # deleted
    cookie, made = store.create(set_role(db, "peeker", "reviewer"))
    assert store.peek(cookie)[0].user.role == "reviewer"
    remove_user(db, "peeker")
    assert store.peek(cookie) == (None, False)


def test_csrf_and_origin_are_checked_on_every_write(server, team_ds):
    c, s = login(server.base, "ann")
    other, s2 = login(server.base, "bob")
    body = {"base_version": _version(team_ds), "end": 9, "reason": "csrf probe"}
    assert c.post("/api/clip/v_1/edit", json=body).status_code == 403  # no token
    assert c.post("/api/clip/v_1/edit", json=body, headers={"x-csrf-token": "x" * 43}).status_code == 403
    r = c.post("/api/clip/v_1/edit", json=body, headers={"x-csrf-token": s2["csrf"]})  # another session's token
    assert r.status_code == 403 and "CSRF" in r.json()["error"]
    r = c.post("/api/clip/v_1/edit", json=body, headers={"x-csrf-token": s["csrf"], "origin": "http://evil.example"})
    assert r.status_code == 403 and r.json()["error"] == "foreign Origin"
    bare = httpx.Client(base_url=server.base, cookies=c.cookies)
    assert bare.post("/api/clip/v_1/edit", json=body, headers={"x-csrf-token": s["csrf"]}).status_code == 403
    r = c.post(
        "/api/clip/v_1/edit",
        content=json.dumps(body),
        headers={"x-csrf-token": s["csrf"], "content-type": "text/plain"},
    )
    assert r.status_code == 415
    assert c.get("/api/session", headers={"host": "evil.example"}).status_code == 403  # DNS rebinding
    assert [e for e in an.history(team_ds, "v_1") if e.reason == "csrf probe"] == []
    r = post(c, s, "/api/clip/v_1/edit", body)
    assert r.status_code == 200, r.text


def test_failed_logins_are_throttled_per_user_and_per_address(server, team_ds):
    _forget_failures(team_ds)
    c = client(server.base)
    try:
        for _ in range(5):
            assert c.post("/login", data={"username": "bob", "password": "guess"}).status_code == 401
        r = c.post("/login", data={"username": "bob", "password": PASSWORD})  # even the right one now
        assert r.status_code == 429 and int(r.headers["retry-after"]) > 0 and "set-cookie" not in r.headers
        for _ in range(5):  # an unknown name is throttled the same way (nothing to learn from it)
            c.post("/login", data={"username": "ghost", "password": "guess"})
        assert c.post("/login", data={"username": "ghost", "password": "guess"}).status_code == 429
        assert login(server.base, "rita")[1]["user"] == "rita"  # other names still log in
        for i in range(10):
            c.post("/login", data={"username": f"spray{i}", "password": "guess"})
        r = c.post("/login", data={"username": "rita", "password": PASSWORD})  # 20 failures from this address
        assert r.status_code == 429
    finally:
        _forget_failures(team_ds)
    assert login(server.base, "bob")[1]["user"] == "bob"


def test_roles_and_assignment_are_enforced_by_the_server(server, team_ds):
    ann, sa = login(server.base, "ann")
    rita, sr = login(server.base, "rita")
    bob, sb = login(server.base, "bob")
    v = _version(team_ds)
    r = post(ann, sa, "/api/clip/v_2/review", {"status": "accepted", "base_version": v})
    assert r.status_code == 403 and "reviewers" in r.json()["error"]
    assert post(ann, sa, "/api/clip/v_2/comment", {"comment": "hi", "base_version": v}).status_code == 403
    r = post(bob, sb, "/api/clip/v_2/edit", {"base_version": v, "command": "wait", "reason": "not mine"})
    assert r.status_code == 403 and "not assigned to bob" in r.json()["error"]
    r = post(bob, sb, "/api/clip/w_1/edit", {"base_version": v, "command": "bothhand pour water", "reason": "fix"})
    assert r.status_code == 200, r.text  # assigned by video
    r = post(rita, sr, "/api/clip/v_2/review", {"status": "accepted", "base_version": _version(team_ds)})
    assert r.status_code == 200 and r.json()["view"]["review"]["status"] == "accepted"
    r = post(rita, sr, "/api/clip/v_3/edit", {"base_version": _version(team_ds), "end": 29, "reason": "tight"})
    assert r.status_code == 200 and r.json()["view"]["review"]["status"] == "fixed"  # a reviewer's edit
    r = post(rita, sr, "/api/clip/w_1/undo", {"base_version": _version(team_ds), "reason": "no"})  # bob's batch
    assert r.status_code == 403 and "made by bob" in r.json()["error"]
    r = post(rita, sr, "/api/some-new-route", {})  # no such route: the router's 404, after the login check
    assert r.status_code == 404
    ada, sd = login(server.base, "ada")
    r = post(ada, sd, "/api/clip/w_1/undo", {"base_version": _version(team_ds), "reason": "not needed"})
    assert r.status_code == 200, r.text
    assert r.json()["clip"]["command"] == "bothhand pour milk"


def test_the_log_names_the_logged_in_user_never_the_request(server, team_ds):
    ann, sa = login(server.base, "ann")
    body = {
        "base_version": _version(team_ds),
        "command": "righthand stir spatula",
        "reason": "verb",
        "actor": "mallory",
        "reviewer": "mallory",
    }
    assert post(ann, sa, "/api/clip/v_1/edit", body).status_code == 200
    ev = [e for e in an.history(team_ds, "v_1") if e.reason == "verb"]
    assert ev and {e.actor for e in ev} == {"ann"}
    hist = ann.get("/api/clip/v_1/history").json()["events"]
    assert hist[-1]["actor"] == "ann"


def test_removed_users_and_new_roles_apply_at_once(server, team_ds):
    db = TeamDB(team_ds)
    add_user(db, "temp", "annotator", PASSWORD)
    c, s = login(server.base, "temp")
    assert post(c, s, "/api/clip/v_2/review", {"status": "accepted", "base_version": 0}).status_code == 403
    set_role(db, "temp", "reviewer")
    assert c.get("/api/session").json()["role"] == "reviewer"
    remove_user(db, "temp")
    assert c.get("/api/session").status_code == 401


def test_names_are_checked_and_unique(team_ds):
    db = TeamDB(team_ds)
    for bad in ("", "   ", "a\nb", "bi\u202edi", "x" * 65, "tab\there"):
        with pytest.raises(TeamError):
            add_user(db, bad, "annotator", PASSWORD)
    with pytest.raises(TeamError, match="already exists"):
        add_user(db, "ANN", "reviewer", PASSWORD)
    with pytest.raises(TeamError, match="too short"):
        add_user(db, "shorty", "reviewer", "1234567")
    with pytest.raises(TeamError, match="role"):
        add_user(db, "carl", "boss", PASSWORD)
    with sqlite3.connect(team_ds / "team.sqlite") as c:
        assert c.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        hashes = [r[0] for r in c.execute("SELECT password_hash FROM users")]
    assert hashes and all(h.startswith("$argon2id$") and PASSWORD not in h for h in hashes)


def _cli(*args: str, input: str | None = None):
    """The command line in this process (click's runner; each subprocess start costs seconds here)."""
    from click.testing import CliRunner

    from v2c_data.cli.main import cli

    return CliRunner().invoke(cli, list(args), env={"COLUMNS": "200"}, input=input)


def test_users_and_assign_commands(tmp_path):
    from v2c_data.annotations.importer import import_annotations

    ds = tmp_path / "ds"
    import_annotations(ds, [write_iit(tmp_path / "train.txt", RECORDS)], "iit-v2c")
    pw = tmp_path / "pw.txt"
    pw.write_text(PASSWORD + "\n")
    r = _cli("users", "add", str(ds), "<b>ann</b>", "--role", "annotator", "--password-file", str(pw))
    assert r.exit_code == 0, r.output
    assert _cli("users", "add", str(ds), "rita", "--role", "reviewer", "--password-file", str(pw)).exit_code == 0
    r = _cli("users", "add", str(ds), "rita", "--role", "admin", "--password-file", str(pw))
    assert r.exit_code == 1 and "already exists" in r.stderr
    r = _cli("users", "add", str(ds), "evil\x1b[31m", "--role", "admin", "--password-file", str(pw))
    assert r.exit_code == 1 and "control or format character" in r.stderr
    r = _cli("users", "add", str(ds), "carl", "--role", "admin", input="correct horse 1\ncorrect horse 1\n")
    assert r.exit_code == 0, r.output  # the password from a hidden prompt, asked twice
    assert _cli("users", "set-role", str(ds), "rita", "admin").exit_code == 0
    r = _cli("users", "list", str(ds), "--json")
    assert [(u["name"], u["role"]) for u in json.loads(r.stdout)] == [
        ("<b>ann</b>", "annotator"),
        ("carl", "admin"),
        ("rita", "admin"),
    ]
    assert "<b>ann</b>" in _cli("users", "list", str(ds)).stdout  # shown as text, not rich markup
    assert _cli("users", "reset-password", str(ds), "rita", "--password-file", str(pw)).exit_code == 0
    r = _cli("assign", str(ds), "--to", "<b>ann</b>", "--queue", "all,video:v")
    assert r.exit_code == 0 and "3 clip(s)" in r.stdout, r.output
    r = _cli("assign", str(ds), "--to", "rita", "--video", "nope")
    assert r.exit_code == 1 and "no video 'nope'" in r.stderr
    assert _cli("users", "remove", str(ds), "rita").exit_code == 0
    assert "rita" not in _cli("users", "list", str(ds)).stdout


def test_serve_over_tls(tmp_path, team_ds):
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            str(key),
            "-out",
            str(cert),
            "-days",
            "1",
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=DNS:localhost,IP:127.0.0.1",
        ],
        check=True,
        capture_output=True,
    )
    import os
    import sys

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "v2c_data.cli.main",
            "serve",
            str(team_ds),
            "--json",
            "--tls-cert",
            str(cert),
            "--tls-key",
            str(key),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, TEST_ENV: "1"},
    )
    try:
        url = json.loads(proc.stdout.readline())["url"]
        base = url.rsplit("/login", 1)[0]
        assert base.startswith("https://127.0.0.1:")
        import ssl

        c = httpx.Client(
            base_url=base, verify=ssl.create_default_context(cafile=str(cert)), headers={"origin": base}, timeout=30
        )
        r = c.post("/login", data={"username": "rita", "password": PASSWORD})
        assert r.status_code == 303
        ck = r.headers["set-cookie"]
        assert ck.startswith("__Host-v2c_team_") and "Secure" in ck and "HttpOnly" in ck
        assert "strict-transport-security" in r.headers
        s = c.get("/api/session").json()
        assert s["user"] == "rita"
        c.close()
    finally:
        proc.terminate()
        proc.wait(15)


def _serve(ds: Path, *args: str) -> tuple[subprocess.Popen, str]:
    import os
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "v2c_data.cli.main", "serve", str(ds), "--json", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, TEST_ENV: "1"},
    )
    line = proc.stdout.readline()
    assert line, proc.stderr.read()
    return proc, json.loads(line)["url"].rsplit("/login", 1)[0]


def test_serve_trusts_forwarded_headers_only_from_the_proxies_it_is_told(team_ds):
    """A local client's own X-Forwarded-For does not move it to another address in the login throttle."""
    proc, base = _serve(team_ds)
    try:
        r = httpx.post(
            base + "/login",
            data={"username": "rita", "password": "wrong one"},
            headers={"origin": base, "x-forwarded-for": "10.9.9.9"},
            timeout=30,
        )
        assert r.status_code == 401
        with sqlite3.connect(team_ds / "team.sqlite") as db:
            keys = {k for kind, k in db.execute("SELECT kind, key FROM login_failures") if kind == "address"}
        assert keys == {"127.0.0.1"}, keys
    finally:
        proc.terminate()
        proc.wait(15)
    _forget_failures(team_ds)
    proc, base = _serve(team_ds, "--forwarded-allow-ips", "127.0.0.1")
    try:  # named: the proxy's header is the client's address
        httpx.post(
            base + "/login",
            data={"username": "rita", "password": "wrong one"},
            headers={"origin": base, "x-forwarded-for": "203.0.113.7"},
            timeout=30,
        )
        with sqlite3.connect(team_ds / "team.sqlite") as db:
            assert ("address", "203.0.113.7") in db.execute("SELECT kind, key FROM login_failures").fetchall()
    finally:
        proc.terminate()
        proc.wait(15)
        _forget_failures(team_ds)
    # an https public URL behind a proxy that is not named: refused with what to do
    r = _cli("serve", str(team_ds), "--public-url", "https://team.example.org")
    assert r.exit_code != 0 and "--forwarded-allow-ips" in r.output, r.output


def test_behind_a_tls_proxy(team_ds):
    """What nginx or Caddy sends (README's config): the public Host, X-Forwarded-Proto/-For from 127.0.0.1."""
    srv = start_team(team_ds, public={"team.example.org"}, forwarded="127.0.0.1")
    try:
        pub = "https://team.example.org"
        proxied = {
            "host": "team.example.org",
            "x-forwarded-proto": "https",
            "x-forwarded-for": "203.0.113.9",
            "origin": pub,
        }
        c = httpx.Client(base_url=srv.base, headers=proxied, timeout=30)
        assert c.post("/login", data={"username": "rita", "password": "wrong one"}).status_code == 401
        with sqlite3.connect(team_ds / "team.sqlite") as db:  # throttled by the client's address, not the proxy's
            assert ("address", "203.0.113.9") in db.execute("SELECT kind, key FROM login_failures").fetchall()
        _forget_failures(team_ds)
        r = c.post("/login", data={"username": "rita", "password": PASSWORD})
        ck = r.headers["set-cookie"]
        assert r.status_code == 303 and ck.startswith("__Host-v2c_team=") and "Secure" in ck
        assert "strict-transport-security" in r.headers
        c.cookies.set("__Host-v2c_team", ck.split(";")[0].split("=", 1)[1])
        assert c.get("/api/session").json()["user"] == "rita"
        plain = c.post(
            "/login", data={"username": "rita", "password": PASSWORD}, headers={"origin": "http://team.example.org"}
        )  # the http:// origin is another site
        assert plain.status_code == 403
    finally:
        srv.stop()


def test_live_updates_reach_other_pages_of_that_video(server, team_ds):
    import threading

    rita, _ = login(server.base, "rita")
    ann, sa = login(server.base, "ann")
    bob, sb = login(server.base, "bob")
    got: list[tuple[float, str, dict]] = []

    def listen() -> None:
        with rita.stream("GET", "/api/events", params={"video": "v"}, timeout=30) as r:
            assert r.headers["content-type"].startswith("text/event-stream")
            name = None
            for line in r.iter_lines():
                if line.startswith("event: "):
                    name = line[7:]
                elif line.startswith("data: "):
                    got.append((time.monotonic(), name, json.loads(line[6:])))
                    if name == "change" and len(got) >= 2:
                        return

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    deadline = time.monotonic() + 10
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    assert got and got[0][1] == "hello"
    r = post(bob, sb, "/api/clip/w_1/edit", {"base_version": _version(team_ds), "end": 11, "reason": "other video"})
    assert r.status_code == 200
    r = post(ann, sa, "/api/clip/v_2/edit", {"base_version": _version(team_ds), "end": 19, "reason": "live"})
    assert r.status_code == 200
    acked = time.monotonic()
    t.join(10)
    change = got[1]
    assert change[1] == "change" and change[2]["actor"] == "ann" and change[2]["clips"] == ["v_2"]
    assert "end_frame" in change[2]["fields"] and change[2]["batch_id"] == r.json()["batch_id"]
    assert change[0] - acked < 2.0  # well within the 2 s the page promises
    assert all("w_1" not in m.get("clips", []) for _, _, m in got)  # another video's batch is not sent


def test_per_person_progress_in_info(server, team_ds):
    from v2c_data.info import dataset_info

    rita, sr = login(server.base, "rita")
    ann, sa = login(server.base, "ann")
    r = post(
        ann,
        sa,
        "/api/clip/v_1/edit",
        {"base_version": _version(team_ds), "command": "righthand take spatula", "reason": "progress"},
    )
    assert r.status_code == 200, r.text
    r = post(
        rita,
        sr,
        "/api/clip/v_1/review",
        {"status": "rejected", "base_version": _version(team_ds), "comment": "late start"},
    )
    assert r.status_code == 200, r.text
    team = dataset_info(team_ds).to_dict()["team"]
    assert team["ann"]["role"] == "annotator" and team["ann"]["assigned"] == 3
    assert team["ann"]["annotated"] >= 1 and team["ann"]["annotated_rejected"] >= 1  # v_1, edited by ann earlier
    assert team["rita"]["reviewed"] >= 1 and team["rita"]["rejected"] >= 1
    assert team["bob"]["assigned"] == 1  # by video: w_1
    out = _cli("info", str(team_ds), "--json")
    assert json.loads(out.stdout)["team"]["rita"]["rejected"] == team["rita"]["rejected"]


def test_serve_options_are_checked_before_anything_listens(team_ds, tmp_path):
    from v2c_data.errors import ConfigError
    from v2c_data.team.server import ServeOptions, _checked, public_hosts

    with pytest.raises(ConfigError, match="wildcard"):
        _checked(ServeOptions(host="0.0.0.0"))
    _checked(ServeOptions(host="0.0.0.0", public_urls=["https://team.example.org"], forwarded_allow_ips="127.0.0.1"))
    with pytest.raises(ConfigError, match="forwarded-allow-ips"):
        _checked(ServeOptions(host="0.0.0.0", public_urls=["https://team.example.org"]))
    with pytest.raises(ConfigError, match="both a certificate and its key"):
        _checked(ServeOptions(tls_cert=str(tmp_path / "c.pem")))
    with pytest.raises(ConfigError, match="no such file"):
        _checked(ServeOptions(tls_cert=str(tmp_path / "c.pem"), tls_key=str(tmp_path / "k.pem")))
    with pytest.raises(ConfigError, match="public URL"):
        public_hosts(["team.example.org"])
    empty = tmp_path / "empty"
    from v2c_data.annotations.importer import import_annotations

    import_annotations(empty, [write_iit(tmp_path / "train.txt", RECORDS)], "iit-v2c")
    r = _cli("serve", str(empty))
    assert r.exit_code == 1 and "no users yet" in r.stderr


def test_creating_on_a_gap_needs_the_video_assigned(server, team_ds):
    """The page's new-clip routes (create on a gap, split, merge, delete) are in the permission table:
    an annotator makes them on an assigned video or clip only, a reviewer not at all."""
    ann, sa = login(server.base, "ann")
    bob, sb = login(server.base, "bob")
    rita, sr = login(server.base, "rita")
    gap = {"start": 20, "end": 30, "command": "lefthand stir pot"}
    r = post(ann, sa, "/api/video/w/create", {**gap, "base_version": _version(team_ds)})  # ann has v's clips, not w
    assert r.status_code == 403 and "video w is not assigned to ann" in r.json()["error"]
    r = post(rita, sr, "/api/video/w/create", {**gap, "base_version": _version(team_ds)})
    assert r.status_code == 403 and "create clips" in r.json()["error"]
    r = post(bob, sb, "/api/video/w/create", {**gap, "base_version": _version(team_ds)})  # bob has the video w
    assert r.status_code == 200, r.text
    made = r.json()["clip"]["clip_id"]
    assert made.startswith("w_") and an.history(team_ds, made)[-1].actor == "bob"  # the logged-in user, in the log
    assert post(ann, sa, f"/api/clip/{made}/delete", {"base_version": _version(team_ds)}).status_code == 403
    r = post(bob, sb, f"/api/clip/{made}/delete", {"base_version": _version(team_ds)})
    assert r.status_code == 200 and r.json()["deleted"] == made, r.text


def test_merging_needs_the_next_clip_assigned_too(server, team_ds):
    """A merge changes the next clip as well: an annotator may not merge into a clip not theirs."""
    ada, sd = login(server.base, "ada")
    ann, sa = login(server.base, "ann")
    r = post(
        ada, sd, "/api/video/v/create", {"start": 30, "end": 40, "command": "wait", "base_version": _version(team_ds)}
    )
    assert r.status_code == 200, r.text
    extra = r.json()["clip"]["clip_id"]  # after v_3, assigned to nobody
    try:
        r = post(ann, sa, "/api/clip/v_3/merge-next", {"base_version": _version(team_ds)})
        assert (
            r.status_code == 403 and f"clip {extra}" in r.json()["error"] and "not assigned to ann" in r.json()["error"]
        )
        assert extra in {c["clip_id"] for c in Dataset.open(team_ds).read("clips").to_pylist()}  # nothing merged
    finally:
        assert post(ada, sd, f"/api/clip/{extra}/delete", {"base_version": _version(team_ds)}).status_code == 200


def test_team_progress_is_for_admins(server, team_ds):
    ada, _ = login(server.base, "ada")
    ann, _ = login(server.base, "ann")
    p = ada.get("/api/team/progress")
    assert p.status_code == 200 and p.json()["ann"]["assigned"] == 3 and p.json()["bob"]["role"] == "annotator"
    r = ann.get("/api/team/progress")
    assert r.status_code == 403 and "only admins" in r.json()["error"]


def test_queues_mine_and_annotated(server, team_ds):
    ann, sa = login(server.base, "ann")
    rita, sr = login(server.base, "rita")
    assert set(ann.get("/api/queue", params={"spec": "mine"}).json()["ids"]) == {"v_1", "v_2", "v_3"}
    r = post(
        ann,
        sa,
        "/api/clip/v_2/edit",
        {"base_version": _version(team_ds), "command": "lefthand close lid", "reason": "stage one"},
    )
    assert r.status_code == 200, r.text
    q = rita.get("/api/queue", params={"spec": "annotated"}).json()
    assert "v_2" in q["ids"] and q["spec"] == "annotated"
    assert (
        post(rita, sr, "/api/clip/v_2/review", {"status": "accepted", "base_version": _version(team_ds)}).status_code
        == 200
    )
    assert "v_2" not in rita.get("/api/queue", params={"spec": "annotated"}).json()["ids"]  # stage two done
    assert rita.get("/api/queue", params={"spec": "mine,annotated"}).json()["ids"] == []  # rita has nothing assigned


def test_event_stream_ends_with_its_session(server, team_ds):
    """The stream ends with "bye" once its session does. The batches the previous tests logged
    just before it opened may come first (the server's one poller looks every 0.25 s, and the
    hello names the version it had seen): none is newer than the dataset was at the open."""
    db = TeamDB(team_ds)
    add_user(db, "brief", "reviewer", PASSWORD)
    c, _ = login(server.base, "brief")
    names, ids = [], []
    opened_at = _version(team_ds)
    with c.stream("GET", "/api/events", params={"video": "v"}, timeout=20) as r:
        for line in r.iter_lines():
            if line.startswith("id: "):
                ids.append(int(line[4:]))
            if line.startswith("event: "):
                names.append(line[7:])
                if names == ["hello"]:
                    remove_user(db, "brief")
            if "bye" in names:
                break
    assert names[0] == "hello" and names[-1] == "bye"
    assert set(names[1:-1]) <= {"change"} and all(v <= opened_at for v in ids), (names, ids, opened_at)


def test_the_page_is_told_what_the_user_may_not_do(server, team_ds):
    """``/api/session`` lists the role's refusals; each clip view the actions refused on that
    clip, from the server's own check (role, and an annotator's assignment), with the reason."""
    ann, sa = login(server.base, "ann")
    rita, sr = login(server.base, "rita")
    ada, sd = login(server.base, "ada")
    assert "review" not in sa["permissions"] and "reviewers" in sa["refusals"]["review"]
    assert "edit" not in sa["refusals"] and "split" not in sa["refusals"]
    assert set(sr["refusals"]) >= {"create", "split", "merge", "delete"} and "review" not in sr["refusals"]
    assert sd["refusals"] == {}
    mine = ann.get("/api/clip/v_1").json()["refused"]
    assert set(mine) == {"review", "comment", "create"}  # edit, split, delete, merge with v_2: all ann's clips
    assert mine["create"].startswith("video v is not assigned to ann")  # her clips were assigned, not the video
    other = ann.get("/api/clip/w_1").json()["refused"]
    assert {"edit", "split", "merge", "delete", "undo", "create"} <= set(other)
    assert other["edit"] == "clip w_1 is not assigned to ann; ask an admin to assign it"
    assert other["create"].startswith("video w is not assigned to ann")
    # what the page is told matches what the server does
    r = post(ann, sa, "/api/clip/w_1/split", {"at": 5, "base_version": _version(team_ds)})
    assert r.status_code == 403 and r.json()["error"] == other["split"]
    theirs = rita.get("/api/clip/w_1").json()["refused"]
    assert "edit" not in theirs and "review" not in theirs and "split" in theirs
    assert ada.get("/api/clip/w_1").json()["refused"] == {}


def test_a_reviewers_edit_is_one_batch(server, team_ds):
    """The edit and the ``fixed`` it brings are one audited change: one version, one history
    step, and one undo takes both back."""
    rita, sr = login(server.base, "rita")
    before = Dataset.open(team_ds).read("clips").to_pylist()
    old = next(r for r in before if r["clip_id"] == "w_1")["command"]
    v = _version(team_ds)
    r = post(rita, sr, "/api/clip/w_1/edit", {"base_version": v, "command": "bothhand pour water", "reason": "fix"})
    assert r.status_code == 200, r.text
    assert r.json()["version"] == v + 1 and r.json()["view"]["review"]["status"] == "fixed"
    batch = r.json()["batch_id"]
    events = [e for e in an.history(team_ds, "w_1") if e.version > v]
    assert {e.batch_id for e in events} == {batch}
    assert {e.field for e in events} >= {"command", "status", "reviewer"}
    assert next(e for e in events if e.field == "status").new == "fixed"
    hist = rita.get("/api/clip/w_1/history").json()
    assert hist["last_batch"] == batch and hist["undo"]["command"] == "edit"
    r = post(rita, sr, "/api/clip/w_1/undo", {"base_version": _version(team_ds), "reason": "one step"})
    assert r.status_code == 200, r.text
    assert r.json()["clip"]["command"] == old and r.json()["view"]["review"]["status"] != "fixed"


def test_local_commands_on_a_team_dataset_write_as_an_admin_only(team_ds):
    """No free-text actor on a team dataset: the local page and edit commands take one of its
    admins, and refuse anyone else (made up, or a member whose role the server would check)."""
    v = _version(team_ds)
    r = _cli("accept", str(team_ds), "v_1", "--actor", "rita")
    assert r.exit_code == 1 and "'rita' is a team reviewer" in r.stderr and "admins (ada)" in r.stderr
    r = _cli("edit", str(team_ds), "v_1", "--command", "wait", "--why", "x", "--actor", "mallory")
    assert r.exit_code == 1 and "'mallory' is not one of its users" in r.stderr and "v2c-data serve" in r.stderr
    r = _cli("review", str(team_ds), "--actor", "ann")  # refused before anything listens
    assert r.exit_code == 1 and "'ann' is a team annotator" in r.stderr
    assert _version(team_ds) == v
    assert _cli("tag", str(team_ds)).exit_code == 0  # listing writes nothing: no actor needed
    r = _cli("tag", str(team_ds), "checked-by-ada", "--actor", "ADA")  # names match as the login does
    assert r.exit_code == 0, r.stderr
    assert an.tags(team_ds)["checked-by-ada"]["actor"] == "ada"
