"""v2c-data query: SQL over the manifests with the real DuckDB, read-only (issue #16, point 3)."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys

import pytest

from v2c_data import Dataset
from v2c_data.query import QueryError, query, read_log
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

from conftest import run_cli


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Dataset:
    ds = make_command_dataset(tmp_path_factory.mktemp("query") / "ds", n_train=30, n_test=10, seed=4)
    write_synthetic_features(ds, "synth", frames=4, dim=4)
    write_synthetic_features(ds, "other", frames=4, dim=4)
    return ds


def snapshot(root) -> dict:
    return {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(root.rglob("*")) if p.is_file()}


def test_views_answer_from_the_manifests(ds):
    clips = ds.read("clips").to_pylist()
    r = query(ds, "SELECT split, count(*) AS n FROM clips GROUP BY split ORDER BY split")
    assert r.columns == ["split", "n"] and r.rows == [("test", 10), ("train", 30)]
    longest = max(clips, key=lambda c: (c["end_frame"] - c["start_frame"], c["clip_id"]))
    r = query(ds, "SELECT clip_id FROM clips ORDER BY end_frame - start_frame DESC, clip_id DESC LIMIT 1")
    assert r.rows == [(longest["clip_id"],)]
    acts = ds.read("actions").to_pylist()
    assert query(ds, "SELECT sum(count_total) FROM actions").rows == [(sum(a["count_total"] for a in acts),)]
    r = query(ds, "SELECT features, count(*) FROM features_index GROUP BY features ORDER BY features")
    assert r.rows == [("other", 40), ("synth", 40)]
    assert query(ds, "SELECT count(*) FROM videos").rows == [(0,)]  # no segment run: an empty view, typed
    # joins work across views
    r = query(ds, "SELECT count(*) FROM clips c JOIN features_index f USING (clip_id) WHERE f.features = 'synth'")
    assert r.rows == [(40,)]
    # the import is the log's first batch: one create event per clip
    r = query(ds, "SELECT operation, count(DISTINCT clip_id) FROM log WHERE operation = 'import' GROUP BY operation")
    assert r.rows == [("import", 40)]


REFUSED = [
    "INSERT INTO clips SELECT * FROM clips",
    "UPDATE clips SET command = 'x'",
    "DELETE FROM clips",
    "CREATE TABLE t AS SELECT 1",
    "DROP VIEW clips",
    "COPY (SELECT 1) TO '{root}/x.csv'",
    "COPY clips TO '{root}/clips.parquet' (FORMAT parquet)",
    "ATTACH '{root}/x.duckdb' AS x",
    "SET enable_external_access = true",
    "INSTALL httpfs",
    "LOAD httpfs",
    "PRAGMA threads=1",
    "SELECT 1; DROP VIEW clips",
]


@pytest.mark.parametrize("sql", REFUSED)
def test_statements_that_write_are_refused(ds, sql):
    before = snapshot(ds.root)
    with pytest.raises(QueryError, match="read-only|exactly one"):
        query(ds, sql.format(root=ds.root))
    assert snapshot(ds.root) == before


@pytest.mark.parametrize(
    "sql,name",
    [
        ("INSTALL httpfs", "INSTALL"),
        ("USE system", "USE"),
        ("CHECKPOINT", "CHECKPOINT"),
        ("  -- note\n force checkpoint", "FORCE CHECKPOINT"),
        ("reset threads", "RESET"),
        ("LOAD httpfs", "LOAD"),
        ("SET threads = 1", "SET"),
        ("ANALYZE", "ANALYZE"),
    ],
)
def test_a_refusal_names_the_statement_as_written(ds, sql, name):
    with pytest.raises(QueryError) as e:
        query(ds, sql)
    assert f"{name} statements are refused" in str(e.value)


@pytest.mark.parametrize(
    "sql",
    [
        "SELECT * FROM read_csv('/etc/passwd')",
        "SELECT * FROM read_parquet('{root}/clips.parquet')",
        "SELECT * FROM read_text('{root}/dataset.json')",
        "SELECT * FROM glob('{root}/*')",
    ],
)
def test_selects_cannot_reach_files(ds, sql):
    """Even a SELECT cannot touch the file system: DuckDB's external access is off and locked."""
    with pytest.raises(QueryError, match="disabled|Permission"):
        query(ds, sql.format(root=ds.root))


def test_log_view_reads_parquet_segments_and_jsonl_batches(tmp_path):
    """The log view holds the bulk batches (Parquet segments) and the edits (JSON lines) of the real log."""
    from v2c_data import annotate

    ds = make_command_dataset(tmp_path / "ds", n_train=240, n_test=10, seed=1)  # > 200 events: a Parquet segment
    clip = ds.read("clips").column("clip_id")[0].as_py()
    before = query(ds, "SELECT count(*) FROM log").rows[0][0]
    v = annotate.current_version(ds)
    annotate.edit_clip(ds, clip, command="righthand take cup", base_version=v, actor="ann", reason="typo")
    assert any(p.suffix == ".parquet" for p in (ds.root / "log").iterdir())  # the import's bulk batch
    r = query(ds, f"SELECT actor, operation, field, new, reason FROM log WHERE seq > {before} AND field = 'command'")
    assert r.rows == [("ann", "update", "command", '"righthand take cup"', "typo")]
    (ds.root / "log" / "active.jsonl").open("ab").write(b'{"batch_id": "torn", "ev')  # a killed writer's line
    assert query(ds, "SELECT count(*) FROM log").rows[0][0] == read_log(ds.root / "log").num_rows > before


def test_cli_table_csv_json(ds):
    sql = "SELECT person, count(*) AS clips FROM clips GROUP BY person ORDER BY clips DESC, person"
    want = query(ds, sql).rows
    r = run_cli("query", ds.root, sql, "--json", check=True)
    assert [(o["person"], o["clips"]) for o in json.loads(r.stdout)] == want
    r = run_cli("query", ds.root, sql, "--csv", check=True)
    rows = list(csv.reader(io.StringIO(r.stdout)))
    assert rows[0] == ["person", "clips"] and [(a, int(b)) for a, b in rows[1:]] == want
    r = run_cli("query", ds.root, sql, "--max-rows", "2", check=True)
    assert "person" in r.stdout and want[0][0] in r.stdout and f"{len(want)} row(s), first 2 shown" in r.stdout
    r = run_cli("query", ds.root, "DELETE FROM clips")
    assert r.returncode == 1 and "read-only" in r.stderr and "Traceback" not in r.stderr


def test_missing_duckdb_says_how_to_install(ds):
    """Simulated in a subprocess where importing duckdb fails, as on an install without the extra."""
    code = (
        "import sys; sys.modules['duckdb'] = None; from v2c_data.cli.main import main; "
        f"sys.argv = ['v2c-data', 'query', {str(ds.root)!r}, 'SELECT 1']; main()"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"}
    )
    assert p.returncode == 1
    assert (
        "needs the duckdb extra" in p.stderr
        and "pip install -c constraints.txt -e '.[duckdb]'" in p.stderr
        and "Traceback" not in p.stderr
    )
