"""House rules the code keeps (issue #11): no function over ~80 lines, no library function with
more than 8 positional parameters (options after the first few are keyword-only).

A function's length is counted in logical lines (statements, as Python's tokenizer ends them):
``ruff format`` puts one argument per line where a call does not fit, which changes the count
of physical lines but not the size of the function."""

from __future__ import annotations

import ast
import io
import tokenize
from bisect import bisect_left, bisect_right
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES, MAX_POSITIONAL = 80, 8

# Long functions other #11 helpers are splitting on their branches right now; the lead
# empties this set as those branches land (an entry that no longer breaks a rule fails below).
PENDING: set[str] = set()  # functions still to split (each entry fails the test once fixed)


def logical_line_ends(source: str) -> list[int]:
    """The physical line on which each logical line of ``source`` ends (sorted)."""
    toks = tokenize.generate_tokens(io.StringIO(source).readline)
    return [t.start[0] for t in toks if t.type == tokenize.NEWLINE]


def test_length_is_counted_in_logical_lines():
    wrapped = "def f(\n    a,\n    b,\n):\n    return g(\n        a,\n        b,\n    )\n"
    node = ast.parse(wrapped).body[0]
    ends = logical_line_ends(wrapped)
    assert bisect_right(ends, node.end_lineno) - bisect_left(ends, node.lineno) == 2  # def, return


def offenders() -> dict[str, str]:
    out = {}
    files = sorted(ROOT.glob("v2c_data/**/*.py")) + sorted(ROOT.glob("cli/*.py"))
    for path in files:
        rel = path.relative_to(ROOT).as_posix()
        source = path.read_text()
        ends = logical_line_ends(source)
        for node in ast.walk(ast.parse(source, rel)):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            lines = bisect_right(ends, node.end_lineno) - bisect_left(ends, node.lineno)
            args = node.args.posonlyargs + node.args.args
            positional = len(args) - (1 if args and args[0].arg in ("self", "cls") else 0)
            library = rel.startswith("v2c_data/")  # click commands take every option positionally
            if lines > MAX_LINES or (library and positional > MAX_POSITIONAL):
                out[f"{rel}:{node.name}"] = f"{lines} lines, {positional} positional parameters"
    return out


def test_functions_are_short_and_take_few_positional_parameters():
    found = offenders()
    new = {k: v for k, v in found.items() if k not in PENDING}
    assert not new, f"split these up or make options keyword-only: {new}"
    assert not PENDING - set(found), f"fixed, remove from PENDING: {sorted(PENDING - set(found))}"


# -- the import graph (issue #20): layers, no cycles, no lazy imports without a reason ----------
#: The layers of v2c_data, bottom to top, as docs/architecture.md declares them: a module may
#: import its own layer and those below, never one above.
LAYERS = {
    1: "errors fsutil schemas ids constants records progress parquet sampling quiet notices extras hardware",
    2: "journal",
    3: "dataset",
    4: "annotations video actions split features runners",
    5: "annotate",
    6: "review query card report info doctor model torch synthetic examples cli hf annotations.export "
    "annotations.tools team gaps propose lerobot",
}
#: Third-party modules that may be imported inside a function: optional extras, and heavy
#: libraries kept out of CLI start-up (a module importing one of them may be imported lazily too).
LAZY_OK = {
    "pandas",
    "ray",
    "datasets",
    "duckdb",
    "starlette",
    "uvicorn",
    "httpx",
    "playwright",
    "torch",
    "torchvision",
    "spacy",
    "stanza",
    "nltk",
    "matplotlib",
    "pycocoevalcap",
}
#: Modules that exist for an optional dependency (the Ray runners, Hugging Face export) or that
#: bring torch in when used: they may be imported inside the function that needs them.
LAZY_MODULES = {
    "v2c_data.runners",
    "v2c_data.hf",
    "v2c_data.features.backbones",
    "v2c_data.features.encode",
    "v2c_data.features.extract",
}
#: Function-level imports of plain library modules still waiting to move to the top (a fixed
#: entry fails below). Empty since the last six moved.
LAZY_PENDING: set[str] = set()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.glob("v2c_data/**/*.py"))}


def _targets(mod: str, node: ast.ImportFrom | ast.Import) -> list[str]:
    """The v2c_data modules an import statement loads (with the packages above them)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names if a.name.startswith("v2c_data")]
    else:
        pkg = mod if MODULES[mod].name == "__init__.py" else mod.rsplit(".", 1)[0]
        if node.level:
            base = ".".join(pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)])
            target = base + ("." + node.module if node.module else "")
        elif (node.module or "").startswith("v2c_data"):
            target = node.module
        else:
            return []
        names = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES] or [target]
    out = []
    for name in names:
        while name not in MODULES and "." in name:
            name = name.rsplit(".", 1)[0]
        parts = name.split(".")
        for k in range(2, len(parts) + 1):  # importing a.b.c runs a.b's __init__ too
            p = ".".join(parts[:k])
            if p in MODULES and p != mod and not mod.startswith(p + "."):
                out.append(p)
    return out


def import_graph() -> tuple[
    dict[str, set[str]], dict[str, set[str]], list[tuple[str, int, list[str]]], dict[str, set[str]]
]:
    """(every internal import edge, the module-level ones, function-level internal imports,
    module-level third-party top-level names)."""
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    top: dict[str, set[str]] = {m: set() for m in MODULES}
    lazy: list[tuple[str, int, list[str]]] = []
    external: dict[str, set[str]] = {m: set() for m in MODULES}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text())
        inner = {
            id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)) for n in ast.walk(f)
        }
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            targets = _targets(mod, node)
            edges[mod].update(targets)
            if id(node) in inner and targets:
                lazy.append((mod, node.lineno, targets))
            elif id(node) not in inner and targets:
                top[mod].update(targets)
            elif id(node) not in inner and not getattr(node, "level", 0):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                external[mod].update(n.split(".")[0] for n in names)
    return edges, top, lazy, external


def _layer(mod: str) -> int | None:
    names = {f"v2c_data.{n}": k for k, v in LAYERS.items() for n in v.split()}
    while mod not in names and "." in mod:
        mod = mod.rsplit(".", 1)[0]
    return names.get(mod)


def test_every_module_has_a_layer_and_none_imports_upwards():
    edges, _, _, _ = import_graph()
    assert not [m for m in MODULES if m != "v2c_data" and _layer(m) is None], "add new modules to LAYERS"
    up = sorted(
        f"{m} -> {t}"
        for m, ts in edges.items()
        for t in ts
        if t != "v2c_data" and m != "v2c_data" and _layer(t) > _layer(m)
    )
    assert not up, f"upward imports (see docs/architecture.md): {up}"
    doc = (ROOT / "docs" / "architecture.md").read_text()
    for k, v in LAYERS.items():
        assert f"| {k} |" in doc and all(f"`{n}`" in doc for n in v.split()), f"layer {k} not in the doc"


def test_no_import_cycles():
    edges, _, _, _ = import_graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v] - {"v2c_data"}:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for m in MODULES:
        if m not in index:
            visit(m)
    assert not cycles, f"import cycles: {cycles}"


def test_function_level_imports_only_for_optional_or_heavy_dependencies():
    _, top, lazy, external = import_graph()

    def heavy(m: str, seen: set[str]) -> bool:  # m imports (at module level, maybe indirectly) a LAZY_OK library
        seen.add(m)
        return (
            m in LAZY_MODULES
            or bool(external[m] & LAZY_OK)
            or any(heavy(t, seen) for t in top[m] - seen if t != "v2c_data")
        )

    bad = {m for m, _, targets in lazy if not any(heavy(t, set()) for t in targets)}
    assert not bad - LAZY_PENDING, f"import these at the top of the module: {sorted(bad - LAZY_PENDING)}"
    assert not LAZY_PENDING - bad, f"fixed, remove from LAZY_PENDING: {sorted(LAZY_PENDING - bad)}"


def test_the_wheel_lists_every_package():
    """pyproject.toml names the packages one by one (cli/ and schemas/ are mapped in): a package
    directory missing there is missing from a non-editable install (``pip install .``), which
    then cannot import v2c_data at all. journal, lerobot and propose were missing once."""
    import tomllib

    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "v2c_data").rglob("__init__.py")} | {
        "v2c_data.cli",
        "v2c_data._schemas",
    }
    assert on_disk - listed == set(), f"add to [tool.setuptools] packages: {sorted(on_disk - listed)}"
    assert listed - on_disk == set()


def test_the_servers_load_without_the_model_code():
    """A restarted server answers once it has loaded: importing torch (through the proposal
    worklists) once cost it 1.9 s of its 3 s, and each request waiting on the restart as long."""
    import subprocess
    import sys

    probe = (
        "import sys, v2c_data.cli.main, v2c_data.review.server, v2c_data.team.server; "
        "print(sorted(m for m in ('torch', 'torchvision') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
