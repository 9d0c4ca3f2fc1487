"""Several annotators on one video: tracks in the journal, their rules, which clips are data,
agreement between tracks (worked by hand) and adjudication as one audited batch."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotate.consensus import adjudicate, track_agreement
from v2c_data.annotations.export import export_dataset
from v2c_data.annotations.proposed import tracks_left_out, without_proposed
from v2c_data.cli.main import cli
from v2c_data.examples import example_dataset
from v2c_data.schemas import get_schema
from v2c_data.split import split_dataset

A, B, C = "righthand take cup", "righthand pour milk", "lefthand stir coffee"
# reference ben: A 0-10, B 10-20, A 20-30; ana: A 0-8, B 8-22, C 22-25, (gap) A 26-30
BEN = [(0, 10, A), (10, 20, B), (20, 30, A)]
ANA = [(0, 8, A), (8, 22, B), (22, 25, C), (26, 30, A)]


def _add(root, video, track, cuts):
    for s, e, cmd in cuts:
        an.add_clip(root, video_id=video, start=s, end=e, command=cmd, track=track, actor=track or "admin", reason="t")


@pytest.fixture
def ds(tmp_path):
    # video w: imported once (its own clips); video v: imported, then two tracks of it; video u: one track
    root = example_dataset("w_1\n0 40\nwait\n\n")
    rows = [{"video_id": v, "status": "ok", "frames_decodable": n} for v, n in (("w", 40), ("v", 30), ("u", 5))]
    Dataset.open(root).write("videos", get_schema("videos").table_from_rows(rows))  # v and u: no clips yet
    return root


def test_tracks_are_lanes_clips_of_one_track_do_not_overlap(ds):
    _add(ds, "w", "ana", [(0, 10, A)])  # overlaps w_1 (the video's own clip): another lane, allowed
    _add(ds, "w", "ben", [(5, 12, B)])  # overlaps ana's: another lane
    with pytest.raises(an.EditRefused, match=r"overlap clip w_2 .* \(track ana\)"):
        _add(ds, "w", "ana", [(9, 15, C)])
    with pytest.raises(an.EditRefused, match="track"):
        an.add_clip(ds, video_id="w", start=30, end=35, command=C, track="ana\nben", actor="admin", reason="t")
    rows = {r["clip_id"]: r for r in an.read_clips(ds).to_pylist()}
    assert rows["w_2"]["track"] == "ana" and rows["w_3"]["track"] == "ben" and rows["w_1"]["track"] is None
    # a split keeps the track; a merge across tracks is refused; a merge within one track works
    v = an.current_version(ds)
    an.split_clip(ds, "w_2", at=4, base_version=v, actor="ana", reason="t")
    rows = {r["clip_id"]: r for r in an.read_clips(ds).to_pylist()}
    assert rows["w_4"]["track"] == "ana" and (rows["w_4"]["start_frame"], rows["w_4"]["end_frame"]) == (4, 10)
    with pytest.raises(an.EditRefused, match="different annotators' tracks"):
        an.merge_clips(ds, "w_4", "w_3", base_version=an.current_version(ds), actor="admin", reason="t")
    an.merge_clips(ds, "w_2", "w_4", base_version=an.current_version(ds), actor="ana", reason="t")
    rows = {r["clip_id"]: r for r in an.read_clips(ds).to_pylist()}
    assert (rows["w_2"]["end_frame"], "w_4" in rows) == (10, False)


def test_which_clips_are_data_and_the_counts_said(ds, tmp_path):
    _add(ds, "v", "ana", ANA)
    _add(ds, "v", "ben", BEN)
    _add(ds, "u", "cleo", [(0, 5, A)])
    d = Dataset.open(ds)
    kept, left = without_proposed(d, d.read("clips"))
    # v: two tracks, nobody adjudicated: left out; u: one track: its data; w: its own clip
    assert sorted(kept.column("clip_id").to_pylist()) == ["u_1", "w_1"] and left == 7
    assert tracks_left_out(d) == 1
    r = split_dataset(ds, ratio=0.5, seed=1)
    assert r.clips == 2 and r.tracks_left_out == 1 and r.proposed_left_out == 0
    out = export_dataset(ds, "jsonl", tmp_path / "exp")
    exported = [json.loads(x)["clip_id"] for p in out if p.suffix == ".jsonl" for x in p.read_text().splitlines()]
    assert sorted(exported) == ["u_1", "w_1"]
    import pyarrow.parquet as pq

    export_dataset(ds, "hf", tmp_path / "hf")  # the HF export once read every clip, proposals too
    hf_ids = [
        c for p in sorted((tmp_path / "hf").rglob("*.parquet")) for c in pq.read_table(p).column("clip_id").to_pylist()
    ]
    assert sorted(hf_ids) == ["u_1", "w_1"]
    from v2c_data.report import report_stats

    assert report_stats(d).to_dict()["clips"] == 2  # the report and the HF card count the data too
    res = CliRunner().invoke(cli, ["export", str(ds), "--format", "jsonl", "--out", str(tmp_path / "e2")])
    assert res.exit_code == 0 and "1 video(s) annotated by several people" in res.output


def test_agreement_between_tracks_worked_by_hand(ds):
    _add(ds, "v", "ana", ANA)
    _add(ds, "v", "ben", BEN)
    rep = track_agreement(ds)
    p = rep.pairs[("v", "ana", "ben")]  # ben is the reference
    seg = p.segmental.to_json()
    # MS-TCN's F1: ana's segments A 8/10, B 10/14, C (no C in ben's), A 4/10 against ben's
    assert seg["f1@10"] == pytest.approx(85.7143, abs=1e-3) and seg["f1@25"] == pytest.approx(85.7143, abs=1e-3)
    assert seg["f1@50"] == pytest.approx(57.1429, abs=1e-3)
    assert seg["edit"] == pytest.approx(75.0) and seg["frame_accuracy"] == pytest.approx(73.3333, abs=1e-3)
    # commands of segments matched at IoU >= 0.5: (A 0-8, A 0-10) .8, (B 8-22, B 10-20) .71, (C 22-25, A 20-30) .3 no,
    # (A 26-30, A 20-30) .4 no: two pairs, both the same command
    assert (p.agreement.matched, p.agreement.command_exact) == (2, 1.0)
    assert rep.videos["v"] == {"tracks": ["ana", "ben"], "adjudicated": False}
    assert rep.disagreement() == [("v", pytest.approx(57.1429, abs=1e-3))]
    assert rep.annotators["ana"]["others"].f1(0.5) == pytest.approx(57.1429, abs=1e-3)
    # ben against ana: ben's A 0-10 ~ ana's A 0-8 (.8), B (.71), A 20-30 ~ A 26-30 (.4): F1@50 2 of 3 / 2 of 4
    assert rep.annotators["ben"]["others"].f1(0.5) == pytest.approx(57.1429, abs=1e-3)
    res = CliRunner().invoke(cli, ["agree", str(ds), "--tracks", "--json"])
    assert res.exit_code == 0, res.output
    j = json.loads(res.output)
    assert j["pairs"][0]["f1@50"] == pytest.approx(57.1429, abs=1e-3) and j["disagreement"][0]["video_id"] == "v"
    res = CliRunner().invoke(cli, ["agree", str(ds), "--tracks"])
    assert res.exit_code == 0 and "57.1" in res.output and "1 video(s) wait for adjudication" in res.output
    assert CliRunner().invoke(cli, ["agree", str(ds)]).exit_code != 0  # neither OTHER nor --tracks


def test_adjudication_is_one_batch_the_tracks_stay_and_revert_undoes_it(ds):
    _add(ds, "v", "ana", ANA)
    _add(ds, "v", "ben", BEN)
    v = an.current_version(ds)
    picks = [
        {"start_frame": 0, "end_frame": 10, "command": A, "track": "ben"},
        {"start_frame": 10, "end_frame": 22, "command": B, "track": "ana"},
        {"start_frame": 22, "end_frame": 30, "command": A, "track": "ben"},
    ]
    with pytest.raises(an.EditRefused, match="overlap"):
        adjudicate(ds, "v", picks + [{"start_frame": 5, "end_frame": 7, "command": A}], base_version=v, actor="rita")
    with pytest.raises(an.EditRefused, match="no track 'zed'"):
        adjudicate(ds, "v", [{**picks[0], "track": "zed"}], base_version=v, actor="rita")
    assert an.current_version(ds) == v  # nothing written by the refusals
    an.edit_clip(ds, "v_2", end=9, base_version=v, actor="ana", reason="later fix")
    with pytest.raises(an.StaleEditError):
        adjudicate(ds, "v", picks, base_version=v, actor="rita")
    r = adjudicate(ds, "v", picks, base_version=an.current_version(ds), actor="rita")
    own = [c for c in an.read_clips(ds).to_pylist() if c["video_id"] == "v" and c["track"] is None]
    assert [(c["start_frame"], c["end_frame"], c["command"]) for c in own] == [(0, 10, A), (10, 22, B), (22, 30, A)]
    assert len(an.read_clips(ds).to_pylist()) == 1 + 3 + 4 + 3  # w_1, the tracks (7), the adjudicated (3)
    batch = [e for e in an.history(ds) if e.batch_id == r.batch_id]
    assert {e.reason for e in batch} == {"adjudicated from tracks ana, ben"} and {e.actor for e in batch} == {"rita"}
    rv = {x["clip_id"]: x for x in an.read_reviews(ds).to_pylist()}
    assert all(rv[c["clip_id"]]["status"] == "accepted" and rv[c["clip_id"]]["reviewer"] == "rita" for c in own)
    d = Dataset.open(ds)
    assert tracks_left_out(d) == 0
    assert sorted(without_proposed(d, d.read("clips"))[0].column("clip_id").to_pylist()) == [
        "v_10",
        "v_8",
        "v_9",
        "w_1",
    ]
    rep = track_agreement(ds)
    assert rep.videos["v"]["adjudicated"] and rep.annotators["ben"]["adjudicated"].f1(0.5) == pytest.approx(100.0)
    an.undo_batch(ds, r.batch_id, actor="admin", reason="redo")
    assert not [c for c in an.read_clips(ds).to_pylist() if c["video_id"] == "v" and c["track"] is None]
    # the command line takes a whole track
    res = CliRunner().invoke(cli, ["adjudicate", str(ds), "v", "--take", "ben", "--why", "ben's is right", "--json"])
    assert res.exit_code == 0, res.output
    own = [c for c in an.read_clips(ds).to_pylist() if c["video_id"] == "v" and c["track"] is None]
    assert [(c["start_frame"], c["end_frame"]) for c in own] == [(0, 10), (10, 20), (20, 30)]
    res = CliRunner().invoke(cli, ["adjudicate", str(ds), "v", "--take", "zed", "--why", "x"])
    assert res.exit_code != 0 and "no track 'zed'" in res.output


def test_an_import_and_a_table_commit_keep_the_tracks(ds, tmp_path):
    _add(ds, "v", "ana", ANA)
    _add(ds, "v", "ben", BEN)
    before = {r["clip_id"]: r["track"] for r in an.read_clips(ds).to_pylist()}
    f = tmp_path / "train.txt"
    f.write_text("z_1\n0 9\nwait\n\n")  # another video's annotations, imported into the same dataset
    from v2c_data.annotations.importer import import_annotations

    import_annotations(ds, [f], "iit-v2c")
    after = {r["clip_id"]: r["track"] for r in an.read_clips(ds).to_pylist()}
    assert {k: v for k, v in after.items() if k in before} == before and after["z_1"] is None
    split_dataset(ds, ratio=0.5, seed=2)  # a stage's table commit
    assert {
        k: v for k, v in ((r["clip_id"], r["track"]) for r in an.read_clips(ds).to_pylist()) if k in before
    } == before


def test_one_track_of_a_video_given_to_several_is_work_in_progress(ds):
    from v2c_data.annotations.tracks import OVERLAP_KEY
    from v2c_data.team.db import TeamDB
    from v2c_data.team.queue_assign import assign_overlap_queue
    from v2c_data.team.users import add_user

    db = TeamDB(ds)
    for n in ("ana", "ben"):
        add_user(db, n, "annotator", "pa55word pa55")
    r = assign_overlap_queue(ds, db, ["ana", "ben"], 2, videos=["v"], by="admin")
    assert r == {"videos": 1, "tracks": {"ana": 1, "ben": 1}}
    assert Dataset.open(ds).meta[OVERLAP_KEY] == ["v"]
    _add(ds, "v", "ana", ANA[:2])  # ana has started; ben has not
    d = Dataset.open(ds)
    kept = without_proposed(d, d.read("clips"))[0].column("clip_id").to_pylist()
    assert kept == ["w_1"] and tracks_left_out(d) == 1  # her half is not the video's data
    assert split_dataset(ds, ratio=0.5, seed=1).tracks_left_out == 1
