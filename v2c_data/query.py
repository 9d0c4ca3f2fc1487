"""``v2c-data query``: SQL over a dataset with DuckDB, read-only.

Views (one per manifest, read and schema-checked by :class:`~v2c_data.dataset.Dataset`):

* ``clips``, ``videos``, ``actions``: the manifests;
* ``features_index``: every feature set's index, with a ``features`` column naming the set;
* ``log``: the annotation log's events (``DS/log/``, one row per event), when there is one.

Read-only for real, not by convention: the manifests are handed to an in-memory DuckDB as
Arrow tables, then the connection's file-system access is switched off and its
configuration locked, so no statement can reach a file (``COPY … TO``, ``ATTACH``,
``read_csv``, extensions are refused by DuckDB itself). On top, only one ``SELECT`` (or
``EXPLAIN``) statement is accepted, so ``INSERT``/``CREATE``/``SET`` … are refused with a
clear message before they run.

>>> from v2c_data.examples import example_dataset
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\nv_2\\n9 30\\nrighthand take cup\\n\\n")
>>> query(root, "SELECT split, count(*) AS n FROM clips GROUP BY split").rows
[('train', 2)]
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from .dataset import MANIFESTS, Dataset, read_parquet_checked
from .errors import V2CError
from .extras import require
from .features.store import features_dir, list_feature_sets
from .journal.log import read_events
from .schemas import get_schema

ALLOWED = ("SELECT", "EXPLAIN")
#: columns of the annotation log (schemas/log.json)
from .journal.events import EVENT_FIELDS as LOG_COLUMNS  # noqa: E402

_LOG_INTS = ("seq", "version", "base_version")


class QueryError(V2CError):
    """A query was refused or failed."""


@dataclass
class QueryResult:
    columns: list[str]
    types: list[str]
    rows: list[tuple[Any, ...]]

    def records(self) -> list[dict[str, Any]]:
        return [dict(zip(self.columns, r)) for r in self.rows]


def tables(ds: Dataset) -> dict[str, pa.Table]:
    """The views ``query`` offers, as Arrow tables."""
    out = {m: ds.read(m) for m in MANIFESTS}
    parts = []
    for name in list_feature_sets(ds):
        p = features_dir(ds, name) / "index.parquet"
        if p.exists():
            t = read_parquet_checked(p, "features_index")
            parts.append(t.append_column("features", pa.array([name] * t.num_rows, pa.string())))
    if parts:
        out["features_index"] = pa.concat_tables(parts)
    else:
        empty = get_schema("features_index").arrow.empty_table()
        out["features_index"] = empty.append_column("features", pa.array([], pa.string()))
    if (ds.root / "log").is_dir():
        out["log"] = read_log(ds.root / "log")
    return out


def read_log(d: Path) -> pa.Table:
    """Every event of an annotation log folder ``d`` (``DS/log``), read by the annotate log reader.

    ``old`` and ``new`` are JSON text; a batch that was never acknowledged (a torn last line) is
    skipped, exactly as the annotation manager skips it.
    """
    rows = []
    for e in read_events(Path(d).parent):
        row = e.to_json()
        for k in ("old", "new"):
            row[k] = None if row[k] is None else json.dumps(row[k], sort_keys=True)
        rows.append(row)
    schema = pa.schema([(k, pa.int64() if k in _LOG_INTS else pa.string()) for k in LOG_COLUMNS])
    return pa.Table.from_pylist(rows, schema=schema)


def connect(dataset: Dataset | str | os.PathLike) -> Any:
    """An in-memory DuckDB connection with the dataset's views that can reach no file."""
    duckdb = require("duckdb")
    ds = Dataset.coerce(dataset)
    con = duckdb.connect(":memory:")
    for name, t in tables(ds).items():
        con.register(name, t)
    con.execute("SET enable_external_access = false")
    con.execute("SET autoinstall_known_extensions = false")
    con.execute("SET autoload_known_extensions = false")
    con.execute("SET lock_configuration = true")
    return con


_LEADING = re.compile(r"\s+|--[^\n]*(\n|$)|/\*.*?\*/|\(", re.S)


def statement_name(sql: str) -> str | None:
    """The statement's own keyword, as written (DuckDB files ``INSTALL`` under LOAD, ``USE``
    under SET, ``CHECKPOINT`` under CALL): the refusal names what the user typed.

    >>> [statement_name(q) for q in ("INSTALL httpfs", " use system", "-- x\\nCHECKPOINT", "force checkpoint")]
    ['INSTALL', 'USE', 'CHECKPOINT', 'FORCE CHECKPOINT']
    """
    i = 0
    while True:
        m = _LEADING.match(sql, i)
        if not m or m.end() == i:
            break
        i = m.end()
    words = re.findall(r"[A-Za-z_]+", sql[i : i + 40])[:2]
    if not words:
        return None
    return " ".join(words).upper() if words[0].upper() == "FORCE" and len(words) > 1 else words[0].upper()


def query(dataset: Dataset | str | os.PathLike, sql: str, *, con: Any = None) -> QueryResult:
    """Run one read-only SQL statement over the dataset's views (see the module docs)."""
    duckdb = require("duckdb")
    con = con or connect(dataset)
    try:
        stmts = con.extract_statements(sql)
    except duckdb.Error as e:
        raise QueryError(f"SQL does not parse: {_first_line(e)}") from None
    if len(stmts) != 1:
        raise QueryError(f"give exactly one SQL statement, not {len(stmts)}")
    kind = stmts[0].type.name
    if kind not in ALLOWED:
        name = statement_name(getattr(stmts[0], "query", sql)) or kind
        raise QueryError(f"query is read-only: {name} statements are refused (only SELECT / EXPLAIN run)")
    try:
        rel = con.execute(sql)
        cols = [d[0] for d in rel.description]
        types = [str(d[1]) for d in rel.description]
        rows = rel.fetchall()
    except duckdb.Error as e:
        raise QueryError(f"query failed: {_first_line(e)}") from None
    return QueryResult(cols, types, rows)


def _first_line(e: Exception) -> str:
    return str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__


__all__ = ["query", "connect", "tables", "read_log", "QueryResult", "QueryError"]
