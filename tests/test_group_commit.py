"""A team never waits (issue 32): a server's writes are grouped in one committer thread, and
what follows the log in memory (the review state, the event stream's history) never skips or
repeats a batch, whatever the order in which threads read and commit."""

from __future__ import annotations

import subprocess
import sys
import threading

import pyarrow.parquet as pq
import pytest

from v2c_data import annotate as an
from v2c_data.dataset import Dataset
from v2c_data.errors import StaleEditError
from v2c_data.examples import example_dataset
from v2c_data.journal import commit as commit_mod
from v2c_data.journal import live
from v2c_data.journal.group import committer, group_commits, stop_group_commits
from v2c_data.review import state as state_mod
from v2c_data.review.state import StateCache


def _clips(n: int) -> str:
    return "".join(f"v_{i}\n{i * 10} {i * 10 + 10}\nrighthand carry spatula\n\n" for i in range(1, n + 1))


def _commit_elsewhere(root, code: str) -> None:
    """Commit from another process: this one's views learn of it only from the files."""
    subprocess.run(
        [sys.executable, "-c", f"from v2c_data import annotate as an\nroot = {str(root)!r}\n{code}"], check=True
    )


def test_the_review_state_never_skips_a_batch_logged_between_its_reads_of_clips_and_reviews(monkeypatch):
    """The state reads the clips' events, then the reviews'. A batch logged in between (another
    process's edit, then a review) used to be skipped for good: the state took the version the
    reviews had reached as its own, and the page showed the clip's old command from then on."""
    root = example_dataset(_clips(3))
    cache = StateCache(Dataset.open(root))
    v0 = cache.get().version
    real_live, armed = state_mod.live, [True]

    def live_then_commit(r, name="clips"):
        if name == "reviews" and armed:
            armed.clear()  # the clips' events are read: another process commits two batches now
            _commit_elsewhere(
                root,
                f"an.edit_clip(root, 'v_2', command='lefthand open lid', base_version={v0}, actor='ana', reason='r')\n"
                f"an.accept(root, 'v_3', base_version={v0 + 1}, actor='rita')",
            )
        return real_live(r, name)

    monkeypatch.setattr(state_mod, "live", live_then_commit)
    an.accept(root, "v_1", base_version=v0, actor="rita")  # a new version: the next get applies events
    first = cache.get().version  # (the state is kept up to date in place: its version, now)
    assert not armed  # the other process committed between the two reads
    monkeypatch.setattr(state_mod, "live", real_live)
    now = cache.get()
    assert now.version == an.current_version(root) == v0 + 3
    assert now.by_id["v_2"]["command"] == "lefthand open lid"  # the edit logged between the reads
    assert now.by_id["v_3"]["status"] == "accepted" and now.by_id["v_1"]["status"] == "accepted"
    assert first <= v0 + 1  # labelled with what it had applied, not past the batch it had not


def test_a_reader_refreshing_between_the_append_and_the_apply_does_not_double_a_batch(monkeypatch):
    """Another thread may read a batch from the log between its append and the committing
    thread's apply: the in-memory events then hold it once, not twice."""
    root = example_dataset(_clips(2))
    v0 = an.current_version(root)
    real_append = commit_mod.append_batch

    def append_then_read(r, events):
        real_append(r, events)
        live(r, "clips")  # a reader's refresh: it reads the new line from the file
        live(r, "reviews")

    monkeypatch.setattr(commit_mod, "append_batch", append_then_read)
    an.edit_clip(root, "v_1", command="lefthand open lid", base_version=v0, actor="ana", reason="r")
    an.accept(root, "v_2", base_version=v0 + 1, actor="rita")
    lv = live(root, "clips")
    assert [e.field for e in lv.events_since(v0, "v_1")] == ["command"]
    assert len(live(root, "reviews").events_since(v0)) == len({e.seq for e in live(root, "reviews").events_since(v0)})
    assert an.history(root, since=v0) == sorted(an.history(root, since=v0), key=lambda e: e.seq)
    assert len(an.history(root, since=v0)) == len({e.seq for e in an.history(root, since=v0)})


def test_group_commits_run_many_writers_writes_each_checked_alone_and_all_durable():
    """Eight threads edit at once through the committer: every write lands once, in the log,
    each stale one is refused to its own caller alone, and writes share holdings of the lock."""
    root = example_dataset(_clips(40))
    group_commits(root)
    try:
        errors: list[BaseException] = []
        refused: list[str] = []
        results: dict[str, str] = {}

        def writer(k: int) -> None:
            try:
                for j in range(10):
                    cid = f"v_{k * 5 + j % 5 + 1}"
                    res = an.edit_clip(
                        root,
                        cid,
                        command=f"lefthand take cup {k} {j}",
                        base_version=an.current_version(root),
                        actor=f"u{k}",
                        reason="load",
                    )
                    results[res.batch_id] = cid
                try:  # a base from before this thread's own last edit of the clip: refused, alone
                    an.edit_clip(
                        root, f"v_{k * 5 + 1}", command="lefthand drop cup", base_version=1, actor=f"u{k}", reason="x"
                    )
                except StaleEditError:
                    refused.append(f"u{k}")
            except BaseException as e:  # noqa: BLE001
                errors.append(e)

        threads = [threading.Thread(target=writer, args=(k,)) for k in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        assert not errors, errors
        c = committer(root)
        assert c is not None and c.writes == 8 * 11
        assert c.groups < c.writes  # writes waiting together shared one holding of the lock
        assert sorted(refused) == sorted(f"u{k}" for k in range(8))
    finally:
        stop_group_commits(root)
    from v2c_data.journal.live import forget

    forget(root)  # what a new process reads: the files
    batches = {e.batch_id for e in an.history(root)}
    assert set(results) <= batches and len(results) == 80
    clips = {r["clip_id"]: r["command"] for r in Dataset.open(root).read("clips").to_pylist()}
    for k in range(8):
        for j in range(5, 10):
            assert clips[f"v_{k * 5 + j % 5 + 1}"] == f"lefthand take cup {k} {j}"


def test_a_grouped_write_waits_behind_another_process_and_lands(monkeypatch):
    """A stage of another process holds the lock: the committer's write waits (up to the server's
    wait), never refused, and lands once the stage lets go."""
    monkeypatch.setenv("V2C_LOCK_WAIT", "30")
    root = example_dataset(_clips(2))
    code = (
        "import time\nfrom v2c_data.fsutil import dataset_lock\n"
        f"with dataset_lock({str(root)!r}):\n    print('locked', flush=True)\n    time.sleep(1.5)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    group_commits(root)
    try:
        res = an.edit_clip(root, "v_1", end=18, base_version=an.current_version(root), actor="ana", reason="late")
    finally:
        stop_group_commits(root)
        holder.wait()
    assert res.events == 1 and live(root).row("v_1")["end_frame"] == 18


def test_writes_after_group_commits_stop_run_in_their_callers():
    root = example_dataset(_clips(1))
    group_commits(root)
    stop_group_commits(root)
    assert committer(root) is None
    res = an.edit_clip(root, "v_1", end=19, base_version=an.current_version(root), actor="ana", reason="r")
    assert res.events == 1


def test_a_refused_write_in_a_group_changes_nothing():
    root = example_dataset(_clips(2))
    group_commits(root)
    try:
        before = an.current_version(root)
        with pytest.raises(an.EditRefused):
            an.edit_clip(root, "v_1", start=15, end=12, base_version=before, actor="ana", reason="bad")
        assert an.current_version(root) == before
    finally:
        stop_group_commits(root)


def test_a_write_made_under_its_callers_own_lock_runs_there_and_does_not_wait_for_itself():
    """create_in_gap checks the gap and adds the clip under one holding of the lock: with group
    commits on, that add runs in the caller (the committer would wait for the caller's lock)."""
    from v2c_data.gaps import create_in_gap

    root = example_dataset(_clips(1))  # v_1 is [10, 20)
    group_commits(root)
    try:
        done: list = []

        def add() -> None:
            try:
                v = an.current_version(root)
                done.append(create_in_gap(root, video_id="v", start=20, end=30, command="wait", base_version=v))
            except BaseException as e:  # noqa: BLE001
                done.append(e)

        t = threading.Thread(target=add, daemon=True)
        t.start()
        t.join(20)
        assert done, "the write under its caller's lock waited for itself"
        assert done[0].clip_ids == ["v_2"]
    finally:
        stop_group_commits(root)


def test_the_snapshot_flusher_writes_its_files_while_others_commit(monkeypatch):
    """A server rewrites clips.parquet behind the log without holding the dataset lock while
    it writes (at 100,000 clips that write set the edit p95): another writer commits meanwhile,
    the file put in place is the version read under the lock, and a newer one is never replaced."""
    from v2c_data.journal import snapshot as snap_mod
    from v2c_data.journal.live import _resolved, live as view

    root = example_dataset(_clips(4))
    v0 = an.current_version(root)
    commit_mod.coalesce_snapshot_writes(root, delay=3600)  # acknowledged once logged; flushed by hand below
    try:
        an.edit_clip(root, "v_1", command="lefthand open lid", base_version=v0, reason="r")
        real_stage, during = snap_mod.stage_snapshot, []

        def stage_while_another_commits(r, name, table, version, retired=None):
            path = real_stage(r, name, table, version, retired)
            if name == "clips" and not during:  # the lock is free: a writer in another process gets it
                _commit_elsewhere(
                    root, f"an.edit_clip(root, 'v_2', command='lefthand pour milk', base_version={v0 + 1}, reason='r')"
                )
                during.append(version)
            return path

        monkeypatch.setattr(commit_mod, "stage_snapshot", stage_while_another_commits)
        flusher = commit_mod._COALESCING[_resolved(root)]
        flusher.flush()
        assert during == [v0 + 1]
        # the other process wrote its own snapshot, at v0 + 2: the staged (older) one was dropped
        assert snap_mod.snapshot_version(snap_mod.snapshot_path(root, "clips")) == v0 + 2
        assert not list(root.glob(".*staged*"))
        t = Dataset.open(root).read("clips").to_pylist()
        assert {r["clip_id"]: r["command"] for r in t}["v_1"] == "lefthand open lid"
        assert {r["clip_id"]: r["command"] for r in t}["v_2"] == "lefthand pour milk"
        # this process's view read the other commit before the files were put in place
        assert view(root).row("v_2")["command"] == "lefthand pour milk"
        an.edit_clip(root, "v_3", command="wait", base_version=v0 + 2, reason="r")
        monkeypatch.setattr(commit_mod, "stage_snapshot", real_stage)
        flusher.flush()  # nothing newer on disk: the staged file goes in place
        assert snap_mod.snapshot_version(snap_mod.snapshot_path(root, "clips")) == v0 + 3
        outside = pq.read_table(root / "clips.parquet").to_pylist()
        assert {r["clip_id"]: r["command"] for r in outside}["v_3"] == "wait"  # a reader of the file alone
    finally:
        flusher = commit_mod._COALESCING.pop(_resolved(root), None)
        if flusher is not None:
            flusher.stop = True
