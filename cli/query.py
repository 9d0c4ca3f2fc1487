"""query: read-only SQL over a dataset (DuckDB)."""

from __future__ import annotations

import csv
import io
import json
import sys

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.query import query

from .common import console, dataset_arg


@click.command("query")
@dataset_arg()
@click.argument("sql")
@click.option("--csv", "as_csv", is_flag=True, help="Print CSV (header row, every row).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list of objects (every row).")
@click.option("--max-rows", default=50, show_default=True, help="Rows shown in the table (CSV and JSON print all).")
def query_cmd(dataset, sql, as_csv, as_json, max_rows):
    """Run one read-only SQL statement over DATASET with DuckDB.

    Views: clips, videos, actions, features_index (column 'features' names the set) and
    log (the annotation log, when the dataset has one). Statements that write are refused.

    \b
    Examples:
      v2c-data query mydata "SELECT split, action, count(*) n FROM clips GROUP BY ALL ORDER BY n DESC"
      v2c-data query mydata "SELECT clip_id, end_frame - start_frame AS frames FROM clips ORDER BY 2 DESC LIMIT 10"
      v2c-data query mydata "SELECT person, count(*) FROM clips GROUP BY person" --csv > per_person.csv
    """
    if as_csv and as_json:
        raise click.UsageError("choose one of --csv and --json")
    r = query(dataset, sql)
    if as_json:
        click.echo(json.dumps(r.records(), indent=1, default=str))
        return
    if as_csv:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(r.columns)
        w.writerows(["" if v is None else v for v in row] for row in r.rows)
        sys.stdout.write(buf.getvalue())
        return
    t = Table(title_justify="left")
    for c, typ in zip(r.columns, r.types):
        num = typ.upper() in ("BIGINT", "INTEGER", "DOUBLE", "FLOAT", "HUGEINT", "SMALLINT") or typ.startswith(
            "DECIMAL"
        )
        t.add_column(escape(c), justify="right" if num else "left")
    for row in r.rows[:max_rows]:
        t.add_row(*("" if v is None else escape(str(v)) for v in row))
    console.print(t)
    more = f", first {max_rows} shown (--csv / --json for all)" if len(r.rows) > max_rows else ""
    console.print(f"{len(r.rows)} row(s){more}", highlight=False)
