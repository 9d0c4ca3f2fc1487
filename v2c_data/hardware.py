"""What this machine can do, and the precision the toolkit picks for it.

Importing this module does not import torch (``v2c-data doctor`` and the CLI start fast);
the functions that need torch import it when called.

- :func:`cpu_info`: CPU model, the instruction-set flags that matter for the CNN and the
  trainer (AVX2, AVX-512, AVX512-BF16, AMX), cores this process may use; read from
  ``/proc/cpuinfo`` (Linux), with ``platform`` as the fallback elsewhere.
- :func:`probe_capabilities`: the facts precision choices rest on: the CPU's native
  bfloat16 matrix units (as torch reports them, ``torch.cpu.get_capabilities()``, or the
  CPU flags when torch's report is not available), and whether the CUDA GPU supports bf16.
- :func:`choose_precision`: ``auto`` → bf16 on a CPU only with native bf16 units (AMX-BF16
  or AVX512-BF16), else fp32; on CUDA bf16 where the GPU supports it, else fp16. Why is
  said in words, and an explicit precision that is likely slower here gets a warning.

Why not bf16 everywhere: without native units bf16 is emulated. Measured on a 2-core
AVX-512 CPU without AMX/AVX512-BF16, ResNet50 ran at 5.7 frames/s in fp32 and 3.4 in bf16
(0.6×); on the AMX machine of ``bench/RESULTS.md`` bf16 is 2-4× fp32.

The probe is injectable: pass ``caps=`` (a :class:`Capabilities`) to test a choice for
another machine. The environment variable ``V2C_NO_BF16=1`` makes :func:`probe_capabilities`
report no native bf16 units (whatever the CPU has): a machine with AMX then behaves, and
is tested, as a CPU without bf16 (``.ci/run`` runs the precision tests once that way).

>>> no_units = Capabilities(cpu_bf16_units=())
>>> c = choose_precision("auto", "cpu", caps=no_units)
>>> c.precision, c.warning is None
('fp32', True)
>>> choose_precision("auto", "cpu", caps=Capabilities(cpu_bf16_units=("AMX-BF16",))).precision
'bf16'
>>> choose_precision("bf16", "cpu", caps=no_units).warning.code
'precision-slower'
>>> choose_precision("auto", "cuda", caps=Capabilities(cuda_bf16=False)).precision
'fp16'
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .notices import Notice

PRECISIONS = ("fp32", "bf16", "fp16")
PRECISION_CHOICES = ("auto", *PRECISIONS)

#: cpuinfo flag -> name shown to users, for the flags that matter here (in this order).
FLAGS_THAT_MATTER: dict[str, str] = {
    "avx2": "AVX2",
    "fma": "FMA",
    "avx512f": "AVX-512",
    "avx512_vnni": "AVX512-VNNI",
    "avx512_bf16": "AVX512-BF16",
    "avx512_fp16": "AVX512-FP16",
    "amx_tile": "AMX",
    "amx_bf16": "AMX-BF16",
    "amx_fp16": "AMX-FP16",
    "asimd": "NEON",
    "sve": "SVE",
    "bf16": "ARM-BF16",
}
#: names of the CPU units that run bfloat16 matrix products natively, keyed by the
#: torch capability / cpuinfo flag that reports them.
BF16_UNITS: dict[str, str] = {"amx_bf16": "AMX-BF16", "avx512_bf16": "AVX512-BF16"}
#: set to 1 (or yes/true/on) and the probe reports no native bf16 units (a CPU without them).
NO_BF16_ENV = "V2C_NO_BF16"


def bf16_forced_off() -> bool:
    """Whether ``$V2C_NO_BF16`` tells the probe to report no native bf16 units.

    >>> import os; old = os.environ.pop(NO_BF16_ENV, None)
    >>> os.environ[NO_BF16_ENV] = "1"; bf16_forced_off()
    True
    >>> os.environ[NO_BF16_ENV] = "0"; bf16_forced_off()
    False
    >>> _ = os.environ.pop(NO_BF16_ENV) if old is None else os.environ.update({NO_BF16_ENV: old})
    """
    return os.environ.get(NO_BF16_ENV, "").strip().lower() in ("1", "yes", "true", "on")


# -- the CPU -----------------------------------------------------------------------------


@dataclass(frozen=True)
class CpuInfo:
    """The CPU as the OS reports it. ``flags``: every cpuinfo flag; ``cores``: usable by us."""

    model: str
    arch: str
    cores: int
    flags: frozenset[str] = field(default_factory=frozenset)

    @property
    def notable(self) -> list[str]:
        """The flags that matter here, as users know them (``AVX-512``, ``AMX-BF16`` …)."""
        return [name for flag, name in FLAGS_THAT_MATTER.items() if flag in self.flags]


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask, not the machine's total).

    >>> usable_cores() >= 1
    True
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def cpu_info(cpuinfo: str | os.PathLike = "/proc/cpuinfo") -> CpuInfo:
    """Read the CPU model and flags from ``cpuinfo`` (Linux); other systems get ``platform``'s.

    >>> c = cpu_info()
    >>> c.cores >= 1 and isinstance(c.model, str)
    True
    """
    model, flags = "", set()
    try:
        text = Path(cpuinfo).read_text(errors="replace")
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip().lower()
        if key in ("model name", "cpu model", "hardware") and not model:
            model = value.strip()
        elif key in ("flags", "features") and not flags:  # x86 "flags", ARM "Features"
            flags = set(value.split())
        if model and flags:
            break
    return CpuInfo(
        model or platform.processor() or platform.machine() or "unknown CPU",
        platform.machine(),
        usable_cores(),
        frozenset(flags),
    )


# -- capabilities the precision choice rests on ----------------------------------------------


@dataclass(frozen=True)
class Capabilities:
    """Facts :func:`choose_precision` decides by (what :func:`probe_capabilities` finds).

    ``cpu_bf16_units``: native bf16 units of the CPU (``("AMX-BF16", "AVX512-BF16")``, or
    empty); ``cuda_bf16``: whether the CUDA GPU supports bf16 (None: no GPU seen);
    ``source``: where the CPU facts came from.
    """

    cpu_bf16_units: tuple[str, ...] = ()
    cuda_bf16: bool | None = None
    cuda_name: str | None = None
    source: str = "given"


def _torch_cpu_caps() -> tuple[dict[str, Any], str] | None:
    """The CPU capabilities torch sees (what its kernels dispatch on), or None without torch."""
    try:
        import torch
    except ImportError:
        return None
    get = getattr(getattr(torch, "cpu", None), "get_capabilities", None)
    if get is not None:  # torch >= 2.10: a mapping of flags
        return dict(get()), "torch.cpu.get_capabilities()"
    # older torch: private probes (2.3+), beside backends.cpu.get_cpu_capability() ('AVX512')
    cpu = getattr(torch, "cpu", None)
    caps: dict[str, Any] = {}
    for key, fn in (("avx512_bf16", "_is_avx512_bf16_supported"), ("amx_bf16", "_is_amx_tile_supported")):
        f = getattr(cpu, fn, None)
        if f is not None:
            caps[key] = bool(f())
    return (caps, "torch.cpu._is_*_supported()") if caps else None


def probe_capabilities(cuda: bool = True) -> Capabilities:
    """Probe this machine: native bf16 CPU units (torch's view, else cpuinfo) and CUDA bf16.

    ``cuda=False`` skips the GPU (no CUDA initialisation). With ``$V2C_NO_BF16`` set
    (:func:`bf16_forced_off`) the CPU is reported without native bf16 units.

    >>> isinstance(probe_capabilities(cuda=False).cpu_bf16_units, tuple)
    True
    """
    got = _torch_cpu_caps()
    if got is not None:
        caps, source = got
    else:
        caps, source = {f: True for f in cpu_info().flags}, "/proc/cpuinfo"
    units = tuple(name for key, name in BF16_UNITS.items() if caps.get(key))
    if bf16_forced_off():
        units, source = (), f"{NO_BF16_ENV} is set: told to report no native bf16 units"
    cuda_bf16 = cuda_name = None
    if cuda:
        try:
            import torch

            if torch.cuda.is_available():
                cuda_bf16 = bool(torch.cuda.is_bf16_supported())
                cuda_name = torch.cuda.get_device_name(0)
        except (ImportError, RuntimeError):
            pass
    return Capabilities(units, cuda_bf16, cuda_name, source)


# -- the choice ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PrecisionChoice:
    """A resolved precision: what was asked, what runs, why, and a warning when it is slow."""

    requested: str
    precision: str
    device: str
    reason: str
    warning: Notice | None = None

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["warning"] = str(self.warning) if self.warning else None
        return d


def _cpu_reason(units: tuple[str, ...]) -> str:
    if units:
        return f"the CPU has native bf16 units ({', '.join(units)}): bf16 autocast is the fast path"
    return "the CPU has no native bf16 units (no AMX-BF16 or AVX512-BF16): bf16 would be emulated, slower than fp32"


def choose_precision(
    requested: str = "auto", device: str = "cpu", *, caps: Capabilities | None = None
) -> PrecisionChoice:
    """Resolve ``requested`` (auto, fp32, bf16, fp16) for ``device`` (cpu or cuda).

    ``caps``: the machine's facts (default: :func:`probe_capabilities`). An explicit
    precision is kept; ``warning`` says when it is likely slower here than fp32 or than the
    other reduced precision (bf16 without native units, fp16 on a CPU, bf16 on a GPU without
    it). fp32 where bf16 would be faster is not warned about (exact results are a reason to
    choose it), but ``reason`` says what auto would pick.

    >>> c = choose_precision("fp32", "cpu", caps=Capabilities(cpu_bf16_units=("AMX-BF16",)))
    >>> c.precision, c.warning, c.reason.startswith("asked for fp32 (auto would pick bf16")
    ('fp32', None, True)
    """
    if requested not in PRECISION_CHOICES:
        raise ConfigError(f"precision must be one of {', '.join(PRECISION_CHOICES)}, not {requested!r}")
    dev = str(device).split(":")[0]
    if dev not in ("cpu", "cuda"):
        raise ConfigError(f"device must be cpu or cuda, not {device!r}")
    if caps is None:
        caps = probe_capabilities(cuda=dev == "cuda")
    if dev == "cpu":
        fast = "bf16" if caps.cpu_bf16_units else "fp32"
        why = _cpu_reason(caps.cpu_bf16_units)
    else:
        name = caps.cuda_name or "the GPU"
        if caps.cuda_bf16 is False:
            fast, why = "fp16", f"{name} has no bf16 support: fp16 autocast is the fast path"
        else:
            fast, why = "bf16", f"{name} supports bf16: bf16 autocast (fp32 range, tensor cores)"
    if requested == "auto":
        return PrecisionChoice("auto", fast, dev, f"auto: {why}")
    warning = None
    if requested != fast:
        slower = _slower_note(requested, fast, dev, caps)
        if slower:
            warning = Notice(slower, code="precision-slower")
    return PrecisionChoice(requested, requested, dev, f"asked for {requested} (auto would pick {fast}: {why})", warning)


def _slower_note(requested: str, fast: str, dev: str, caps: Capabilities) -> str | None:
    """Why ``requested`` is likely slower here than ``fast``, or None when it is not."""
    if dev == "cpu":
        if requested == "fp16":
            return "fp16 on CPU is slow on most processors; bf16 (with AMX/AVX512-BF16) or fp32 is faster"
        if requested == "bf16":
            return (
                "bf16 on this CPU is likely slower than fp32: it has no native bf16 units (AMX-BF16, "
                "AVX512-BF16), so bf16 is emulated (measured 0.6x fp32 for ResNet50 on such a CPU)"
            )
        return None  # fp32 where bf16 is faster: a deliberate choice of exact results (the reason says so)
    if requested == "bf16" and fast == "fp16":
        return "this GPU has no native bf16: bf16 autocast is likely slower than fp16"
    return None  # fp32 (exact results, deliberate) or fp16 where bf16 is supported (about as fast)


# -- threads and torch build -----------------------------------------------------------------


def torch_build() -> dict[str, Any]:
    """torch's version, build (CPU or CUDA x.y), threads and CPU capability, or ``{}`` without torch."""
    try:
        import torch
    except ImportError:
        return {}
    cap = None
    with _suppress():
        cap = torch.backends.cpu.get_cpu_capability()
    return {
        "version": torch.__version__,
        "build": f"CUDA {torch.version.cuda}"
        if torch.version.cuda
        else ("ROCm " + str(torch.version.hip) if getattr(torch.version, "hip", None) else "CPU"),
        "threads": torch.get_num_threads(),
        "interop_threads": torch.get_num_interop_threads(),
        "cpu_capability": cap,
        "mkldnn": bool(torch.backends.mkldnn.is_available()),
    }


def _suppress():
    import contextlib

    return contextlib.suppress(Exception)


def gpus() -> list[dict[str, Any]]:
    """The CUDA GPUs torch sees (name, memory GiB, compute capability, bf16), or ``[]``."""
    try:
        import torch
    except ImportError:
        return []
    out = []
    with _suppress():
        if torch.cuda.is_available():
            for i in range(torch.cuda.device_count()):
                p = torch.cuda.get_device_properties(i)
                out.append(
                    {
                        "index": i,
                        "name": p.name,
                        "memory_gib": round(p.total_memory / 2**30, 1),
                        "capability": f"{p.major}.{p.minor}",
                        "bf16": bool(torch.cuda.is_bf16_supported()),
                    }
                )
    return out


def machine_summary(caps: Capabilities | None = None) -> dict[str, Any]:
    """One dict for benchmarks and records: CPU model + notable flags, cores, torch build, precisions.

    >>> sorted(machine_summary(Capabilities())) # doctest: +NORMALIZE_WHITESPACE
    ['auto_precision_cpu', 'cores', 'cpu', 'cpu_bf16_units', 'cpu_flags', 'gpus', 'torch']
    """
    caps = caps or probe_capabilities()
    c = cpu_info()
    return {
        "cpu": c.model,
        "cpu_flags": c.notable,
        "cores": c.cores,
        "cpu_bf16_units": list(caps.cpu_bf16_units),
        "torch": torch_build(),
        "gpus": gpus(),
        "auto_precision_cpu": choose_precision("auto", "cpu", caps=caps).precision,
    }


__all__ = [
    "Capabilities",
    "bf16_forced_off",
    "NO_BF16_ENV",
    "CpuInfo",
    "PrecisionChoice",
    "choose_precision",
    "cpu_info",
    "probe_capabilities",
    "torch_build",
    "gpus",
    "machine_summary",
    "usable_cores",
    "PRECISIONS",
    "PRECISION_CHOICES",
]
