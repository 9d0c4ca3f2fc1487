"""Precision from the hardware (probe injected), its records, doctor, segment --jobs auto, typed warnings."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from conftest import run_cli
from v2c_data import open_features
from v2c_data.annotations.importer import import_annotations
from v2c_data.errors import ConfigError
from v2c_data.features.backbones import RANDOM_WARNING, Backbone
from v2c_data.features.extract import extract_features
from v2c_data.hardware import NO_BF16_ENV, Capabilities, bf16_forced_off, choose_precision, cpu_info, probe_capabilities
from v2c_data.notices import Notice, severity_of
from v2c_data.synthetic.videos import make_synthetic

NO_UNITS = Capabilities(cpu_bf16_units=(), source="test: a CPU with AVX-512 only")
AMX = Capabilities(cpu_bf16_units=("AMX-BF16", "AVX512-BF16"), source="test: an AMX CPU")

pytestmark = pytest.mark.bf16  # .ci/run runs this file again with V2C_NO_BF16=1


# -- the rule -------------------------------------------------------------------------------
def test_auto_follows_the_injected_probe():
    c = choose_precision("auto", "cpu", caps=NO_UNITS)
    assert (c.precision, c.requested, c.warning) == ("fp32", "auto", None)
    assert "no native bf16 units" in c.reason
    c = choose_precision("auto", "cpu", caps=AMX)
    assert c.precision == "bf16" and "AMX-BF16" in c.reason
    assert choose_precision("auto", "cuda", caps=Capabilities(cuda_bf16=True, cuda_name="H100")).precision == "bf16"
    assert choose_precision("auto", "cuda:1", caps=Capabilities(cuda_bf16=False)).precision == "fp16"


def test_explicit_precision_is_honoured_and_warns_when_slower():
    c = choose_precision("bf16", "cpu", caps=NO_UNITS)
    assert c.precision == "bf16" and isinstance(c.warning, Notice) and c.warning.code == "precision-slower"
    assert "emulated" in c.warning
    assert choose_precision("fp16", "cpu", caps=AMX).warning is not None
    assert choose_precision("bf16", "cpu", caps=AMX).warning is None  # the fast path
    exact = choose_precision("fp32", "cpu", caps=AMX)  # exact results: a reason, not a warning
    assert exact.precision == "fp32" and exact.warning is None and "auto would pick bf16" in exact.reason
    assert choose_precision("bf16", "cuda", caps=Capabilities(cuda_bf16=False)).warning is not None
    with pytest.raises(ConfigError):
        choose_precision("int8", "cpu", caps=AMX)


def test_cpu_info_reads_flags_and_the_real_probe_agrees_with_them(tmp_path):
    f = tmp_path / "cpuinfo"
    f.write_text(
        "processor\t: 0\nmodel name\t: Test CPU 9000\nflags\t\t: fpu avx2 avx512f amx_tile amx_bf16\n\n"
        "processor\t: 1\nmodel name\t: Test CPU 9000\nflags\t\t: fpu avx2 avx512f amx_tile amx_bf16\n"
    )
    c = cpu_info(f)
    assert c.model == "Test CPU 9000" and {"AVX2", "AVX-512", "AMX", "AMX-BF16"} <= set(c.notable)
    assert "AVX512-BF16" not in c.notable
    # on this machine: torch's view of the bf16 units matches the OS's flags (unless told to report none)
    here, caps = cpu_info(), probe_capabilities(cuda=False)
    if bf16_forced_off():
        assert caps.cpu_bf16_units == () and NO_BF16_ENV in caps.source
    else:
        assert ("AMX-BF16" in caps.cpu_bf16_units) == ("amx_bf16" in here.flags)
        assert ("AVX512-BF16" in caps.cpu_bf16_units) == ("avx512_bf16" in here.flags)


def test_the_probe_can_be_told_there_are_no_bf16_units(monkeypatch):
    monkeypatch.setenv(NO_BF16_ENV, "1")
    caps = probe_capabilities(cuda=False)
    assert caps.cpu_bf16_units == () and NO_BF16_ENV in caps.source
    assert choose_precision("auto", "cpu").precision == "fp32"  # auto on an AMX CPU too
    monkeypatch.setenv(NO_BF16_ENV, "0")
    assert NO_BF16_ENV not in probe_capabilities(cuda=False).source


# -- extract-features records the choice -------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_ds(tmp_path_factory):
    d = tmp_path_factory.mktemp("prec")
    s = make_synthetic(d / "raw", n_videos=1, clips_per_video=3, layouts=("flat",), max_len=20)
    import_annotations(d / "ds", s.annotation_files, "iit-v2c")
    return d / "ds", s.flat_root


def conv_backbone() -> Backbone:
    torch.manual_seed(0)  # a convolution, so autocast really changes the numbers
    m = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.AdaptiveAvgPool2d(1), nn.Flatten())
    return Backbone("conv", m, 8, (16, 16))


def test_extract_auto_metadata_and_explicit_precision(tiny_ds):
    ds, videos = tiny_ds
    warned: list[str] = []
    a = extract_features(
        ds, conv_backbone(), frames=3, videos=videos, precision="auto", hardware=NO_UNITS, warn=warned.append
    )
    assert a.name == "conv-f3" and a.precision.precision == "fp32" and not warned
    meta = json.loads((a.directory / "meta.json").read_text())
    assert meta["precision"] == "fp32"
    assert meta["precision_choice"]["requested"] == "auto" and "no native bf16" in meta["precision_choice"]["reason"]
    b = extract_features(
        ds, conv_backbone(), frames=3, videos=videos, precision="auto", hardware=AMX, warn=warned.append
    )
    assert b.name == "conv-f3-bf16" and not warned
    assert json.loads((b.directory / "meta.json").read_text())["precision_choice"]["precision"] == "bf16"
    # asked for bf16 where it is slow: honoured (same store as auto on an AMX CPU: it already holds it), warned
    c = extract_features(
        ds, conv_backbone(), frames=3, videos=videos, precision="bf16", hardware=NO_UNITS, warn=warned.append
    )
    assert c.name == "conv-f3-bf16" and c.nothing_to_do and c.precision.precision == "bf16"
    assert [getattr(w, "code", None) for w in warned] == ["precision-slower"]
    # nothing was computed, so the record still tells how the stored features were made
    assert json.loads((c.directory / "meta.json").read_text())["precision_choice"]["requested"] == "auto"
    # the bf16 features really are bf16 computations: close to fp32, not equal
    fa, fb = open_features(ds, a.name), open_features(ds, b.name)
    x, y = fa.get(fa.clip_ids[0])[0], fb.get(fa.clip_ids[0])[0]
    assert not np.array_equal(x, y) and np.allclose(x, y, atol=0.05)
    # an explicit fp32 is the same feature set as auto's fp32 (the choice is provenance, not a setting)
    assert extract_features(
        ds, conv_backbone(), frames=3, videos=videos, precision="fp32", warn=warned.append
    ).nothing_to_do


def test_cli_extract_prints_the_choice_and_random_weights_panel_by_type(tiny_ds):
    ds, videos = tiny_ds
    p = run_cli("extract-features", ds, "--weights", "none", "--frames", "1", "--videos", videos, "--name", "cli")
    assert p.returncode == 0, p.stderr
    want = choose_precision("auto", "cpu")
    assert f"precision {want.precision} on cpu: auto:" in p.stdout
    assert json.loads((ds / "features" / "cli" / "meta.json").read_text())["precision"] == want.precision
    assert "WARNING" in p.stderr and "RANDOMLY INITIALISED" in p.stderr  # the danger panel
    assert severity_of(RANDOM_WARNING) == "danger" and RANDOM_WARNING.code == "random-weights"
    assert severity_of("the CNN is RANDOMLY INITIALISED") == "warning"  # decided by type, not by the words


# -- train-baseline --amp auto ------------------------------------------------------------------
def test_train_amp_auto_by_probe_and_recorded(tmp_path):
    from v2c_data.model.train import TrainConfig, amp_choice, amp_dtype, train_baseline
    from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features

    cpu = torch.device("cpu")
    assert amp_dtype(cpu, "auto", caps=NO_UNITS) is None and amp_dtype(cpu, "auto", caps=AMX) == torch.bfloat16
    assert amp_dtype(cpu, "off", caps=AMX) is None
    with pytest.raises(ConfigError, match="this CPU cannot train in bf16"):  # no bf16 LSTM there: refused
        amp_choice(cpu, "on", caps=NO_UNITS)
    on = amp_choice(cpu, "on", caps=AMX)
    assert on.precision == "bf16" and on.warning is None
    ds = make_command_dataset(tmp_path / "d", n_train=20, n_test=4)
    write_synthetic_features(ds, "synth", frames=4, dim=8)
    r = train_baseline(ds, TrainConfig("synth", epochs=1, hidden=8, tcn_channels=(8, 8, 8), fc=8, val="none"))
    rec = json.loads((r.run_dir / "config.json").read_text())["precision"]
    assert rec == amp_choice(cpu, "auto").to_json() and rec["requested"] == "auto"


# -- doctor --------------------------------------------------------------------------------------
def test_doctor_json_has_the_fields_and_really_tries_codecs():
    p = run_cli("doctor", "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    for key in ("cpu", "torch", "gpus", "precision_auto", "codecs", "java", "taggers", "cnn_weights", "notes"):
        assert key in r
    assert r["cpu"]["cores"] >= 1 and isinstance(r["cpu"]["flags"], list) and r["torch"]["version"] == torch.__version__
    assert r["cpu"]["bf16_units"] == list(probe_capabilities(cuda=False).cpu_bf16_units)  # [] with V2C_NO_BF16=1
    assert r["precision_auto"][0] == {
        "device": "cpu",
        **{k: v for k, v in choose_precision("auto", "cpu").to_json().items() if k in ("precision", "reason")},
    }
    codecs = {c["name"]: c for c in r["codecs"]}
    assert set(codecs) == {"MJPG", "XVID", "FFV1", "VP9", "H.264"}
    assert codecs["MJPG"]["encode"] and codecs["MJPG"]["decode"]  # written and read back in a temp folder
    assert "pixel error" in codecs["MJPG"]["note"]
    assert all(c["decode"] is None for c in codecs.values() if not c["encode"])  # untried is not "no"
    assert r["taggers"]["auto"] == "spacy"


def test_codec_check_detects_a_broken_round_trip(tmp_path, monkeypatch):
    import cv2

    from v2c_data import doctor

    real = cv2.VideoCapture

    class DropsFrames:  # a decoder that loses every other frame (a real capture underneath)
        def __init__(self, path):
            self.cap, self.n = real(path), 0

        def isOpened(self):
            return self.cap.isOpened()

        def read(self):
            ok, f = self.cap.read()
            self.n += 1
            if ok and self.n % 2 == 0:
                ok, f = self.cap.read()
            return ok, f

        def release(self):
            self.cap.release()

    monkeypatch.setattr(cv2, "VideoCapture", DropsFrames)
    r = doctor.check_codecs(["FFV1"], folder=tmp_path)[0]
    assert r.encode and r.decode is False and "read back" in r.note


def test_doctor_human_output_lists_codecs_and_precision():
    p = run_cli("doctor")
    assert p.returncode == 0, p.stderr
    assert "auto precision (cpu)" in p.stdout and "MJPG" in p.stdout and "H.264" in p.stdout


# -- segment --jobs auto -------------------------------------------------------------------------
def test_segment_jobs_auto_uses_the_cores(tmp_path):
    from v2c_data.hardware import usable_cores
    from v2c_data.video.segment import resolve_jobs, segment

    s = make_synthetic(tmp_path / "raw", n_videos=3, clips_per_video=2, layouts=("flat",), max_len=12)
    r = segment(
        tmp_path / "ds", s.flat_root, annotations=s.annotation_files, fmt="iit-v2c", write_clips=True, jobs="auto"
    )
    assert r.jobs == min(usable_cores(), 3) and not r.failed_videos
    assert len(list((tmp_path / "ds" / "clips").rglob("*.avi"))) == 6
    assert resolve_jobs("auto", 0) == 1 and resolve_jobs(4, 1) == 4
    with pytest.raises(ConfigError):
        segment(tmp_path / "ds", s.flat_root, jobs=0)
    p = run_cli("segment", tmp_path / "ds", "--videos", s.flat_root, "--jobs", "none")
    assert p.returncode == 2 and "or auto" in p.stderr
