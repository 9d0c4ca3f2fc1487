"""Annotating a ~3,000-frame video from scratch on the page, without and with proposals (issue #22).

A scripted Chromium session (Playwright, the review page's real keys) annotates one unseen
synthetic video twice, on two copies of a dataset (:func:`make_proposal_setup`: a run trained
on other synthetic videos):

- **without proposals**: for each true clip, step the playhead to its end (Shift+→ tens,
  → ones), ``[`` at its first frame, ``]`` at its last, ``N``, type the command, Enter, ``G``
  (the next gap); a true clip that a kept proposal overlaps is annotated on the frames of
  the gap only;
- **with proposals** (``propose`` ran first): Tab through the proposals; a proposal whose
  frames match a true clip (tIoU >= 0.5) and whose command is right gets ``A`` (accepted);
  one with the right frames and a wrong command gets ``E``, Ctrl+A, the command, Enter
  Esc (fixed); one with wrong frames gets ``Delete``; then the gaps left are annotated as
  without proposals.

It counts key presses (a typed character is one) and seconds per clip the video ends up
with, and prints them; the goal is <= 3 keys per correct proposal and half the time.

Run:  python bench/bench_annotate_session.py [--clips 110]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from machine import drop_scratch  # noqa: E402
from proposal_common import proposal_setup, results as emit  # noqa: E402
from review_helpers import CHROMIUM, CHROMIUM_ARGS, start_server  # noqa: E402

from v2c_data import Dataset  # noqa: E402
from v2c_data.annotate.agree import temporal_iou  # noqa: E402
from v2c_data.propose import propose  # noqa: E402
from v2c_data.synthetic.videos import make_synthetic  # noqa: E402
from v2c_data.video.register import add_videos  # noqa: E402

VID = "long_take"


class Keys:
    """The page's keyboard, counting presses."""

    def __init__(self, pg):
        self.pg, self.n = pg, 0

    def press(self, key: str, times: int = 1) -> None:
        for _ in range(times):
            self.pg.keyboard.press(key)
        self.n += times

    def type(self, text: str) -> None:
        self.pg.keyboard.type(text)
        self.n += len(text)


def _view(pg, cond: str) -> None:
    pg.wait_for_function(f"() => {{ const v = window.__v2c.view; return v && window.__v2c.preview && "
                         f"!window.__v2c.swapping && window.__v2c.shown !== null && ({cond}); }}",
                         timeout=60000)


def _settle(pg) -> None:
    pg.wait_for_function("() => (document.body.dataset.pending || '0') === '0'", timeout=60000)


def _at(pg) -> int:
    h = pg.wait_for_function("() => { const s = window.__v2c.shown; return s !== null && !window.__v2c.swapping && "
                             "!document.getElementById('video').seeking ? String(s) : false; }", timeout=60000)
    return int(h.json_value())


def _step_to(k: Keys, frame: int) -> None:
    d = frame - _at(k.pg)
    key = "ArrowRight" if d > 0 else "ArrowLeft"
    k.press(f"Shift+{key}", abs(d) // 10)
    k.press(key, abs(d) % 10)
    k.pg.wait_for_function("(f) => window.__v2c.shown === f && !document.getElementById('video').seeking", arg=frame,
                           timeout=60000)


def _gap_after(v: dict) -> int | None:
    """Where G goes from view ``v`` (the page's nextGap), or None when no gap follows."""
    cur = v["clip"]["end_frame"]
    for a, b in sorted((c["start_frame"], c["end_frame"]) for c in v["neighbours"]):
        if a > cur:
            break
        cur = max(cur, b)
    return cur if cur < (v["video"]["frames"] or 0) else None


def _next_gap(k: Keys, v: dict) -> bool:
    """G from view ``v``, waiting for the gap it opens; False when no gap follows."""
    nxt = _gap_after(v)
    if nxt is None:
        return False
    k.press("G")
    _view(k.pg, f"v.gap && v.clip.start_frame === {nxt}")
    return True


def _create_rest(k: Keys, truth: list) -> None:
    """Annotate the gaps left, one after the other (G), each with the true clips' frames inside it."""
    pg = k.pg
    while True:
        v = pg.evaluate("window.__v2c.view")
        if not v.get("gap"):
            if not _next_gap(k, v):
                return
            continue
        g0, g1 = v["clip"]["start_frame"], v["clip"]["end_frame"]
        inside = [(max(c.start, g0), min(c.end, g1), c.command) for c in truth if c.start < g1 and c.end > g0]
        inside = [x for x in inside if x[1] - x[0] >= 2]
        if not inside:  # a sliver or the tail: nothing to annotate here
            if not _next_gap(k, v):
                return
            continue
        a, b, command = inside[0]
        _trace(f"create {a}-{b} in gap {g0}-{g1}")
        _step_to(k, a)
        k.press("[")
        _step_to(k, b - 1)
        k.press("]")
        k.press("N")
        k.type(command)
        k.press("Enter")
        _settle(pg)
        _view(pg, "v.clip.clip_id !== null")


def _review_proposals(k: Keys, truth: list) -> None:
    pg = k.pg
    _view(pg, "v.clip.clip_id !== null")
    seen = set()
    while True:
        v = pg.evaluate("window.__v2c.view")
        cid = v["clip"]["clip_id"]
        if cid is None or cid in seen:
            break
        seen.add(cid)
        s, e, cmd = v["clip"]["start_frame"], v["clip"]["end_frame"], v["clip"]["command"]
        _trace(f"proposal {cid} {s}-{e} {cmd!r}")
        match = max(truth, key=lambda c: temporal_iou((s, e), (c.start, c.end)))
        _trace(f"  best match {match.start}-{match.end} {match.command!r}")
        if temporal_iou((s, e), (match.start, match.end)) < 0.5:
            k.press("Delete")
            _settle(pg)
            _view(pg, "v.gap")
        else:
            if cmd == match.command:
                k.press("A")
            else:
                k.press("E")
                k.press("Control+a")
                k.type(match.command)
                k.press("Enter")
                k.press("Escape")  # out of the command field, back to the player's keys
            _settle(pg)
        if pg.evaluate("v2c.neighbour(1)") is None:
            break
        k.press("Tab")
        _view(pg, f"v.clip.clip_id !== {cid!r} && v.clip.clip_id !== null")


def _trace(msg: str) -> None:
    print(msg, flush=True)


def _session(browser, ds: Path, truth: list, proposals: bool) -> dict[str, float]:
    srv = start_server(ds, "--queue", "all", actor="annotator")
    try:
        ctx = browser.new_context(viewport={"width": 1280, "height": 900})
        pg = ctx.new_page()
        pg.on("dialog", lambda d: d.accept())
        pg.goto(f"{srv.url}#video={VID}&frame=0")
        pg.wait_for_selector("body[data-ready='1']", timeout=60000)
        k = Keys(pg)
        t0 = time.perf_counter()
        if proposals:
            _review_proposals(k, truth)
            pg.evaluate("() => v2c.openAt('long_take', 0)")  # back to the start (a person scrolls there)
            k.n += 1
            _view(pg, "true")
        _create_rest(k, truth)
        sec = time.perf_counter() - t0
        ctx.close()
    finally:
        srv.kill()
    clips = [c for c in Dataset.open(ds).read("clips").to_pylist() if c["video_id"] == VID]
    reviews = {r["clip_id"]: r["status"] for r in Dataset.open(ds).read("reviews").to_pylist()}
    accepted = sum(reviews.get(c["clip_id"]) == "accepted" for c in clips)
    return {"keys": k.n, "seconds": sec, "clips": len(clips), "accepted_proposals": accepted}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=110, help="clips of the long video (about 26 frames each)")
    ap.add_argument("--keep", action="store_true")
    a = ap.parse_args()
    from playwright.sync_api import sync_playwright

    work, s = proposal_setup("bench-session-", "setup", n_videos=8, held_out=1, clips_per_video=8, epochs=60)
    long = make_synthetic(work / "long", n_videos=1, clips_per_video=a.clips, seed=77, layouts=("flat",),
                          gap_prob=0.0, min_len=12, max_len=40)
    src = next(iter(long.videos.values()))
    shutil.copy(src, work / f"{VID}.avi")
    truth = [c for c in long.clips]
    print(f"video {VID}: {truth[-1].end + 3} frames, {len(truth)} clips")
    dsa, dsb = work / "without", work / "with"
    shutil.copytree(s.dataset, dsa)
    shutil.copytree(s.dataset, dsb)
    for d in (dsa, dsb):
        add_videos(d, [work / f"{VID}.avi"])
    t = time.perf_counter()
    r = propose(dsb, s.run, videos=[VID], backbone=s.backbone)
    print(f"propose: {len(r.proposed)} proposals in {time.perf_counter() - t:.1f} s ({r.detector['method']})")
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    try:
        res = {"without": _session(browser, dsa, truth, False), "with": _session(browser, dsb, truth, True)}
    finally:
        browser.close()
        pw.stop()
    for name, m in res.items():
        print(f"{name} proposals: {m}")
        n = max(m["clips"], 1)
        emit(f"session_{name}", {"keys_per_clip": (m["keys"] / n, "keys", 2),
                                 "seconds_per_clip": (m["seconds"] / n, "s", 2)})
    emit("session", {"with_accepted_proposals": (int(res["with"]["accepted_proposals"]), "clips"),
                     "time_ratio": (res["with"]["seconds"] / res["without"]["seconds"], "ratio", 2)})
    drop_scratch(work, keep=a.keep)


if __name__ == "__main__":
    main()
