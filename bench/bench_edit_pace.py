"""One person's edits on the review page's library path, at two paces, on a large dataset.

Builds ``--clips`` clips with :func:`bench_serve.build` (IIT-V2C records, tagged with spaCy),
opens a :class:`~v2c_data.review.service.ReviewService` and edits ``--edits`` clips with a
fresh command each (a new command is re-tagged), as the page does: open the clip
(``clip_view``), then save the edit. Two paces:

- ``edit_pace_back_to_back_ms``: open and save at once, edit after edit (the worst case for
  the background ``validate`` that every new version asks for);
- ``edit_pace_typing_ms``: 1 s between opening and saving and 1 s after, like a person.

Medians, in ms. Before the edit path's fixes (2026-12-17, machine C, quiet) back to back
was ~205 ms and with typing ~43 ms at 11,000 clips; see bench/RESULTS.md.

Run: ``python bench/bench_edit_pace.py [--clips 11000] [--edits 10]``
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

from bench_serve import build  # noqa: E402
from machine import print_machine  # noqa: E402
from v2c_data.actions.tag import tag_actions  # noqa: E402
from v2c_data.review.service import ReviewService  # noqa: E402


def edits(svc: ReviewService, ids: list[str], n: int, pause: float, salt: str) -> list[float]:
    """``n`` edits of clips from ``ids`` (each a new command), ``pause`` s before and after saving."""
    out = []
    for i, cid in enumerate(ids[:n]):
        v = svc.clip_view(cid)["version"]
        time.sleep(pause)
        t = time.perf_counter()
        svc.edit(cid, command=f"lefthand carry pot {salt} {i}", base_version=v, reason="bench")
        out.append((time.perf_counter() - t) * 1000)
        time.sleep(pause)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=11000)
    ap.add_argument("--edits", type=int, default=10)
    a = ap.parse_args()
    print_machine()
    with tempfile.TemporaryDirectory() as d:
        ds, ids = build(Path(d), a.clips)
        tag_actions(ds, tagger="spacy")
        svc = ReviewService(ds, actor="bench")
        try:
            random.Random(0).shuffle(ids)
            edits(svc, ids[:3], 3, 0.0, "warm")  # tagger loaded, caches filled
            fast = edits(svc, ids[3:], a.edits, 0.0, "fast")
            slow = edits(svc, ids[3 + a.edits:], a.edits, 1.0, "slow")
        finally:
            svc.close()
    print(f"RESULT edit_pace_back_to_back_ms {statistics.median(fast):.1f} ms")
    print(f"RESULT edit_pace_typing_ms {statistics.median(slow):.1f} ms")
    print(f"RESULT edit_pace_back_to_back_vs_before {205 / statistics.median(fast):.1f} x faster than ~205 ms")


if __name__ == "__main__":
    main()
