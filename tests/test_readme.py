"""Every ``bash`` and ``python`` block of README.md, run as written on generated data.

How a block is read (the README says the same near its top):

* A fenced block whose language is ``bash`` / ``sh`` / ``shell`` or ``python`` / ``py`` is
  a snippet; a block without a language (diagrams, directory listings), ``text`` or a
  configuration file's language (``nginx``, ``caddyfile``, ``json``, ``yaml``, ``toml``,
  ``ini``) is not. Any other language fails :func:`test_readme_markers_are_well_formed`, so a
  snippet cannot slip past by its fence.
* An HTML comment on the line right above the fence says how it is checked:

  - no marker: it runs; every shell line (``\\`` continuations joined) must exit 0 and
    must not answer "nothing changed"; a Python block is executed in a fresh namespace
    and must not raise. A plain ``v2c-data …`` line (no glob, variable, pipe or
    redirection) runs in this process through the command line's click group (the same
    code as the entry point, without one interpreter start per line); any other line
    runs with ``bash -c``.
  - ``<!-- readme-test: new-ds -->``: it runs too, but ``DS`` does not exist yet (the
    block makes it: an import).
  - ``<!-- readme-test: usage -->``: a synopsis (``[--opt]``, ``a|b``). Every line is a
    ``v2c-data COMMAND …`` line; the command must exist, every ``--flag`` must be one of
    its options, and every ``--flag a|b|c`` of a choice option must list real choices.
  - ``<!-- readme-test: skip: REASON -->``: not run (it needs the network, a GPU, a
    cluster or a server that runs until stopped); the reason is required.

* Placeholders: each block runs in a fresh copy of one working directory, where the
  capitalised names and the file names the README uses exist:

  - ``DS``: a dataset of 52 synthetic IIT-V2C-style clips (train and test, tagged), with
    one feature set named as the demo names its own, ``resnet50-f8-random-112px``
    (8 frames × 2048); absent for ``new-ds`` blocks.
  - ``train.txt``, ``test.txt``: the fixture ``tests/fixtures/iit-v2c-sample`` (real records of
    the IIT-V2C release: three whole videos).
  - ``groundTruth/*.txt``: the fixture ``tests/fixtures/breakfast`` (real frame-wise ground
    truth, label names per frame), ``mapping.txt`` (``id label`` lines of their labels,
    as the MS-TCN release ships it) and ``P03/cam01/P03_coffee.avi.labels`` (the same
    ground truth as ``1-30 SIL`` segment lines).
  - ``my_clips.csv``: four clips of one video in the csv format.
  - ``second_annotator/``: another dataset of the same videos (``train.txt test.txt``
    imported).
  - ``alice.txt``, ``bob.txt``, ``rita.txt``: one-line password files (the team server's
    ``users add --password-file`` examples).
  - ``recordings/``: two short videos (OpenCV MJPG ``.avi``) that no dataset knows yet
    (``add-videos``).
  - ``BATCH`` (substituted in the line, not a file): the id of the newest batch in DS's
    log when the line runs.

``v2c-data`` is the entry point next to this Python (``pip install -e .``), run with
``V2C_OFFLINE=1``, so a snippet that would download fails here instead.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import FIXTURES

README = Path(__file__).resolve().parents[1] / "README.md"
SHELL, PYTHON = ("bash", "sh", "shell"), ("python", "py")
NOT_SNIPPETS = ("", "text", "nginx", "caddyfile", "json", "yaml", "toml", "ini")  # shown, not run
KINDS = ("usage", "new-ds", "skip")
_FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
_MARKER = re.compile(r"^\s*<!--\s*readme-test:\s*(.*?)\s*-->\s*$")
DEMO_FEATURES = "resnet50-f8-random-112px"


@dataclass
class Block:
    line: int  # 1-based line of the opening fence
    lang: str
    marker: str | None
    section: str
    text: str

    @property
    def kind(self) -> str:
        return (self.marker or "run").split(":", 1)[0].strip()

    @property
    def id(self) -> str:
        slug = re.sub(r"[^a-z0-9]+", "-", self.section.lower()).strip("-")
        return f"L{self.line}-{slug}"


def readme_blocks(text: str) -> list[Block]:
    """The fenced blocks of ``text`` with their marker and section heading."""
    lines = text.splitlines()
    out, section, i = [], "", 0
    while i < len(lines):
        if lines[i].startswith("#"):
            section = lines[i].lstrip("#").strip()
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = m[1], m[2].lower(), i
        i += 1
        body = []
        while i < len(lines) and not _FENCE.match(lines[i]):
            body.append(lines[i][len(indent) :] if lines[i].startswith(indent) else lines[i])
            i += 1
        mk = _MARKER.match(lines[start - 1]) if start else None
        out.append(Block(start + 1, lang, mk[1] if mk else None, section, "\n".join(body) + "\n"))
        i += 1
    return out


BLOCKS = [b for b in readme_blocks(README.read_text()) if b.lang not in NOT_SNIPPETS]


def test_readme_markers_are_well_formed():
    """Known languages and kinds, a reason for every skip, and no marker that marks nothing."""
    text = README.read_text()
    lines = text.splitlines()
    for b in BLOCKS:
        assert b.lang in SHELL + PYTHON, f"README line {b.line}: fence language {b.lang!r}; use bash or python"
        assert b.kind in KINDS + ("run",), f"README line {b.line}: unknown marker {b.marker!r}"
        if b.kind == "skip":
            assert b.marker and b.marker.split(":", 1)[1:] and b.marker.split(":", 1)[1].strip(), (
                f"README line {b.line}: a skip needs a reason (readme-test: skip: REASON)"
            )
    for n, line in enumerate(lines):
        if _MARKER.match(line):
            assert n + 1 < len(lines) and _FENCE.match(lines[n + 1]), (
                f"README line {n + 1}: a readme-test marker must sit right above a fence"
            )
    assert sum(b.kind in ("run", "new-ds") for b in BLOCKS) >= 6  # the README's examples really run here


# -- the working directory ------------------------------------------------------------------


def _segments_from_framewise(path: Path) -> str:
    """Breakfast ``.avi.labels`` lines (1-based, inclusive) from a frame-wise ground-truth file."""
    labels = path.read_text().split()
    out, start = [], 0
    for f in range(1, len(labels) + 1):
        if f == len(labels) or labels[f] != labels[start]:
            out.append(f"{start + 1}-{f} {labels[start]}\n")
            start = f
    return "".join(out)


def _write_inputs(wd: Path) -> None:
    from v2c_data.annotations.importer import import_annotations

    for name in ("train.txt", "test.txt"):
        shutil.copy(FIXTURES / "iit-v2c-sample" / name, wd / name)
    gt = wd / "groundTruth"
    gt.mkdir()
    labels: set[str] = set()
    for f in sorted((FIXTURES / "breakfast").glob("*.txt")):
        shutil.copy(f, gt / f.name)
        labels |= set(f.read_text().split())
    ordered = ["SIL"] + sorted(labels - {"SIL"})
    (wd / "mapping.txt").write_text("".join(f"{i} {lab}\n" for i, lab in enumerate(ordered)))
    seg = wd / "P03" / "cam01"
    seg.mkdir(parents=True)
    (seg / "P03_coffee.avi.labels").write_text(_segments_from_framewise(gt / "P03_cam01_P03_coffee.txt"))
    (wd / "my_clips.csv").write_text(
        "clip_id,start_frame,end_frame,command\n"
        + "".join(
            f"P10_cam01_P10_tea_{k},{40 * (k - 1)},{40 * k},{cmd}\n"
            for k, cmd in enumerate(
                ["righthand take cup", "righthand pour water to cup", "lefthand stir tea", "wait"], start=1
            )
        )
    )
    import_annotations(wd / "second_annotator", [wd / "train.txt", wd / "test.txt"], "iit-v2c")
    for name in ("alice", "bob", "rita"):  # the team server's --password-file examples
        (wd / f"{name}.txt").write_text(f"{name}-correct-horse-battery\n")
    _write_recordings(wd / "recordings")


def _write_recordings(out: Path) -> None:
    """Two short real videos without annotations (``add-videos recordings/``)."""
    import cv2
    import numpy as np

    out.mkdir()
    rng = np.random.default_rng(7)
    for name, frames in (("P20_cam01_P20_juice", 40), ("P21_cam01_P21_tea", 30)):
        w = cv2.VideoWriter(str(out / f"{name}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (64, 48))
        for _ in range(frames):
            w.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
        w.release()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """The inputs every block finds (without DS), and the DS the blocks without new-ds get."""
    from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

    if not (FIXTURES / "iit-v2c-sample").is_dir():
        pytest.fail(f"test fixtures not found at {FIXTURES} (tests/fixtures, or $V2C_FIXTURES)")
    root = tmp_path_factory.mktemp("readme")
    (root / "inputs").mkdir()
    _write_inputs(root / "inputs")
    ds = make_command_dataset(root / "DS", n_train=40, n_test=12, seed=3)
    write_synthetic_features(ds, DEMO_FEATURES, frames=8, dim=2048, seed=3)
    return root


def _fresh_dir(workdir: Path, dest: Path, with_ds: bool) -> Path:
    shutil.copytree(workdir / "inputs", dest)
    if with_ds:
        shutil.copytree(workdir / "DS", dest / "DS")
    return dest


# -- running a block ------------------------------------------------------------------------


def shell_lines(text: str) -> list[str]:
    """The commands of a shell block: continuations joined, blank and comment lines left out."""
    out, cur = [], ""
    for raw in text.splitlines():
        if raw.rstrip().endswith("\\"):
            cur += raw.rstrip()[:-1] + " "
            continue
        line = (cur + raw).strip()
        cur = ""
        if line and not line.startswith("#"):
            out.append(line)
    return out


def _newest_batch(wd: Path) -> str:
    from v2c_data import annotate

    events = annotate.history(wd / "DS")
    assert events, "BATCH: the dataset has no logged batch yet"
    return events[-1].batch_id


def _entry_point_env() -> dict[str, str]:
    bin_dir = Path(sys.executable).parent
    if not (bin_dir / "v2c-data").exists():
        pytest.fail(f"no v2c-data next to {sys.executable}: install the package (pip install -e .)")
    return {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "V2C_OFFLINE": "1",
        "COLUMNS": "120",
    }


_SHELL_SYNTAX = re.compile(r"[*?$|&;<>(){}`~]")


def run_line(line: str, wd: Path, env: dict[str, str]) -> tuple[int, str]:
    """Exit code and output of one shell line run in ``wd`` (see the module docstring)."""
    if line.startswith("v2c-data ") and not _SHELL_SYNTAX.search(line):
        import traceback

        from click.testing import CliRunner

        from v2c_data.cli.main import cli

        r = CliRunner().invoke(
            cli, shlex.split(line, comments=True)[1:], prog_name="v2c-data", env={"V2C_OFFLINE": "1", "COLUMNS": "120"}
        )
        crash = r.exception if r.exception and not isinstance(r.exception, SystemExit) else None
        tb = "".join(traceback.format_exception(crash)) if crash else ""
        return r.exit_code, r.output + tb
    p = subprocess.run(["bash", "-c", line], cwd=wd, env=env, capture_output=True, text=True, timeout=600)
    return p.returncode, p.stdout + p.stderr


def run_shell(block: Block, wd: Path, monkeypatch) -> None:
    env = _entry_point_env()
    monkeypatch.chdir(wd)
    for line in shell_lines(block.text):
        if re.search(r"\bBATCH\b", line):
            line = re.sub(r"\bBATCH\b", _newest_batch(wd), line)
        code, said = run_line(line, wd, env)
        assert code == 0, f"README line {block.line} block: `{line}` exited {code}:\n{said[-3000:]}"
        assert "nothing changed" not in said, f"README line {block.line} block: `{line}` changed nothing:\n{said}"


def run_python(block: Block, wd: Path, monkeypatch) -> dict:
    monkeypatch.chdir(wd)
    env: dict = {"__name__": "__readme__"}
    exec(compile(block.text, f"README.md:{block.line}", "exec"), env)
    return env


def check_usage(block: Block) -> None:
    import click

    from v2c_data.cli.main import cli

    for line in shell_lines(block.text):
        words = line.split()
        assert words[0] == "v2c-data" and len(words) > 1, f"README line {block.line}: usage line {line!r}"
        cmd = cli.commands.get(words[1])
        assert cmd is not None, f"README line {block.line}: no command {words[1]!r}"
        params = {o: p for p in cmd.params for o in (*p.opts, *p.secondary_opts)}
        for flag in re.findall(r"(?<![\w-])--[a-z0-9][a-z0-9-]*", line):
            assert flag in params or flag == "--help", f"README line {block.line}: {words[1]} has no option {flag}"
        for flag, alts in re.findall(r"(--[a-z0-9-]+)[ =]([\w.:-]+(?:\|[\w.:-]+)+)", line):
            ptype = params[flag].type
            if isinstance(ptype, click.Choice):
                unknown = set(alts.split("|")) - set(ptype.choices)
                assert not unknown, f"README line {block.line}: {words[1]} {flag} has no choice {sorted(unknown)}"


# -- what some blocks must have done, beyond exiting 0 ----------------------------------------


def _clips(ds: Path) -> dict[str, dict]:
    from v2c_data import Dataset

    return {r["clip_id"]: r for r in Dataset.open(ds).read("clips").to_pylist()}


def _after_import(wd: Path) -> None:
    fw = _clips(wd / "framewise-ds")
    assert {r["video_id"] for r in fw.values()} == {"P03_cam01_P03_coffee", "P28_cam02_P28_sandwich"}
    assert "take cup" in {r["command"] for r in fw.values()} and "sil" not in {r["command"] for r in fw.values()}
    seg = _clips(wd / "segments-ds")
    assert sorted((r["start_frame"], r["end_frame"], r["command"]) for r in seg.values()) == sorted(
        (r["start_frame"], r["end_frame"], r["command"]) for r in fw.values() if r["video_id"].startswith("P03")
    )
    assert len(_clips(wd / "csv-ds")) == 4 and (wd / "DIR").is_dir()


def _after_walk(wd: Path) -> None:
    c = _clips(wd / "DS")
    assert c["P03_cam01_P03_coffee_2"]["end_frame"] == 140
    assert c["P03_cam01_P03_coffee_13"]["command"] == "righthand pour milk to cup"
    assert c["P03_cam01_P03_coffee_15"]["command"] == "lefthand turn cup"
    assert c["P53_webcam02_P53_friedegg_6"]["command"] == "righthand take salt shaker"
    assert c["P53_webcam02_P53_friedegg_12"]["end_frame"] == 700 and "P53_webcam02_P53_friedegg_23" in c
    assert c["P53_webcam02_P53_friedegg_14"]["end_frame"] == 981 and "P53_webcam02_P53_friedegg_15" not in c
    assert "P03_cam01_P03_coffee_22" not in c
    added = [r for r in c.values() if r["command"] == "lefthand place cup"]
    assert [(r["start_frame"], r["end_frame"]) for r in added] == [(140, 150)]
    assert (wd / "release" / "train.txt").read_text().count("\n\n") + (wd / "release" / "test.txt").read_text().count(
        "\n\n"
    ) == len(c)


#: a line of the block → what must hold after it ran
AFTER = {"--format breakfast-framewise groundTruth/": _after_import, "v2c-data agree DS second_annotator/": _after_walk}
CHECKED = [b for b in BLOCKS if b.kind != "skip"]  # skip blocks: their reason is checked above, nothing runs


@pytest.mark.parametrize("block", CHECKED, ids=[b.id for b in CHECKED])
def test_readme_block(block: Block, workdir: Path, tmp_path: Path, monkeypatch):
    if block.kind == "usage":
        check_usage(block)
        return
    wd = _fresh_dir(workdir, tmp_path / "wd", with_ds=block.kind != "new-ds")
    if block.lang in SHELL:
        run_shell(block, wd, monkeypatch)
    else:
        run_python(block, wd, monkeypatch)
    for marker_line, after in AFTER.items():
        if marker_line in block.text:
            after(wd)
