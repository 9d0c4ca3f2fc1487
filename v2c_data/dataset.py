"""Layer 3 of the storage stack: the dataset directory, ``dataset.json`` plus its manifests.

:class:`Dataset` reads a manifest now or at a version, commits changes against a base
version, and holds the one (re-entrant) dataset lock, only while a commit is written.
``clips`` and ``reviews`` are journaled (:mod:`v2c_data.journal`); the other manifests are
plain Parquet files (:mod:`v2c_data.parquet`).

>>> import tempfile
>>> ds = Dataset.create(tempfile.mkdtemp() + "/demo")
>>> ds.has("clips"), ds.current_version()
(False, 0)
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

import pyarrow as pa

from . import __version__
from .errors import ConfigError, DatasetError
from .fsutil import atomic_write_bytes, dataset_lock, holds_lock, sha256_file
from .journal.group import in_committer
from .journal.log import default_actor
from .journal.snapshot import write_snapshot

if TYPE_CHECKING:  # pandas loads only when a DataFrame is asked for (read_df): CLI start-up
    import pandas as pd
from .journal import (
    LOGGED,
    Change,
    EditResult,
    Merged,
    commit_changes,
    head_version,
    live,
    merge_changes,
    state_at,
    table_changes,
)
from .parquet import check_unique_keys, read_parquet_checked, table_to_df, write_parquet_checked
from .schemas import get_schema, schema_versions

MANIFESTS = ("videos", "clips", "actions")
FORMAT_VERSION = 1
__all__ = ["Dataset", "MANIFESTS", "FORMAT_VERSION", "read_parquet_checked", "write_parquet_checked", "table_to_df"]


class Dataset:
    """A v2c-data dataset directory.

    Use :meth:`create` for a new one, :meth:`open` for an existing one. Manifests are read
    with :meth:`read` / :meth:`read_df` (validated against ``schemas/``) and written with
    :meth:`write` (validated, atomic). Commands that change the dataset hold :meth:`lock`.
    """

    def __init__(self, root: str | os.PathLike, meta: dict[str, Any], version: int | None = None):
        self.root = Path(root)
        self.meta = meta
        self.version = version  # None: the dataset now; a number: a read-only view (see at())

    # -- creation -----------------------------------------------------------------
    @classmethod
    def create(cls, root: str | os.PathLike, name: str | None = None, exist_ok: bool = False) -> "Dataset":
        """Create a dataset directory (or open it when ``exist_ok`` and it exists)."""
        root = Path(root)
        if (root / "dataset.json").exists():
            if exist_ok:
                return cls.open(root)
            raise DatasetError(f"{root}: a dataset already exists here")
        if root.exists() and not root.is_dir():
            raise DatasetError(f"{root}: exists and is not a directory")
        root.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": "v2c-data",
            "format_version": FORMAT_VERSION,
            "name": name or root.resolve().name,
            "created": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "tool_version": __version__,
            "schema_versions": schema_versions(),
            "sources": [],
        }
        ds = cls(root, meta)
        ds.save_meta()
        return ds

    @classmethod
    def open(cls, root: str | os.PathLike, create: bool = False) -> "Dataset":
        """Open an existing dataset; with ``create`` make it when it is missing."""
        root = Path(root)
        path = root / "dataset.json"
        if not path.exists():
            if create:
                return cls.create(root)
            raise DatasetError(f"{root}: not a v2c-data dataset (no dataset.json); create one with 'v2c-data import'")
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise DatasetError(f"{path}: not valid JSON ({e})") from None
        return cls(root, _checked_meta(path, meta))

    @classmethod
    def coerce(cls, ds: "Dataset | str | os.PathLike") -> "Dataset":
        """``ds`` itself, or the dataset at that path (every API takes either).

        >>> import tempfile
        >>> d = tempfile.mkdtemp() + "/c"; _ = Dataset.create(d)
        >>> Dataset.coerce(d).has("clips")
        False
        """
        return ds if isinstance(ds, Dataset) else cls.open(ds)

    # -- training runs ------------------------------------------------------------
    def run_dir(self, run: str | os.PathLike) -> Path:
        """The folder of the training run ``run``: ``DS/runs/<run>`` when it holds a run, else
        ``run`` itself as a path to a run folder; :class:`ConfigError` when neither is one.

        The dataset's own run comes first, so ``--run demo`` means ``DS/runs/demo`` even where a
        folder ``./demo`` (the demo's output, say) sits in the current directory.

        >>> import tempfile
        >>> ds = Dataset.create(tempfile.mkdtemp() + "/d")
        >>> (ds.root / "runs" / "r1").mkdir(parents=True); (ds.root / "runs" / "r1" / "config.json").write_text("{}")
        2
        >>> ds.run_dir("r1") == ds.root / "runs" / "r1", ds.run_dir(ds.root / "runs" / "r1").name
        (True, 'r1')
        """
        own = self.root / "runs" / str(run)
        if "/" not in str(run) and os.sep not in str(run) and (own / "config.json").is_file():
            return own
        given = Path(run)
        if (given / "config.json").is_file():
            return given
        raise ConfigError(
            f"{self.root}: no training run {str(run)!r} (no {own / 'config.json'}"
            + (f", no {given / 'config.json'}" if given != own else "")
            + "); train one with 'v2c-data train-baseline'"
        )

    # -- metadata -----------------------------------------------------------------
    def save_meta(self) -> None:
        self.meta["tool_version"] = __version__
        self.meta["schema_versions"] = schema_versions()
        text = json.dumps(self.meta, indent=2, sort_keys=True) + "\n"
        atomic_write_bytes(self.root / "dataset.json", text.encode())

    def add_source(self, path: str | os.PathLike, kind: str, **extra: Any) -> dict[str, Any]:
        """Record an imported file (name, kind, size, sha256); the same file is recorded once."""
        path = Path(path)
        entry = {
            "file": path.name,
            "path": str(path.resolve()),
            "kind": kind,
            "size": path.stat().st_size,
            "sha256": sha256_file(path),
            **extra,
        }
        for old in self.meta["sources"]:
            if old["sha256"] == entry["sha256"] and old["kind"] == kind and old["file"] == entry["file"]:
                return old
        self.meta["sources"].append(entry)
        return entry

    # -- manifests ----------------------------------------------------------------
    def path(self, manifest: str) -> Path:
        return self.root / f"{manifest}.parquet"

    def has(self, manifest: str) -> bool:
        return self.path(manifest).exists()

    def read(self, manifest: str, schema: str | None = None) -> pa.Table:
        """Read a manifest, checked against its schema; an empty table when absent.

        ``clips`` and ``reviews`` are the current state (or the state at :attr:`version`
        for a view from :meth:`at`), kept in memory and followed incrementally.
        """
        if manifest in LOGGED and schema in (None, manifest):
            if self.version is not None:
                return state_at(self.root, manifest, self.version)
            return live(self.root, manifest).table()
        sch = get_schema(schema or manifest)
        path = self.path(manifest)
        if not path.exists():
            return sch.arrow.empty_table()
        return read_parquet_checked(path, sch.name)

    def read_df(self, manifest: str) -> pd.DataFrame:
        """Read a manifest as a pandas DataFrame with nullable dtypes."""
        return table_to_df(self.read(manifest))

    def read_versioned(self, manifest: str = "clips") -> tuple[pa.Table, int]:
        """A logged manifest now and the version it is at: the base of work done unlocked."""
        if self.version is not None:
            return self.read(manifest), self.version
        lv = live(self.root, manifest)
        with lv.lock:
            return lv.table(), lv.version

    def current_version(self) -> int:
        """The dataset's version: the number of batches committed (the view's version for :meth:`at`)."""
        return head_version(self.root) if self.version is None else self.version

    def at(self, version: int) -> "Dataset":
        """A read-only view of this dataset as it was at ``version`` (resolve names first)."""
        return Dataset(self.root, self.meta, version=version)

    def write(self, manifest: str, table: pa.Table | pd.DataFrame, schema: str | None = None) -> pa.Table:
        """Validate and atomically write a manifest; returns the table as written.

        ``clips`` and ``reviews`` are committed (:meth:`commit_table`, command ``write``):
        the difference to the current table goes to the log as one batch.
        """
        self._writable()
        if manifest in LOGGED and schema in (None, manifest):
            return self.commit_table(manifest, table, command="write").table
        with self.lock():
            return write_parquet_checked(self.path(manifest), table, schema or manifest)

    def write_table_if_changed(self, manifest: str, rows: list[dict[str, Any]]) -> bool:
        """Write ``rows`` as ``manifest`` unless the file already holds exactly them."""
        table = get_schema(manifest).table_from_rows(rows, str(self.path(manifest)))
        if self.has(manifest) and self.read(manifest).equals(table):
            return False
        self.write(manifest, table)
        return True

    # -- commits ------------------------------------------------------------------
    def commit(
        self,
        changes: list[Change],
        *,
        command: str,
        actor: str,
        reason: str | None = None,
        base_version: int | None = None,
    ) -> EditResult:
        """Commit ``changes`` as one batch (one new version), holding the lock only for that.

        The caller has checked them against the present (under :meth:`lock`, when it must
        see the present unchanged: the lock is re-entrant).
        """
        self._writable()
        with self.lock():
            return commit_changes(
                self.root, changes, command=command, actor=actor, reason=reason, base_version=base_version
            )

    def commit_table(
        self,
        manifest: str,
        table: pa.Table | pd.DataFrame,
        *,
        command: str,
        actor: str | None = None,
        reason: str | None = None,
        base: pa.Table | None = None,
        base_version: int | None = None,
        derived: tuple[str, ...] = (),
        inputs: tuple[str, ...] = (),
    ) -> "TableCommit":
        """Make ``table`` the new ``clips`` / ``reviews``: its difference to ``base`` is committed.

        Without ``base`` the difference to the current table is committed as is. With
        ``base`` (the table read at ``base_version``, see :meth:`read_versioned`) the work
        was done unlocked: the change is merged three-way with what others committed since
        (:func:`v2c_data.journal.merge_changes`: ``derived`` fields are recomputed, never
        refused or overwritten; any other field changed by both is refused).
        """
        self._writable()
        sch = get_schema(manifest)
        new = sch.conform(table, str(self.path(manifest)))
        check_unique_keys(new, manifest, str(self.path(manifest)))
        who = default_actor(actor)
        with self.lock():
            lv = live(self.root, manifest)
            if base is None or base_version is None:
                merged = Merged(table_changes(lv.table(), new, manifest, command))
            else:
                ours = table_changes(sch.conform(base), new, manifest, command)
                merged = merge_changes(lv, ours, base_version, derived=derived, inputs=inputs)
            res = commit_changes(
                self.root, merged.changes, command=command, actor=who, reason=reason, base_version=base_version
            )
            if not self.has(manifest) and manifest == "clips":
                write_snapshot(self.root, manifest, lv.table(), res.version, lv.retired)
            return TableCommit(res, merged, lv.table())

    @contextlib.contextmanager
    def lock(self, wait: bool = True) -> Iterator["Dataset"]:
        """The dataset lock (re-entrant in a thread): hold it only while a commit is written.

        It waits for another writer's commit (milliseconds) up to
        :func:`v2c_data.fsutil.lock_wait_seconds`; ``wait=False`` refuses at once instead.
        """
        if holds_lock(self.root):
            if in_committer():  # the committer holds the lock for a group: each write reads dataset.json
                self._reread_meta()
            yield self
            return
        with dataset_lock(self.root, wait=wait):
            # Another command may have changed dataset.json since this object read it:
            # work from the current file so its changes are not written back over.
            self._reread_meta()
            yield self

    def _reread_meta(self) -> None:
        """Work from dataset.json as it is now (another command may have changed it since this
        object read it), read again only when the file changed (a server's every write asks)."""
        try:
            st = os.stat(self.root / "dataset.json")
            key: tuple | None = (st.st_ino, st.st_size, st.st_mtime_ns)
        except OSError:
            key = None
        if key is not None and key == getattr(self, "_meta_key", None):
            return
        self.meta = Dataset.open(self.root).meta
        self._meta_key = key  # taken before the read: a change made meanwhile is read next time

    def _writable(self) -> None:
        if self.version is not None:
            raise DatasetError(f"{self.root}: a view at version {self.version} is read-only")

    def __repr__(self) -> str:
        at = f", version={self.version}" if self.version is not None else ""
        return f"Dataset({str(self.root)!r}{at})"


@dataclasses.dataclass
class TableCommit:
    """What :meth:`Dataset.commit_table` did: the batch, the merge, and the table now."""

    result: EditResult
    merged: Merged
    table: pa.Table


def _checked_meta(path: Path, meta: Any) -> dict[str, Any]:
    if not isinstance(meta, dict) or meta.get("format") != "v2c-data":
        raise DatasetError(f"{path}: not a v2c-data dataset.json")
    fv = meta.get("format_version")
    if not isinstance(fv, int):
        raise DatasetError(f"{path}: format_version {fv!r} is not an integer")
    if fv > FORMAT_VERSION:
        raise DatasetError(f"{path}: written by a newer v2c-data (format {fv}); upgrade")
    if not isinstance(meta.get("sources", []), list):
        raise DatasetError(f"{path}: 'sources' is not a list")
    meta.setdefault("sources", [])
    return meta
