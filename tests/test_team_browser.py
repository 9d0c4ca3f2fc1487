"""The team server in a real headless Chromium: two people, two roles, one dataset.

An annotator (whose name is an XSS payload) and a reviewer log in through the form in two
browser contexts. The annotator edits an assigned clip; the reviewer's page shows the change
and who made it within 2 s, without a reload (server-sent events); the annotator's accept is refused by the server (403) and the page hides
the buttons the role cannot use; the name never runs as markup; logout ends the session.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import pytest

from v2c_data import annotate as an
from v2c_data.team.db import TeamDB
from v2c_data.team.service import assign_queue
from v2c_data.team.users import add_user

from review_helpers import make_review_dataset
from team_helpers import PASSWORD, start_team, weak_hashing
from test_review_browser import browser  # noqa: F401  (the one Chromium fixture of the page tests)

pytestmark = pytest.mark.slow
weak_hashing()
EVIL = "<img src=x onerror=window.__pwned=1>ann"
CLIP = "P03_cam01_P03_coffee_2"
SHOTS = Path(tempfile.gettempdir()) / "v2c-team-browser-shots"  # screenshots of the pages, to look at


@pytest.fixture(scope="module", autouse=True)
def _shots():
    SHOTS.mkdir(exist_ok=True)


@pytest.fixture(scope="module")
def team_ds(tmp_path_factory) -> Path:
    ds = make_review_dataset(tmp_path_factory.mktemp("team-browser"), tag=False)
    db = TeamDB(ds)
    add_user(db, EVIL, "annotator", PASSWORD)
    add_user(db, "rita", "reviewer", PASSWORD)
    add_user(db, "una", "annotator", PASSWORD)  # nothing assigned
    add_user(db, "ada", "admin", PASSWORD)
    assign_queue(ds, db, EVIL, videos=["P03_cam01_P03_coffee"], by="admin")
    return ds


@pytest.fixture(scope="module")
def server(team_ds):
    srv = start_team(team_ds)
    yield srv
    srv.stop()


def new_page(browser):
    pg = browser.new_context(viewport={"width": 1280, "height": 900}).new_page()
    pg.errors = []
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.on("dialog", lambda d: (pg.errors.append(f"dialog: {d.message}"), d.dismiss()))
    return pg


def submit_login(pg, base: str, name: str, password: str) -> None:
    assert pg.goto(base + "/").url.endswith("/login")  # no session: the form
    pg.fill("input[name=username]", name)
    pg.fill("input[name=password]", password)
    pg.click("button[type=submit]")


def logged_in(browser, base: str, name: str, clip: str):
    """A fresh browser context logged in as ``name`` through the form, showing ``clip``."""
    pg = new_page(browser)
    submit_login(pg, base, name, PASSWORD)
    pg.wait_for_url(base + "/")
    pg.wait_for_selector("body[data-ready='1']", timeout=30000)  # the first page has settled its own hash
    pg.goto(base + f"/#q=all&clip={clip}")  # only the hash changes: no new page load ...
    pg.reload()  # ... so load it again, opening that clip
    pg.wait_for_selector("body[data-ready='1']", timeout=30000)
    pg.wait_for_function(f"() => document.getElementById('s-clip').textContent === '{clip}'", timeout=30000)
    return pg


def help_keys(pg) -> set[str]:
    """The keys the help overlay lists (rows the role cannot use are hidden)."""
    return set(pg.eval_on_selector_all("#keys tr:not([hidden])", "trs => trs.map(tr => tr.cells[0].textContent)"))


def text(pg, sel: str) -> str:
    return pg.text_content(sel) or ""


def settle(pg) -> None:
    pg.wait_for_function("() => (document.body.dataset.pending || '0') === '0'", timeout=30000)


def test_annotator_and_reviewer_in_two_browsers(browser, server, team_ds):
    ann = logged_in(browser, server.base, EVIL, CLIP)
    rev = logged_in(browser, server.base, "rita", CLIP)
    assert text(ann, "#actor") == f"{EVIL} (annotator)" and text(rev, "#actor") == "rita (reviewer)"
    assert not ann.is_visible("#btn-accept") and not ann.is_visible("#comment") and ann.is_visible("#logout")
    assert ann.is_visible("#btn-undo") and not ann.is_visible("#btn-reject")
    assert rev.is_visible("#btn-accept") and rev.is_visible("#comment")
    menu = ann.eval_on_selector_all("#queue-status option", "os => os.map(o => o.textContent)")
    assert "assigned to me (4)" in menu and any(m.startswith("annotated, to review") for m in menu)
    # the annotator fixes the command of an assigned clip
    kb = ann.keyboard
    kb.press("e"), kb.press("Control+a")
    kb.type("righthand stir spatula")
    kb.press("Enter")
    settle(ann)
    assert text(ann, "#s-command") == "righthand stir spatula"
    assert {e.actor for e in an.history(team_ds, CLIP) if e.field == "command"} == {EVIL}
    # the reviewer's open page shows it within 2 s (live update), with who made it (as text)
    t0 = time.monotonic()
    rev.wait_for_function(
        "() => document.getElementById('s-command').textContent === 'righthand stir spatula'", timeout=2000
    )
    delay = time.monotonic() - t0
    assert text(rev, "#live").startswith(f"{EVIL} changed {CLIP}")
    rev.wait_for_function("(n) => document.getElementById('history').textContent.includes(n)", arg=EVIL)
    print(f"live update shown {delay:.2f} s after the annotator's save was acknowledged")
    # the annotator's A key says why instead of writing; the server refuses the request itself
    kb.press("Escape")
    kb.press("a")
    assert ann.evaluate("() => document.body.dataset.refusedKey") == "a:review"
    assert "annotators may not do this: only reviewers and admins accept" in text(ann, "#t-save")
    status = ann.evaluate(
        """async () => {
        try { await v2c.api("POST", "/api/clip/%s/review", {status: "accepted", base_version: 1e6}); return 200; }
        catch (e) { return e.status; } }"""
        % CLIP
    )
    assert status == 403
    assert [e for e in an.history(team_ds, CLIP) if e.operation == "review"] == []
    # the reviewer may not split: the S key says why, the help lists no S, M, Delete or N
    rev.keyboard.press("s")
    assert "reviewers may not do this: only annotators" in text(rev, "#t-save")
    assert [e for e in an.history(team_ds, CLIP) if e.command == "split-clip"] == []
    assert help_keys(rev) >= {"A / R", "C"} and not help_keys(rev) & {"S", "M", "Delete", "N"}
    assert help_keys(ann) >= {"S", "M", "Delete", "N"} and not help_keys(ann) & {"A / R", "C"}
    ann.screenshot(path=str(SHOTS / "annotator.png"))
    rev.screenshot(path=str(SHOTS / "reviewer.png"))
    # the reviewer accepts it
    rev.keyboard.press("a")
    settle(rev)
    assert text(rev, "#s-status") == "accepted"
    # the name never ran, anywhere
    for pg in (ann, rev):
        assert pg.evaluate("() => window.__pwned === undefined && document.querySelectorAll('img').length === 0")
        assert pg.errors == []
    # logout ends the session: the API refuses the old cookie, pages go back to the form
    ann.click("#logout")
    ann.wait_for_url(server.base + "/login")
    assert ann.request.get(server.base + "/api/session").status == 401
    assert ann.goto(server.base + "/").url.endswith("/login")


PAYLOAD = "<img src=x onerror=window.__pwned=2><script>window.__pwned=3</script>"


def test_unassigned_clip_throttled_form_and_a_comment_with_markup(browser, server, team_ds):
    clip = "P04_cam01_P04_coffee_1"  # assigned to nobody
    una = logged_in(browser, server.base, "una", clip)
    rev = logged_in(browser, server.base, "rita", clip)
    una.keyboard.press("e"), una.keyboard.press("Control+a")
    una.keyboard.type("bothhand take bowl")
    una.keyboard.press("Enter")
    settle(una)
    assert f"clip {clip} is not assigned to una" in text(una, "#error")
    assert [e for e in an.history(team_ds, clip) if e.actor == "una"] == []
    refused = una.evaluate("() => document.body.dataset.refused").split(",")
    assert {"edit", "split", "merge", "delete", "review"} <= set(refused)  # the clip view said so
    assert not una.is_visible("#btn-undo") and not una.is_visible("#btn-accept")  # nothing of hers to undo here
    # a reviewer's comment with markup reaches the annotator's open page as text; una is back
    # in the command field (Enter left it), so the page waits until she leaves it
    assert una.evaluate("() => document.activeElement.id") != "command"
    una.keyboard.press("e")
    rev.keyboard.press("c")
    rev.keyboard.type(PAYLOAD)
    rev.keyboard.press("Enter")
    settle(rev)
    una.wait_for_function("() => document.getElementById('live').textContent.startsWith('rita changed')", timeout=5000)
    assert una.evaluate("() => document.activeElement.id") == "command"
    assert "shown once you leave the field" in text(una, "#live") and PAYLOAD not in text(una, "#review-info")
    una.keyboard.press("Escape")
    una.wait_for_function(
        "(p) => document.getElementById('review-info').textContent.includes(p)", arg=PAYLOAD, timeout=5000
    )
    assert "shown once" not in text(una, "#live")
    una.keyboard.press("s")  # not her clip: the S key says so, nothing is sent
    assert f"clip {clip} is not assigned to una" in text(una, "#t-save")
    una.screenshot(path=str(SHOTS / "unassigned.png"))
    for pg in (una, rev):
        assert pg.evaluate("() => window.__pwned === undefined && document.querySelectorAll('img').length === 0")
        assert pg.errors == []
    # the form after repeated wrong passwords
    pg = new_page(browser)
    for _ in range(5):
        submit_login(pg, server.base, "rita", "not the password")
        assert "Wrong user name or password." in text(pg, "#login-error")
    submit_login(pg, server.base, "rita", PASSWORD)  # the right one, too late
    assert "Too many failed logins" in text(pg, "#login-error") and pg.url.endswith("/login")
    with TeamDB(team_ds).write() as c:
        c.execute("DELETE FROM login_failures")


def test_admin_sees_the_team_progress(browser, server, team_ds):
    ada = logged_in(browser, server.base, "ada", CLIP)
    una = logged_in(browser, server.base, "una", CLIP)
    assert not una.is_visible("#team-btn")
    # a gap of a video not assigned to una: the page knows she may not create there
    una.keyboard.press("g")
    una.wait_for_function("() => document.getElementById('s-clip').textContent.startsWith('gap ')", timeout=30000)
    assert una.evaluate("() => document.body.dataset.refused") == "create"
    una.keyboard.press("[")
    assert "video P03_cam01_P03_coffee is not assigned to una" in text(una, "#t-save")
    assert una.evaluate("() => document.body.dataset.mark") in (None, "")  # nothing was marked
    ada.click("#team-btn")
    ada.wait_for_selector("#team-overlay:not([hidden])")
    rows = {
        r[0]: r
        for r in ada.eval_on_selector_all(
            "#team-table tbody tr", "trs => trs.map(tr => [...tr.cells].map(td => td.textContent))"
        )
    }
    assert rows[EVIL][1] == "annotator" and int(rows[EVIL][2]) == 4  # the name as text; P03's four clips
    assert ada.evaluate("() => window.__pwned === undefined && document.querySelectorAll('img').length === 0")
    ada.click("#team-close")
    assert not ada.is_visible("#team-overlay") and ada.errors == []


GAP_VIDEO = "P03_cam01_P03_coffee"  # clips 0-165, then a 12-frame gap (make_indexed's tail)


def at_gap(browser, base: str, name: str, frame: int):
    """A fresh context logged in as ``name``, showing the gap of GAP_VIDEO at ``frame``."""
    pg = new_page(browser)
    submit_login(pg, base, name, PASSWORD)
    pg.wait_for_url(base + "/")
    pg.wait_for_selector("body[data-ready='1']", timeout=30000)
    pg.goto(base + f"/#video={GAP_VIDEO}&frame={frame}")
    pg.reload()
    pg.wait_for_selector("body[data-ready='1']", timeout=30000)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true && window.__v2c.preview")
    return pg


def show_frame(pg, f: int) -> None:
    pg.evaluate("(f) => v2c.seekIndex(v2c.nearestIndex(f))", f)
    pg.wait_for_function(
        "(n) => document.getElementById('frame-no').dataset.frame === n && !document.getElementById('video').seeking",
        arg=str(f),
        timeout=10000,
    )


def test_a_page_on_a_gap_updates_live_and_enter_leaves_the_field(browser, server, team_ds):
    """Issue 31 item 5: a page showing a gap follows its video (another person's clip made there
    replaces the gap on screen), and after Enter in the command field the next key is a key."""
    rev = at_gap(browser, server.base, "rita", 170)
    assert not rev.is_visible("#comment")  # a gap has no clip to comment on: no field that would fail
    ann = at_gap(browser, server.base, EVIL, 166)
    show_frame(ann, 166)
    ann.keyboard.press("[")
    show_frame(ann, 174)
    ann.keyboard.press("]")
    ann.keyboard.press("N")
    ann.wait_for_function("() => document.activeElement.id === 'command'")
    ann.keyboard.type("righthand take cup")
    ann.keyboard.press("Enter")
    settle(ann)
    ann.wait_for_function("() => window.__v2c.view && window.__v2c.view.clip.clip_id !== null")
    made = ann.evaluate("window.__v2c.view.clip.clip_id")
    assert ann.evaluate("document.activeElement.id") != "command"
    made_rows = [c for c in an.read_clips(team_ds).to_pylist() if c["clip_id"] == made]
    assert made_rows and (made_rows[0]["start_frame"], made_rows[0]["end_frame"]) == (166, 175)
    # the reviewer's page was on that gap: it now shows the clip, without a reload
    rev.wait_for_function("(id) => window.__v2c.view && window.__v2c.view.clip.clip_id === id", arg=made, timeout=5000)
    assert text(rev, "#s-clip") == made and text(rev, "#s-command") == "righthand take cup"
    rev.screenshot(path=str(SHOTS / "gap-live.png"))
    # the clip's last batch is the annotator's: the reviewer's Undo says so instead of failing
    rev.wait_for_function("(who) => document.body.dataset.undoBy === who", arg=EVIL, timeout=5000)
    assert rev.is_disabled("#btn-undo") and "you can undo only your own" in rev.get_attribute("#btn-undo", "title")
    # an address typed into the open page goes there (hashchange)
    rev.evaluate("(c) => { location.hash = `#q=all&clip=${c}`; }", CLIP)
    rev.wait_for_function("(c) => document.getElementById('s-clip').textContent === c", arg=CLIP, timeout=10000)
    # an edit's Enter leaves the field too: the next J is the queue's key, not a letter typed
    ann.keyboard.press("e")
    ann.keyboard.press("Control+a")
    ann.keyboard.type("righthand take mug")
    ann.keyboard.press("Enter")
    settle(ann)
    assert ann.evaluate("document.activeElement.id") != "command"
    assert text(ann, "#s-command") == "righthand take mug"
    assert ann.errors == [] and rev.errors == []
