"""The LeRobot round trip with the edits made on the review page in Chromium: a dataset LeRobot
wrote is imported, three commands and one boundary are changed with the page's keys, and
``export --format lerobot --update`` writes back only those frames' tasks (videos untouched)."""

from __future__ import annotations

import os

import pytest

from review_helpers import CHROMIUM, CHROMIUM_ARGS, start_server
from test_lerobot import check_update_in_place, imported_copy

pytestmark = pytest.mark.slow


def test_edits_on_the_page_go_back_into_the_lerobot_dataset(tmp_path):
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (apt-get install chromium; .ci/run does)")
    from playwright.sync_api import sync_playwright

    lr, ds = imported_copy(tmp_path)
    srv = start_server(ds, "--queue", "all", actor="annotator-1")
    pw = sync_playwright().start()
    try:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        pg = b.new_context(viewport={"width": 1280, "height": 900}).new_page()
        errors: list[str] = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(srv.url)
        pg.wait_for_selector("body[data-ready='1']", timeout=30000)
        kb = pg.keyboard

        def open_clip(cid: str) -> None:
            pg.evaluate("(c) => window.v2c.openClip(c)", cid)
            pg.wait_for_function("(c) => document.getElementById('s-clip').textContent === c", arg=cid)

        def settle() -> None:
            pg.wait_for_function("() => (document.body.dataset.pending || '0') === '0'", timeout=30000)

        for cid, command in (
            ("episode_000000_1", "pick up the blue cup"),
            ("episode_000001_1", "pull the drawer open"),
            ("episode_000002_1", "wipe the table clean"),
        ):
            open_clip(cid)
            kb.press("e")
            kb.press("Control+a")
            kb.type(command)
            if "clean" in command:  # a word the dataset never had is flagged as it is typed
                pg.wait_for_function("() => document.getElementById('vocab-warn').textContent.includes('clean')")
            kb.press("Enter")
            settle()
            pg.wait_for_function("(c) => document.getElementById('s-command').textContent === c", arg=command)
            kb.press("Escape")
        open_clip("episode_000001_2")  # frames 25-54: its start to 30
        assert pg.text_content("#vocab-warn") == ""  # that warning was about the last clip's typing
        kb.press("Home")
        for _ in range(5):
            kb.press("ArrowRight")
        pg.wait_for_function("() => document.getElementById('frame-no').dataset.frame === '30'", timeout=10000)
        kb.press("[")
        settle()
        pg.wait_for_function("() => document.getElementById('t-range').textContent.startsWith('30')", timeout=10000)
        pg.screenshot(path=str(tmp_path / "lerobot-page.png"))
        assert errors == []
        b.close()
    finally:
        pw.stop()
        srv.kill()
    check_update_in_place(lr, ds)
