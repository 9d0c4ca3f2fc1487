"""The review page in a real headless Chromium (Debian's chromium, driven by Playwright).

The dataset's videos show their own frame index as a bar code, so every check of "the
frame number the page shows" is made against the picture really on screen: the video
element is drawn into a canvas, read back as PNG and decoded.
"""

from __future__ import annotations

import base64
import os
import shutil
import signal
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from v2c_data import annotate as an
from v2c_data.synthetic.indexed import decode_index

from review_helpers import CHROMIUM, CHROMIUM_ARGS, make_review_dataset, start_server

pytestmark = pytest.mark.slow
ACTOR = "reviewer-1"


@pytest.fixture(scope="module")
def review_ds(tmp_path_factory) -> Path:
    return make_review_dataset(tmp_path_factory.mktemp("review-browser"))


@pytest.fixture(scope="module")
def server(review_ds):
    srv = start_server(review_ds, "--queue", "all", actor=ACTOR)
    yield srv
    srv.kill()


@pytest.fixture(scope="module")
def browser():
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(
            f"{CHROMIUM} not found: install Debian's chromium (apt-get install chromium; .ci/run does) "
            "or point V2C_CHROMIUM at a Chromium binary"
        )
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    yield b
    b.close()
    pw.stop()


def open_page(browser, url: str):
    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    pg = ctx.new_page()
    pg.errors = []
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.on("dialog", lambda d: (pg.errors.append(f"dialog: {d.message}"), d.dismiss()))
    pg.goto(url)
    ready(pg)
    return pg


def ready(pg) -> None:
    pg.wait_for_selector("body[data-ready='1']", timeout=30000)
    pg.wait_for_function("() => document.getElementById('frame-no').dataset.frame !== undefined", timeout=30000)


def settle(pg, timeout: float = 30000) -> None:
    """Wait until every write the page sent has been answered."""
    pg.wait_for_function("() => (document.body.dataset.pending || '0') === '0'", timeout=timeout)


def wait_frame(pg, n: int) -> None:
    pg.wait_for_function(
        "(n) => document.getElementById('frame-no').dataset.frame === n && !document.getElementById('video').seeking",
        arg=str(n),
        timeout=10000,
    )


def shown(pg) -> int:
    pg.wait_for_function("() => !document.getElementById('video').seeking", timeout=10000)
    return int(pg.get_attribute("#frame-no", "data-frame"))


def on_screen(pg) -> int:
    """The index drawn in the frame the video element is presenting now."""
    url = pg.evaluate("""() => { const v = document.getElementById('video');
        const c = document.createElement('canvas'); c.width = v.videoWidth; c.height = v.videoHeight;
        c.getContext('2d').drawImage(v, 0, 0); return c.toDataURL('image/png'); }""")
    img = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    return decode_index(img)


def settled_on_screen(pg, want: int, within: float = 3.0) -> int:
    """The frame on screen once the compositor has caught up with a seek (Chromium may hand
    drawImage the previous frame for a moment after 'seeked'); a lasting mismatch still fails."""
    deadline = time.monotonic() + within
    got = on_screen(pg)
    while got != want and time.monotonic() < deadline:
        time.sleep(0.05)
        got = on_screen(pg)
    return got


def check_frame(pg, n: int) -> None:
    wait_frame(pg, n)
    assert settled_on_screen(pg, n) == n


def text(pg, sel: str) -> str:
    return pg.text_content(sel) or ""


def clip_row(ds: Path, clip_id: str) -> dict:
    return next(r for r in an.read_clips(ds).to_pylist() if r["clip_id"] == clip_id)


def test_keyboard_review_session(browser, server, review_ds, tmp_path):
    pg = open_page(browser, server.url)
    kb = pg.keyboard
    assert text(pg, "#s-clip") == "P03_cam01_P03_coffee_1"
    check_frame(pg, 0)
    kb.press("j")  # next item of the queue: clip 2, frames 20..50
    pg.wait_for_function("() => document.getElementById('s-clip').textContent === 'P03_cam01_P03_coffee_2'")
    kb.press("k")
    pg.wait_for_function("() => document.getElementById('s-clip').textContent === 'P03_cam01_P03_coffee_1'")
    kb.press("j")
    pg.wait_for_function("() => document.getElementById('s-clip').textContent === 'P03_cam01_P03_coffee_2'")
    cid = "P03_cam01_P03_coffee_2"
    check_frame(pg, 20)
    for key, want in [
        ("ArrowRight", 21),
        ("ArrowRight", 22),
        ("ArrowRight", 23),
        ("Shift+ArrowRight", 33),
        ("ArrowLeft", 32),
        ("Shift+ArrowLeft", 22),
        ("Shift+ArrowLeft", 12),
        ("End", 49),
        ("Home", 20),
    ]:
        kb.press(key)
        check_frame(pg, want)
    # playback: whatever frame it stops on, the number shown is the frame on screen
    kb.press("Space")
    time.sleep(0.7)
    kb.press("Space")
    f = shown(pg)
    assert f > 20 and settled_on_screen(pg, f) == f
    # speeds 0.25x .. 4x
    kb.press("+"), kb.press("+")
    assert text(pg, "#t-speed") == "1.5×" and pg.evaluate("document.getElementById('video').playbackRate") == 1.5
    for _ in range(9):
        kb.press("-")
    assert text(pg, "#t-speed") == "0.25×"
    for _ in range(12):
        kb.press("+")
    assert text(pg, "#t-speed") == "4×"
    kb.press("l")
    assert pg.get_attribute("#t-loop", "class") == "on"
    kb.press("Space")  # at 4x the 60-frame preview lasts 1 s: after 2 s it is still playing, looped
    time.sleep(2.0)
    assert pg.evaluate("() => { const v = document.getElementById('video'); return !v.paused && !v.ended; }")
    kb.press("Space")
    f = shown(pg)
    assert settled_on_screen(pg, f) == f
    # boundaries: [ at 22, ] at 45 (the last frame), then nudge the end and the start
    kb.press("Home"), kb.press("ArrowRight"), kb.press("ArrowRight")
    check_frame(pg, 22)
    kb.press("[")
    settle(pg)
    for _ in range(23):
        kb.press("ArrowRight")
    check_frame(pg, 45)
    kb.press("]")
    settle(pg)
    assert (clip_row(review_ds, cid)["start_frame"], clip_row(review_ds, cid)["end_frame"]) == (22, 46)
    kb.press("Alt+ArrowRight")  # the end was selected last: it moves to 47
    kb.press("b")
    kb.press("Alt+ArrowLeft"), kb.press("Alt+ArrowLeft")  # then the start to 20
    pg.wait_for_function("() => document.getElementById('t-save').textContent.startsWith('saved (nudge')")
    settle(pg)
    assert text(pg, "#t-range").startswith("20–46")
    assert (clip_row(review_ds, cid)["start_frame"], clip_row(review_ds, cid)["end_frame"]) == (20, 47)
    # the command: the implied action follows as it is typed, Enter saves
    kb.press("e")
    kb.press("Control+a")
    kb.type("lefthand pour milk")
    pg.wait_for_function("() => document.getElementById('implied').textContent === 'pour'", timeout=30000)
    kb.press("Enter")
    settle(pg)
    assert text(pg, "#s-command") == "lefthand pour milk" and text(pg, "#s-action") == "pour"
    kb.press("Escape")
    kb.press("o")  # override the implied action from the list: type-ahead "s" picks "stir"
    kb.press("s")
    kb.press("Enter")
    settle(pg)
    assert text(pg, "#s-action") == "stir" and text(pg, "#s-command") == "lefthand pour milk"
    kb.press("Escape")
    kb.press("c")
    kb.type("boundaries checked")
    kb.press("Enter")
    settle(pg)
    kb.press("Escape")
    kb.press("a")
    settle(pg)
    assert text(pg, "#s-status") == "accepted"
    # neighbours with Tab / Shift+Tab, the key list with ?
    kb.press("Tab")
    pg.wait_for_function("() => document.getElementById('s-clip').textContent === 'P03_cam01_P03_coffee_3'")
    kb.press("Shift+Tab")
    pg.wait_for_function(f"() => document.getElementById('s-clip').textContent === '{cid}'")
    check_frame(pg, 20)
    shot = tmp_path / "review.png"
    pg.screenshot(path=str(shot))
    if os.environ.get("V2C_REVIEW_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["V2C_REVIEW_SCREENSHOT"])
    kb.press("?")
    assert pg.is_visible("#overlay") and "nudge the selected boundary" in text(pg, "#keys")
    kb.press("Escape")
    assert not pg.is_visible("#overlay")
    # everything survives a reload, and the queue position too
    pg.reload()
    ready(pg)
    assert text(pg, "#s-clip") == cid and text(pg, "#queue-pos").startswith("2 /")
    assert text(pg, "#s-command") == "lefthand pour milk" and text(pg, "#s-status") == "accepted"
    assert text(pg, "#s-action") == "stir"
    assert text(pg, "#t-range").startswith("20–46") and pg.input_value("#comment") == "boundaries checked"
    check_frame(pg, 20)
    # the audit log holds each event, with the reviewer as the actor
    ev = [e for e in an.history(review_ds, cid) if e.actor == ACTOR]
    fields = {e.field for e in ev}
    assert {"start_frame", "end_frame", "command", "action", "status", "comment"} <= fields
    assert all(e.reason for e in ev if e.operation != "review")
    # U undoes the last batch (the accept)
    kb.press("u")
    settle(pg)
    assert text(pg, "#s-status") == "unreviewed"
    assert pg.errors == []


PAYLOAD = "<img src=x onerror=window.__pwned=1><script>window.__pwned=2</script>"


def test_user_text_is_shown_as_text_and_never_runs(browser, server, review_ds):
    pg = open_page(browser, server.url + "#q=all&clip=P04_cam01_P04_coffee_1")
    assert text(pg, "#s-clip") == "P04_cam01_P04_coffee_1"
    kb = pg.keyboard
    kb.press("w")
    kb.type(f"why {PAYLOAD}")
    kb.press("Escape")
    kb.press("e"), kb.press("Control+a")
    kb.type(f"righthand take {PAYLOAD}")
    kb.press("Enter")
    settle(pg)
    # a command holding markup is refused (commands are words), and the refusal, which quotes
    # it, is shown as text
    assert "holds markup" in text(pg, "#error") and PAYLOAD in text(pg, "#error")
    kb.press("Escape")
    kb.press("e"), kb.press("Control+a")
    kb.type("righthand take bowl")
    kb.press("Enter")
    settle(pg)
    kb.press("Escape")
    kb.press("c")
    kb.type(PAYLOAD)
    kb.press("Enter")
    settle(pg)
    pg.reload()
    ready(pg)
    assert text(pg, "#s-command") == "righthand take bowl" and PAYLOAD in text(pg, "#history")  # the reason
    assert PAYLOAD in text(pg, "#review-info") and pg.input_value("#comment") == PAYLOAD
    assert pg.evaluate(
        "() => window.__pwned === undefined && document.querySelectorAll('img, main script').length === 0"
    )
    assert pg.errors == []
    # no token, no page
    anon = browser.new_context().new_page()
    assert anon.goto(server.base + "/").status == 403
    assert anon.goto(server.base + "/api/session").status == 403


def test_two_pages_editing_one_clip_get_the_stale_message(browser, server, review_ds):
    url = server.url + "#q=all&clip=P04_cam01_P04_coffee_2"
    a, b = open_page(browser, url), open_page(browser, url)
    a.keyboard.press("e"), a.keyboard.press("Control+a")
    a.keyboard.type("bothhand take bowl")
    a.keyboard.press("Enter")
    settle(a)
    assert text(a, "#s-command") == "bothhand take bowl"
    b.keyboard.press("e"), b.keyboard.press("Control+a")
    b.keyboard.type("lefthand take cup")
    b.keyboard.press("Enter")
    settle(b)
    assert b.is_visible("#stale")
    table = text(b, "#stale-table")
    assert "garbage" in table  # what b saw: the imported command
    assert "bothhand take bowl" in table and ACTOR in table and "lefthand take cup" in table
    assert clip_row(review_ds, "P04_cam01_P04_coffee_2")["command"] == "bothhand take bowl"
    b.click("#stale-reload")
    b.wait_for_function("() => document.getElementById('s-command').textContent === 'bothhand take bowl'")
    assert not b.is_visible("#stale")


def test_sigkill_between_two_edits_loses_no_acknowledged_edit(browser, review_ds):
    cid = "P04_cam01_P04_coffee_3"
    srv = start_server(review_ds, "--queue", "all", actor="killer")
    try:
        pg = open_page(browser, srv.url + f"#q=all&clip={cid}")
        pg.keyboard.press("e"), pg.keyboard.press("Control+a")
        pg.keyboard.type("righthand stir egg")
        pg.keyboard.press("Enter")
        settle(pg)
        assert text(pg, "#t-save").startswith("saved")  # acknowledged ...
    finally:
        srv.kill(signal.SIGKILL)  # ... then the server dies at once
    assert clip_row(review_ds, cid)["command"] == "righthand stir egg"
    srv = start_server(review_ds, "--queue", "all", actor="killer")
    try:
        pg = open_page(browser, srv.url + f"#q=all&clip={cid}")
        assert text(pg, "#s-command") == "righthand stir egg"
        pg.keyboard.press("ArrowRight")
        wait_frame(pg, clip_row(review_ds, cid)["start_frame"] + 1)
        pg.keyboard.press("[")
        settle(pg)
        assert text(pg, "#t-save").startswith("saved")
    finally:
        srv.kill(signal.SIGKILL)
    row = clip_row(review_ds, cid)
    assert row["command"] == "righthand stir egg" and row["start_frame"] == 51
    mine = [
        (e.field, e.new)
        for e in an.history(review_ds, cid)
        if e.actor == "killer" and e.field in ("command", "start_frame")
    ]
    assert mine == [("command", "righthand stir egg"), ("start_frame", 51)]


def test_dragging_a_boundary_on_the_timeline(browser, server, review_ds):
    cid = "P04_cam01_P04_coffee_4"  # frames 75..165
    pg = open_page(browser, server.url + f"#q=all&clip={cid}")
    box = pg.locator("#tl-detail").bounding_box()
    xs = pg.evaluate("""() => { const c = document.getElementById('tl-detail'), p = window.__v2c.preview;
        const from = p.frames[0], to = p.frames.at(-1) + 1, w = c.clientWidth;
        return [165, 170].map((f) => (f - from) / (to - from) * w); }""")
    y = box["y"] + box["height"] / 2
    pg.mouse.move(box["x"] + xs[0], y)
    pg.mouse.down()
    pg.mouse.move(box["x"] + (xs[0] + xs[1]) / 2, y)
    pg.mouse.move(box["x"] + xs[1], y)
    pg.mouse.up()
    settle(pg)
    assert text(pg, "#t-save").startswith("saved (drag end)")
    assert clip_row(review_ds, cid)["end_frame"] == 170


def test_queue_menu_from_the_keyboard(browser, server, review_ds):
    pg = open_page(browser, server.url + "#q=all")
    pg.keyboard.press("f")
    pg.keyboard.press("ArrowDown")  # "all clips" -> "unreviewed"
    pg.wait_for_function("() => location.hash.includes('q=unreviewed')")
    reviewed = {r["clip_id"] for r in an.read_reviews(review_ds).to_pylist() if r["status"] != "unreviewed"}
    n = 8 - len(reviewed)
    assert text(pg, "#counts").startswith(f"{n} in queue") and text(pg, "#queue-pos").endswith(f"/ {n}")
    assert text(pg, "#s-clip") not in reviewed
    pg.keyboard.press("Escape")
    pg.keyboard.press("j")
    pg.wait_for_function("() => document.getElementById('queue-pos').textContent.startsWith('2 /')")


# -- what probes found (issue 21): undo of a pipeline batch, the detail timeline, queue counts --------
@pytest.fixture(scope="module")
def probe_ds(tmp_path_factory) -> Path:
    """Two videos of three clips each, tagged (tag-actions' batch touched every clip)."""
    return make_review_dataset(tmp_path_factory.mktemp("review-probes"), clips=(20, 30, 25))


@pytest.fixture(scope="module")
def probe_server(probe_ds):
    srv = start_server(probe_ds, "--queue", "all", actor=ACTOR)
    yield srv
    srv.kill()


def history_loaded(pg, clip_id: str) -> None:
    pg.wait_for_function(
        "(id) => window.__v2c.undo !== null && window.__v2c.view.clip.clip_id === id && "
        "document.querySelector('#history li') !== null",
        arg=clip_id,
        timeout=15000,
    )


def test_undo_key_never_reverts_the_pipelines_batch(browser, probe_server, probe_ds):
    cid = "P04_cam01_P04_coffee_1"
    before = {r["clip_id"]: r for r in an.read_clips(probe_ds).to_pylist()}
    pg = open_page(browser, probe_server.url + f"#q=all&clip={cid}")
    history_loaded(pg, cid)
    assert pg.is_disabled("#btn-undo")  # unedited: its newest batch is tag-actions'
    assert "v2c-data revert" in pg.get_attribute("#btn-undo", "title")
    pg.keyboard.press("u")
    settle(pg)
    assert "not undone" in text(pg, "#t-save")
    assert {r["clip_id"]: r for r in an.read_clips(probe_ds).to_pylist()} == before  # 0 clips changed
    # an edit made on the page is what U takes back, and nothing else
    start = before[cid]["start_frame"]
    for _ in range(4):
        pg.keyboard.press("ArrowRight")
    wait_frame(pg, start + 4)
    pg.keyboard.press("]")
    settle(pg)
    assert clip_row(probe_ds, cid)["end_frame"] == start + 5
    pg.wait_for_function("() => !document.getElementById('btn-undo').disabled", timeout=15000)
    pg.keyboard.press("u")
    settle(pg)
    assert "undid batch" in text(pg, "#t-save")
    after = {r["clip_id"]: r for r in an.read_clips(probe_ds).to_pylist()}
    assert after[cid]["end_frame"] == before[cid]["end_frame"]
    assert {k: v for k, v in after.items() if k != cid} == {k: v for k, v in before.items() if k != cid}
    assert not pg.errors


def truth(clips: list[dict], a: int, b: int) -> list[int]:
    """How many clips cover each frame of [a, b)."""
    return [sum(c["start_frame"] <= f < c["end_frame"] for c in clips) for f in range(a, b)]


def test_detail_timeline_shows_the_same_gaps_and_overlaps_as_the_clips(browser, probe_server, probe_ds):
    # a gap at frames 46-49 between clip 2 and clip 3; clip 1 ends before the detail window of clip 3
    c2 = clip_row(probe_ds, "P03_cam01_P03_coffee_2")
    an.edit_clip(
        probe_ds,
        c2["clip_id"],
        end=c2["end_frame"] - 4,
        base_version=an.current_version(probe_ds),
        reason="gap",
        actor="test",
    )
    cid = "P03_cam01_P03_coffee_3"
    pg = open_page(browser, probe_server.url + f"#q=all&clip={cid}")
    pg.wait_for_function(
        f"() => window.__v2c.preview !== null && window.__v2c.view.clip.clip_id === '{cid}'", timeout=20000
    )
    got = pg.evaluate("""() => { const S = window.__v2c, a = S.preview.frames[0], b = S.preview.frames.at(-1) + 1;
        const runs = (x, y) => v2c.coverage(S.view.neighbours, x, y);
        return { a, b, detail: runs(a, b), whole: runs(0, S.view.video.frames), clips: S.view.neighbours }; }""")
    a, b = got["a"], got["b"]
    first = next(c for c in got["clips"] if c["clip_id"].endswith("_1"))
    assert first["end_frame"] <= a  # the clip that made the whole bar orange: ends before the window

    def per_frame(runs, x, y):
        out = [None] * (y - x)
        for s, e, n in runs:
            for f in range(s, e):
                out[f - x] = n
        return out

    detail = per_frame(got["detail"], a, b)
    assert detail == truth(got["clips"], a, b)
    assert 0 in detail and max(detail) == 1  # the gap is a gap; no frame is covered twice
    whole = per_frame(got["whole"], 0, got["whole"][-1][1])
    assert whole[a:b] == detail  # both bars agree on the frames they share
    assert not pg.errors


def test_position_counts_and_reviewer_agree_after_accept_reload_and_comment(browser, probe_server, probe_ds):
    pg = open_page(browser, probe_server.url + "#q=unreviewed")
    first = text(pg, "#s-clip")
    import httpx

    n = len(
        httpx.get(f"{probe_server.base}/api/queue", params={"spec": "unreviewed"}, cookies=probe_server.cookies).json()[
            "ids"
        ]
    )
    assert text(pg, "#queue-pos") == f"1 / {n}"
    pg.keyboard.press("a")
    settle(pg)
    pg.wait_for_function(
        "(n) => document.getElementById('counts').textContent.startsWith(`${n} in queue`)", arg=n - 1, timeout=10000
    )

    def agree(pg, m: int) -> None:
        menu = pg.evaluate("() => document.querySelector('#queue-status option:checked').textContent")
        assert menu.endswith(f"({m})") and text(pg, "#counts").startswith(f"{m} in queue"), (menu, text(pg, "#counts"))
        assert text(pg, "#queue-pos").endswith(f"{m} in queue") and "–" not in text(pg, "#queue-pos")

    agree(pg, n - 1)
    assert text(pg, "#queue-pos").startswith("not in this queue (accepted)")
    pg.reload()
    ready(pg)
    assert text(pg, "#s-clip") == first
    agree(pg, n - 1)
    pg.keyboard.press("j")  # goes on with the clip after it, first of the queue now
    pg.wait_for_function("() => document.getElementById('queue-pos').textContent.startsWith('1 /')", timeout=10000)
    second = text(pg, "#s-clip")
    assert second != first and text(pg, "#queue-pos") == f"1 / {n - 1}"
    # a comment is no review: the page does not say "unreviewed by ..."
    pg.keyboard.press("c")
    pg.keyboard.type("looks fine")
    pg.keyboard.press("Enter")
    settle(pg)
    pg.wait_for_function(
        "() => document.querySelector('#review-info div').textContent === 'status: unreviewed'", timeout=10000
    )
    assert not pg.errors
