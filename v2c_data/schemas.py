"""Manifest schemas: loaded from ``schemas/*.json``, enforced on every read and write.

A schema file names each column with its Arrow type, nullability and meaning, plus a
version. Parquet files carry the schema name and version in their metadata, so a file
from another manifest or a newer version of the tool is recognised and refused clearly.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

import pyarrow as pa

from .errors import SchemaError

_TYPES: dict[str, pa.DataType] = {
    "string": pa.string(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "bool": pa.bool_(),
}

# Every key v2c_data writes into Parquet footers, in one list so no two modules pick one key.
META_NAME = b"v2c_data.schema"  # any manifest: the schema it follows, and its version
META_VERSION = b"v2c_data.schema_version"
META_LOG_VERSION = b"v2c_data.log_version"  # a snapshot: the annotation-log version it holds
META_LOG_FIRST = b"v2c_data.first_version"  # a log segment: its first and last version, last seq
META_LOG_LAST = b"v2c_data.last_version"
META_LOG_SEQ = b"v2c_data.last_seq"


@dataclass(frozen=True)
class Column:
    name: str
    type: str
    nullable: bool
    description: str
    since: int = 1  # the schema version that added the column


@dataclass(frozen=True)
class ManifestSchema:
    """A manifest's schema: ``arrow`` is the exact Arrow schema files are written with."""

    name: str
    version: int
    description: str
    primary_key: str | None
    columns: tuple[Column, ...]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    @property
    def arrow(self) -> pa.Schema:
        fields = [pa.field(c.name, _TYPES[c.type], nullable=c.nullable) for c in self.columns]
        return pa.schema(fields, metadata={META_NAME: self.name.encode(), META_VERSION: str(self.version).encode()})

    def conform(self, table: pa.Table | Any, where: str = "") -> pa.Table:
        """Return ``table`` (Arrow table or pandas DataFrame) cast to this schema.

        Missing nullable columns are added as nulls; unknown columns, missing required
        columns, nulls in non-nullable columns and uncastable values raise SchemaError.
        """
        if not isinstance(table, pa.Table):
            table = pa.Table.from_pandas(table, preserve_index=False)
        where = where or self.name
        extra = [n for n in table.column_names if n not in self.names]
        if extra:
            raise SchemaError(f"{where}: columns not in schema {self.name} v{self.version}: {', '.join(extra)}")
        arrays = []
        for c in self.columns:
            typ = _TYPES[c.type]
            if c.name in table.column_names:
                arr = table.column(c.name)
                if arr.type != typ:
                    try:
                        arr = arr.cast(typ)
                    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as e:
                        raise SchemaError(f"{where}: column {c.name} cannot be {c.type}: {e}") from None
            elif c.nullable:
                arr = pa.nulls(table.num_rows, typ)
            else:
                raise SchemaError(f"{where}: required column {c.name} is missing")
            if not c.nullable and arr.null_count:
                raise SchemaError(f"{where}: column {c.name} has {arr.null_count} null value(s) but may not be null")
            arrays.append(arr)
        return pa.Table.from_arrays(arrays, schema=self.arrow)

    def table_from_rows(self, rows: list[dict[str, Any]], where: str = "") -> pa.Table:
        """Rows (dicts that may lack nullable columns) as a table of exactly this schema.

        Types come from the schema, not from the values, so a column that is all None in
        these rows still gets its declared type.

        >>> get_schema("videos").table_from_rows([{"video_id": "v", "status": "ok"}]).num_columns
        15
        """
        present = set().union(*(r.keys() for r in rows)) if rows else set(self.names)
        schema = pa.schema([f for f in self.arrow if f.name in present])
        return self.conform(pa.Table.from_pylist(rows, schema=schema), where)

    def check_file_schema(self, schema: pa.Schema, where: str) -> None:
        """Refuse a file written for another manifest or a newer schema version."""
        meta = schema.metadata or {}
        name = meta.get(META_NAME, b"").decode() or None
        version = meta.get(META_VERSION, b"").decode() or None
        if name != self.name:
            raise SchemaError(
                f"{where}: not a v2c-data '{self.name}' manifest (schema tag: {name or 'none'}); "
                "was it written by another tool?"
            )
        if version is None or not version.isdigit():
            raise SchemaError(f"{where}: schema version tag is missing or invalid")
        if int(version) > self.version:
            raise SchemaError(
                f"{where}: written with {self.name} schema v{version}, this v2c-data reads up to "
                f"v{self.version}; upgrade v2c-data"
            )
        if int(version) < self.version and not self.reads_version(int(version)):
            raise SchemaError(f"{where}: old {self.name} schema v{version}; rerun the command that writes it")

    def reads_version(self, version: int) -> bool:
        """Whether a file of an older ``version`` reads as this one: every column added
        since then is nullable (it reads as nulls until the command that fills it runs).

        >>> get_schema("clips").reads_version(1)
        True
        """
        return all(c.nullable for c in self.columns if c.since > version)


@lru_cache(maxsize=None)
def get_schema(name: str) -> ManifestSchema:
    """Load the schema of manifest ``name`` (``clips``, ``videos``, ``actions``, ``features_index``).

    >>> get_schema("clips").primary_key
    'clip_id'
    """
    try:
        text = resources.files("v2c_data._schemas").joinpath(f"{name}.json").read_text()
    except FileNotFoundError:
        raise SchemaError(f"unknown manifest schema {name!r}") from None
    d = json.loads(text)
    cols = tuple(
        Column(c["name"], c["type"], bool(c["nullable"]), c["description"], int(c.get("since", 1)))
        for c in d["columns"]
    )
    for c in cols:
        if c.type not in _TYPES:
            raise SchemaError(f"schemas/{name}.json: unknown type {c.type} for {c.name}")
    return ManifestSchema(d["name"], int(d["version"]), d["description"], d.get("primary_key"), cols)


def schema_versions() -> dict[str, int]:
    """Version of every manifest schema, as recorded in dataset.json."""
    out = {}
    for entry in sorted(resources.files("v2c_data._schemas").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".json"):
            s = get_schema(entry.name[:-5])
            out[s.name] = s.version
    return out
