"""Benchmark the team server under a team's load: simulated users editing and reviewing.

Builds a dataset of ``--clips`` clips (IIT-V2C records, no videos needed: the load is the
API, not previews), adds ``--users`` users (half annotators, each assigned their own
clips; half reviewers, each with their own clips to review), starts ``v2c-data serve`` in
a subprocess and lets every user work for ``--seconds`` seconds through its own HTTP
session (an httpx client that logged in through the form): annotators open a clip and
change its command; reviewers open a clip and accept or reject it. A server-sent event
stream listens to every batch. With ``--kill`` the server is SIGKILLed half-way and
started again (the users' sessions live in ``team.sqlite``, so they carry on).

Measured:

- ``serve_<kind>_p50_ms`` / ``_p95_ms``: latency per request kind (``clip`` = open a
  clip, ``edit``, ``review``), over HTTP, and ``serve_<kind>_timeouts``: requests of that
  kind with no answer within the client's 30 s (not in the percentiles);
- ``serve_live_delay_p50_ms`` / ``_p95_ms``: from an edit's acknowledgement to its batch
  arriving on the event stream (negative when the event beat the HTTP answer);
- ``serve_acknowledged`` (and ``serve_writes_per_s``), ``serve_refused``, ``serve_lost``, ``serve_duplicated``: every acknowledged write
  is looked up afterwards: its batch in the log exactly once, and the last acknowledged
  value of each clip in ``clips.parquet`` / the review states. Goal: 0 lost, 0 duplicated.
- ``serve_requests_per_s`` and ``serve_server_cpu_per_request_ms`` (the server process's CPU
  time over the load per request; steadier between runs than the rates, which move with
  whatever shares the cores; not with ``--kill``);
- the baseline, first (``--single N``): one client alone, ``serve_single_client_clip_ms`` /
  ``_edit_ms`` (median of N), and ``serve_team_layer_p50_ms`` / ``_p95_ms``: the team
  layer's own work per request (session lookup and role / assignment check in SQLite).

``segment`` runs on the same dataset during the load (``--segment cut``, the default:
``segment --write-clips`` over real videos, one small MJPG AVI written with OpenCV and
hard-linked as every video of the dataset, flat layout; ``index``: without cutting clip
files; ``none``: not at all). It starts with the users; when it outlasts the load the check
waits for it, so the lost / duplicated figures hold for the log and ``clips.parquet`` after
segment's own commits. ``serve_segment_s`` is its wall time, ``serve_segment_overlap`` the
share of the load it ran through (1.0: the whole load).

With ``--think SECONDS`` every user waits an exponential think time of that mean before each
request, as people work (the issue's paced targets); without it the users never pause (a
closed loop: the saturation run).

With ``--peer label-studio`` the same team and mix then run against Label Studio 1.23.2 (its
own virtualenv, ``bench/label_studio/make_venv.sh``, made when missing; started as its users
start it: ``label-studio start``, see ``bench/label_studio/peer.py``), printed as
``serve_peer_*`` and side by side with ours (``serve_vs_peer_*_ratio``: how many times better
ours is). The peer runs without segment and without ``--kill``.

Run: ``python bench/bench_serve.py [--clips 11000] [--users 20] [--seconds 60] [--think 3] [--kill] [--segment cut]``
(the issue's size is the default, with ``--kill``); ``--tagged`` tags the dataset first, so every edit re-tags its new command (spaCy), as on a curated dataset.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import print_machine  # noqa: E402

from v2c_data import annotate as an  # noqa: E402
from v2c_data.annotations.importer import import_annotations  # noqa: E402
from v2c_data.dataset import Dataset  # noqa: E402
from v2c_data.team.assignments import assign  # noqa: E402
from v2c_data.team.db import TeamDB  # noqa: E402
from v2c_data.team.users import add_user  # noqa: E402

PASSWORD = "bench password 1"
ACTIVITIES = ("cereals", "coffee", "friedegg", "juice", "milk", "pancake", "salat", "sandwich", "scrambledegg", "tea")
PER_VIDEO = 25


def build(root: Path, n: int) -> tuple[Path, list[str]]:
    """An imported dataset of ``n`` clips (25 per video, 20 frames each; videos: :func:`write_videos`)."""
    videos = [f"P{p:02d}_cam01_P{p:02d}_{a}" for p in range(3, 55) for a in ACTIVITIES]
    lines, ids = [], []
    for i in range(n):
        vid, k = videos[(i // PER_VIDEO) % len(videos)], i % PER_VIDEO + 1
        if i // PER_VIDEO >= len(videos):
            vid = f"{vid}x{i // (PER_VIDEO * len(videos))}"
        cid = f"{vid}_{k}"
        lines.append(f"{cid}\n{(k - 1) * 20} {k * 20}\nrighthand carry spatula\n\n")
        ids.append(cid)
    (root / "train.txt").write_text("".join(lines))
    import_annotations(root / "ds", [root / "train.txt"], "iit-v2c")
    return root / "ds", ids


def write_videos(root: Path, video_ids: list[str], frames: int) -> Path:
    """One real ``frames``-frame MJPG AVI (64x48, the frame number drawn in), hard-linked as
    ``<video_id>.avi`` for every id: segment decodes each of them, as it would IIT-V2C's."""
    import cv2
    import numpy as np

    out = root / "avi_video"
    out.mkdir()
    first = out / f"{video_ids[0]}.avi"
    w = cv2.VideoWriter(str(first), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (64, 48))
    for i in range(frames):
        img = np.full((48, 64, 3), (i * 5) % 256, np.uint8)
        cv2.putText(img, str(i), (2, 40), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1)
        w.write(img)
    w.release()
    for vid in video_ids[1:]:
        os.link(first, out / f"{vid}.avi")
    return out


def start_segment(ds: Path, videos: Path, mode: str) -> subprocess.Popen | None:
    """``v2c-data segment`` on the dataset in a subprocess (None for mode ``none``)."""
    if mode == "none":
        return None
    cmd = [sys.executable, "-m", "v2c_data.cli.main", "segment", str(ds), "--videos", str(videos), "--layout", "flat"]
    p = subprocess.Popen(cmd + (["--write-clips", "--codec", "mjpg"] if mode == "cut" else []) + ["--json"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    p.started = time.monotonic()  # type: ignore[attr-defined]
    threading.Thread(target=_drain, args=(p,), daemon=True).start()
    return p


def _drain(p: subprocess.Popen) -> None:
    """Keep segment's progress lines (stderr) flowing: when each video was done, and the last lines."""
    tail: list[str] = []
    p.done_at = []  # type: ignore[attr-defined]
    for line in p.stderr:
        tail = (tail + [line])[-5:]
        try:
            ev = json.loads(line)
        except ValueError:
            continue
        if ev.get("unit") == "videos" and ev.get("kind") == "advance":
            p.done_at.append((time.monotonic(), ev["done"], ev.get("total")))  # type: ignore[attr-defined]
    p.tail = "".join(tail)  # type: ignore[attr-defined]


def start(ds: Path, port: int) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([sys.executable, "-m", "v2c_data.cli.main", "serve", str(ds), "--port", str(port), "--json",
                          "--queue", "all"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    url = json.loads(p.stdout.readline())["url"]
    return p, url.rsplit("/login", 1)[0]


class User(threading.Thread):
    """One person: logs in, then works through their own clips until told to stop."""

    def __init__(self, base: str, name: str, role: str, clips: list[str], stop: threading.Event, log: dict,
                 think: float = 0.0):
        super().__init__(daemon=True)
        self.base, self.name, self.role, self.clips, self.stop, self.log = base, name, role, clips, stop, log
        self.think = think  # mean seconds between a user's requests (exponential); 0: none (saturation)
        self.rng = random.Random(name)
        self.last_status: dict[str, str] = {}  # a reviewer's last status set per clip
        self.c = httpx.Client(base_url=base, headers={"origin": base}, timeout=30)
        r = self.c.post("/login", data={"username": name, "password": PASSWORD})
        assert r.status_code == 303, r.text
        self.csrf = self.c.get("/api/session").json()["csrf"]

    def review_status(self, cid: str, i: int) -> str:
        """2 accepts : 1 reject; a clip seen again gets the other status (the same one again
        would change nothing: no batch to find in the log)."""
        last = self.last_status.get(cid)
        value = ("rejected" if last == "accepted" else "accepted") if last else ("accepted" if i % 3 else "rejected")
        self.last_status[cid] = value
        return value

    def _pause(self) -> None:
        if self.think > 0:
            self.stop.wait(self.rng.expovariate(1.0 / self.think))

    def _timed(self, kind: str, fn) -> httpx.Response | None:
        self._pause()
        t0 = time.perf_counter()
        try:
            r = fn()
        except httpx.TimeoutException:  # no answer within the client's 30 s: counted per kind, not a latency
            self.log.setdefault("timeouts", []).append(kind)
            return None
        except httpx.HTTPError:
            self.log["errors"].append(kind)
            time.sleep(0.2)  # the server is restarting
            return None
        t1 = time.perf_counter()
        self.log["lat"].setdefault(kind, []).append((t1 - t0) * 1000)
        # when it ran (monotonic): with --kill, the requests that waited on the restart are told apart
        self.log.setdefault("spans", {}).setdefault(kind, []).append((time.monotonic() - (t1 - t0), time.monotonic()))
        return r

    def run(self) -> None:
        i = 0
        while not self.stop.is_set():
            cid = self.clips[i % len(self.clips)]
            i += 1
            r = self._timed("clip", lambda: self.c.get(f"/api/clip/{cid}"))
            if r is None or r.status_code != 200:
                continue
            v = r.json()["version"]
            if self.role == "annotator":
                value = (f"righthand {EDIT_VERBS[0]} spatula {i}" if i % 2 else f"lefthand {EDIT_VERBS[1]} spatula {i}")
                body, path, kind = {"base_version": v, "command": value, "reason": "bench"}, "edit", "edit"
            else:
                value = self.review_status(cid, i)
                body, path, kind = {"base_version": v, "status": value}, "review", "review"
            r = self._timed(kind, lambda: self.c.post(f"/api/clip/{cid}/{path}", json=body,
                                                      headers={"x-csrf-token": self.csrf}))
            if r is not None and r.status_code == 200:
                self.log["acks"].append((time.monotonic(), kind, cid, r.json()["clip"]["command"] if kind == "edit"
                                         else value, r.json()["batch_id"], r.json()["version"]))
            elif r is not None:
                self.log["refused"].append((kind, r.status_code, r.text[:200]))


def listen(base: str, cookies: httpx.Cookies, stop: threading.Event, arrivals: dict) -> None:
    """Record when each batch arrives on the event stream (reconnecting after a restart with
    Last-Event-ID, as a browser's EventSource does, so the server replays what it missed)."""
    last_id: str | None = None
    while not stop.is_set():
        try:
            headers = {"last-event-id": last_id} if last_id else {}
            with httpx.Client(base_url=base, cookies=cookies, timeout=None) as c, c.stream(
                "GET", "/api/events", headers=headers
            ) as r:
                for line in r.iter_lines():
                    if line.startswith("id: "):
                        last_id = line[4:]
                    if line.startswith("data: "):
                        arrivals.setdefault(json.loads(line[6:]).get("batch_id"), time.monotonic())
                    if stop.is_set():
                        return
        except httpx.HTTPError:
            time.sleep(0.2)


def verify(ds: Path, acks: list) -> tuple[int, int]:
    """(lost, duplicated): acknowledged batches missing from (or repeated in) the log; final values kept."""
    events = an.history(ds)
    per_batch: dict[str, set[int]] = {}
    for e in events:
        per_batch.setdefault(e.batch_id, set()).add(e.seq)
    noop = [a for a in acks if a[4] is None]  # acknowledged, nothing to change: no batch (the value is checked below)
    if noop:
        print(f"{len(noop)} acknowledged writes changed nothing (no batch); their values are checked all the same")
    acks_b = [a for a in acks if a[4] is not None]
    missing = [a for a in acks_b if a[4] not in per_batch]
    for a in missing[:5]:
        print(f"LOST: acknowledged {a[1]} of {a[2]} ({a[3]!r}), batch {a[4]}: not in the log", flush=True)
    lost = len(missing)
    batches = [a[4] for a in acks_b]
    dup = len(batches) - len(set(batches))
    clips = {r["clip_id"]: r for r in Dataset.open(ds).read("clips").to_pylist()}
    reviews = {r["clip_id"]: r for r in an.read_reviews(ds).to_pylist()}
    last: dict[tuple[str, str], str] = {}
    seen_at: dict[tuple[str, str], tuple[str, int]] = {}
    version_of = {e.batch_id: e.version for e in events}
    for _, kind, cid, value, batch, answered in sorted(acks):
        last[(kind, cid)] = value
        seen_at[(kind, cid)] = (batch, answered)
    for (kind, cid), value in last.items():
        now = clips[cid]["command"] if kind == "edit" else (reviews.get(cid) or {}).get("status")
        if now != value:
            batch, answered = seen_at[(kind, cid)]
            print(f"LOST: the last acknowledged {kind} of {cid} set {value!r}; the files say {now!r} (batch "
                  f"{batch} of version {version_of.get(batch)}, answered with the view of version {answered})", flush=True)
        lost += now != value
    return lost, dup


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def free_port() -> int:
    """A free TCP port on loopback (bound and released, so the server can take it, twice with --kill)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def team(ds: Path, ids: list[str], n: int) -> tuple[list[tuple[str, str]], dict[str, list[str]]]:
    """``n`` users, half annotators (assigned their share of the clips), half reviewers, plus a watcher."""
    db = TeamDB(ds)
    names = [(f"user{i:02d}", "annotator" if i % 2 == 0 else "reviewer") for i in range(n)]
    share = len(ids) // n
    work = {}
    for i, (name, role) in enumerate(names):
        add_user(db, name, role, PASSWORD)
        work[name] = ids[i * share:(i + 1) * share]
        if role == "annotator":
            assign(db, name, clips=work[name], by="bench")
    add_user(db, "watcher", "reviewer", PASSWORD)
    return names, work


def load(ds: Path, names, work, seconds: float, kill: bool,
         segment_run: Callable[[], subprocess.Popen | None] = lambda: None,
         think: float = 0.0) -> tuple[dict, dict, float]:
    """Run the users against a fresh server for ``seconds`` (``segment_run`` starts segment with
    them); returns the log, event arrivals and the time."""
    port = free_port()
    proc, base = start(ds, port)
    log: dict = {"lat": {}, "acks": [], "errors": [], "refused": []}
    stop = threading.Event()
    users = [User(base, n, r, work[n], stop, log, think) for n, r in names]
    watcher = httpx.Client(base_url=base, headers={"origin": base})
    watcher.post("/login", data={"username": "watcher", "password": PASSWORD})
    arrivals: dict = {}
    heard = threading.Event()  # the listener stops only after the last writes had time to arrive
    threading.Thread(target=listen, args=(base, watcher.cookies, heard, arrivals), daemon=True).start()
    time.sleep(1.0)
    t0 = time.monotonic()
    cpu0 = cpu_seconds(proc.pid)
    for u in users:
        u.start()
    seg = segment_run()
    if kill:
        time.sleep(seconds / 2)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        log["killed_at"] = time.monotonic()
        print(f"killed the server after {log['killed_at'] - t0:.1f} s; restarting", flush=True)
        proc, _ = start(ds, port)
        log["ready_at"] = time.monotonic()
        print(f"the restarted server answered {log['ready_at'] - log['killed_at']:.1f} s after the kill", flush=True)
    time.sleep(max(0.0, seconds - (time.monotonic() - t0)))
    if "killed_at" not in log:  # the server's own CPU over the load (a restarted one's start-up would blur it)
        log["server_cpu_s"] = cpu_seconds(proc.pid) - cpu0
    stop.set()
    for u in users:
        u.join(30)
    elapsed = time.monotonic() - t0
    log["segment"] = finish_segment(seg, t0, elapsed)
    time.sleep(2.0)
    heard.set()
    proc.send_signal(signal.SIGTERM)
    proc.wait(30)
    return log, arrivals, elapsed


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def finish_segment(seg: subprocess.Popen | None, t0: float, elapsed: float) -> dict | None:
    """Wait for segment (it may outlast the load): its seconds, exit code and the share of the load it ran through."""
    if seg is None:
        return None
    while seg.poll() is None:  # polled, so its end is seen within 0.1 s however long it runs
        time.sleep(0.1)
    took = time.monotonic() - seg.started
    time.sleep(0.2)
    err = getattr(seg, "tail", "")
    overlap = (min(seg.started + took, t0 + elapsed) - seg.started) / elapsed
    done = getattr(seg, "done_at", [])
    during = max((d for t, d, _ in done if t <= t0 + elapsed), default=0)
    total = done[-1][2] if done else None
    return {"seconds": took, "rc": seg.returncode, "overlap": overlap, "stderr": err[-500:],
            "videos_during_load": during, "videos": total}


def single(ds: Path, work: dict[str, list[str]], n: int) -> None:
    """Baseline: one client alone (``n`` open + edit pairs), and the team layer's own cost per request."""
    from v2c_data.team.policy import check_request
    from v2c_data.team.sessions import SessionStore
    from v2c_data.team.users import get_user

    proc, base = start(ds, free_port())
    try:
        name = next(iter(work))
        u = User(base, name, "annotator", work[name], threading.Event(), {"lat": {}, "acks": [], "errors": [],
                                                                           "refused": []})
        for i in range(n):
            cid = work[name][-1 - i]  # clips the load will not touch first
            u._timed("clip", lambda: u.c.get(f"/api/clip/{cid}"))
            v = u.c.get(f"/api/clip/{cid}").json()["version"]
            u._timed("edit", lambda: u.c.post(f"/api/clip/{cid}/edit", headers={"x-csrf-token": u.csrf},
                                              json={"base_version": v, "command": f"lefthand {EDIT_VERBS[0]} lid {i}",
                                                    "reason": "baseline"}))
        for kind, xs in sorted(u.log["lat"].items()):
            print(f"RESULT serve_single_client_{kind}_ms {statistics.median(xs):.1f} ms")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
    db = TeamDB(ds)
    store = SessionStore(db)
    cookie, _ = store.create(get_user(db, name))
    ts = []
    for cid in work[name][:200]:
        t0 = time.perf_counter()
        check_request(db, store.lookup(cookie), "clip.edit", {"clip_id": cid}, lambda c: c.rsplit("_", 1)[0])
        ts.append((time.perf_counter() - t0) * 1000)
    print(f"RESULT serve_team_layer_p50_ms {statistics.median(ts):.2f} ms")
    print(f"RESULT serve_team_layer_p95_ms {pct(ts, 0.95):.2f} ms")


#: The verbs of the annotators' new commands (--tagged: a class of the tagged dataset).
EDIT_VERBS = ["stir", "take"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=11000)
    ap.add_argument("--users", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--kill", action="store_true", help="SIGKILL the server half-way and start it again")
    ap.add_argument("--single", type=int, default=20, metavar="N",
                    help="first, the baseline: one client alone, N open+edit pairs (0: skip)")
    ap.add_argument("--think", type=float, default=0.0, metavar="SECONDS",
                    help="mean think time between a user's requests (exponential), as people work; "
                         "0 (default): none, the saturation run")
    ap.add_argument("--segment", choices=("cut", "index", "none"), default="cut",
                    help="segment during the load: cut (--write-clips), index (no clip files), none")
    ap.add_argument("--peer", choices=("none", "label-studio"), default="none",
                    help="afterwards, the same team and mix against Label Studio 1.23.2 in its own virtualenv "
                         "(bench/label_studio/make_venv.sh, made when missing), and the two side by side")
    ap.add_argument("--tagged", action="store_true",
                    help="tag-actions (spaCy) the dataset first, as a curated dataset is: every edit's new "
                         "command is then tagged (its verb 'carry', a class of the dataset)")
    a = ap.parse_args()
    print_machine()
    with tempfile.TemporaryDirectory() as tmp:
        if os.environ.get("BENCH_KEEP"):
            tmp = tempfile.mkdtemp()
            print("KEEP", tmp)
        ds, ids = build(Path(tmp), a.clips)
        if a.tagged:
            from v2c_data.actions.tag import tag_actions

            tag_actions(ds, tagger="spacy")
            EDIT_VERBS[:] = ["carry", "carry"]
        vids = sorted({r["video_id"] for r in Dataset.open(ds).read("clips").select(["video_id"]).to_pylist()})
        videos = write_videos(Path(tmp), vids, PER_VIDEO * 20)
        names, work = team(ds, ids, a.users)
        if a.single:
            single(ds, work, a.single)
        log, arrivals, elapsed = load(ds, names, work, a.seconds, a.kill, lambda: start_segment(ds, videos, a.segment),
                                      think=a.think)
        lost, dup = verify(ds, log["acks"])
        cut = sum(bool(r.get("clip_path")) for r in Dataset.open(ds).read("clips").to_pylist())
    delays = [(arrivals[b] - t) * 1000 for t, kind, _, _, b, _ in log["acks"] if b in arrivals]
    paced = f"think time mean {a.think:g} s" if a.think else "no think time (saturation)"
    print(f"{a.users} users ({paced}), {a.clips} clips, {elapsed:.1f} s, {n_requests(log)} requests, "
          f"{len(log['errors'])} connection errors, {len(log['refused'])} refused writes, "
          f"{len(delays)}/{len(log['acks'])} writes seen on the event stream")
    ours = figures("serve", log, elapsed, lost)
    print(f"RESULT serve_live_delay_p50_ms {statistics.median(delays) if delays else float('nan'):.1f} ms")
    print(f"RESULT serve_live_delay_p95_ms {pct(delays, 0.95):.1f} ms")
    if "server_cpu_s" in log:  # steadier than the rates, which move with what shares the cores
        print(f"RESULT serve_server_cpu_per_request_ms {log['server_cpu_s'] * 1000 / max(1, n_requests(log)):.2f} ms")
    print(f"RESULT serve_duplicated {dup} writes")
    if "killed_at" in log:
        restart_split(log)
        after = sum(1 for t, *_ in log["acks"] if t > log["killed_at"])
        print(f"{after} writes acknowledged after the restart (the sessions outlived the server)")
        print(f"RESULT serve_acknowledged_after_restart {after} writes")
    report_segment(log.get("segment"), cut)
    if log["refused"]:
        print("first refusals:", log["refused"][:3])
    if a.peer == "label-studio":
        peer_run(a, names, work, ids, ours)


def restart_split(log: dict) -> None:
    """With --kill: the requests in flight between the kill and the restarted server's first
    answer waited on the restart (an outage, however quick the server): how many, how long, and
    each kind's percentiles over the other requests, the server's own latency."""
    k, ready = log["killed_at"], log["ready_at"]
    print(f"RESULT serve_restart_s {ready - k:.2f} s (from the SIGKILL to the restarted server's first answer)")
    for kind, spans in sorted(log.get("spans", {}).items()):
        lat = log["lat"][kind]
        waited = [x for x, (t0, t1) in zip(lat, spans) if t0 < ready and t1 > k]
        rest = [x for x, (t0, t1) in zip(lat, spans) if not (t0 < ready and t1 > k)]
        print(f"RESULT serve_{kind}_waited_on_restart {len(waited)} requests (longest {max(waited, default=0):.0f} ms)")
        print(f"RESULT serve_{kind}_p95_ms_outside_restart {pct(rest, 0.95):.1f} ms")


def n_requests(log: dict) -> int:
    return sum(len(v) for v in log["lat"].values())


def figures(prefix: str, log: dict, elapsed: float, lost: int) -> dict[str, float]:
    """Print (and return) a run's per-kind latencies, counts and rates as RESULT lines."""
    out: dict[str, float] = {}
    timeouts = log.get("timeouts", [])
    for kind in sorted(set(log["lat"]) | set(timeouts)):
        xs = log["lat"].get(kind, [])
        out[f"{kind}_p50_ms"] = statistics.median(xs) if xs else float("nan")
        out[f"{kind}_p95_ms"] = pct(xs, 0.95)
        print(f"RESULT {prefix}_{kind}_p50_ms {out[f'{kind}_p50_ms']:.1f} ms")
        print(f"RESULT {prefix}_{kind}_p95_ms {out[f'{kind}_p95_ms']:.1f} ms")
        print(f"RESULT {prefix}_{kind}_requests {len(xs)} requests")
        print(f"RESULT {prefix}_{kind}_timeouts {timeouts.count(kind)} requests (no answer in 30 s)")
    out["requests_per_s"] = n_requests(log) / elapsed
    out["writes_per_s"] = len(log["acks"]) / elapsed
    print(f"RESULT {prefix}_requests_per_s {out['requests_per_s']:.1f} 1/s")
    print(f"RESULT {prefix}_writes_per_s {out['writes_per_s']:.1f} 1/s")
    print(f"RESULT {prefix}_acknowledged {len(log['acks'])} writes")
    print(f"RESULT {prefix}_refused {len(log['refused'])} writes")
    print(f"RESULT {prefix}_lost {lost} writes")
    return out


def peer_run(a: argparse.Namespace, names, work, ids: list[str], ours: dict[str, float]) -> None:
    """The same team and mix against Label Studio (bench/label_studio/peer.py), then the two side by side."""
    sys.path.insert(0, str(Path(__file__).resolve().parent / "label_studio"))
    from peer import run_peer

    print(f"peer: Label Studio 1.23.2, {a.users} users, {len(ids)} clips, {a.seconds:g} s, the same mix "
          "(no segment and no kill: it has neither a stage nor a log to restart from)", flush=True)
    log = run_peer(User, names, work, ids, a.seconds, a.think, free_port(), PASSWORD, "righthand carry spatula")
    theirs = figures("serve_peer", log, log["elapsed"], log["lost"])
    rows = []
    for key in ("clip_p50_ms", "clip_p95_ms", "edit_p50_ms", "edit_p95_ms", "review_p50_ms", "review_p95_ms",
                "requests_per_s", "writes_per_s"):
        o, t = ours.get(key, float("nan")), theirs.get(key, float("nan"))
        # ratio: how many times better ours is (their latency / ours; our rate / theirs)
        rows.append((key, o, t, (o / t if key.endswith("_per_s") else t / o) if o and t else float("nan")))
    print(f"{'':<22}{'ours':>12}{'Label Studio':>14}{'ratio':>9}")
    for key, o, t, ratio in rows:
        print(f"{key:<22}{o:>12.1f}{t:>14.1f}{ratio:>8.1f}x")
    for key, _, _, ratio in rows:
        print(f"RESULT serve_vs_peer_{key}_ratio {ratio:.1f} x")


def report_segment(seg: dict | None, cut: int) -> None:
    """What segment did during the load."""
    if seg is None:
        print("segment: not run (--segment none)")
        return
    print(f"segment exited {seg['rc']} after {seg['seconds']:.1f} s; {cut} clip files cut")
    if seg["rc"] != 0:
        print("segment stderr:", seg["stderr"])
    print(f"segment finished {seg['videos_during_load']} of {seg['videos']} videos while the users worked")
    print(f"RESULT serve_segment_s {seg['seconds']:.1f} s")
    print(f"RESULT serve_segment_overlap {seg['overlap']:.2f} of the load")
    print(f"RESULT serve_segment_clips_cut {cut} clips")


if __name__ == "__main__":
    main()
