"""One set of clip rules on every path that makes or moves a clip (issue 30 items 2, 4, 5).

Frames inside the video, a known video, no overlap with another clip of the video unless the
dataset already holds it; commands are words. The rules live in ``annotate.rules.check_clip``
and every operation (edit, add, split, merge, create on a gap; the page and the team API call
them) applies them; ``validate`` reports what breaks them in data that came in otherwise.
"""

from __future__ import annotations

import pytest

from conftest import run_cli, write_iit
from team_helpers import PASSWORD, login, post, start_team, weak_hashing
from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotate.errors import EditRefused
from v2c_data.annotations.importer import import_annotations
from v2c_data.annotations.validate import validate_dataset
from v2c_data.gaps import create_in_gap
from v2c_data.schemas import get_schema

V = "P04_cam01_P04_tea"
# 14 clips sharing boundaries, and one imported overlap: _15 [100, 130) over _6 and _7
RECORDS = [(f"{V}_{k}", 40 * (k - 1), 40 * k, "righthand take cup") for k in range(1, 15)] + [
    (f"{V}_15", 220, 250, "lefthand hold cup")
]


def make_ds(tmp_path) -> Dataset:
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", RECORDS)], "iit-v2c")
    return Dataset.open(tmp_path / "ds")


def frames(ds: Dataset, cid: str) -> tuple[int, int]:
    r = [x for x in ds.read("clips").to_pylist() if x["clip_id"] == cid][0]
    return r["start_frame"], r["end_frame"]


def test_an_edit_may_not_reach_over_other_clips(tmp_path):
    ds = make_ds(tmp_path)
    v = an.current_version(ds)
    with pytest.raises(EditRefused, match=f"overlap clip {V}_1 "):
        an.edit_clip(ds, f"{V}_5", start=0, end=570, base_version=v, reason="grab")
    with pytest.raises(EditRefused, match=f"overlap clip {V}_6"):
        an.edit_clip(ds, f"{V}_5", end=201, base_version=v, reason="one frame too far")
    assert frames(ds, f"{V}_5") == (160, 200) and an.current_version(ds) == v
    an.edit_clip(ds, f"{V}_5", end=190, base_version=v, reason="shorter")  # a gap is fine
    an.edit_clip(ds, f"{V}_6", start=190, base_version=an.current_version(ds), reason="shared boundary")
    assert frames(ds, f"{V}_6") == (190, 240)


def test_an_overlap_the_dataset_already_holds_is_kept_but_not_made_bigger(tmp_path):
    ds = make_ds(tmp_path)
    # _15 [220, 250) overlaps _6 [200, 240) and _7 [240, 280) as imported: its command can change,
    # and its frames, as long as it reaches no clip it did not already overlap
    an.edit_clip(ds, f"{V}_15", command="lefthand put cup", base_version=an.current_version(ds), reason="x")
    an.edit_clip(ds, f"{V}_15", end=270, base_version=an.current_version(ds), reason="x")
    with pytest.raises(EditRefused, match=f"overlap clip {V}_8"):
        an.edit_clip(ds, f"{V}_15", end=290, base_version=an.current_version(ds), reason="x")
    with pytest.raises(EditRefused, match=f"overlap clip {V}_5"):
        an.edit_clip(ds, f"{V}_15", start=190, base_version=an.current_version(ds), reason="x")
    # a split of it keeps what it held
    an.split_clip(ds, f"{V}_15", at=235, base_version=an.current_version(ds), reason="two")


def test_add_split_merge_and_create_follow_the_same_rules(tmp_path):
    ds = make_ds(tmp_path)
    with pytest.raises(EditRefused, match="overlap"):
        an.add_clip(ds, video_id=V, start=30, end=50, command="wait", reason="x")
    an.add_clip(ds, video_id=V, start=560, end=600, command="wait", reason="after the last clip")
    with pytest.raises(EditRefused, match="overlap"):
        create_in_gap(ds, video_id=V, start=590, end=620, command="wait", base_version=an.current_version(ds))
    an.merge_clips(ds, f"{V}_1", f"{V}_2", base_version=an.current_version(ds), reason="one")
    assert frames(ds, f"{V}_1") == (0, 80)
    r = an.split_clip(ds, f"{V}_1", at=30, base_version=an.current_version(ds), reason="two")
    assert len(r.clip_ids) == 2


def test_a_clip_of_a_video_the_dataset_does_not_know_is_refused_and_validate_says_so(tmp_path):
    ds = make_ds(tmp_path)
    for make in (
        lambda: an.add_clip(ds, video_id="NOPE", start=0, end=10, command="wait", reason="x"),
        lambda: create_in_gap(
            ds, video_id="NOPE", start=0, end=10, command="wait", base_version=an.current_version(ds)
        ),
    ):
        with pytest.raises(EditRefused, match="'NOPE' is not known"):
            make()
    p = run_cli("add", ds.root, "--video", "NOPE", "--start", "0", "--end", "10", "--command", "wait", "--why", "x")
    assert p.returncode != 0 and "not known" in p.stderr and "Traceback" not in p.stderr
    # a video in videos.parquet is known before it has a clip
    ds.write(
        "videos",
        get_schema("videos").table_from_rows(
            [
                {"video_id": V, "status": "ok", "frames_decodable": 600},
                {"video_id": "NEW", "status": "ok", "frames_decodable": 100},
            ]
        ),
    )
    an.add_clip(ds, video_id="NEW", start=0, end=10, command="wait", reason="registered")
    assert validate_dataset(ds.root).ok()
    # a clip whose video videos.parquet does not hold (written some other way) is an error
    ds.write("videos", get_schema("videos").table_from_rows([{"video_id": V, "status": "ok", "frames_decodable": 600}]))
    rep = validate_dataset(ds.root)
    assert [p.code for p in rep.problems if p.level == "error"] == ["unknown-video"]
    p = run_cli("validate", ds.root)
    assert p.returncode != 0 and "NEW" in p.stdout + p.stderr


@pytest.mark.parametrize(
    "command",
    [
        "<img src=x onerror=alert(1)>",
        "righthand <script>x</script>",
        "righthand take\x07cup",
        "righthand take &amp; cup",
    ],
)
def test_commands_are_words(tmp_path, command):
    ds = make_ds(tmp_path)
    with pytest.raises(EditRefused, match="markup or control characters|not ASCII|one line|control"):
        an.edit_clip(ds, f"{V}_1", command=command, base_version=an.current_version(ds), reason="x")
    # such a command that came in some other way: validate warns
    t = ds.read("clips").to_pylist()
    t[0]["command"] = command.replace("\x07", "\x1b")
    ds.write("clips", get_schema("clips").table_from_rows(t))
    rep = validate_dataset(ds.root)
    assert "markup" in {p.code for p in rep.problems if p.level == "warning"}, rep.problems


def test_an_annotator_on_the_team_server_cannot_edit_over_clips_of_others(tmp_path):
    """The issue's probe: an annotator assigned only _5 edits it to frames 0-570 (was HTTP 200)."""
    from v2c_data.team.assignments import assign
    from v2c_data.team.db import TeamDB
    from v2c_data.team.users import add_user

    weak_hashing()
    ds = make_ds(tmp_path)
    db = TeamDB(ds.root)
    add_user(db, "ada", "admin", PASSWORD)
    add_user(db, "ann", "annotator", PASSWORD)
    assign(db, "ann", clips=[f"{V}_5"], by="ada")
    srv = start_team(ds.root)
    try:
        c, sess = login(srv.base, "ann")
        v = an.current_version(ds)
        r = post(c, sess, f"/api/clip/{V}_5/edit", {"base_version": v, "start": 0, "end": 570, "reason": "grab"})
        assert 400 <= r.status_code < 500 and "overlap" in r.text, (r.status_code, r.text)
        assert frames(ds, f"{V}_5") == (160, 200) and an.current_version(ds) == v
        r = post(c, sess, f"/api/clip/{V}_5/edit", {"base_version": v, "end": 190, "reason": "ok"})
        assert r.status_code == 200, r.text
    finally:
        srv.stop()


# -- review states follow their workflow (item 3) ----------------------------------------------------


def test_a_person_review_accepts_rejects_or_comments_never_proposes(tmp_path):
    """The issue's probe: a reviewer's ``{"status": "proposed"}`` answered 200 and export then left
    the clip out. Now the library refuses it, so the page, the team API and scripts do."""
    from v2c_data.annotations.export import export_dataset
    from v2c_data.review.service import ReviewService

    ds = make_ds(tmp_path)
    cid = f"{V}_7"
    for status in ("proposed", "fixed"):  # "unreviewed" as it is: a comment
        with pytest.raises(EditRefused, match=f"cannot set '{status}'"):
            an.set_review(ds, cid, status, base_version=an.current_version(ds), actor="rita")
    svc = ReviewService(ds, actor="rita")
    try:
        with pytest.raises(EditRefused, match="cannot set 'proposed'"):
            svc.review(cid, status="proposed", base_version=an.current_version(ds))
        svc.review(cid, status="rejected", base_version=an.current_version(ds), comment="late start")
        svc.comment(cid, comment="start is at 241", base_version=an.current_version(ds))  # keeps 'rejected'
    finally:
        svc.close()
    row = [r for r in ds.read("reviews").to_pylist() if r["clip_id"] == cid][0]
    assert (row["status"], row["comment"]) == ("rejected", "start is at 241")
    export_dataset(ds, "csv", tmp_path / "out")
    assert cid in (tmp_path / "out" / "clips.csv").read_text()


def test_an_undo_that_would_break_a_clip_rule_is_refused_and_changes_nothing():
    """Found by the replay property test: the end of a clip moved out, then its start moved past
    the old end; undoing the first edit would have left the clip with its start after its end.
    An undo is checked as an edit is; an undo that would overlap a newer clip is refused too."""
    from v2c_data.examples import example_dataset

    root = example_dataset("v_1\n0 10\nwait\n\n")
    v = an.current_version(root)
    widen = an.edit_clip(root, "v_1", end=40, base_version=v, actor="a", reason="end out")
    an.edit_clip(root, "v_1", start=30, base_version=v + 1, actor="a", reason="start past the old end")
    before = an.current_version(root)
    with pytest.raises(EditRefused, match=f"batch {widen.batch_id} is not undone: .*start frame 30 is not before"):
        an.undo_batch(root, widen.batch_id)  # [30, 10): refused
    assert an.current_version(root) == before
    assert validate_dataset(root).count("error") == 0

    root = example_dataset("v_1\n0 10\nwait\n\nv_2\n10 20\nwait\n\n")
    v = an.current_version(root)
    gone = an.delete_clip(root, "v_2", base_version=v, actor="a", reason="d")
    an.add_clip(root, video_id="v", start=12, end=18, command="wait", actor="a", reason="a newer clip")
    after = an.current_version(root)
    with pytest.raises(EditRefused, match="overlap"):
        an.undo_batch(root, gone.batch_id)  # v_2 [10, 20) would overlap the newer [12, 18)
    assert an.current_version(root) == after
    assert validate_dataset(root).count("error") == 0
