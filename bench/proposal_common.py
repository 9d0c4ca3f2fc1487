"""What the two proposal benchmarks share (bench_propose.py, bench_annotate_session.py):
the set-up (machine lines, one torch thread, a scratch folder, a trained run on synthetic
videos) and the ``RESULT`` lines.

    from proposal_common import proposal_setup, results   # bench/ is on sys.path
    work, s = proposal_setup("bench-propose-", n_videos=8, held_out=4)
    results("propose", {"auto_f1": (0.78, "ratio"), "auto_seconds": (41.2, "s", 1)})
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

from machine import print_machine

from v2c_data.synthetic.proposals import ProposalSetup, make_proposal_setup


def proposal_setup(prefix: str, subfolder: str = "", **setup: Any) -> tuple[Path, ProposalSetup]:
    """Print the machine, use one torch thread, make a scratch folder (``prefix``) and
    :func:`make_proposal_setup` in it (or in its ``subfolder``) with ``setup``; says how long that took."""
    import torch

    torch.set_num_threads(1)
    print_machine()
    work = Path(tempfile.mkdtemp(prefix=prefix))
    t0 = time.perf_counter()
    s = make_proposal_setup(work / subfolder if subfolder else work, **{"input_size": 64, "frames": 8, **setup})
    print(f"setup (videos, segment, features, training): {time.perf_counter() - t0:.1f} s")
    return work, s


def results(prefix: str, values: Mapping[str, tuple]) -> None:
    """Print ``RESULT <prefix>_<name> <value> <unit>`` for each ``name: (value, unit)`` or
    ``(value, unit, digits)`` (3 decimals unless given; a whole number as it is)."""
    for name, (value, unit, *digits) in values.items():
        shown = str(value) if isinstance(value, int) else f"{value:.{digits[0] if digits else 3}f}"
        print(f"RESULT {prefix}_{name} {shown} {unit}")
