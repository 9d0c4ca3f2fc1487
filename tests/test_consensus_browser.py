"""Two annotators and a reviewer through the team server: the annotators make and submit their
tracks over HTTP (their page's create); in Chromium, a reviewer opens the tracks of a video two annotators
annotated (T), takes a whole track (Shift+2), a segment of the other (1), a command (Alt+1)
and a boundary (← to it, then ]), and commits (Enter); the video's clips are then exactly that, in one batch by the reviewer.
An annotator's T says why not; the page shows whose track a clip is."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from v2c_data import annotate as an
from v2c_data.team.db import TeamDB
from v2c_data.team.tracks import assign_overlap
from v2c_data.team.users import add_user

from review_helpers import make_review_dataset
from team_helpers import PASSWORD, login, post, start_team, weak_hashing
from test_review_browser import browser  # noqa: F401  (the one Chromium fixture of the page tests)
from test_team_browser import logged_in, text

pytestmark = pytest.mark.slow
weak_hashing()
SHOTS = Path(tempfile.gettempdir()) / "v2c-team-browser-shots"
V = "P03_cam01_P03_coffee"
TAKE, POUR, STIR = "righthand take cup", "righthand pour milk", "lefthand stir coffee"


@pytest.fixture(scope="module")
def team_ds(tmp_path_factory) -> Path:
    ds = make_review_dataset(tmp_path_factory.mktemp("consensus-browser"), tag=False)
    db = TeamDB(ds)
    for name, role in (("ana", "annotator"), ("ben", "annotator"), ("rita", "reviewer")):
        add_user(db, name, role, PASSWORD)
    assign_overlap(db, [V], ["ana", "ben"], 2, by="admin")
    return ds


def _annotate_over_http(base: str, who: str, cuts) -> None:
    """An annotator's track made through the server (their page's create), then submitted."""
    c, sess = login(base, who)
    for s, e, cmd in cuts:
        v = c.get("/api/queue?spec=all").json()["version"]
        r = post(c, sess, f"/api/video/{V}/create", {"start": s, "end": e, "command": cmd, "base_version": v})
        assert r.status_code == 200, r.text
    assert post(c, sess, f"/api/video/{V}/submit", {}).status_code == 200


def test_reviewer_adjudicates_with_keys(browser, team_ds):  # noqa: F811
    SHOTS.mkdir(exist_ok=True)
    end = max(c["end_frame"] for c in an.read_clips(team_ds).to_pylist() if c["video_id"] == V)
    srv = start_team(team_ds)
    try:
        _annotate_over_http(srv.base, "ana", [(0, 30, TAKE), (30, end, POUR)])
        _annotate_over_http(srv.base, "ben", [(0, 20, TAKE), (20, end, STIR)])
        ana_clip = next(c["clip_id"] for c in an.read_clips(team_ds).to_pylist() if c.get("track") == "ana")
        ana = logged_in(browser, srv.base, "ana", ana_clip)
        assert text(ana, "#s-track") == "ana" and ana.is_visible("#s-track")
        ana.keyboard.press("t")
        assert "only reviewers and admins adjudicate" in text(ana, "#t-save") and not ana.is_visible("#adjudicate")
        rev = logged_in(browser, srv.base, "rita", f"{V}_1")  # the video's own (imported) clip
        assert not rev.is_visible("#s-track")
        kb = rev.keyboard
        kb.press("t")
        rev.wait_for_selector("#adjudicate:not([hidden])")
        names = rev.eval_on_selector_all(".adj-name", "els => els.map(e => e.textContent)")
        assert names == ["1 ana ✓", "2 ben ✓", "result"]  # ✓: submitted
        assert rev.locator(".adj-differ").count() >= 2  # 20-30 differ (take / stir), and 30-end (pour / stir)
        # by hand, ben the reference: ana's take 0-30 meets ben's take 0-20 at IoU 2/3 (a hit at 0.5),
        # her pour finds no pour (a false positive), his stir is missed: P = R = 1/2, F1@50 50.0;
        # the orders take-pour and take-stir are one substitution of two apart: Edit 50.0
        assert "ana / ben: F1@50 50.0, Edit 50.0" in text(rev, "#adj-agree")
        kb.press("Shift+Digit2")  # ben's track whole
        for _ in range(6):
            kb.press("ArrowLeft")  # back to frame 0, boundary by boundary
        assert "cursor frame 0;" in text(rev, "#adj-cursor")
        kb.press("Digit1")  # ana's 0-30 segment at the cursor
        kb.press("ArrowRight"), kb.press("ArrowRight")  # 20, then 30: inside the result's second segment
        assert "cursor frame 30;" in text(rev, "#adj-cursor")
        kb.press("Alt+Digit1")  # that segment takes ana's command there
        kb.press("ArrowLeft")  # to ben's boundary at 20
        kb.press("]")  # the result's first segment ends there (the second follows)
        assert "cursor frame 20;" in text(rev, "#adj-cursor")
        rev.screenshot(path=str(SHOTS / "adjudicate.png"))
        result = rev.eval_on_selector_all(".adj-row:last-child .adj-seg", "els => els.map(e => e.title)")
        assert result == [f"0–20 {TAKE} (from ana)", f"20–{end} {POUR} (from ana)"]  # its command is ana's
        kb.press("Enter")
        rev.wait_for_function(
            "() => document.getElementById('t-save').textContent.startsWith('adjudicated')", timeout=20000
        )
        assert "adjudicated" in text(rev, "#t-save"), text(rev, "#t-save")
        assert rev.errors == [] and ana.errors == []
    finally:
        srv.stop()
    own = [c for c in an.read_clips(team_ds).to_pylist() if c["video_id"] == V and c.get("track") is None]
    assert [(c["start_frame"], c["end_frame"], c["command"]) for c in own] == [(0, 20, TAKE), (20, end, POUR)]
    batch = [e for e in an.history(team_ds) if e.command == "adjudicate"]
    assert {e.actor for e in batch} == {"rita"} and {e.reason for e in batch} == {"adjudicated from tracks ana, ben"}
