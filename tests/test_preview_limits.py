"""Previews cost seconds and megabytes: a gap preview only of a gap, a disk budget with
least-recently-used eviction, and a bounded share per person (issue 31, item 5)."""

from __future__ import annotations

import time

import anyio

from starlette.testclient import TestClient

from review_helpers import make_review_dataset
from v2c_data.review.app import TokenAuth, create_app
from v2c_data.review.previews import PREVIEW_DIR, ensure_preview
from v2c_data.review.routes import PreviewGate
from v2c_data.review.service import ReviewService

HOST = "testserver"
VIDEO = "P03_cam01_P03_coffee"  # clips 0-165, then a 12-frame gap


def test_a_gap_preview_is_only_made_of_a_gap(tmp_path):
    root = make_review_dataset(tmp_path, tag=False)
    app = create_app(ReviewService(root, actor="rev"), TokenAuth("t", actor="rev"), hosts={HOST})
    c = TestClient(app, base_url=f"http://{HOST}", cookies={"v2c_review": "t"})
    t0 = time.perf_counter()
    r = c.get(f"/api/video/{VIDEO}/gap-preview", params={"start": 0, "end": 165, "frame": 40})
    assert r.status_code == 400 and "not a gap" in r.json()["error"]
    assert time.perf_counter() - t0 < 2.0 and not (root / PREVIEW_DIR / VIDEO).exists()  # no work was done
    r = c.get(f"/api/video/{VIDEO}/gap-preview", params={"start": 160, "end": 177, "frame": 170})
    assert r.status_code == 400  # reaches into the last clip
    r = c.get(f"/api/video/{VIDEO}/gap-preview", params={"start": 165, "end": 177, "frame": 170})
    assert r.status_code == 200, r.text
    assert r.json()["frames"][0] == 165


def test_previews_past_the_budget_evict_the_least_recently_used(tmp_path, monkeypatch):
    root = make_review_dataset(tmp_path, tag=False)
    probe = ensure_preview(root, f"{VIDEO}_3", context=0)  # its size, to set the budget by
    size3 = probe.path.stat().st_size
    probe.path.unlink(), probe.path.with_suffix(".json").unlink()
    first = ensure_preview(root, f"{VIDEO}_1", context=0)
    second = ensure_preview(root, f"{VIDEO}_2", context=0)
    time.sleep(0.01)
    assert ensure_preview(root, f"{VIDEO}_1", context=0).cached  # used again: now the newest
    assert first.path.is_file() and second.path.is_file()
    size1, size2 = first.path.stat().st_size, second.path.stat().st_size
    budget = 1.25 * (size1 + size3) + 1  # the newest two fit in 80% of it; all three do not fit
    assert size1 + size2 + size3 > budget
    monkeypatch.setenv("V2C_PREVIEW_BUDGET_MB", f"{budget / (1024 * 1024):.9f}")
    third = ensure_preview(root, f"{VIDEO}_3", context=0)
    assert third.path.is_file() and first.path.is_file()
    assert not second.path.exists() and not second.path.with_suffix(".json").exists()  # the least recently used
    again = ensure_preview(root, f"{VIDEO}_2", context=0)  # made again on demand
    assert not again.cached and again.path.is_file()


def test_each_person_has_a_bounded_share_of_the_preview_pool():
    """Two of ann's previews in the making: her third waits, bob's goes ahead at once."""
    gate = PreviewGate(workers=4, per_user=2)
    order: list[str] = []

    async def build(who: str, seconds: float) -> None:
        async with gate.share(who):
            order.append(f"{who} starts")
            await anyio.sleep(seconds)

    async def main() -> None:
        async with anyio.create_task_group() as tg:
            for _ in range(3):
                tg.start_soon(build, "ann", 0.2)
            await anyio.sleep(0.05)
            tg.start_soon(build, "bob", 0.0)

    anyio.run(main)
    assert order[:3] == ["ann starts", "ann starts", "bob starts"] and order[3] == "ann starts"
