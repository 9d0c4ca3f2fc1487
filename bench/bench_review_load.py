"""Benchmark the review server's API while many previews are being made (issue 21, item 8).

Writes a dataset of index-frame videos (clips of 90 frames, nothing cached), starts the real
server (``v2c-data review``), sends ``--requests`` concurrent ``GET /api/preview`` over all
clips and, while they run, times ``GET /api/session`` every 0.2 s:

- ``review_session_under_preview_load_max_ms`` / ``_median_ms``: how long the page's API
  calls wait while previews are built (the probe measured 10.3 s before previews had a
  bounded pool of their own);
- ``review_preview_load_total_s``: until every preview request was answered.

Run: ``python bench/bench_review_load.py [--clips 32] [--requests 200]``.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bench_review import build  # noqa: E402
from review_helpers import start_server  # noqa: E402


def session_times(srv, futures: list) -> list[float]:
    """``/api/session`` latencies (ms) while any of ``futures`` is still running."""
    out = []
    with httpx.Client(base_url=srv.base, cookies=srv.cookies, timeout=120) as c:
        while any(not f.done() for f in futures):
            t = time.perf_counter()
            c.get("/api/session").raise_for_status()
            out.append((time.perf_counter() - t) * 1000)
            time.sleep(0.2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=32)
    ap.add_argument("--requests", type=int, default=200)
    a = ap.parse_args()
    from machine import print_machine  # bench/machine.py (bench/ is on sys.path when run as a script)

    print_machine()
    root = Path(tempfile.mkdtemp(prefix="bench-review-load-"))
    try:
        ds, ids = build(root, a.clips)
        srv = start_server(ds, "--queue", "all", actor="bench")
        try:
            t0 = time.perf_counter()
            limits = httpx.Limits(max_connections=a.requests, max_keepalive_connections=a.requests)
            with ThreadPoolExecutor(a.requests) as pool, httpx.Client(base_url=srv.base, cookies=srv.cookies,
                                                                      timeout=600, limits=limits) as c:
                futs = [pool.submit(c.get, f"/api/preview/{ids[i % len(ids)]}") for i in range(a.requests)]
                waits = session_times(srv, futs)
                assert all(f.result().status_code == 200 for f in futs)
            total = time.perf_counter() - t0
        finally:
            srv.kill()
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"{a.requests} preview requests over {len(ids)} clips; /api/session timed {len(waits)} times")
    print(f"RESULT review_session_under_preview_load_max_ms {max(waits):.0f} ms")
    print(f"RESULT review_session_under_preview_load_median_ms {statistics.median(waits):.0f} ms")
    print(f"RESULT review_preview_load_total_s {total:.1f} s")


if __name__ == "__main__":
    main()
