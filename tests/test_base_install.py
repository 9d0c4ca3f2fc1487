"""The base install runs every command that needs no extra (issue 29).

CI installs ``.[test]``, which carries every extra, so an import of an optional package on a
base command's path would pass every other test and break ``pip install -e .``. Here a
subprocess makes packages unimportable (``tests/blocked_cli.py``: ``sys.meta_path``'s finders
wrapped so they no longer find them)
and runs the command line:

* with **everything the extras add** blocked (the packages of ``.[test]`` and ``.[bench]``
  that the base install does not bring): ``--help`` of every command, a small pipeline on
  the fixtures and a synthetic demo (import … train-baseline, evaluate, predict, validate,
  info, history, edits, export), and ``info`` / ``validate`` / ``users list`` on a team dataset;
* with **one extra** blocked at a time: the commands that need it exit non-zero with one
  line naming the extra and how to install it, and no traceback.

Which packages an extra adds is computed from ``pyproject.toml`` and the installed packages'
own metadata (their dependency closure), not from a list kept here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from importlib.metadata import PackageNotFoundError, distribution, packages_distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from conftest import FIXTURES
from v2c_data.extras import EXTRA_MODULES, EXTRAS

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


# -- which packages each extra adds --------------------------------------------------------


def _closure(reqs: list[str]) -> set[str]:
    """Canonical names of the installed distributions ``reqs`` bring in, transitively."""
    seen: set[tuple[str, frozenset[str]]] = set()
    names: set[str] = set()
    stack = [Requirement(r) for r in reqs]
    while stack:
        req = stack.pop()
        key = (canonicalize_name(req.name), frozenset(req.extras))
        if key in seen:
            continue
        seen.add(key)
        try:
            dist = distribution(req.name)
        except PackageNotFoundError:  # an optional dependency of a dependency, not installed
            continue
        names.add(key[0])
        for r in dist.requires or []:
            sub = Requirement(r)
            wanted = (
                sub.marker is None
                or sub.marker.evaluate({"extra": ""})
                or any(sub.marker.evaluate({"extra": e}) for e in req.extras)
            )
            if wanted:
                stack.append(sub)
    return names


def _modules_of(dists: set[str], keep: set[str]) -> set[str]:
    """Top-level modules that only distributions in ``dists`` (none in ``keep``) provide."""
    out = set()
    for module, owners in packages_distributions().items():
        owners_c = {canonicalize_name(o) for o in owners}
        if owners_c & dists and not owners_c & keep and not module.startswith("_"):
            out.add(module)
    return out


BASE = _closure(PYPROJECT["dependencies"])
OPTIONAL = PYPROJECT["optional-dependencies"]
USER_EXTRAS = sorted(set(OPTIONAL) - {"test", "bench"})


def added_modules(*extras: str) -> set[str]:
    """The top-level modules ``pip install '.[extras]'`` adds over the base install."""
    dists = _closure([r for e in extras for r in OPTIONAL[e]]) - BASE
    return _modules_of(dists, BASE)


def test_the_extra_table_matches_pyproject():
    """extras.EXTRA_MODULES (what the error messages name) lists each extra's own packages."""
    assert set(EXTRA_MODULES) == set(USER_EXTRAS)
    for extra in USER_EXTRAS:
        direct = {canonicalize_name(Requirement(r).name) for r in OPTIONAL[extra]}
        assert set(EXTRA_MODULES[extra]) <= _modules_of(direct, BASE), extra
        for dist in direct:  # every package of the extra is named by one of its modules
            assert set(EXTRA_MODULES[extra]) & _modules_of({dist}, BASE), (extra, dist)
        assert set(EXTRA_MODULES[extra]) <= set(EXTRAS)


# -- running the command line with packages blocked ----------------------------------------


def run_blocked(blocked: set[str], runs: list, cwd: Path, tmp_path: Path) -> list[dict]:
    spec = tmp_path / f"spec-{len(list(tmp_path.glob('spec-*')))}.json"
    out = spec.with_suffix(".out.json")
    spec.write_text(json.dumps({"blocked": sorted(blocked), "cwd": str(cwd), "runs": runs}))
    env = {k: v for k, v in os.environ.items() if not k.startswith("V2C_DEBUG")}
    p = subprocess.run(
        [sys.executable, str(REPO / "tests" / "blocked_cli.py"), str(spec), str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert p.returncode == 0 and out.exists(), f"the blocked run itself failed:\n{p.stdout[-3000:]}\n{p.stderr[-6000:]}"
    return json.loads(out.read_text())


def _show(r: dict) -> str:
    return f"v2c-data {' '.join(r['args'])} -> {r['code']}\n{r['output'][-2500:]}\n{r['traceback'][-4000:]}"


def _fixture_dataset(path: Path) -> Path:
    """The fixtures' IIT-V2C records imported into a dataset at ``path``."""
    from v2c_data.annotations.importer import import_annotations

    import_annotations(
        path, [FIXTURES / "iit-v2c-sample" / "train.txt", FIXTURES / "iit-v2c-sample" / "test.txt"], "iit-v2c"
    )
    return path


def _team_dataset(path: Path) -> Path:
    """A dataset with a team (users made here, where argon2 is installed)."""
    from v2c_data.dataset import Dataset
    from v2c_data.team.assignments import assign
    from v2c_data.team.db import TeamDB
    from v2c_data.team.users import add_user

    _fixture_dataset(path)
    before = os.environ.get("V2C_TEAM_TEST_WEAK_HASH")  # other modules set it for the whole process
    os.environ["V2C_TEAM_TEST_WEAK_HASH"] = "1"
    try:
        db = TeamDB(path)
        add_user(db, "ada", "admin", "correct horse battery")
        add_user(db, "ann", "annotator", "correct horse battery")
        assign(db, "ann", clips=[Dataset.open(path).read("clips").column("clip_id")[0].as_py()], by="ada")
    finally:
        if before is None:
            os.environ.pop("V2C_TEAM_TEST_WEAK_HASH", None)
        else:
            os.environ["V2C_TEAM_TEST_WEAK_HASH"] = before
    return path


@pytest.mark.slow
def test_every_base_command_runs_with_every_extra_missing(tmp_path):
    blocked = added_modules(*OPTIONAL)
    assert {"argon2", "starlette", "uvicorn", "duckdb", "datasets", "ray", "pytest"} <= blocked
    assert not blocked & {"numpy", "torch", "pandas", "pyarrow", "click", "rich", "cv2", "av", "spacy"}
    work = tmp_path / "work"
    work.mkdir()
    for name in ("train.txt", "test.txt"):
        (work / name).write_bytes((FIXTURES / "iit-v2c-sample" / name).read_bytes())
    team = _team_dataset(work / "team-ds")
    tiny = [
        "--videos",
        "2",
        "--clips-per-video",
        "3",
        "--frames",
        "2",
        "--input-size",
        "32",
        "--epochs",
        "2",
        "--precision",
        "fp32",
    ]
    runs = [
        "@help",
        ["import", "ds", "--format", "iit-v2c", "train.txt", "test.txt"],
        ["validate", "ds"],
        ["info", "ds"],
        ["info", "ds", "--json"],
        ["tag-actions", "ds"],
        ["split", "ds", "--keep-released"],
        ["report", "ds"],
        ["edit", "ds", "P03_cam01_P03_coffee_1", "--command", "righthand take cup", "--why", "t", "--actor", "a"],
        ["history", "ds"],
        ["diff", "ds", "1", "2"],
        ["card", "ds"],
        ["export", "ds", "--format", "csv", "--out", "out-csv"],
        ["export", "ds", "--format", "iit-v2c", "--out", "out-iit"],
        ["demo", "demo", *tiny],
        ["validate", "demo/dataset"],
        ["info", "demo/dataset"],
        ["evaluate", "demo/dataset", "--run", "demo"],
        ["info", str(team)],
        ["validate", str(team)],
        ["users", "list", str(team)],
        ["assign", str(team), "--to", "ann", "--video", "P03_cam01_P03_coffee", "--by", "ada"],
        ["assign", str(team), "--to", "ann", "--queue", "unreviewed", "--by", "ada"],
        ["review-queue", str(team)],
        ["doctor"],
    ]
    results = run_blocked(blocked, runs, work, tmp_path)
    helps = [r for r in results if r["args"][-1] == "--help"]
    assert len(helps) > 40, "every command's --help ran"
    bad = [r for r in results if r["code"] != 0 or r["traceback"]]
    assert not bad, "\n\n".join(_show(r) for r in bad)
    # the pipeline really ran: the demo trained and predicted; the team dataset was read
    assert (work / "demo" / "dataset" / "runs").is_dir()
    info = next(r for r in results if r["args"] == ["info", str(team)])["output"]
    assert "ann" in info or "team" in info.lower(), info


#: extra -> command lines that need it (run on the example dataset ``ds``)
NEEDS = {
    "review": [["review", "ds", "--port", "0"], ["serve-media", "ds", "--port", "0"]],
    "team": [
        ["serve", "ds", "--port", "0"],
        ["users", "add", "ds", "zed", "--role", "annotator", "--password-file", "pw.txt"],
    ],
    "duckdb": [["query", "ds", "select count(*) from clips"]],
    "hf": [["export", "ds", "--format", "hf", "--out", "out-hf"]],
    "ray": [["extract-features", "ds", "--runner", "ray", "--weights", "none"]],
}


@pytest.mark.parametrize("extra", USER_EXTRAS)
def test_a_command_that_needs_a_missing_extra_says_so_in_one_line(tmp_path, extra):
    assert extra in NEEDS, f"say here which commands need the new extra {extra!r}"
    work = tmp_path / "work"
    _fixture_dataset(work / "ds")
    (work / "pw.txt").write_text("correct horse battery\n")
    results = run_blocked(added_modules(extra), [*NEEDS[extra], ["--help"]], work, tmp_path)
    *needing, help_ = results
    assert help_["code"] == 0 and not help_["traceback"], _show(help_)
    for r in needing:
        assert r["code"] != 0 and not r["traceback"], _show(r)
        lines = [ln for ln in r["output"].splitlines() if ln.strip()]
        assert len(lines) == 1, _show(r)
        assert f"needs the {extra} extra" in lines[0], _show(r)
        assert f"pip install -c constraints.txt -e '.[{extra}]'" in lines[0], _show(r)
        assert f"v2c-data {r['args'][0]}" in lines[0] or r["args"][0] == "extract-features", _show(r)


# -- a run name means the dataset's run first (issue 29 item 6) -----------------------------


def test_a_run_name_resolves_under_the_dataset_before_the_current_folder(tmp_path, monkeypatch):
    """``v2c-data demo demo`` leaves ``./demo`` (no run in it) and ``demo/dataset/runs/demo``:
    ``--run demo`` beside it is the dataset's run, for evaluate, propose and review's queue."""
    from v2c_data.dataset import Dataset
    from v2c_data.errors import ConfigError
    from v2c_data.propose.run import run_dir_for

    ds_root = _fixture_dataset(tmp_path / "demo" / "dataset")
    run = ds_root / "runs" / "demo"
    run.mkdir(parents=True)
    (run / "config.json").write_text("{}")
    monkeypatch.chdir(tmp_path)
    ds = Dataset.open("demo/dataset")
    assert ds.run_dir("demo") == ds.root / "runs" / "demo"
    assert run_dir_for(ds, "demo").resolve() == run.resolve()
    assert ds.run_dir("demo/dataset/runs/demo").resolve() == run.resolve()  # a path still works
    # a folder of that name that is itself a run does not shadow the dataset's run either
    (tmp_path / "demo" / "config.json").write_text("{}")
    assert ds.run_dir("demo") == ds.root / "runs" / "demo"
    with pytest.raises(ConfigError, match="no training run 'nope'"):
        ds.run_dir("nope")


# -- the README says it, and CI runs what the README says ------------------------------------


def test_ci_runs_the_readme_commands_and_the_readme_names_every_dependency():
    sys.path.insert(0, str(REPO / ".ci"))
    try:
        from readme_command import two_commands
    finally:
        sys.path.pop(0)
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    demo, suite = two_commands(readme)
    assert "pip install -c constraints.txt -e . " in demo and "[" not in demo and "v2c-data demo" in demo
    assert "'.[test]'" in suite and "pytest" in suite
    ci = (REPO / ".ci" / "run").read_text()
    assert "readme_command.py 1" in ci and "readme_command.py 2" in ci
    table = readme.split("## Why each dependency", 1)[1].split("\n## ", 1)[0]
    named = {
        canonicalize_name(w)
        for row in table.splitlines()
        if row.startswith("| ")
        for w in row.split("|")[1].replace("`", " ").replace(",", " ").replace("+", " ").replace("[", " ").split()
    }
    wanted = {canonicalize_name(Requirement(r).name) for r in PYPROJECT["dependencies"]}
    wanted |= {canonicalize_name(Requirement(r).name) for reqs in OPTIONAL.values() for r in reqs}
    assert wanted - named == set(), f"say in the README's dependency table why these are here: {wanted - named}"
