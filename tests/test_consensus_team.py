"""Consensus through the team server (real HTTP): two annotators get one video each in their
own track (assign --overlap), do not see each other's, submit; a reviewer sees the tracks
stacked with their agreement (checked against the hand-worked F1@50 and Edit) and adjudicates
them into the video's clips, which then are the data."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from v2c_data import Dataset
from v2c_data import annotate as an
from v2c_data.annotations.proposed import tracks_left_out, without_proposed
from v2c_data.cli.main import cli
from v2c_data.examples import example_dataset
from v2c_data.schemas import get_schema
from v2c_data.team.db import TeamDB
from v2c_data.team.queue_assign import assign_queue
from v2c_data.team.tracks import holders
from v2c_data.team.users import add_user

from team_helpers import PASSWORD, login, post, start_team, weak_hashing

weak_hashing()
A, B, C = "righthand take cup", "righthand pour milk", "lefthand stir coffee"
TAKE2 = "righthand take mug"
BEN = [(0, 10, A), (10, 20, B), (20, 30, A)]
ANA = [(0, 8, A), (8, 22, B), (22, 25, C), (26, 30, A)]


@pytest.fixture
def team(tmp_path) -> Path:
    root = example_dataset("w_1\n0 40\nwait\n\n")
    rows = [{"video_id": v, "status": "ok", "frames_decodable": n} for v, n in (("w", 40), ("v", 30))]
    Dataset.open(root).write("videos", get_schema("videos").table_from_rows(rows))
    db = TeamDB(root)
    for name, role in (
        ("ada", "admin"),
        ("ana", "annotator"),
        ("ben", "annotator"),
        ("rita", "reviewer"),
        ("carl", "annotator"),
    ):
        add_user(db, name, role, PASSWORD)
    r = CliRunner().invoke(
        cli,
        ["assign", str(root), "--queue", "unannotated", "--overlap", "2", "--to", "ana,ben", "--by", "ada"],
        env={"COLUMNS": "200"},
    )
    assert r.exit_code == 0 and "gave 1 video(s) to 2 annotators each" in r.output, r.output
    return root


def _create(c, sess, video, cuts):
    ids = []
    for s, e, cmd in cuts:
        v = c.get("/api/queue?spec=all").json()["version"]
        r = post(c, sess, f"/api/video/{video}/create", {"start": s, "end": e, "command": cmd, "base_version": v})
        assert r.status_code == 200, r.text
        ids.append(r.json()["clip"]["clip_id"])
    return ids


def test_two_annotators_a_reviewer_and_the_adjudicated_clips(team):
    assert set(holders(TeamDB(team), "v")) == {"ana", "ben"}
    srv = start_team(team)
    try:
        ana, sa = login(srv.base, "ana")
        ben, sb = login(srv.base, "ben")
        rita, sr = login(srv.base, "rita")
        # each annotator's gap queue is their own track's: the whole video at first
        gaps = ana.get("/api/queue?spec=unannotated").json()
        assert any(g["video_id"] == "v" and (g["start"], g["end"]) == (0, 30) for g in gaps["gaps"].values())
        v0 = ana.get("/api/queue?spec=all").json()["version"]
        ana_ids = _create(ana, sa, "v", ANA)
        ben_ids = _create(ben, sb, "v", BEN)  # overlaps ana's clips: another track
        bv = ben.get("/api/queue?spec=all").json()["version"]  # ben splits a clip and merges it back
        r = post(ben, sb, f"/api/clip/{ben_ids[2]}/split", {"at": 25, "base_version": bv})
        assert r.status_code == 200, r.text
        r = post(ben, sb, f"/api/clip/{ben_ids[2]}/merge-next", {"base_version": r.json()["version"]})
        assert r.status_code == 200, r.text
        # ana's event stream of the video tells her of her own batches, never of ben's track
        vz = ana.get("/api/queue?spec=all").json()["version"]
        r = post(ana, sa, f"/api/clip/{ana_ids[0]}/edit", {"base_version": vz, "command": TAKE2})
        r = post(ana, sa, f"/api/clip/{ana_ids[0]}/edit", {"base_version": r.json()["version"], "command": A})
        assert r.status_code == 200, r.text  # and back: the metrics below are of the commands as made
        heard = []
        with ana.stream("GET", f"/api/events?video=v&since={v0}") as ev:
            for line in ev.iter_lines():
                if line.startswith("data: ") and '"clips"' in line:
                    m = json.loads(line[6:])
                    heard += m["clips"]
                    if m["version"] == r.json()["version"]:
                        break
        assert set(heard) == set(ana_ids) and not set(heard) & set(ben_ids)
        # ben's gaps are his own, so the whole of v is covered for him, though ana left 25-26 open
        ben_gaps = ben.get("/api/queue?spec=unannotated").json()["gaps"].values()
        assert not [g for g in ben_gaps if g["video_id"] == "v"]
        ana_gaps = ana.get("/api/queue?spec=unannotated").json()["gaps"].values()
        assert [(g["start"], g["end"]) for g in ana_gaps if g["video_id"] == "v"] == [(25, 26)]
        # within one track clips do not overlap
        v = ana.get("/api/queue?spec=all").json()["version"]
        r = post(ana, sa, "/api/video/v/create", {"start": 24, "end": 26, "command": A, "base_version": v})
        assert r.status_code == 422 and "overlap" in r.json()["error"]
        # ana does not see ben's track, cannot change it, cannot see the stacked tracks
        for path in ("/api/clip/{}", "/api/clip/{}/history", "/api/preview/{}", "/api/clip/{}/model"):
            assert ana.get(path.format(ben_ids[0])).status_code == 403, path  # no route shows ben's track to ana
        assert not ana.get(f"/api/clip/{ana_ids[0]}").json()["flags"]  # tracks overlap: no warning
        mine = ana.get("/api/queue?spec=all").json()["ids"]
        assert set(ana_ids) <= set(mine) and not set(ben_ids) & set(mine) and "w_1" in mine
        r = post(ana, sa, f"/api/clip/{ben_ids[0]}/edit", {"base_version": v, "command": C})
        assert r.status_code == 403 and "not in your track" in r.json()["error"]
        assert ana.get("/api/video/v/tracks").status_code == 403
        view = ana.get(f"/api/clip/{ana_ids[0]}").json()
        assert view["clip"]["track"] == "ana" and [n["clip_id"] for n in view["neighbours"]] == ana_ids
        # blind: ben is not prompted with ana's words; carl, given the video plainly, cannot add clips
        # of its own to it (they would stand in for the tracks) and has no gap of it to fill
        objects = [w for w, _ in ben.get("/api/vocabulary").json()["objects"]]
        assert "cup" in objects and "coffee" not in objects  # "lefthand stir coffee" is ana's alone
        assign_queue(team, TeamDB(team), "carl", videos=["v"], by="ada")
        carl, sc = login(srv.base, "carl")
        assert not [g for g in carl.get("/api/queue?spec=unannotated").json()["gaps"].values() if g["video_id"] == "v"]
        r = post(carl, sc, "/api/video/v/create", {"start": 25, "end": 26, "command": A, "base_version": vz + 2})
        assert r.status_code == 422 and "given to ana, ben" in r.json()["error"]
        assert "tracks" not in ana.get("/api/queue?spec=all").json()["queue_counts"]  # no agreement shown to her
        # a reviewer does not change an annotator's track (only adjudicates); the video's data is not it yet
        r = post(rita, sr, f"/api/clip/{ana_ids[1]}/edit", {"base_version": vz + 2, "command": C})
        assert r.status_code == 403 and "ana's track" in r.json()["error"]
        res = CliRunner().invoke(cli, ["validate", str(team)], env={"COLUMNS": "200"})
        assert res.exit_code == 0 and res.output.strip().endswith("valid") and "overlap" not in res.output, res.output
        # the reviewer's queue holds the data: not the two unadjudicated tracks
        assert not (set(ana_ids) | set(ben_ids)) & set(rita.get("/api/queue?spec=all").json()["ids"])
        # submitting: one, then both
        r = post(ana, sa, "/api/video/v/submit", {})
        assert r.status_code == 200 and r.json()["all_submitted"] is False
        assert post(rita, sr, "/api/video/v/submit", {}).status_code == 403
        r = post(ben, sb, "/api/video/v/submit", {})
        assert r.json()["all_submitted"] is True and set(r.json()["holders"]) == {"ana", "ben"}
        # the reviewer's queue of videos to adjudicate, lowest agreement first: v, as a whole-video gap
        q = rita.get("/api/queue?spec=tracks").json()
        assert q["ids"] == ["gap:v:0"] and q["gaps"]["gap:v:0"]["end"] == 30
        assert q["agreement"]["v"] == pytest.approx(57.1429, abs=1e-3) and q["queue_counts"]["tracks"] == 1
        assert ["tracks", "videos to adjudicate (lowest agreement first)"] in q["queues"]
        # the reviewer's stacked view: both tracks, where they differ, the worked F1@50 and Edit
        t = rita.get("/api/video/v/tracks").json()
        assert sorted(t["tracks"]) == ["ana", "ben"] and not t["own"]
        assert [[c["start_frame"], c["end_frame"]] for c in t["tracks"]["ben"]] == [[0, 10], [10, 20], [20, 30]]
        pair = t["pairs"][0]
        assert (pair["a"], pair["b"]) == ("ana", "ben")
        assert pair["f1@50"] == pytest.approx(57.1429, abs=1e-3) and pair["edit"] == pytest.approx(75.0)
        assert t["differ"] == [[8, 10], [20, 26]]  # B against A, then C / background / A against A
        segs = [
            {"start_frame": 0, "end_frame": 10, "command": A, "track": "ben"},
            {"start_frame": 10, "end_frame": 22, "command": B, "track": "ana"},
            {"start_frame": 22, "end_frame": 30, "command": A, "track": "ben"},
        ]
        r = post(rita, sr, "/api/video/v/adjudicate", {"segments": segs, "base_version": t["version"] - 1})
        assert r.status_code == 409 and r.json()["stale"]
        for bad in ({"segments": []}, {"segments": [{"start_frame": 0}]}, {"segments": "x"}):
            r = post(rita, sr, "/api/video/v/adjudicate", {**bad, "base_version": t["version"]})
            assert r.status_code in (400, 422), r.text
        assert (
            post(ana, sa, "/api/video/v/adjudicate", {"segments": segs, "base_version": t["version"]}).status_code
            == 403
        )
        r = post(rita, sr, "/api/video/v/adjudicate", {"segments": segs, "base_version": t["version"]})
        assert r.status_code == 200, r.text
        own = r.json()["own"]
        assert [(c["start_frame"], c["end_frame"], c["command"]) for c in own] == [
            (s["start_frame"], s["end_frame"], s["command"]) for s in segs
        ]
        assert {c["clip_id"] for c in own} <= set(rita.get("/api/queue?spec=all").json()["ids"])
        assert rita.get("/api/queue?spec=tracks").json()["ids"] == []  # nothing waits any more
    finally:
        srv.stop()
    # in the log: one batch by rita naming the tracks; the data is now the adjudicated clips
    batch = [e for e in an.history(team) if e.command == "adjudicate"]
    assert {e.actor for e in batch} == {"rita"} and {e.reason for e in batch} == {"adjudicated from tracks ana, ben"}
    d = Dataset.open(team)
    kept = without_proposed(d, d.read("clips"))[0].to_pylist()
    assert sorted((r["video_id"], r["start_frame"]) for r in kept) == [("v", 0), ("v", 10), ("v", 22), ("w", 0)]
    assert tracks_left_out(d) == 0
    j = json.loads(CliRunner().invoke(cli, ["agree", str(team), "--tracks", "--json"]).output)
    assert j["annotators"]["ben"]["adjudicated"]["edit"] == pytest.approx(100.0)
    assert j["annotators"]["ana"]["others"]["f1@50"] == pytest.approx(57.1429, abs=1e-3)
    info = json.loads(CliRunner().invoke(cli, ["info", str(team), "--json"]).output)
    c = info["consensus"]
    assert (c["videos_with_tracks"], c["waiting"]) == (1, 0)
    assert c["annotators"]["ana"]["f1@50_others"] == pytest.approx(57.1429, abs=1e-3)
    assert info["team"]["ben"]["f1@50_adjudicated"] == pytest.approx(100.0) and info["team"]["ben"]["tracks"] == 1
