"""The annotation-format registry: a new format is one module (found by the package) plus its test."""

from __future__ import annotations

import textwrap

import pytest

import v2c_data.annotations as annotations
from v2c_data import Dataset
from v2c_data.annotations.importer import import_annotations
from v2c_data.cli.main import cli

# The example module of docs/architecture.md, "Adding an annotation format".
TSV_MODULE = textwrap.dedent('''
    """Tab-separated clips: ``clip_id<TAB>start<TAB>end<TAB>command``, one per line."""
    from __future__ import annotations

    from pathlib import Path

    from v2c_data.errors import Location
    from v2c_data.ids import split_clip_id
    from v2c_data.annotations.common import (AnnotationFormat, ParseOptions, ParseResult, check_ids,
                                             command_problem, make_record, parse_int, read_text_lines)


    def parse_tsv(path: Path, opts: ParseOptions) -> ParseResult:
        res = ParseResult()
        for i, line in enumerate(read_text_lines(path, res, strict_ascii_layout=False), start=1):
            if line is None or not line.strip():
                continue
            fields = line.split("\\t")
            if len(fields) != 4:
                res.problems.append((Location(path.name, i), f"expected 4 tab-separated fields, got {len(fields)}"))
                continue
            clip_id, start, end, command = fields
            (s, e1), (e, e2) = parse_int(start, "start frame"), parse_int(end, "end frame")
            parts = split_clip_id(clip_id)
            why = (e1 or e2 or (None if parts else f"clip id {clip_id!r} is not '<video id>_<k>'")
                   or check_ids(clip_id, parts[0]) or command_problem(command)
                   or (None if s < e else f"start frame {s} is not before end frame {e}"))
            if why:
                res.problems.append((Location(path.name, i), why))
                continue
            res.records.append(make_record(clip_id=clip_id, video_id=parts[0], start=s, end=e, command=command,
                                           split=opts.split, fmt="tsv", file=path.name, line=i))
        return res


    ANNOTATION_FORMATS = (AnnotationFormat("tsv", parse_tsv, "tab-separated clip_id, start, end, command"),)
''')


@pytest.fixture
def tsv_registered(tmp_path, monkeypatch):
    """The example module dropped into the package (via its search path), as a user would add it."""
    pkg = tmp_path / "plugin"
    pkg.mkdir()
    (pkg / "tsv.py").write_text(TSV_MODULE)
    monkeypatch.setattr(annotations, "__path__", [*annotations.__path__, str(pkg)])
    registry = annotations._discover()
    monkeypatch.setattr(annotations, "REGISTRY", registry)
    monkeypatch.setattr(annotations, "FORMATS", tuple(registry))
    return registry


def test_builtin_formats_come_from_their_modules():
    assert annotations.FORMATS == (
        "iit-v2c",
        "breakfast-segments",
        "breakfast-framewise",
        "csv",
        "jsonl",
        "elan",
        "label-studio",
        "lerobot",
        "hf",
        "via",
    )  # the tools' formats (issue #16) and LeRobot (#34) after
    assert all(f.description for f in annotations.REGISTRY.values())
    choices = cli.commands["import"].params
    fmt = next(p for p in choices if p.name == "fmt")
    assert tuple(fmt.type.choices) == annotations.FORMATS  # the CLI offers exactly the registry


def test_one_new_module_adds_a_format(tmp_path, tsv_registered):
    assert list(tsv_registered).index("tsv") >= 5 and list(tsv_registered)[:5] == list(annotations.FORMATS[:5])
    f = tmp_path / "mine.tsv"
    f.write_text("v_1\t0\t10\trighthand take cup\nv_2\t10\t5\twait\nv_3\t10\t20\twait\n")
    parsed = annotations.parse_file(f, "tsv", split="train")
    assert [r.clip_id for r in parsed.records] == ["v_1", "v_3"]
    assert [(loc.line, msg) for loc, msg in parsed.problems] == [(2, "start frame 10 is not before end frame 5")]
    r = import_annotations(tmp_path / "ds", [f], "tsv", skip_bad=True)
    assert (r.added, r.rejected) == (2, 1)
    assert Dataset.open(tmp_path / "ds").read("clips").column("source_format").to_pylist() == ["tsv", "tsv"]
