"""The team server's peer in ``bench_serve.py --peer label-studio``: Label Studio 1.23.2 under
the same team and the same mix.

Label Studio runs from its own virtualenv (``bench/label_studio/make_venv.sh``), started as its
users start it: ``label-studio start`` (Django's server, SQLite) with a fresh ``--data-dir``,
kept off the network by ``SENTRY_DSN=""``, ``LATEST_VERSION_CHECK=false`` and
``COLLECT_ANALYTICS=false``. Setup, not timed:

- the users (``label-studio shell``: one Django ORM script, each user with an API token);
- one project whose labelling config holds the command (a TextArea) and the review
  (accepted / rejected Choices);
- the same clips as tasks, each with one annotation holding its command (one import request).

Then each user works as in our run: an annotator opens a clip (``GET /api/tasks/ID``, what the
labelling page fetches) and changes its command (``PATCH /api/annotations/ID``); a reviewer
opens one and accepts or rejects it (the same PATCH with the Choices set: Label Studio
Community has no review step of its own). Afterwards the export (``GET
/api/projects/ID/export``) is checked against every acknowledged write, as our files are.
Label Studio has no event stream and no batch ids, so neither is counted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import httpx

HERE = Path(__file__).resolve().parent
ADMIN, TOKEN = "admin@bench.local", "benchadmintoken0123456789"
CONFIG = (
    '<View><Text name="clip" value="$clip_id"/>'
    '<TextArea name="command" toName="clip" maxSubmissions="1" editable="true"/>'
    '<Choices name="review" toName="clip"><Choice value="accepted"/><Choice value="rejected"/></Choices></View>'
)
#: made in ``label-studio shell``: each user, in the admin's organisation, with an API token
USERS_SCRIPT = """
import json
from organizations.models import Organization
from users.models import User
org = Organization.objects.first()
out = {}
for email in json.loads(%r):
    u = User.objects.filter(email=email).first() or User.objects.create_user(email=email, password=%r)
    org.add_user(u)
    u.active_organization = org
    u.save(update_fields=["active_organization"])
    out[email] = u.auth_token.key
print("TOKENS " + json.dumps(out))
"""


def label_studio_bin() -> Path:
    """``label-studio`` of the bench's Label Studio virtualenv, made first when missing (minutes)."""
    print("peer: making (or reusing) the Label Studio virtualenv (bench/label_studio/make_venv.sh)", flush=True)
    py = subprocess.run([str(HERE / "make_venv.sh")], check=True, capture_output=True, text=True).stdout.strip()
    return Path(py).parent / "label-studio"


def _env(data: Path) -> dict[str, str]:
    return {
        **os.environ,
        "SENTRY_DSN": "",
        "LATEST_VERSION_CHECK": "false",
        "COLLECT_ANALYTICS": "false",
        "LABEL_STUDIO_BASE_DATA_DIR": str(data),
    }


class LabelStudio:
    """One ``label-studio start`` with a fresh data directory, and the setup of the run."""

    def __init__(self, tool: Path, port: int, password: str):
        self.tool, self.port, self.password = tool, port, password
        self.tmp = tempfile.TemporaryDirectory(prefix="v2c-peer-")
        self.data = Path(self.tmp.name) / "data"
        self.base = f"http://127.0.0.1:{port}"
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        cmd = [str(self.tool), "start", "--no-browser", "-p", str(self.port), "--data-dir", str(self.data),
               "--username", ADMIN, "--password", self.password, "--user-token", TOKEN, "--enable-legacy-api-token"]
        log = open(Path(self.tmp.name) / "label-studio.log", "w")
        self.proc = subprocess.Popen(cmd, env=_env(self.data), stdout=log, stderr=subprocess.STDOUT,
                                     cwd=self.tmp.name, start_new_session=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 300:
            if self.proc.poll() is not None:
                raise SystemExit(f"label-studio start exited {self.proc.returncode}; see its log: "
                                 f"{(Path(self.tmp.name) / 'label-studio.log').read_text()[-2000:]}")
            try:
                if httpx.get(self.base + "/health", timeout=2).status_code == 200:
                    print(f"peer: Label Studio answered after {time.monotonic() - t0:.0f} s", flush=True)
                    return
            except httpx.HTTPError:
                pass
            time.sleep(1.0)
        raise SystemExit("label-studio start did not answer /health within 300 s")

    def users(self, names: list[str]) -> dict[str, str]:
        """API tokens of ``names`` (made as Label Studio users)."""
        emails = [f"{n}@bench.local" for n in names]
        script = USERS_SCRIPT % (json.dumps(emails), self.password)
        one_line = f"exec({script!r})\n"  # the shell reads lines: one statement
        out = subprocess.run([str(self.tool), "shell", "--data-dir", str(self.data)], input=one_line,
                             env=_env(self.data), capture_output=True, text=True, cwd=self.tmp.name)
        line = next((ln for ln in out.stdout.splitlines() if "TOKENS " in ln), None)
        if line is None:
            raise SystemExit(f"label-studio shell made no users: {out.stdout[-1500:]} {out.stderr[-1500:]}")
        tokens = json.loads(line.split("TOKENS ", 1)[1])
        return {n: tokens[e] for n, e in zip(names, emails)}

    def project(self, clips: list[str], command: str) -> tuple[int, dict[str, tuple[int, int]]]:
        """A project holding ``clips`` as tasks, each with one annotation: its id and clip -> (task, annotation)."""
        c = httpx.Client(base_url=self.base, headers={"authorization": f"Token {TOKEN}"}, timeout=900)
        r = c.post("/api/projects", json={"title": "bench", "label_config": CONFIG})
        r.raise_for_status()
        pid = r.json()["id"]
        tasks = [{"data": {"clip_id": cid}, "annotations": [{"result": result(command)}]} for cid in clips]
        t0 = time.monotonic()
        c.post(f"/api/projects/{pid}/import", json=tasks).raise_for_status()
        print(f"peer: imported {len(tasks)} tasks with their annotations in {time.monotonic() - t0:.0f} s", flush=True)
        ids = {t["data"]["clip_id"]: (t["id"], t["annotations"][0]["id"]) for t in self.export(pid)}
        return pid, ids

    def export(self, pid: int) -> list[dict]:
        c = httpx.Client(base_url=self.base, headers={"authorization": f"Token {TOKEN}"}, timeout=900)
        r = c.get(f"/api/projects/{pid}/export", params={"exportType": "JSON", "download_all_tasks": "true"})
        r.raise_for_status()
        return r.json()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # label-studio start runs Django's server as a child
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.tmp.cleanup()


def result(command: str, status: str | None = None) -> list[dict]:
    """An annotation's result: the command, and the review when given."""
    out = [{"from_name": "command", "to_name": "clip", "type": "textarea", "value": {"text": [command]}}]
    if status is not None:
        out.append({"from_name": "review", "to_name": "clip", "type": "choices", "value": {"choices": [status]}})
    return out


def values(annotation: dict) -> tuple[str | None, str | None]:
    """(command, review status) of an exported annotation."""
    command = status = None
    for r in annotation.get("result", []):
        if r.get("from_name") == "command":
            command = (r["value"].get("text") or [None])[0]
        elif r.get("from_name") == "review":
            status = (r["value"].get("choices") or [None])[0]
    return command, status


def make_user_class(base_user: type) -> type:
    """The peer's user: ``base_user`` (bench_serve's User: think time, timing) over Label Studio's API."""

    class PeerUser(base_user):
        def __init__(self, base, name, role, clips, stop, log, think, token, ids, original):
            threading.Thread.__init__(self, daemon=True)
            self.base, self.name, self.role, self.clips, self.stop, self.log = base, name, role, clips, stop, log
            self.think, self.ids, self.original = think, ids, original
            import random

            self.rng = random.Random(name)
            self.last_status: dict[str, str] = {}
            self.c = httpx.Client(base_url=base, headers={"authorization": f"Token {token}"}, timeout=30)

        def run(self) -> None:
            i = 0
            while not self.stop.is_set():
                cid = self.clips[i % len(self.clips)]
                i += 1
                task, ann = self.ids[cid]
                r = self._timed("clip", lambda: self.c.get(f"/api/tasks/{task}"))
                if r is None or r.status_code != 200:
                    continue
                if self.role == "annotator":
                    value = f"righthand stir spatula {i}" if i % 2 else f"lefthand take spatula {i}"
                    body, kind = {"result": result(value)}, "edit"
                else:
                    value = self.review_status(cid, i)
                    body, kind = {"result": result(self.original, value)}, "review"
                r = self._timed(kind, lambda: self.c.patch(f"/api/annotations/{ann}", json=body))
                if r is not None and r.status_code == 200:
                    self.log["acks"].append((time.monotonic(), kind, cid, value, None, None))
                elif r is not None:
                    self.log["refused"].append((kind, r.status_code, r.text[:200]))

    return PeerUser


def run_peer(base_user: type, names: list[tuple[str, str]], work: dict[str, list[str]], clips: list[str],
             seconds: float, think: float, port: int, password: str, command: str) -> dict:
    """The load against Label Studio: the log (as bench_serve's), the time, and the lost writes."""
    ls = LabelStudio(label_studio_bin(), port, password)
    try:
        ls.start()
        tokens = ls.users([n for n, _ in names])
        pid, ids = ls.project(clips, command)
        log: dict = {"lat": {}, "acks": [], "errors": [], "refused": []}
        stop = threading.Event()
        cls = make_user_class(base_user)
        users = [cls(ls.base, n, r, work[n], stop, log, think, tokens[n], ids, command) for n, r in names]
        t0 = time.monotonic()
        for u in users:
            u.start()
        time.sleep(seconds)
        stop.set()
        for u in users:
            u.join(30)
        log["elapsed"] = time.monotonic() - t0
        log["lost"] = lost_writes(ls.export(pid), log["acks"])
        return log
    finally:
        ls.stop()


def lost_writes(exported: list[dict], acks: list) -> int:
    """Acknowledged writes whose last value the export does not hold."""
    now = {t["data"]["clip_id"]: values(t["annotations"][0]) for t in exported if t.get("annotations")}
    last: dict[tuple[str, str], str] = {}
    for _, kind, cid, value, _, _ in sorted(acks, key=lambda a: a[0]):
        last[(kind, cid)] = value
    lost = 0
    for (kind, cid), value in last.items():
        got = now.get(cid, (None, None))[0 if kind == "edit" else 1]
        if got != value:
            print(f"peer LOST: the last acknowledged {kind} of {cid} set {value!r}; the export says {got!r}", flush=True)
            lost += 1
    return lost
