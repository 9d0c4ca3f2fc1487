"""extract-features / import-features: frames fed to the CNN, shapes per CNN, padding and
masks, failures, resume after SIGKILL, no recomputation, settings kept apart, weights,
import of released .npy features. Random weights only (no network here)."""

from __future__ import annotations

import doctest
import json
import shutil
import signal
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch import nn

from conftest import read_video_frames, run_cli, sigkill_when, write_iit
from v2c_data import Dataset, open_features
from v2c_data.errors import ConfigError, FeatureError
from v2c_data.features.backbones import CNNS, SPECS, Backbone, build_backbone, load_backbone, resolve_weights
from v2c_data.features.extract import (
    DEVICES,
    DTYPES,
    PRECISIONS,
    clip_input,
    default_feature_name,
    extract_features,
    preprocess,
)
from v2c_data.features.import_npy import import_npy_features
from v2c_data.annotations.importer import import_annotations
from v2c_data.sampling import IMAGENET_MEAN_BGR, sample_frame_indices
from v2c_data.video.segment import segment
from v2c_data.synthetic.videos import make_synthetic


def quiet(msg: str) -> None:
    pass


def pool_backbone(size: tuple[int, int] = (32, 32)) -> Backbone:
    """An identity-like CNN: the 4×4 average of the normalised input, so features show the frames."""
    return Backbone("pool", nn.Sequential(nn.AdaptiveAvgPool2d(4), nn.Flatten()), 48, size, layer="4x4 mean")


def reference(
    frames_bgr: list[np.ndarray], start: int, end: int, n: int, b: Backbone, mean_bgr=IMAGENET_MEAN_BGR
) -> np.ndarray:
    """What the features of clip [start, end) must be, from frames read directly."""
    idx = sample_frame_indices(start, end, n).indices
    h, w = frames_bgr[0].shape[:2]
    pad = np.empty((h, w, 3), np.uint8)
    pad[:] = mean_bgr
    rgb = np.stack([cv2.cvtColor(frames_bgr[i] if i >= 0 else pad, cv2.COLOR_BGR2RGB) for i in idx])
    with torch.no_grad():
        return b.module(preprocess(rgb, b.input_size, b.mean, b.std)).numpy()


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """3 synthetic videos (flat layout), 4 clips each, some shorter than 8 frames."""
    return make_synthetic(
        tmp_path_factory.mktemp("raw"), n_videos=3, clips_per_video=4, seed=3, min_len=3, max_len=30, layouts=("flat",)
    )


def make_ds(path: Path, synth) -> Path:
    import_annotations(path, synth.annotation_files, "iit-v2c")
    return path


def video_len(synth, vid: str) -> int:
    return len(read_video_frames(synth.videos[vid]))


# -- what the CNN is fed --------------------------------------------------------------------
def test_preprocess_equals_torchvision_resize_and_normalize():
    from torchvision.transforms.v2 import functional as TF

    rgb = np.random.default_rng(0).integers(0, 256, (2, 240, 320, 3), dtype=np.uint8)
    mean, std = SPECS["resnet50"].mean, SPECS["resnet50"].std
    got = preprocess(rgb, (224, 224), mean, std)
    t = TF.resize(torch.from_numpy(rgb).permute(0, 3, 1, 2), [224, 224], antialias=True)
    want = TF.normalize(TF.to_dtype(t, torch.float32, scale=True), list(mean), list(std))
    assert got.shape == (2, 3, 224, 224) and got.dtype == torch.float32
    torch.testing.assert_close(got, want, rtol=0, atol=1e-5)
    # channel order: a pure red frame is high in channel 0 only
    red = np.zeros((1, 24, 32, 3), np.uint8)
    red[..., 0] = 255
    x = preprocess(red, (8, 8), mean, std)
    assert x[0, 0].min() > 2 and x[0, 1].max() < -1 and x[0, 2].max() < -1


def test_sampled_frames_padding_and_shared_frames(tmp_path, synth):
    vid_a, vid_b = sorted(synth.videos)[:2]
    la = video_len(synth, vid_a)
    recs = [(c.clip_id, c.start, c.end, c.command) for c in synth.clips if c.video_id in (vid_a, vid_b)]
    recs += [
        (f"{vid_a}_90", 0, la - 1, "righthand take cup"),  # long: spans the whole video
        (f"{vid_a}_91", 5, 8, "wait"),  # 3 frames: padded
        (f"{vid_a}_92", 5, 13, "wait"),
    ]  # shares frames 5..7 with _91
    ann = write_iit(tmp_path / "ann" / "train.txt", recs)
    ds = tmp_path / "ds"
    import_annotations(ds, [ann], "iit-v2c")
    b, n = pool_backbone(), 8
    r = extract_features(ds, b, frames=n, batch_size=5, videos=synth.flat_root, warn=quiet)
    assert r.failed == {} and r.computed == len(recs) and r.ok
    # each distinct frame index goes through the CNN once (+1 for the padding frame)
    per_video: dict[str, set[int]] = {}
    for cid, s, e, _ in recs:
        per_video.setdefault(cid.rsplit("_", 1)[0], set()).update(
            int(i) for i in sample_frame_indices(s, e, n).indices if i >= 0
        )
    assert r.frames_computed == sum(len(v) for v in per_video.values()) + 1

    fs = open_features(ds, r.name)
    frames = {v: read_video_frames(synth.videos[v]) for v in (vid_a, vid_b)}
    differs_from_shifted = 0
    for cid, s, e, _ in recs:
        arr, mask = fs.get(cid)
        v = cid.rsplit("_", 1)[0]
        want = reference(frames[v], s, e, n, b)
        np.testing.assert_allclose(arr, want, rtol=0, atol=1e-5, err_msg=cid)
        assert mask.tolist() == [i < min(e - s, n) for i in range(n)], cid
        if e - s > n:  # a sample one frame later would have given other features
            shifted = reference(frames[v], s + 1, e + 1, n, b) if e + 1 <= len(frames[v]) else want
            differs_from_shifted += not np.allclose(shifted, want, atol=1e-5)
        # the library's own per-clip batch is the same input
        x, m2 = clip_input(synth.videos[v], s, e, b, frames=n)
        with torch.no_grad():
            np.testing.assert_allclose(b.module(x).numpy(), want, rtol=0, atol=1e-5)
        assert (m2 == mask).all()
    assert differs_from_shifted >= 2  # the comparison above can tell frames apart

    # padding = the ImageNet-mean frame (B 104, G 117, R 124) through the same preprocessing
    arr, mask = fs.get(f"{vid_a}_91")
    assert mask.tolist() == [True] * 3 + [False] * 5
    rgb_mean = np.array([124, 117, 104]) / 255
    expect = np.repeat((rgb_mean - np.array(b.mean)) / np.array(b.std), 16)
    for row in arr[3:]:
        np.testing.assert_allclose(row, expect, atol=1e-5)
    # shared frames: the clip sharing frames 5..7 has the same features there
    arr2, _ = fs.get(f"{vid_a}_92")
    idx2 = sample_frame_indices(5, 13, n).indices.tolist()
    for k, i in enumerate([5, 6, 7]):
        np.testing.assert_array_equal(arr[k], arr2[idx2.index(i)])


@pytest.mark.parametrize(
    "cnn,dim,size,dtype",
    [("resnet50", 2048, 224, "float16"), ("vgg16", 4096, 224, "float32"), ("inception_v3", 2048, 299, "float32")],
)
def test_cnn_output_shapes_and_dtypes(tmp_path, synth, cnn, dim, size, dtype):
    ds = make_ds(tmp_path / "ds", synth)
    clip = next(c for c in synth.clips if c.end - c.start >= 2)
    seen: list[tuple[int, ...]] = []

    def first_input(module, args):
        if args and isinstance(args[0], torch.Tensor) and args[0].ndim == 4 and not seen:
            seen.append(tuple(args[0].shape))

    h = torch.nn.modules.module.register_module_forward_pre_hook(first_input)
    try:
        with pytest.warns(UserWarning, match="RANDOMLY INITIALISED"):
            r = extract_features(
                ds, cnn, weights="none", frames=2, clips=[clip.clip_id], dtype=dtype, videos=synth.flat_root
            )
    finally:
        h.remove()
    assert seen == [(2, 3, size, size)]
    assert r.name == f"{cnn}-f2-random" + ("-float16" if dtype == "float16" else "")
    fs = open_features(ds, r.name)
    arr, mask = fs.get(clip.clip_id)
    assert arr.shape == (2, dim) and arr.dtype == np.float32 and mask.all()
    assert np.isfinite(arr).all() and arr.std() > 0
    assert fs.shard(0).dtype == np.dtype(dtype)
    assert fs.meta["dim"] == dim and fs.meta["model"] == cnn and fs.meta["weights"]["name"] == "none"
    assert fs.meta["preprocessing"]["input_size"] == [size, size]
    if cnn == "vgg16":
        assert (arr >= 0).all()  # fc2 is taken after its ReLU


def test_backbone_layers():
    r = load_backbone("resnet50", "none", warn=quiet)
    assert isinstance(r.module.fc, nn.Identity)
    v = load_backbone("vgg16", "none", warn=quiet)
    assert [type(m).__name__ for m in v.module.classifier] == ["Linear", "ReLU", "Dropout", "Linear", "ReLU"]
    assert v.module.classifier[3].out_features == 4096
    assert not v.module.training
    assert list(CNNS) == list(SPECS)


# -- failures ---------------------------------------------------------------------------------
def test_failures_recorded_rest_goes_on_exit_code(tmp_path, synth):
    videos = tmp_path / "videos"
    shutil.copytree(synth.flat_root, videos)
    (videos / "P51_cam01_P51_tea.avi").write_bytes(b"not a video at all" * 100)
    vid = sorted(synth.videos)[0]
    n_frames = video_len(synth, vid)
    ann = write_iit(
        tmp_path / "ann" / "train.txt",
        [
            (f"{vid}_1", 0, 12, "righthand take cup"),
            (f"{vid}_2", 12, 14, "wait"),
            (f"{vid}_3", n_frames - 2, n_frames + 40, "righthand carry cup"),  # runs past the end
            ("P50_cam01_P50_tea_1", 0, 20, "wait"),  # no such video
            ("P51_cam01_P51_tea_1", 0, 20, "wait"),  # unreadable
        ],
    )
    ds = tmp_path / "ds"
    import_annotations(ds, [ann], "iit-v2c")
    p = run_cli("extract-features", ds, "--weights", "none", "--frames", "2", "--precision", "bf16", "--videos", videos)
    assert p.returncode == 1, p.stderr
    assert "3 failed" in p.stdout and "RANDOMLY INITIALISED" in p.stderr
    fs = open_features(ds, "resnet50-f2-bf16-random")
    assert fs.clip_ids == [f"{vid}_1", f"{vid}_2"]
    failures = dict(json.loads(line).values() for line in (fs.dir / "failures.jsonl").read_text().splitlines())
    assert set(failures) == {f"{vid}_3", "P50_cam01_P50_tea_1", "P51_cam01_P51_tea_1"}
    assert "past the end" in failures[f"{vid}_3"] and f"decoding stopped at frame {n_frames}" in failures[f"{vid}_3"]
    assert "missing" in failures["P50_cam01_P50_tea_1"]
    assert "unreadable" in failures["P51_cam01_P51_tea_1"]
    assert fs.failed == set(failures)
    # rerun: nothing to do (failures are not retried unless asked), still not ok
    again = extract_features(ds, "resnet50", weights="none", frames=2, precision="bf16", videos=videos, warn=quiet)
    assert again.nothing_to_do and again.failed_earlier == 3 and again.already_done == 2 and not again.ok
    retry = extract_features(
        ds, "resnet50", weights="none", frames=2, precision="bf16", videos=videos, warn=quiet, retry_failed=True
    )
    assert set(retry.failed) == set(failures) and retry.computed == 0


def test_uses_videos_parquet_after_segment(tmp_path):
    s = make_synthetic(
        tmp_path / "raw", n_videos=2, clips_per_video=2, seed=5, min_len=6, max_len=12, layouts=("breakfast",)
    )
    vid = sorted(s.videos)[0]
    n_frames = video_len(s, vid)
    recs = [(c.clip_id, c.start, c.end, c.command) for c in s.clips]
    recs.append((f"{vid}_9", n_frames - 4, n_frames + 10, "wait"))  # segment clamps it
    ds = tmp_path / "ds"
    import_annotations(ds, [write_iit(tmp_path / "ann" / "train.txt", recs)], "iit-v2c")
    segment(ds, s.breakfast_root)
    r = extract_features(ds, pool_backbone(), frames=6, warn=quiet)  # no --videos: from videos.parquet
    assert r.ok and r.computed == len(recs)
    arr, mask = open_features(ds, r.name).get(f"{vid}_9")
    assert mask.sum() == 4
    np.testing.assert_allclose(
        arr, reference(read_video_frames(s.videos[vid]), n_frames - 4, n_frames, 6, pool_backbone()), atol=1e-5
    )


def test_no_video_root_is_a_clear_error(tmp_path, synth):
    ds = make_ds(tmp_path / "ds", synth)
    with pytest.raises(ConfigError, match="no video root known.*--videos"):
        extract_features(ds, pool_backbone(), frames=4, warn=quiet)


# -- resume, no recomputation, settings apart ------------------------------------------------
def test_resume_after_sigkill_equals_uninterrupted_run(tmp_path, synth):
    clips = [c for c in synth.clips if c.video_id in sorted(synth.videos)[:2]][:6]
    ds = tmp_path / "ds"
    import_annotations(
        ds,
        [write_iit(tmp_path / "ann" / "train.txt", [(c.clip_id, c.start, c.end, c.command) for c in clips])],
        "iit-v2c",
    )
    total = len(clips)
    # one clip per batch and per shard: the kill lands between two committed shards
    args = [
        sys.executable,
        "-m",
        "v2c_data.cli.main",
        "extract-features",
        str(ds),
        "--weights",
        "none",
        "--frames",
        "4",
        "--batch-size",
        "4",
        "--shard-size",
        "1",
        "--videos",
        str(synth.flat_root),
        "--name",
        "run",
        "--precision",
        "fp32",
    ]  # the library's default, resumed below
    store = ds / "features" / "run"
    p = sigkill_when(
        args,
        lambda: bool(list(store.glob("shard-*.json"))),
        stderr_path=tmp_path / "stderr.txt",
        timeout=180,
        poll=0.005,
    )
    assert p.returncode == -signal.SIGKILL
    partial = open_features(ds, "run")
    done_before = len(partial.clip_ids)
    assert 0 < done_before < total
    assert not (store / "index.parquet").exists() and not partial.meta["complete"]

    r = extract_features(
        ds, "resnet50", weights="none", frames=4, batch_size=16, videos=synth.flat_root, name="run", warn=quiet
    )
    assert r.already_done == done_before and r.computed == total - done_before and r.ok
    ref = extract_features(
        ds, "resnet50", weights="none", frames=4, batch_size=16, videos=synth.flat_root, name="straight", warn=quiet
    )
    assert ref.computed == total
    a, b = open_features(ds, "run"), open_features(ds, "straight")
    assert a.clip_ids == b.clip_ids == sorted(c.clip_id for c in clips)
    for cid in a.clip_ids:
        (fa, ma), (fb, mb) = a.get(cid), b.get(cid)
        np.testing.assert_allclose(fa, fb, rtol=1e-5, atol=1e-4, err_msg=cid)
        assert (ma == mb).all()

    # a finished extraction does nothing when run again, and touches no file
    def snapshot() -> dict[str, tuple[int, int]]:  # the data files (not the lock file)
        return {q.name: (q.stat().st_mtime_ns, q.stat().st_size) for q in store.iterdir() if q.name != ".v2c.lock"}

    snap = snapshot()
    again = extract_features(ds, "resnet50", weights="none", frames=4, videos=synth.flat_root, name="run", warn=quiet)
    assert again.nothing_to_do and again.computed == 0 and again.frames_computed == 0
    assert snapshot() == snap and "meta.json" in snap and "index.parquet" in snap


def test_settings_kept_apart(tmp_path, synth):
    ds = make_ds(tmp_path / "ds", synth)
    b = pool_backbone()
    r4 = extract_features(ds, b, frames=4, videos=synth.flat_root, warn=quiet)
    r6 = extract_features(ds, b, frames=6, videos=synth.flat_root, warn=quiet)
    r0 = extract_features(ds, b, frames=6, mean_bgr=(0, 0, 0), videos=synth.flat_root, warn=quiet)
    assert (r4.name, r6.name, r0.name) == ("pool-f4", "pool-f6", "pool-f6-mean0-0-0")
    assert open_features(ds, "pool-f4").frames == 4 and open_features(ds, "pool-f6").frames == 6
    short = min(synth.clips, key=lambda c: c.end - c.start)
    assert short.end - short.start < 6
    pad_mean = open_features(ds, "pool-f6").get(short.clip_id)[0][-1]
    pad_black = open_features(ds, r0.name).get(short.clip_id)[0][-1]
    np.testing.assert_allclose(pad_black, np.repeat(-np.array(b.mean) / np.array(b.std), 16), atol=1e-5)
    assert not np.allclose(pad_mean, pad_black)
    with pytest.raises(FeatureError, match="other settings.*frames"):
        extract_features(ds, b, frames=6, name="pool-f4", videos=synth.flat_root, warn=quiet)
    assert open_features(ds, "pool-f4").frames == 4  # untouched

    # a custom CNN with other weights under the same name is refused too
    def lin(seed: int) -> Backbone:
        torch.manual_seed(seed)
        return Backbone("lin", nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(3, 2)), 2, (8, 8))

    extract_features(ds, lin(0), frames=2, videos=synth.flat_root, warn=quiet)
    with pytest.raises(FeatureError, match="other settings.*weights"):
        extract_features(ds, lin(1), frames=2, videos=synth.flat_root, warn=quiet)
    assert default_feature_name("resnet50") == "resnet50"
    assert default_feature_name("resnet50", "random", 16, "bf16") == "resnet50-f16-bf16-random"
    assert default_feature_name("vgg16", "w0123abcd", dtype="float16") == "vgg16-w0123abcd-float16"


@pytest.mark.parametrize("module", ["backbones", "extract", "import_npy", "store"])
def test_doc_examples_run(module):
    import importlib

    mod = importlib.import_module(f"v2c_data.features.{module}")
    r = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert r.attempted > 0 and r.failed == 0


def test_cli_choices_mirror_the_library():
    from v2c_data.cli import features as cf

    assert cf.CNN_CHOICES == CNNS and cf.PRECISION_CHOICES == PRECISIONS
    assert cf.DEVICE_CHOICES == DEVICES and cf.DTYPE_CHOICES == DTYPES


def test_cli_help_and_errors(tmp_path, synth):
    from click.testing import CliRunner

    from v2c_data.cli.main import cli

    runner = CliRunner()
    p = runner.invoke(cli, ["extract-features", "--help"])
    assert p.exit_code == 0 and "Example" in p.output and "changes the features" in p.output
    p = runner.invoke(cli, ["import-features", "--help"])
    assert p.exit_code == 0 and "npy-per-clip" in p.output
    p = runner.invoke(cli, ["extract-features", str(tmp_path / "nope")])
    assert p.exit_code == 1 and "not a v2c-data dataset" in p.output
    ds = make_ds(tmp_path / "ds", synth)
    p = runner.invoke(cli, ["extract-features", str(ds), "--weights", "none"])
    assert p.exit_code == 1 and "no video root known" in p.output
    p = runner.invoke(cli, ["extract-features", str(ds), "--mean-bgr", "1,2"])
    assert p.exit_code == 2 and "B,G,R" in p.output


# -- weights ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def resnet_state(tmp_path_factory) -> Path:
    """A state dict of a seeded random resnet50 without its fc head."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(7)
        import torchvision

        m = torchvision.models.resnet50(weights=None)
    p = tmp_path_factory.mktemp("w") / "my-resnet50.pth"
    torch.save({k: v for k, v in m.state_dict().items() if not k.startswith("fc.")}, p)
    return p


def test_weights_from_a_state_dict_path(resnet_state):
    from v2c_data.fsutil import sha256_file

    ch = resolve_weights("resnet50", resnet_state)
    assert ch.kind == "file" and ch.sha256 == sha256_file(resnet_state) and ch.label == f"w{ch.sha256[:8]}"
    assert ch.describe() == {"name": "my-resnet50.pth", "sha256": ch.sha256, "file": "my-resnet50.pth"}
    loaded = build_backbone("resnet50", ch)
    random7 = load_backbone("resnet50", "none", seed=7, warn=quiet)
    x = torch.randn(1, 3, 224, 224)
    with torch.no_grad():
        torch.testing.assert_close(loaded.module(x), random7.module(x), rtol=0, atol=0)
        assert not torch.allclose(load_backbone("resnet50", "none", seed=8, warn=quiet).module(x), loaded.module(x))


def test_bad_weights_files(tmp_path):
    wrong = tmp_path / "wrong.pth"
    torch.save({"conv1.weight": torch.zeros(3)}, wrong)
    with pytest.raises(FeatureError, match=r"not a state dict of torchvision's resnet50: .*missing.*wrong shape"):
        build_backbone("resnet50", resolve_weights("resnet50", wrong))
    evil = tmp_path / "evil.pth"
    torch.save({"conv1.weight": torch.zeros(3), "x": Path("/")}, evil)  # needs pickle of arbitrary objects
    with pytest.raises(FeatureError, match="not a loadable weights-only state dict"):
        build_backbone("resnet50", resolve_weights("resnet50", evil))
    with pytest.raises(ConfigError, match="no such file"):
        resolve_weights("resnet50", tmp_path / "missing.pth")
    with pytest.raises(ConfigError, match="unknown CNN"):
        resolve_weights("alexnet", "none")


def test_imagenet_weights_offline_message_and_cache(tmp_path, monkeypatch, resnet_state):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    cached = tmp_path / "torch" / "hub" / "checkpoints" / "resnet50-0676ba61.pth"
    with pytest.raises(FeatureError) as e:
        resolve_weights("resnet50", "imagenet", download=False)
    msg = str(e.value)
    assert str(cached) in msg and "/path/to/resnet50-0676ba61.pth" in msg and "weights 'none'" in msg
    # the file torchvision would have downloaded, put in its cache by hand, is used
    cached.parent.mkdir(parents=True)
    shutil.copyfile(resnet_state, cached)
    ch = resolve_weights("resnet50", "imagenet", download=False)
    assert ch.kind == "torchvision" and ch.name == "ResNet50_Weights.IMAGENET1K_V1" and ch.path == cached
    assert ch.label == "" and ch.describe()["url"].endswith("resnet50-0676ba61.pth")
    with pytest.raises(FeatureError, match="resnet50-11ad3fa6.pth"):  # another torchvision weight name
        resolve_weights("resnet50", "IMAGENET1K_V2", download=False)


# -- import of released features --------------------------------------------------------------
@pytest.fixture
def npy_ds(tmp_path):
    ann = write_iit(
        tmp_path / "ann" / "train.txt",
        [
            ("P03_cam01_P03_coffee_1", 0, 45, "righthand take cup"),
            ("P03_cam01_P03_coffee_2", 45, 57, "righthand carry cup"),  # 12 frames < 30
            ("P03_cam01_P03_coffee_3", 57, 120, "wait"),
        ],
    )
    ds = tmp_path / "ds"
    import_annotations(ds, [ann], "iit-v2c")
    src = tmp_path / "released"
    src.mkdir()
    rng = np.random.default_rng(0)
    arrays = {}
    for k in (1, 2, 3):
        a = rng.normal(size=(30, 16)).astype(np.float32)
        np.save(src / f"P03_cam01_P03_coffee_{k}.npy", a)
        arrays[f"P03_cam01_P03_coffee_{k}"] = a
    return ds, src, arrays


def test_import_npy_features(npy_ds):
    ds, src, arrays = npy_ds
    r = import_npy_features(ds, src)
    assert r.imported == 3 and (r.frames, r.dim) == (30, 16) and r.name == "resnet50-released"
    fs = open_features(ds, "resnet50-released")
    for cid, a in arrays.items():
        got, mask = fs.get(cid)
        np.testing.assert_array_equal(got, a)
    assert fs.get("P03_cam01_P03_coffee_2")[1].sum() == 12 and fs.get("P03_cam01_P03_coffee_1")[1].all()
    again = import_npy_features(ds, src)
    assert again.nothing_to_do and again.already_present == 3
    # through the CLI, into another store, float16
    p = run_cli("import-features", ds, "--format", "npy-per-clip", src, "--name", "half", "--dtype", "float16")
    assert p.returncode == 0, p.stderr
    assert "imported 3 clip(s) of shape (30, 16)" in p.stdout
    assert open_features(ds, "half").shard(0).dtype == np.float16


def test_import_npy_unknown_clips(npy_ds):
    ds, src, _ = npy_ds
    np.save(src / "P99_cam01_P99_tea_1.npy", np.zeros((30, 16), np.float32))
    with pytest.raises(FeatureError, match=r"1 file\(s\) name no clip.*P99_cam01_P99_tea_1.npy.*skip_unknown"):
        import_npy_features(ds, src)
    assert not (Path(ds) / "features" / "resnet50-released" / "meta.json").exists()  # nothing written
    r = import_npy_features(ds, src, skip_unknown=True)
    assert r.imported == 3 and r.skipped_unknown == ["P99_cam01_P99_tea_1"]
    p = run_cli("import-features", ds, "--format", "npy-per-clip", src, "--name", "other")
    assert p.returncode == 1 and "P99_cam01_P99_tea_1.npy" in p.stderr


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros((29, 16), np.float32), r"coffee_2\.npy: shape \(29, 16\) differs from \(30, 16\)"),
        (np.zeros((30, 16, 1), np.float32), r"coffee_2\.npy: array of shape \(30, 16, 1\); expected 2-D"),
        (np.array([["a"] * 16] * 30), r"coffee_2\.npy: dtype <U1 is not numeric"),
        (np.zeros((30, 16), bool), r"coffee_2\.npy: dtype bool is not numeric"),
        (np.array([[None] * 16] * 30, dtype=object), r"coffee_2\.npy: holds Python objects"),
        (np.full((30, 16), np.nan, np.float32), r"coffee_2\.npy: contains NaN"),
    ],
)
def test_import_npy_mismatches_name_the_file(npy_ds, bad, match):
    ds, src, _ = npy_ds
    np.save(src / "P03_cam01_P03_coffee_2.npy", bad, allow_pickle=True)
    with pytest.raises(FeatureError, match=match):
        import_npy_features(ds, src)


def test_import_npy_not_an_array(npy_ds):
    ds, src, _ = npy_ds
    (src / "P03_cam01_P03_coffee_2.npy").write_bytes(b"garbage")
    with pytest.raises(FeatureError, match=r"coffee_2\.npy: not a readable \.npy array"):
        import_npy_features(ds, src)


# -- regressions found in review -------------------------------------------------------------
def test_state_dict_without_num_batches_tracked_loads(tmp_path, resnet_state):
    from v2c_data.features.backbones import load_backbone

    sd = torch.load(resnet_state, weights_only=True)
    old = {k: v for k, v in sd.items() if not k.endswith("num_batches_tracked")}  # pre-0.4.1 files
    p = tmp_path / "old-resnet50.pth"
    torch.save(old, p)
    a = load_backbone("resnet50", resnet_state, warn=lambda m: None)
    b = load_backbone("resnet50", p, warn=lambda m: None)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        assert torch.allclose(a.module(x), b.module(x))


def test_changed_clip_range_is_extracted_again(tmp_path, synth):
    ds = make_ds(tmp_path / "ds", synth)
    b, n = pool_backbone(), 4
    r1 = extract_features(ds, b, frames=n, videos=synth.flat_root, warn=quiet)
    assert r1.computed == len(synth.clips)
    d = Dataset.open(ds)
    clips = d.read("clips").to_pandas()
    k = int((clips.end_frame - clips.start_frame).idxmax())
    cid, vid = clips.loc[k, "clip_id"], clips.loc[k, "video_id"]
    clips.loc[k, "end_frame"] = int(clips.loc[k, "end_frame"]) - 2  # e.g. segment clamped it
    d.write("clips", clips)
    r2 = extract_features(ds, b, frames=n, videos=synth.flat_root, warn=quiet)
    assert (r2.computed, r2.already_done) == (1, len(synth.clips) - 1)
    s, e = int(clips.loc[k, "start_frame"]), int(clips.loc[k, "end_frame"])
    arr, _ = open_features(ds, r1.name).get(cid)
    np.testing.assert_allclose(arr, reference(read_video_frames(synth.videos[vid]), s, e, n, b), rtol=0, atol=1e-5)
    assert extract_features(ds, b, frames=n, videos=synth.flat_root, warn=quiet).nothing_to_do


def test_transposed_released_features_are_refused(npy_ds):
    ds, src, _ = npy_ds
    for p in src.glob("*.npy"):
        np.save(p, np.load(p).T.copy())
    with pytest.raises(FeatureError, match="expected 30 frames first"):
        import_npy_features(ds, src)
