"""--runner ray for extract-features and segment: same results as the local runner, resume, faults.

One local Ray instance (2 CPUs) is started for the whole module and shut down after it;
tests marked ``ray`` need it (``pytest -m 'not ray'`` leaves them out of a quick local
run; .ci/run runs them). The tests without the mark check what must work without Ray.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from conftest import sigkill_when, write_iit
from v2c_data import Dataset, open_features
from v2c_data.annotations.importer import import_annotations
from v2c_data.errors import ConfigError
from v2c_data.features.backbones import Backbone
from v2c_data.features.extract import extract_features
from v2c_data.synthetic.videos import make_synthetic
from v2c_data.video.segment import segment

N = 4  # frames per clip: small, and shorter clips than that exist (padding)


def quiet(msg: str) -> None:
    pass


def pool_backbone() -> Backbone:
    return Backbone("pool", nn.Sequential(nn.AdaptiveAvgPool2d(4), nn.Flatten()), 48, (32, 32), layer="4x4 mean")


class _DieOnce(nn.Module):
    """Kills the process it runs in the first time it runs (a marker file remembers): a real worker death."""

    def __init__(self, marker: str):
        super().__init__()
        self.marker = marker
        self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(4), nn.Flatten())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not os.path.exists(self.marker):
            Path(self.marker).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return self.pool(x)


@pytest.fixture(scope="module")
def ray_address():
    """One local Ray instance for the module (starting Ray costs seconds on 2 cores)."""
    import ray

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # test-only modules and workers
    info = ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    yield info.address_info["address"]
    ray.shutdown()


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    """3 synthetic videos (flat layout), 4 clips each, some shorter than N frames, plus a broken file."""
    s = make_synthetic(
        tmp_path_factory.mktemp("raw"), n_videos=3, clips_per_video=4, seed=3, min_len=2, max_len=30, layouts=("flat",)
    )
    (s.flat_root / "P51_cam01_P51_tea.avi").write_bytes(b"not a video at all" * 100)
    return s


def make_ds(path: Path, s) -> Path:
    """The synthetic clips plus three that must fail: past the end, no video, unreadable video."""
    recs = [(c.clip_id, c.start, c.end, c.command) for c in s.clips]
    vid = sorted(s.videos)[0]
    recs += [
        (f"{vid}_90", 0, 10_000, "righthand carry cup"),
        ("P50_cam01_P50_tea_1", 0, 20, "wait"),
        ("P51_cam01_P51_tea_1", 0, 20, "wait"),
    ]
    import_annotations(path, [write_iit(path.parent / f"{path.name}-ann" / "train.txt", recs)], "iit-v2c")
    return path


@pytest.fixture(scope="module")
def feat_ds(raw, tmp_path_factory) -> Path:
    """One dataset for the extract-features tests, with the local runner's ResNet50 store ``local``."""
    ds = make_ds(tmp_path_factory.mktemp("feat") / "ds", raw)
    loc = extract_features(ds, "resnet50", weights="none", frames=N, videos=raw.flat_root, name="local", warn=quiet)
    assert loc.computed == len(raw.clips) and len(loc.failed) == 3
    return ds


def shard_rows(store: Path) -> list[tuple[str, list[int] | None, int]]:
    out = []
    for p in sorted(store.glob("shard-*.json")):
        s = json.loads(p.read_text())
        out += list(zip(s["clip_ids"], s["ranges"], s["real_frames"]))
    return out


def failures(store: Path) -> dict[str, str]:
    return {r["clip_id"]: r["reason"] for r in map(json.loads, (store / "failures.jsonl").read_text().splitlines())}


def assert_same_store(a_dir: Path, b_dir: Path, exact: bool = True) -> None:
    """Same clips, ranges, masks, failures and settings; features equal (or within 1e-5 relative)."""
    a, b = open_features(a_dir.parent.parent, a_dir.name), open_features(b_dir.parent.parent, b_dir.name)
    assert a.clip_ids == b.clip_ids and a.failed == b.failed
    assert sorted(shard_rows(a_dir)) == sorted(shard_rows(b_dir))
    assert failures(a_dir) == failures(b_dir)
    ma, mb = (json.loads((d / "meta.json").read_text()) for d in (a_dir, b_dir))
    assert {k: v for k, v in ma.items() if k != "name"} == {k: v for k, v in mb.items() if k != "name"}
    for cid in a.clip_ids:
        (fa, ka), (fb, kb) = a.get(cid), b.get(cid)
        assert fa.dtype == fb.dtype == np.float32 and (ka == kb).all(), cid
        if exact:
            assert np.array_equal(fa, fb), cid
        else:
            np.testing.assert_allclose(fa, fb, rtol=1e-5, atol=1e-5 * float(np.abs(fb).max()), err_msg=cid)


# -- extract-features ---------------------------------------------------------------------------
@pytest.mark.ray
def test_ray_features_equal_local_with_the_same_failures(ray_address, raw, feat_ds):
    ds, events = feat_ds, []
    r = extract_features(
        ds,
        "resnet50",
        weights="none",
        frames=N,
        videos=raw.flat_root,
        runner="ray",
        name="ray",
        progress=events.append,
        warn=quiet,
    )
    loc = open_features(ds, "local")
    assert r.computed == len(loc.clip_ids) == len(raw.clips) and r.frames_decoded > 0
    assert set(r.failed) == loc.failed and len(r.failed) == 3 and not r.ok
    # a real CNN (oneDNN convolutions) on other batches: byte-identical on a quiet AMX machine, but on a
    # CPU without AMX under load Ray batches the frames differently and oneDNN's kernels round differently
    # (seen: 2.5e-7 relative on an AVX2 EPYC); a wrong or shifted frame differs by whole units
    assert_same_store(ds / "features" / "ray", ds / "features" / "local", exact=False)
    assert events[0].kind == "start" and events[0].total == len(raw.clips) + 3
    assert events[-1].kind == "finish" and events[-1].done == len(raw.clips) + 3
    # a finished store: nothing to do
    again = extract_features(
        ds, "resnet50", weights="none", frames=N, videos=raw.flat_root, runner="ray", name="ray", warn=quiet
    )
    assert again.nothing_to_do and again.already_done == len(raw.clips) and again.failed_earlier == 3


@pytest.mark.ray
def test_killed_cnn_actor_is_retried_without_lost_or_duplicate_clips(ray_address, raw, feat_ds, tmp_path):
    ds = feat_ds
    marker = tmp_path / "killed.pid"
    dying = Backbone("pool", _DieOnce(str(marker)), 48, (32, 32), layer="4x4 mean")
    r = extract_features(
        ds, dying, frames=N, videos=raw.flat_root, runner="ray", name="pool-ray", batch_size=4, warn=quiet
    )
    assert marker.exists()  # an actor process really died mid-run
    loc = extract_features(
        ds, pool_backbone(), frames=N, videos=raw.flat_root, name="pool-local", batch_size=4, warn=quiet
    )
    assert r.computed == loc.computed == len(raw.clips) and r.frames_computed == loc.frames_computed
    ids = [c for c, _, _ in shard_rows(ds / "features" / "pool-ray")]
    assert len(ids) == len(set(ids)) == len(raw.clips)  # nothing lost, nothing written twice
    a, b = open_features(ds, "pool-ray"), open_features(ds, "pool-local")
    for cid in b.clip_ids:
        assert np.array_equal(a.get(cid)[0], b.get(cid)[0]), cid


def _long_video(path: Path, frames: int) -> None:
    """A 320x240 MJPG video long enough (~1 s to decode) to be caught while it decodes."""
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240))
    base = np.tile(np.linspace(0, 255, 320, dtype=np.uint8)[None, :, None], (240, 1, 3))
    for i in range(frames):
        f = base.copy()
        f[:, i % 300 : (i % 300) + 20] = (i * 7) % 256
        w.write(f)
    w.release()


@pytest.mark.ray
def test_killed_decode_task_is_retried_without_lost_or_duplicate_clips(ray_address, tmp_path):
    import threading

    _long_video(tmp_path / "v" / "long_v.avi", 3000)
    recs = [(f"long_v_{k + 1}", 100 * k, 100 * (k + 1), "wait") for k in range(30)]
    import_annotations(tmp_path / "ds", [write_iit(tmp_path / "train.txt", recs)], "iit-v2c")
    killed: list[int] = []
    stop = threading.Event()

    def hunt() -> None:  # SIGKILL the first Ray worker process seen decoding (Ray names it by its task)
        while not stop.is_set() and not killed:
            for pid in filter(str.isdigit, os.listdir("/proc")):
                try:
                    cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                except OSError:
                    continue
                if cmd.startswith(b"ray::FlatMap(decode_rows)"):
                    os.kill(int(pid), signal.SIGKILL)
                    killed.append(int(pid))
                    break
            time.sleep(0.005)

    th = threading.Thread(target=hunt, daemon=True)
    th.start()
    try:
        r = extract_features(
            tmp_path / "ds", pool_backbone(), frames=N, videos=tmp_path / "v", runner="ray", name="ray", warn=quiet
        )
    finally:
        stop.set()
        th.join()
    assert killed  # a decode worker really died mid-run
    loc = extract_features(tmp_path / "ds", pool_backbone(), frames=N, videos=tmp_path / "v", name="local", warn=quiet)
    assert r.computed == loc.computed == 30 and r.frames_computed == loc.frames_computed and r.ok
    ids = [c for c, _, _ in shard_rows(tmp_path / "ds" / "features" / "ray")]
    assert len(ids) == len(set(ids)) == 30
    a, b = open_features(tmp_path / "ds", "ray"), open_features(tmp_path / "ds", "local")
    for cid in b.clip_ids:
        assert np.array_equal(a.get(cid)[0], b.get(cid)[0]), cid


@pytest.mark.ray
def test_driver_killed_then_rerun_computes_only_what_is_missing(ray_address, raw, feat_ds, tmp_path):
    ds = feat_ds
    store = ds / "features" / "run"
    args = [
        sys.executable,
        "-m",
        "v2c_data.cli.main",
        "extract-features",
        str(ds),
        "--weights",
        "none",
        "--frames",
        str(N),
        "--batch-size",
        "4",
        "--shard-size",
        "1",
        "--videos",
        str(raw.flat_root),
        "--precision",
        "fp32",  # the CLI's default is auto (bf16 on AMX); the rerun below is the library's fp32
        "--name",
        "run",
        "--runner",
        "ray",
        "--ray-address",
        ray_address,
    ]
    sigkill_when(
        args, lambda: len(list(store.glob("shard-*.json"))) >= 2, stderr_path=tmp_path / "stderr.txt", timeout=240
    )
    done_before = len(open_features(ds, "run").clip_ids)
    assert 0 < done_before < len(raw.clips) and not (store / "index.parquet").exists()
    r = extract_features(
        ds, "resnet50", weights="none", frames=N, videos=raw.flat_root, name="run", runner="ray", warn=quiet
    )
    assert r.already_done == done_before and r.computed == len(raw.clips) - done_before
    assert_same_store(store, ds / "features" / "local", exact=False)  # batches differ: see above
    ids = [c for c, _, _ in shard_rows(store)]
    assert len(ids) == len(set(ids))


# -- segment ------------------------------------------------------------------------------------
def _buggy_worker(job):
    raise ZeroDivisionError("a bug in the worker")


def _files(root: Path) -> dict[str, bytes]:
    """Every output file (not the per-video state files: they hold timings). The change log's
    events are compared as the set of changes made (clip, operation, field, old, new): segment
    commits each video as it finishes, so ids, times, versions and order differ between runs."""

    def content(p: Path) -> bytes:
        if p.parts[-2] == "log" and p.suffix == ".jsonl":
            events = [e for line in p.read_text().splitlines() if line.strip() for e in json.loads(line)["events"]]
            keys = ("clip_id", "command", "operation", "field", "old", "new")
            return json.dumps(sorted(json.dumps([e[k] for k in keys], sort_keys=True) for e in events)).encode()
        return p.read_bytes()

    return {
        str(p.relative_to(root)): content(p)
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in (".v2c.lock", "dataset.json") and ".v2c" not in p.parts
    }


@pytest.mark.ray
def test_segment_ray_outputs_are_byte_identical_to_local(ray_address, raw, tmp_path):
    for name in ("local", "ray"):
        make_ds(tmp_path / name, raw)
    kw = dict(write_clips=True, sample_frames=N)
    a = segment(tmp_path / "local", raw.flat_root, **kw)
    b = segment(tmp_path / "ray", raw.flat_root, runner="ray", **kw)
    assert (a.videos_done, a.failed_videos, a.flagged_clips) == (b.videos_done, b.failed_videos, b.flagged_clips)
    assert dict(b.failed_videos).keys() == {"P50_cam01_P50_tea", "P51_cam01_P51_tea"}
    fa, fb = _files(tmp_path / "local"), _files(tmp_path / "ray")
    assert (
        fa.keys() == fb.keys() and any(k.startswith("clips/") for k in fa) and any(k.startswith("samples/") for k in fa)
    )
    assert [k for k in fa if fa[k] != fb[k]] == []
    assert Dataset.open(tmp_path / "ray").meta["segment"] == Dataset.open(tmp_path / "local").meta["segment"]
    again = segment(tmp_path / "ray", raw.flat_root, runner="ray", **kw)
    assert again.videos_done == 0 and not again.wrote_manifests
    # a bug in the per-video function stops the run; it is not recorded as an unreadable video
    shutil.rmtree(tmp_path / "ray" / ".v2c")
    with pytest.raises(ZeroDivisionError, match="a bug in the worker"):
        segment(tmp_path / "ray", raw.flat_root, runner="ray", worker=_buggy_worker, **kw)
    assert not list((tmp_path / "ray").glob(".v2c/segment/*.json"))


# -- without Ray --------------------------------------------------------------------------------
_NO_RAY = "import sys; sys.modules['ray'] = None\n"  # `import ray` now raises ImportError, as when not installed


def test_local_runner_works_and_ray_runner_says_how_to_install_without_ray(raw, tmp_path):
    ds = tmp_path / "ds"
    import_annotations(ds, raw.annotation_files, "iit-v2c")
    code = _NO_RAY + (
        "from v2c_data.features.extract import extract_features\n"
        "from v2c_data.errors import ConfigError\n"
        "from torch import nn\n"
        "from v2c_data.features.backbones import Backbone\n"
        "b = Backbone('pool', nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten()), 3, (8, 8))\n"
        f"r = extract_features({str(ds)!r}, b, frames=2, videos={str(raw.flat_root)!r})\n"
        "print('local', r.computed)\n"
        "try:\n"
        f"    extract_features({str(ds)!r}, b, frames=2, videos={str(raw.flat_root)!r}, runner='ray', name='r')\n"
        "except ConfigError as e:\n"
        "    print('ray', e)\n"
        "assert sys.modules['ray'] is None\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert f"local {len(raw.clips)}" in p.stdout
    assert "needs the ray extra" in p.stdout and "pip install -c constraints.txt -e '.[ray]'" in p.stdout


def test_cli_ray_options_need_the_ray_runner(tmp_path):
    from click.testing import CliRunner

    from v2c_data.cli.main import cli
    from v2c_data.cli.runner_options import RUNNER_CHOICES
    from v2c_data.features.extract import RUNNERS
    from v2c_data.video.segment import RUNNERS as SEGMENT_RUNNERS

    assert RUNNER_CHOICES == RUNNERS == SEGMENT_RUNNERS
    Dataset.create(tmp_path / "ds")
    (tmp_path / "v").mkdir()
    p = CliRunner().invoke(cli, ["extract-features", str(tmp_path / "ds"), "--cnn-workers", "2"])
    assert p.exit_code == 2 and "--cnn-workers only apply with --runner ray" in p.output
    p = CliRunner().invoke(
        cli, ["segment", str(tmp_path / "ds"), "--videos", str(tmp_path / "v"), "--ray-address", "auto"]
    )
    assert p.exit_code == 2 and "--ray-address only apply with --runner ray" in p.output
    for cmd in ("extract-features", "segment"):
        h = CliRunner().invoke(cli, [cmd, "--help"])
        assert "--runner ray" in h.output and "--ray-address" in h.output
    with pytest.raises(ConfigError, match="runner must be one of local, ray"):
        extract_features(tmp_path / "ds", pool_backbone(), runner="spark")


def test_store_step_takes_frames_in_any_order_and_ignores_retried_copies(tmp_path):
    """What Ray's out-of-order, at-least-once delivery looks like to the store step."""
    from v2c_data.features.assemble import ClipAssembler
    from v2c_data.features.decode import VideoEnd
    from v2c_data.features.plan import plan_video
    from v2c_data.features.store import FeatureWriter

    clips = [("v_1", 0, 10), ("v_2", 8, 20), ("v_3", 18, 20)]  # v_3 is padded
    video = plan_video(0, "v", "v.avi", clips, n=N)
    feats = np.arange(len(video.unique) * 2, dtype=np.float32).reshape(-1, 2)
    pad = np.full((1, 2), -1.0, np.float32)

    def run(pieces) -> dict:
        w = FeatureWriter(Dataset.create(tmp_path / f"d{len(list(tmp_path.iterdir()))}"), "s", {"frames": N, "dim": 2})
        asm = ClipAssembler(w, [video], frames=N, dim=2)
        for p in pieces:
            if p == "pad":
                asm.set_padding(pad)
            elif p == "end":
                asm.end(VideoEnd(0, decoded=20, delivered=len(video.unique), error=None))
            else:
                asm.add(0, p[0], feats[p[0] : p[1]])
        w.finalize()
        assert asm.unfinished() == [] and asm.counts.frames_computed == len(video.unique) + 1
        fs = open_features(w.ds, "s")
        return {c: fs.get(c)[0] for c in fs.clip_ids}

    k = len(video.unique)
    in_order = run(["pad", (0, 4), (4, k), "end"])
    shuffled = run([(4, k), "end", (2, 6), (0, 4), (4, k), "pad", (0, 1)])  # copies of retried tasks
    assert sorted(in_order) == sorted(shuffled) == ["v_1", "v_2", "v_3"]
    for c in in_order:
        assert np.array_equal(in_order[c], shuffled[c]), c
    assert np.array_equal(in_order["v_3"][2:], np.repeat(pad, N - 2, axis=0))
