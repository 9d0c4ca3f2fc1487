"""Layer 1 of the storage stack: Parquet files that follow a schema of ``schemas/``.

Reading checks the file's schema name and version; writing conforms the table, checks the
primary key once (:func:`check_unique_keys`) and replaces the file atomically, so a reader
of the file (pandas, DuckDB, polars, ``datasets``) sees the old or the new table, never a
half-written one.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "videos.parquet"
>>> t = write_parquet_checked(p, [{"video_id": "v", "status": "ok"}], "videos")
>>> read_parquet_checked(p, "videos").num_rows
1
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .errors import SchemaError
from .fsutil import atomic_write_with
from .schemas import get_schema

if TYPE_CHECKING:  # pandas is imported where a DataFrame is made: it is most of the CLI's start-up
    import pandas as pd


def table_to_df(table: pa.Table) -> pd.DataFrame:
    """Arrow → pandas keeping integer columns with nulls as nullable integers."""
    import pandas as pd  # here, not at the top: see TYPE_CHECKING above

    def dtype(t: pa.DataType) -> Any:
        return _pandas_type(pd, t)

    return table.to_pandas(types_mapper=dtype)


def _pandas_type(pd: Any, t: pa.DataType) -> Any:
    if pa.types.is_int32(t):
        return pd.Int32Dtype()
    if pa.types.is_int64(t):
        return pd.Int64Dtype()
    if pa.types.is_string(t):
        return pd.StringDtype()
    if pa.types.is_boolean(t):
        return pd.BooleanDtype()
    return None


def check_unique_keys(table: pa.Table, schema_name: str, where: str) -> None:
    """Refuse a table whose primary-key column (if the schema has one) holds a value twice."""
    pk = get_schema(schema_name).primary_key
    if not pk:
        return
    keys = table.column(pk)
    if pc.count_distinct(keys).as_py() != len(keys):
        raise SchemaError(f"{where}: duplicate values in key column {pk}")


def read_parquet_checked(path: Path, schema_name: str) -> pa.Table:
    """Read a Parquet file and insist it is the named manifest at the current version."""
    sch = get_schema(schema_name)
    try:
        file_schema = pq.read_schema(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise SchemaError(
            f"{path}: not a readable Parquet file ({e}); restore it or rerun the command that writes it"
        ) from None
    sch.check_file_schema(file_schema, str(path))
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise SchemaError(f"{path}: corrupt Parquet file ({e})") from None
    try:
        return sch.conform(table.replace_schema_metadata(None), str(path))
    except SchemaError as e:
        raise SchemaError(f"{e} (file does not match schemas/{sch.name}.json)") from None


def write_parquet_checked(
    path: Path,
    table: pa.Table | pd.DataFrame | list,
    schema_name: str,
    metadata: dict[bytes, bytes] | None = None,
    *,
    check_keys: bool = True,
) -> pa.Table:
    """Conform ``table`` to the schema, check its key, and replace ``path`` atomically.

    ``check_keys=False`` is for tables whose keys are unique by construction (a snapshot
    replayed from the log: a create of an existing clip replaces its row).
    """
    sch = get_schema(schema_name)
    t = sch.table_from_rows(table, str(path)) if isinstance(table, list) else sch.conform(table, str(path))
    if metadata:
        t = t.replace_schema_metadata(metadata)
    if check_keys:
        check_unique_keys(t, schema_name, str(path))
    # Deterministic bytes: no statistics that depend on anything but the data.
    atomic_write_with(path, lambda tmp: pq.write_table(t, tmp, compression="zstd"), suffix=".parquet")
    return t
