"""Versions for people and scripts: the current version, the clips at a version, names, diffs.

Thin: each function opens the dataset (a path or a :class:`~v2c_data.Dataset`) and asks
the journal (:mod:`v2c_data.journal.versions`). A **version name** is what the CLI calls
a tag (``v2c-data tag``); :func:`tag` / :func:`tags` keep the CLI's words.
"""

from __future__ import annotations

import os
from typing import Any

import pyarrow as pa

from ..dataset import Dataset
from ..journal import VersionDiff, compact as _compact, name_version, version_names
from ..journal import diff as _diff, resolve_version as _resolve
from .actor import resolve_actor


def current_version(ds: Dataset | str | os.PathLike) -> int:
    """The dataset's version: the number of batches committed (0 before the first)."""
    return Dataset.coerce(ds).current_version()


def resolve_version(ds: Dataset | str | os.PathLike, ref: int | str) -> int:
    """A version number from a number, ``"12"``, ``"v12"`` or a version name."""
    return _resolve(Dataset.coerce(ds).root, ref)


def read_clips(ds: Dataset | str | os.PathLike, version: int | str | None = None) -> pa.Table:
    """The clips at ``version`` (a number or a name; None: now).

    >>> import tempfile
    >>> read_clips(Dataset.create(tempfile.mkdtemp() + "/x"), 0).num_rows
    0
    """
    ds = Dataset.coerce(ds)
    return ds.read("clips") if version is None else ds.at(resolve_version(ds, version)).read("clips")


def read_reviews(ds: Dataset | str | os.PathLike, version: int | str | None = None) -> pa.Table:
    """The review states (reviews.parquet rows) at ``version`` (None: now)."""
    ds = Dataset.coerce(ds)
    return ds.read("reviews") if version is None else ds.at(resolve_version(ds, version)).read("reviews")


def at_version(ds: Dataset | str | os.PathLike, version: int | str) -> Dataset:
    """``ds`` as it was at ``version`` (number or name), for any function that reads a Dataset.

    >>> import tempfile
    >>> view = at_version(Dataset.create(tempfile.mkdtemp() + "/x"), 0)
    >>> view.read("clips").num_rows, view.version
    (0, 0)
    """
    ds = Dataset.coerce(ds)
    return ds.at(resolve_version(ds, version))


def tags(ds: Dataset | str | os.PathLike) -> dict[str, dict[str, Any]]:
    """Version names: ``{name: {"version", "actor", "time"}}``."""
    return version_names(Dataset.coerce(ds).root)


def tag(
    ds: Dataset | str | os.PathLike, name: str, version: int | str | None = None, *, actor: str | None = None
) -> int:
    """Name ``version`` (default: the current one) ``name``; returns the version named.

    A name is never moved: naming another version with an existing name is an error.
    """
    ds = Dataset.coerce(ds)
    who = resolve_actor(actor)
    with ds.lock():
        v = ds.current_version() if version is None else resolve_version(ds, version)
        return name_version(ds.root, name, v, actor=who)


#: the library's noun for a named version (``tag`` is the CLI's word, also used for POS tags)
name_a_version = tag


def diff(ds: Dataset | str | os.PathLike, a: int | str, b: int | str) -> VersionDiff:
    """What changed from version ``a`` to ``b`` (numbers or names), from the log alone."""
    return _diff(Dataset.coerce(ds).root, a, b)


def compact(ds: Dataset | str | os.PathLike) -> dict[str, Any]:
    """Seal the log's active file and make sure the snapshot files are current."""
    ds = Dataset.coerce(ds)
    with ds.lock():
        return _compact(ds.root)


__all__ = [
    "current_version",
    "resolve_version",
    "read_clips",
    "read_reviews",
    "at_version",
    "tags",
    "tag",
    "name_a_version",
    "diff",
    "compact",
    "VersionDiff",
]
