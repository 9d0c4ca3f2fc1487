"""Run ``v2c-data`` command lines with some packages made unimportable (for test_base_install.py).

Usage: ``python tests/blocked_cli.py SPEC.json RESULTS.json``. SPEC holds ``blocked`` (top-level
module names that the import system no longer finds, as when their packages are not
installed), ``cwd`` and ``runs`` (argument lists; ``"@help"`` expands to ``--help`` of every
command and subcommand). RESULTS gets one ``{args, code, output, traceback}`` per run. The
finders are wrapped before anything of the project is imported, so an import of a blocked
package anywhere on a command's path fails as it would in the base install.
"""

from __future__ import annotations

import json
import os
import sys
import traceback


class HideFrom:
    """A ``sys.meta_path`` finder wrapped so the given top-level packages are not found.

    Import then raises ``ModuleNotFoundError`` and ``importlib.util.find_spec`` answers None, as
    when the packages are not installed (a finder that raised instead would break libraries
    that probe with ``find_spec``, torch among them).
    """

    def __init__(self, inner, blocked: set[str]) -> None:  # noqa: ANN001 (any finder)
        self.inner, self.blocked = inner, blocked

    def find_spec(self, name, path=None, target=None):  # noqa: ANN001 (importlib's signature)
        if name.partition(".")[0] in self.blocked:
            return None
        return self.inner.find_spec(name, path, target)

    def find_distributions(self, *args, **kwargs):  # importlib.metadata asks the finders too
        found = getattr(self.inner, "find_distributions", None)
        return iter(()) if found is None else found(*args, **kwargs)

    def invalidate_caches(self) -> None:
        if hasattr(self.inner, "invalidate_caches"):
            self.inner.invalidate_caches()


def every_help(cli) -> list[list[str]]:  # noqa: ANN001
    import click

    out = [["--help"]]
    for name, cmd in sorted(cli.commands.items()):
        out.append([name, "--help"])
        if isinstance(cmd, click.Group):
            out.extend([name, sub, "--help"] for sub in sorted(cmd.commands))
    return out


def main(spec_path: str, results_path: str) -> None:
    with open(spec_path) as f:
        spec = json.load(f)
    blocked = set(spec["blocked"])
    assert not blocked & {m.partition(".")[0] for m in sys.modules}, "a blocked package is already imported"
    sys.meta_path[:] = [HideFrom(f, blocked) for f in sys.meta_path]
    os.chdir(spec["cwd"])
    from click.testing import CliRunner

    from v2c_data.cli.main import cli

    runs: list[list[str]] = []
    for args in spec["runs"]:
        runs.extend(every_help(cli) if args == "@help" else [args])
    results = []
    for args in runs:
        r = CliRunner().invoke(cli, args, prog_name="v2c-data", env={"COLUMNS": "200", "V2C_OFFLINE": "1"})
        crash = r.exception if r.exception is not None and not isinstance(r.exception, SystemExit) else None
        results.append(
            {
                "args": args,
                "code": r.exit_code,
                "output": r.output,
                "traceback": "".join(traceback.format_exception(crash)) if crash else "",
            }
        )
    with open(results_path, "w") as f:
        json.dump(results, f)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
