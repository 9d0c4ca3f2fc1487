"""Annotating new videos on the page, in headless Chromium: the hash URL opens a gap of a video
without clips, [ ] N create a clip, S / M / Delete / U restructure, completion from the dataset's
words, A accepts a proposal, and two pages creating on one gap get a stale-edit refusal."""

from __future__ import annotations

import pytest

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.synthetic.indexed import make_indexed
from v2c_data.video.register import add_videos

from review_helpers import make_review_dataset, start_server
from test_review_browser import browser, check_frame, ready, settle, wait_frame  # noqa: F401  (one browser)

pytestmark = pytest.mark.slow
NEW = "P05_cam01_P05_coffee"  # registered by add-videos, no clips
GAPPY = "P04_cam01_P04_coffee"  # clips 0-165, then a 12-frame gap


@pytest.fixture(scope="module")
def create_ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("create-browser")
    ds = make_review_dataset(root, tag=False)
    extra = make_indexed(root / "raw2", n_videos=3, clips=(40, 40))
    add_videos(ds, [extra.videos[NEW]])
    d = Dataset.open(ds)
    r = an.add_clip(
        d,
        video_id="P03_cam01_P03_coffee",
        start=165,
        end=177,
        command="righthand take cup",
        actor="model:r",
        reason="proposed by run r",
        base_version=an.current_version(d),
    )
    an.set_review(d, r.clip_ids[0], "proposed", actor="model:r", base_version=an.current_version(d))
    return ds


@pytest.fixture(scope="module")
def server(create_ds):
    srv = start_server(create_ds, "--queue", "all", actor="reviewer-1")
    yield srv
    srv.kill()


def page_at(browser, server, hash_: str):  # noqa: F811
    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    pg = ctx.new_page()
    pg.errors = []
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.on("dialog", lambda d: d.accept())  # Delete asks once
    pg.goto(f"{server.url}#{hash_}")
    ready(pg)
    return pg


def goto_frame(pg, f: int) -> None:
    pg.evaluate("(f) => v2c.seekIndex(v2c.nearestIndex(f))", f)
    wait_frame(pg, f)


def create_here(pg, last: int, command: str) -> None:
    """[ at the frame shown, ] at ``last``, N, the command, Enter: a new clip, opened.

    The transport's "selected" line follows the marks (a gap has no clip edge to select)."""
    assert pg.text_content("#t-selected") == "nothing yet: [ and ] mark a new clip"
    assert pg.text_content("#t-range-kind") == "gap"
    first = int(pg.text_content("#frame-no"))
    pg.keyboard.press("[")
    assert pg.text_content("#t-selected") == f"new clip (first frame {first}, last ?)"
    goto_frame(pg, last)
    pg.keyboard.press("]")
    assert pg.text_content("#t-selected") == f"new clip (first frame {first}, last {last})"
    pg.keyboard.press("N")
    pg.keyboard.type(command)
    pg.keyboard.press("Enter")
    settle(pg)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.clip.clip_id !== null")
    assert pg.text_content("#t-range-kind") == "clip"


def clips_of(ds, vid):
    return sorted(
        (c["start_frame"], c["end_frame"], c["clip_id"])
        for c in Dataset.open(ds).read("clips").to_pylist()
        if c["video_id"] == vid
    )


def test_hash_create_split_merge_delete_undo(browser, server, create_ds):  # noqa: F811
    pg = page_at(browser, server, f"video={NEW}&frame=10")
    check_frame(pg, 10)  # the frame on screen is frame 10 of a video without clips
    assert pg.text_content("#s-status") == "gap"
    create_here(pg, 29, "righthand take cup")
    assert clips_of(create_ds, NEW) == [(10, 30, f"{NEW}_1")]
    pg.keyboard.press("G")  # the next gap: the rest of the video after the new clip
    pg.wait_for_function("() => window.__v2c.view.gap === true && window.__v2c.view.clip.start_frame === 30")
    check_frame(pg, 30)
    pg.evaluate("(id) => v2c.openClip(id)", f"{NEW}_1")
    pg.wait_for_function("(id) => window.__v2c.view.clip.clip_id === id && window.__v2c.preview", arg=f"{NEW}_1")
    goto_frame(pg, 20)
    pg.keyboard.press("S")
    settle(pg)
    assert clips_of(create_ds, NEW) == [(10, 20, f"{NEW}_1"), (20, 30, f"{NEW}_2")]
    pg.keyboard.press("M")
    settle(pg)
    assert clips_of(create_ds, NEW) == [(10, 30, f"{NEW}_1")]
    pg.keyboard.press("Delete")
    settle(pg)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true")
    assert clips_of(create_ds, NEW) == []
    # create again, then undo the creation
    create_here(pg, 14, "lefthand open lid")
    assert [c[:2] for c in clips_of(create_ds, NEW)] == [(10, 15)]
    # U acts once the clip's history is in and offers its creation (the button is enabled), as a person sees it
    pg.wait_for_function("() => !document.getElementById('btn-undo').disabled")
    pg.keyboard.press("U")
    settle(pg)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true")
    assert clips_of(create_ds, NEW) == []
    # the address names the gap once its preview is in (openAt remembers the position last)
    pg.wait_for_function("() => location.hash.includes('video=')", timeout=15000)
    assert not pg.errors


def test_completion_and_unseen_word_warning(browser, server):  # noqa: F811
    pg = page_at(browser, server, f"video={NEW}&frame=50")
    pg.wait_for_function("() => window.__v2c.vocab !== null")
    vocab = pg.evaluate("window.__v2c.vocab")
    pg.click("#command")
    pg.keyboard.type("r")
    labels = pg.eval_on_selector_all("#vocab-list option", "os => os.map(o => o.label)")
    agents_r = [f"{w} ({n})" for w, n in vocab["agents"] if w.startswith("r")]
    assert labels[: len(agents_r)] == agents_r and labels[0].startswith("righthand (")
    pg.keyboard.type("ighthand ")
    values = pg.eval_on_selector_all("#vocab-list option", "os => os.map(o => o.value)")
    assert values[0] == f"righthand {vocab['verbs'][0][0]}"  # then the most frequent verb
    pg.keyboard.type("zork")
    assert "zork" in pg.text_content("#vocab-warn")
    assert not pg.errors


def test_accept_a_proposal(browser, server, create_ds):  # noqa: F811
    pg = page_at(browser, server, "video=P03_cam01_P03_coffee&frame=170")
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.review.status === 'proposed'")
    assert "st-proposed" in pg.get_attribute("#s-status", "class")
    pg.keyboard.press("A")
    settle(pg)
    rv = {r["clip_id"]: r for r in Dataset.open(create_ds).read("reviews").to_pylist()}
    cid = pg.evaluate("window.__v2c.view.clip.clip_id")
    assert (rv[cid]["status"], rv[cid]["reviewer"]) == ("accepted", "reviewer-1")


def test_two_pages_on_one_gap_get_a_stale_refusal(browser, server, create_ds):  # noqa: F811
    pages = [page_at(browser, server, f"video={GAPPY}&frame=168") for _ in range(2)]
    for pg in pages:
        pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true")
        goto_frame(pg, 166)
        pg.keyboard.press("[")
        goto_frame(pg, 170)
        pg.keyboard.press("]")
        pg.keyboard.press("N")
        pg.keyboard.type("wait")
    pages[0].keyboard.press("Enter")
    settle(pages[0])
    pages[1].keyboard.press("Enter")
    settle(pages[1])
    assert pages[1].is_visible("#stale") and "changed since version" in pages[1].text_content("#stale-text")
    assert [c[:2] for c in clips_of(create_ds, GAPPY) if c[0] >= 165] == [(166, 171)]


def write_comparison(ds, run: str, rows: list[dict]) -> None:
    """A run's comparison with the clips, in the file and schema ``propose`` writes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from v2c_data.propose.disagree import _SCHEMA, FILE

    clips = {c["clip_id"]: c for c in Dataset.open(ds).read("clips").to_pylist()}
    full = [
        {
            **{k: clips[r["clip_id"]][k] for k in ("video_id", "start_frame", "end_frame", "command", "action")},
            "model_command": "wait",
            "model_action": "wait",
            "confidence": 0.5,
            "version": 0,
            **r,
        }
        for r in rows
    ]
    (ds / "runs" / run).mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(full, schema=_SCHEMA), ds / "runs" / run / FILE)


def menu_options(pg) -> dict[str, str]:
    return dict(pg.eval_on_selector_all("#queue-status option", "os => os.map(o => [o.value, o.textContent])"))


def test_unannotated_and_disagreement_queues_in_the_menu(browser, server, create_ds, tmp_path):  # noqa: F811
    from v2c_data.gaps import unannotated_queue

    a, b, c = "P04_cam01_P04_coffee_2", "P03_cam01_P03_coffee_3", "P04_cam01_P04_coffee_1"
    write_comparison(
        create_ds,
        "r7",
        [
            {"clip_id": b, "action_differs": False, "bleu4": 0.1},
            {"clip_id": c, "action_differs": False, "bleu4": 0.9},
            {"clip_id": a, "action_differs": True, "bleu4": 0.6},
        ],
    )
    gaps = unannotated_queue(create_ds)
    assert len(gaps) >= 2 and gaps[0]["frames"] >= gaps[1]["frames"]
    pg = page_at(browser, server, "q=all")
    opts = menu_options(pg)
    assert opts["unannotated"] == f"unannotated videos and gaps ({len(gaps)})"
    assert opts["disagreement:r7"] == "disagreement with run r7 (3)"
    # the unannotated queue: the longest gap first, opened on screen at its first frame; J goes to the next
    pg.select_option("#queue-status", "unannotated")
    g0, g1 = gaps[0], gaps[1]
    pg.wait_for_function(
        "(g) => { const v = window.__v2c.view; return v && v.gap && v.clip.video_id === g.video_id "
        "&& v.clip.start_frame === g.start; }",
        arg=g0,
    )
    check_frame(pg, g0["start"])
    assert pg.text_content("#queue-pos") == f"1 / {len(gaps)}"
    assert pg.text_content("#s-clip").startswith(f"gap {g0['start']}–{g0['end'] - 1}")
    assert pg.input_value("#queue-status") == "unannotated"
    pg.wait_for_function("() => location.hash.includes('q=unannotated')")
    pg.screenshot(path=str(tmp_path / "unannotated.png"))
    pg.keyboard.press("J")
    pg.wait_for_function(
        "(g) => { const v = window.__v2c.view; return v && v.gap && v.clip.video_id === g.video_id "
        "&& v.clip.start_frame === g.start; }",
        arg=g1,
    )
    check_frame(pg, g1["start"])
    assert pg.text_content("#queue-pos") == f"2 / {len(gaps)}"
    pg.wait_for_function("(s) => location.hash.includes('frame=' + s)", arg=str(g1["start"]))
    pg.reload()  # the address keeps the queue and the gap
    ready(pg)
    pg.wait_for_function(
        "(g) => { const v = window.__v2c.view; return v && v.gap && v.clip.video_id === g.video_id "
        "&& v.clip.start_frame === g.start; }",
        arg=g1,
    )
    assert pg.input_value("#queue-status") == "unannotated" and pg.text_content("#queue-pos") == f"2 / {len(gaps)}"
    # the disagreement queue: a different action first, then the lowest BLEU-4; J / K walk it
    pg.select_option("#queue-status", "disagreement:r7")
    pg.wait_for_function("(id) => window.__v2c.view && window.__v2c.view.clip.clip_id === id", arg=a)
    assert pg.evaluate("window.__v2c.queue.ids") == [a, b, c]
    assert pg.text_content("#queue-pos") == "1 / 3"
    pg.keyboard.press("J")
    pg.wait_for_function("(id) => window.__v2c.view && window.__v2c.view.clip.clip_id === id", arg=b)
    pg.wait_for_function("() => document.getElementById('model-says').textContent.includes('run r7 says: wait')")
    assert pg.text_content("#queue-pos") == "2 / 3" and pg.input_value("#queue-status") == "disagreement:r7"
    check_frame(pg, 50)  # its preview is in: the clip's first frame on screen
    pg.screenshot(path=str(tmp_path / "disagreement.png"))
    assert not pg.errors


RECORD_IMPLIED = """() => { window.__rec = []; const c = document.getElementById('command');
    const rec = () => window.__rec.push([c.value, document.getElementById('implied').textContent,
                                         document.getElementById('implied-note').textContent]);
    c.addEventListener('input', rec);
    new MutationObserver(rec).observe(document.getElementById('implied').parentElement,
                                      {subtree: true, childList: true, characterData: true}); }"""


def test_a_gap_has_no_clip_buttons_and_the_implied_line_follows_the_typing(browser, server, tmp_path):  # noqa: F811
    pg = page_at(browser, server, f"video={NEW}&frame=60")
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true && window.__v2c.preview")
    check_frame(pg, 60)
    for b in ("#btn-accept", "#btn-reject", "#btn-undo"):
        assert not pg.is_visible(b) and pg.is_disabled(b), b
    pg.wait_for_function("() => document.getElementById('implied-note').textContent === 'empty command'")
    pg.evaluate(RECORD_IMPLIED)
    pg.keyboard.press("[")
    pg.keyboard.press("N")  # the command field opens for the new clip
    pg.keyboard.type("righthand take cup", delay=40)
    pg.wait_for_function("() => document.getElementById('implied').dataset.command === 'righthand take cup'")
    rec = pg.evaluate("window.__rec")
    assert rec and rec[-1][0] == "righthand take cup"
    stale = [r for r in rec if r[0].strip() and ("empty command" in r[2] or r[1] == "—")]
    assert not stale, stale[:3]  # never the empty field's answer while the field holds text
    want = pg.evaluate("() => v2c.api('POST', '/api/implied-action', {command: 'righthand take cup'})")
    assert pg.text_content("#implied") == want["action"] == "take"
    pg.screenshot(path=str(tmp_path / "gap-typing.png"))
    pg.keyboard.press("Escape")
    pg.evaluate("() => v2c.openClip('P04_cam01_P04_coffee_1')")
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.clip.clip_id === 'P04_cam01_P04_coffee_1'")
    assert pg.is_visible("#btn-accept") and pg.is_enabled("#btn-accept") and pg.is_visible("#btn-undo")
    assert not pg.errors


def drag_frames(pg, a: int, b: int) -> None:
    """Press the mouse on frame ``a`` of the whole-video timeline, move, release on frame ``b``."""
    xs = pg.evaluate(
        """([a, b]) => { const c = document.getElementById('tl-video'), r = c.getBoundingClientRect();
        const to = window.__v2c.view.video.frames, w = c.clientWidth;
        return [a, (a + b) / 2, b].map((f) => r.left + c.clientLeft + (f + 0.5) / to * w); }""",
        [a, b],
    )
    box = pg.locator("#tl-video").bounding_box()
    y = box["y"] + box["height"] / 2
    pg.mouse.move(xs[0], y)
    pg.mouse.down()
    pg.mouse.move(xs[1], y)
    pg.mouse.move(xs[2], y)
    pg.mouse.up()


def test_drag_on_the_timeline_creates_a_clip_on_the_gap(browser, server, create_ds, tmp_path):  # noqa: F811
    assert clips_of(create_ds, NEW) == []
    late = page_at(browser, server, f"video={NEW}&frame=70")  # opened before anything is created: a stale base
    late.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true && window.__v2c.preview")
    pg = page_at(browser, server, f"video={NEW}&frame=5")
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.gap === true && window.__v2c.preview")
    drag_frames(pg, 10, 29)  # down on frame 10, up on frame 29: [ ] N
    pg.wait_for_function("() => document.activeElement.id === 'command'")
    assert pg.get_attribute("body", "data-mark") == "10-30"
    assert pg.text_content("#t-save").startswith("new clip 10–29: type its command")
    pg.keyboard.type("righthand take cup")
    pg.keyboard.press("Enter")
    settle(pg)
    pg.wait_for_function("() => window.__v2c.view && window.__v2c.view.clip.clip_id !== null")
    [(start, end, made)] = clips_of(create_ds, NEW)
    assert (start, end) == (10, 30) and made.startswith(f"{NEW}_")
    # one batch of the annotate API; and a fresh id (ids are never reused: the earlier tests'
    # clips of NEW, deleted since, keep theirs, so the history of this id starts with its add)
    assert [e.command for e in an.history(create_ds, made)][:1] == ["add"]
    # on the gap after it, a drag from frame 60 back over the new clip is clamped to the gap, and says so
    pg.keyboard.press("G")
    pg.wait_for_function(
        "() => window.__v2c.view.gap === true && window.__v2c.view.clip.start_frame === 30 && window.__v2c.preview"
    )
    drag_frames(pg, 60, 20)
    pg.wait_for_function("() => document.activeElement.id === 'command'")
    assert pg.get_attribute("body", "data-mark") == "30-61"
    msg = pg.text_content("#t-save")
    assert "clamped to the gap 30–89" in msg and made in msg, msg
    pg.screenshot(path=str(tmp_path / "drag-clamped.png"))
    pg.keyboard.type("lefthand open lid")
    pg.keyboard.press("Enter")
    settle(pg)
    assert [c[:2] for c in clips_of(create_ds, NEW)] == [(10, 30), (30, 61)]
    # the page opened before either creation drags over the same frames: refused as stale, no overlap
    drag_frames(late, 50, 70)
    late.wait_for_function("() => document.activeElement.id === 'command'")
    late.keyboard.type("wait")
    late.keyboard.press("Enter")
    settle(late)
    assert late.is_visible("#stale") and "changed since version" in late.text_content("#stale-text")
    assert [c[:2] for c in clips_of(create_ds, NEW)] == [(10, 30), (30, 61)]
    assert not pg.errors and not late.errors
