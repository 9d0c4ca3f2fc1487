"""Creating a clip on a gap whose verb is no action class (issue 31, item 5): Enter alone is
refused with the reason; O, the class, Enter creates it with that class, and the focus leaves
the field. A tagged dataset, the real page in Chromium."""

from __future__ import annotations

import pytest

from review_helpers import make_review_dataset, start_server
from test_review_browser import browser, open_page, ready, settle, wait_frame  # noqa: F401
from v2c_data import annotate as an

pytestmark = pytest.mark.slow
VIDEO = "P03_cam01_P03_coffee"  # clips 0-165, then a 12-frame gap


@pytest.fixture(scope="module")
def tagged_ds(tmp_path_factory):
    return make_review_dataset(tmp_path_factory.mktemp("override-browser"), tag=True)


@pytest.fixture(scope="module")
def server(tagged_ds):
    srv = start_server(tagged_ds, "--queue", "all", actor="rev")
    yield srv
    srv.kill()


def show(pg, f: int) -> None:
    pg.evaluate("(f) => v2c.seekIndex(v2c.nearestIndex(f))", f)
    wait_frame(pg, f)


def test_create_with_an_override_action_on_the_page(browser, server, tagged_ds):  # noqa: F811
    classes = sorted({r["action"] for r in an.read_clips(tagged_ds).to_pylist() if r.get("action")})
    pg = open_page(browser, server.url + f"#video={VIDEO}&frame=170")
    ready(pg)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true && window.__v2c.preview")
    show(pg, 174)
    pg.keyboard.press("]")  # only the last frame marked: N takes the gap's first
    assert pg.text_content("#t-selected") == "new clip (first frame ?, last 174)"
    pg.keyboard.press("N")
    pg.wait_for_function("() => document.activeElement.id === 'command'")
    assert pg.text_content("#t-save").startswith("new clip 165–174")
    assert pg.text_content("#t-selected") == "new clip (first frame 165, last 174)"  # the two lines agree
    pg.keyboard.type("righthand wiggle spatula")  # 'wiggle': no action class of this dataset
    pg.keyboard.press("Enter")
    settle(pg)
    assert pg.evaluate("window.__v2c.view.gap") is True and (pg.text_content("#error") or "").strip()
    assert pg.evaluate("document.activeElement.id") != "command"  # Enter left the field
    assert [c for c in an.read_clips(tagged_ds).to_pylist() if c["start_frame"] == 165] == []
    pg.keyboard.press("O")
    pg.wait_for_function("() => document.activeElement.id === 'action-override'")
    pg.select_option("#action-override", classes[0])
    pg.keyboard.press("Enter")
    settle(pg)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.clip.clip_id !== null")
    made = [c for c in an.read_clips(tagged_ds).to_pylist() if c["start_frame"] == 165]
    assert len(made) == 1 and made[0]["action"] == classes[0] and made[0]["command"] == "righthand wiggle spatula"
    assert pg.evaluate("document.activeElement.id") not in ("command", "action-override")
    assert pg.errors == []
