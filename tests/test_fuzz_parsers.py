"""Property-based tests: every annotation parser either parses valid clips or reports
problems with a location, never anything else (issue #8, point 5)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from v2c_data.annotations import FORMATS

from conftest import check_parsed

FILE_NAMES = {
    "iit-v2c": "train.txt",
    "breakfast-segments": "P03_cam01_P03_coffee.txt",
    "breakfast-framewise": "P03_cam01_P03_coffee.txt",
    "csv": "clips.csv",
    "jsonl": "clips.jsonl",
    "label-studio": "tasks.json",
    "elan": "x.eaf",
    "via": "clips.csv",
    "hf": "dataset_dict.json",
    "lerobot": "info.json",
}

# Text close to each format, so the fuzzer reaches deep into the parsers, plus raw bytes.
words = st.sampled_from(
    [
        "righthand",
        "carry",
        "cup",
        "wait",
        "SIL",
        "take_cup",
        "P03_cam01_P03_coffee_1",
        "v_1",
        "0",
        "10",
        "-1",
        "99999999999999999999",
        "1-30",
        "x",
        "",
        " ",
        "\t",
        "\r",
        "\ufeff",
        "é",
        "../x",
        "a/b",
        "clip_id,start_frame,end_frame,command",
        '{"clip_id": "v_1", "start_frame": 0, "end_frame": 3, "command": "wait"}',
        ",",
    ]
)
lines = st.lists(st.lists(words, max_size=5).map(" ".join), max_size=14).map("\n".join)
contents = st.one_of(
    st.binary(max_size=300), lines.map(lambda s: s.encode("utf-8")), lines.map(lambda s: (s + "\n\n").encode("utf-8"))
)


def _check(fmt: str, data: bytes) -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / FILE_NAMES[fmt]
        p.write_bytes(data)
        check_parsed(p, fmt, source_lines=True)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fmt=st.sampled_from(FORMATS), data=contents)
def test_any_input_parses_or_reports_located_problems(fmt, data):
    _check(fmt, data)


@settings(max_examples=60, deadline=None)
@given(
    records=st.lists(
        st.tuples(
            st.text(min_size=1, max_size=12), st.integers(-5, 2**64), st.integers(-5, 2**64), st.text(max_size=20)
        ),
        max_size=5,
    )
)
def test_iit_records_with_arbitrary_fields(records):
    text = "".join(f"{c}\n{s} {e}\n{cmd}\n\n" for c, s, e, cmd in records)
    _check("iit-v2c", text.encode("utf-8", "surrogatepass"))
