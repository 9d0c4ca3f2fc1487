"""Optional dependencies: import them where needed, with a message that says how to install.

The base install (``pip install -c constraints.txt -e .``) runs the whole data path; the
extras add the web servers, SQL, Hugging Face and Ray. Code that needs an extra imports it
through :func:`require` (or lets the import fail: the command line turns a
``ModuleNotFoundError`` of a package listed here into the same one-line message).

>>> require("json", "hf").__name__
'json'
>>> install_hint("team")
"pip install -c constraints.txt -e '.[team]'"
>>> EXTRA_MODULES["team"]
('starlette', 'uvicorn', 'uvloop', 'httptools', 'argon2')
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import ConfigError

#: extra -> the top-level modules it brings (what its packages are imported as). Kept equal to
#: pyproject.toml's optional dependencies by tests/test_base_install.py.
EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "review": ("starlette", "uvicorn", "uvloop", "httptools"),
    "team": ("starlette", "uvicorn", "uvloop", "httptools", "argon2"),
    "hf": ("datasets",),
    "duckdb": ("duckdb",),
    "ray": ("ray",),
}

#: import name -> (the extra that installs it, what needs it)
EXTRAS: dict[str, tuple[str, str]] = {
    "duckdb": ("duckdb", "SQL queries (v2c-data query)"),
    "datasets": ("hf", "Hugging Face datasets (export/import --format hf)"),
    "huggingface_hub": ("hf", "Hugging Face datasets (export/import --format hf)"),
    "ray": ("ray", "the Ray runner (--runner ray)"),
    "starlette": ("review", "the review page (v2c-data review, serve)"),
    "uvicorn": ("review", "the review page (v2c-data review, serve)"),
    "argon2": ("team", "the team server's password hashing (v2c-data serve, users add)"),
    # uvicorn uses these when they are there (and asyncio and h11 when not): never required
    "uvloop": ("review", "the servers' fast event loop (v2c-data review, serve)"),
    "httptools": ("review", "the servers' fast HTTP parser (v2c-data review, serve)"),
}


def install_hint(extra: str) -> str:
    """The command that installs ``extra`` into a clone of the repository."""
    return f"pip install -c constraints.txt -e '.[{extra}]'"


class MissingExtra(ConfigError):
    """An optional dependency is not installed.

    ``module`` is the missing import, ``extra`` the pip extra that installs it.
    """

    def __init__(self, message: str, *, module: str = "", extra: str = "") -> None:
        super().__init__(message)
        self.module, self.extra = module, extra


def _missing(module: str, extra: str | None = None) -> MissingExtra:
    ex, what = EXTRAS.get(module.split(".")[0], (extra or module, module))
    ex = extra or ex
    return MissingExtra(
        f"{what} needs the {ex} extra (the Python package '{module}' is not installed): {install_hint(ex)}",
        module=module,
        extra=ex,
    )


def require(module: str, extra: str | None = None) -> ModuleType:
    """Import ``module`` or raise :class:`MissingExtra` naming the pip extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise _missing(module, extra) from None


def missing_extra(exc: BaseException, command_extra: str | None = None) -> MissingExtra | None:
    """The :class:`MissingExtra` behind ``exc`` (a ``ModuleNotFoundError`` of an optional
    package, or a MissingExtra itself), or None when ``exc`` is something else.

    ``command_extra``: the extra the running command needs as a whole (``serve`` → team); it
    is named when the missing module is one of its packages.

    >>> missing_extra(ModuleNotFoundError("No module named 'argon2'", name="argon2")).extra
    'team'
    >>> missing_extra(ModuleNotFoundError("x", name="starlette.routing"), "team").extra
    'team'
    >>> missing_extra(ModuleNotFoundError("x", name="numpy")) is None
    True
    """
    if isinstance(exc, MissingExtra):
        top = exc.module.split(".")[0]
        if command_extra and top in EXTRA_MODULES.get(command_extra, ()) and exc.extra != command_extra:
            return _missing(exc.module, command_extra)
        return exc
    if not isinstance(exc, ModuleNotFoundError) or not exc.name:
        return None
    top = exc.name.split(".")[0]
    if top not in EXTRAS:
        return None
    use = command_extra if command_extra and top in EXTRA_MODULES.get(command_extra, ()) else None
    return _missing(top, use)
