"""What the page's queue menu costs per request (issue #22): ``/api/queue`` with the
``unannotated`` and ``disagreement:RUN`` entries counted every time.

Builds a command dataset of ``--clips`` clips over ``--videos`` videos (IIT-V2C import,
no video files: the ``videos`` rows carry only each video's length, 30 frames past its
last clip, so every video has one gap), and a run's comparison with every clip (as
``propose`` writes it, random scores). Then, through :class:`ReviewService` (what the
server calls, without HTTP), the median of ``--repeat`` calls of:

- ``review_queue_all_no_run_ms``: ``queue("all")`` before the comparison exists (menu
  counts include ``unannotated``);
- ``review_queue_all_ms``: the same with the comparison (its menu entry counted too);
- ``review_queue_unannotated_ms`` and ``review_queue_disagreement_ms``: the two queues
  themselves;
- ``review_queue_menu_ms``: of ``queue("all")``, the part these entries add
  (:func:`v2c_data.review.worklists.menu`).

Run:  python bench/bench_review_queues.py [--clips 50000] [--videos 400] [--repeat 7]
(``--only-all``: only the first figure, e.g. run from a checkout before these queues, the baseline.)
"""
from __future__ import annotations

import argparse
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from machine import drop_scratch, print_machine  # noqa: E402

from v2c_data.propose.disagree import _SCHEMA, FILE  # noqa: E402
from v2c_data.review.service import ReviewService  # noqa: E402
from v2c_data.schemas import get_schema  # noqa: E402
from v2c_data.synthetic.features import make_command_dataset  # noqa: E402


def _video_rows(ds) -> None:
    ends: dict[str, int] = {}
    for r in ds.read("clips").select(["video_id", "end_frame"]).to_pylist():
        ends[r["video_id"]] = max(ends.get(r["video_id"], 0), r["end_frame"])
    rows = [{"video_id": v, "status": "ok", "frames_decodable": e + 30, "frames_reported": e + 30,
             "path": f"{v}.avi"} for v, e in ends.items()]
    ds.write("videos", get_schema("videos").table_from_rows(rows))


def _comparison(ds, run: str) -> None:
    rng = random.Random(0)
    cols = ("clip_id", "video_id", "start_frame", "end_frame", "command", "action")
    rows = [{**{k: c[k] for k in cols}, "model_command": "wait", "model_action": "wait",
             "action_differs": rng.random() < 0.3, "bleu4": rng.random(), "confidence": rng.random(), "version": 0}
            for c in ds.read("clips").select(list(cols)).to_pylist()]
    (ds.root / "runs" / run).mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows, schema=_SCHEMA), ds.root / "runs" / run / FILE)


def _median_ms(svc: ReviewService, spec: str, repeat: int) -> tuple[float, int]:
    svc.queue(spec)  # warm: the state, the tag lists, the comparison's ranking
    ts, n = [], 0
    for _ in range(repeat):
        t = time.perf_counter()
        n = len(svc.queue(spec)["ids"])
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1000, n


def _menu_ms(svc: ReviewService, repeat: int) -> tuple[float, int]:
    from v2c_data.review import worklists
    from v2c_data.review.queues import parse_queue

    st, q, ts = svc.state(), parse_queue("all"), []
    for _ in range(repeat):
        t = time.perf_counter()
        entries, _ = worklists.menu(svc.ds, st, q, None)
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1000, len(entries)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", type=int, default=50000)
    ap.add_argument("--videos", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--keep", action="store_true", help="keep the scratch folder")
    ap.add_argument("--only-all", action="store_true", help="only queue('all') without a comparison (the baseline)")
    a = ap.parse_args()
    print_machine()
    work = Path(tempfile.mkdtemp(prefix="bench-queues-"))
    ds = make_command_dataset(work / "ds", n_train=a.clips * 4 // 5, n_test=a.clips - a.clips * 4 // 5, seed=1,
                              tag=False, videos=a.videos)
    _video_rows(ds)
    out = {}
    out["all_no_run"] = _median_ms(ReviewService(ds, actor="bench"), "all", a.repeat)
    if not a.only_all:
        _comparison(ds, "bench")
        svc = ReviewService(ds, actor="bench")
        for name, spec in (("all", "all"), ("unannotated", "unannotated"), ("disagreement", "disagreement:bench")):
            out[name] = _median_ms(svc, spec, a.repeat)
        out["menu"] = _menu_ms(svc, a.repeat)
    for name, (ms, n) in out.items():
        print(f"{name}: {n} item(s) in the queue")
        print(f"RESULT review_queue_{name}_ms {ms:.1f} ms")
    drop_scratch(work, keep=a.keep)


if __name__ == "__main__":
    main()
