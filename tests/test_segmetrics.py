"""Temporal segmentation metrics (F1@k, Edit, frame accuracy) against cases worked by hand."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from v2c_data.annotate import agreement
from v2c_data.annotate.segmetrics import levenshtein, segment_scores, segments
from v2c_data.annotations.segments import frame_labels
from v2c_data.cli.main import cli
from v2c_data.examples import example_dataset


def labels(*runs: tuple[str, int]) -> list[str]:
    return [x for label, n in runs for x in [label] * n]


# reference A 0-10, B 10-20, A 20-30; prediction A 0-8, B 8-22, C 22-25, background 25, A 26-30
REF = labels(("A", 10), ("B", 10), ("A", 10))
PRED = labels(("A", 8), ("B", 14), ("C", 3), ("", 1), ("A", 4))


def test_the_worked_case_by_hand():
    s = segment_scores(PRED, REF)
    # IoUs with the same-label reference segment: A 8/10, B 10/14, C none, A 4/10
    assert (s.tp[0.1], s.fp[0.1], s.fn[0.1]) == (3, 1, 0)
    assert (s.tp[0.5], s.fp[0.5], s.fn[0.5]) == (2, 2, 1)
    assert s.f1(0.10) == pytest.approx(100 * 2 * 0.75 * 1.0 / 1.75)  # 85.714
    assert s.f1(0.25) == pytest.approx(85.7142857)
    assert s.f1(0.50) == pytest.approx(100 * 2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))  # 57.143
    assert s.edit == pytest.approx(75.0)  # A B C A vs A B A: one deletion, of 4
    assert s.accuracy == pytest.approx(100 * 22 / 30)  # frames 0-7, 10-19, 26-29 agree


def test_a_reference_segment_counts_once_and_labels_must_match():
    ref = labels(("A", 10))
    pred = labels(("A", 5), ("A", 0), ("", 1), ("A", 4))  # two A segments over one reference A
    s = segment_scores(pred, ref)
    assert (s.tp[0.1], s.fp[0.1], s.fn[0.1]) == (1, 1, 0)  # the second finds its match taken
    other = segment_scores(labels(("B", 10)), ref)
    assert (other.tp[0.1], other.fp[0.1], other.fn[0.1], other.f1(0.1)) == (0, 1, 1, 0.0)
    assert other.edit == 0.0 and other.accuracy == 0.0


def test_segments_merge_equal_neighbours_and_skip_background():
    assert segments(labels(("", 2), ("A", 3), ("A", 1), ("B", 2))) == [("A", 2, 6), ("B", 6, 8)]
    assert levenshtein("kitten", "sitting") == 3
    clips = [{"start_frame": 2, "end_frame": 5, "command": "x"}, {"start_frame": 5, "end_frame": 9, "command": "x"}]
    assert segments(frame_labels([(c["start_frame"], c["end_frame"], c["command"]) for c in clips], 10)) == [
        ("x", 2, 9)
    ]
    empty = segment_scores(["", ""], ["", ""])
    assert empty.f1(0.5) is None and empty.edit == 100.0 and empty.accuracy == 100.0
    with pytest.raises(ValueError, match="differ in length"):
        segment_scores(["A"], ["A", "A"])


def test_agree_reports_them_per_video_and_summed(tmp_path):
    a = example_dataset("v_1\n0 10\ngrab cup\n\nv_2\n10 20\npour milk\n\nv_3\n20 30\ngrab cup\n\n", split="test")
    b = example_dataset(
        "v_1\n0 8\ngrab cup\n\nv_2\n8 22\npour milk\n\nv_3\n22 25\nstir tea\n\nv_4\n26 30\ngrab cup\n\n", split="test"
    )
    rep = agreement(b, a)  # a is the reference, as REF above (commands as labels)
    assert rep.label == "command"
    o = rep.overall.to_json()
    assert (o["f1@10"], o["f1@50"], o["edit"]) == (
        pytest.approx(85.7143, abs=1e-3),
        pytest.approx(57.1429, abs=1e-3),
        75.0,
    )
    assert o["frame_accuracy"] == pytest.approx(100 * 22 / 30, abs=1e-3)
    res = CliRunner().invoke(cli, ["agree", str(b), str(a), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["overall"]["f1@25"] == pytest.approx(85.7143, abs=1e-3)
    table = CliRunner().invoke(cli, ["agree", str(b), str(a)])
    assert "F1@50" in table.output and "57.1" in table.output
