"""The run's command beside the annotated one, and the ``disagreement`` queue.

For every clip that exists (and that no run proposed) whose features the run's feature
set holds, :func:`compare_run` asks the run for a command (``predict``'s code path) and
records, in ``runs/<run>/disagreement.parquet``: the annotated and the run's command and
action, whether their actions differ, the sentence BLEU-4 of the run's command against the
annotated one, and the classifier's probability of the annotated action. The queue
(:func:`disagreement_queue`) lists the clips where model and annotation disagree most:
a different action (verb) first, then low BLEU-4, then low classifier confidence; that is
where annotation errors hide. A clip edited since the comparison is marked ``stale``.
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..annotations.proposed import proposed_ids
from ..annotate.versions import current_version
from ..dataset import Dataset
from ..errors import ConfigError
from ..fsutil import atomic_write_with
from ..ids import id_problem
from ..constants import CHECKPOINT_DEFAULT
from .runs import run_dir_for

if TYPE_CHECKING:  # the model code (torch) is imported by compare_run alone: the review server needs none
    from ..model.predict import Predictor

FILE = "disagreement.parquet"


def sentence_bleu4(references: list[str], predictions: list[str]) -> list[float]:
    """BLEU-4 of each prediction against its one reference (coco-caption's BLEU, per sentence).

    >>> [round(b, 3) for b in sentence_bleu4(["a b c d", "a b c d"], ["a b c d", "x y z w"])]
    [1.0, 0.0]
    """
    from pycocoevalcap.bleu.bleu import Bleu

    if not references:
        return []
    gts = {str(i): [r] for i, r in enumerate(references)}
    res = {str(i): [p or "<empty>"] for i, p in enumerate(predictions)}
    with contextlib.redirect_stdout(io.StringIO()):
        _, per = Bleu(4).compute_score(gts, res, verbose=0)
    return [float(max(0.0, b)) for b in per[3]]


def _rows(ds: Dataset, pr: Predictor) -> list[dict[str, Any]]:
    proposed = proposed_ids(ds)
    cols = ["clip_id", "video_id", "start_frame", "end_frame", "command", "action"]
    clips = [
        c
        for c in ds.read("clips").select(cols).to_pylist()
        if c["clip_id"] not in proposed and c["clip_id"] in pr.store
    ]
    classes = list(pr.conf.get("classes") or [])
    out = []
    for c in clips:
        feats, mask = pr.store.get(c["clip_id"])
        command, _, action, actions = pr(feats, mask, top=max(1, len(classes)))
        probs = dict(actions)
        annotated = list(pr.resolve_action([c["command"]]))[0] if c["action"] is None else c["action"]
        out.append(
            {
                **c,
                "action": annotated,
                "model_command": command,
                "model_action": action,
                "action_differs": annotated != action,
                "confidence": float(probs.get(annotated, 0.0)) if probs else None,
            }
        )
    for r, b in zip(out, sentence_bleu4([r["command"] for r in out], [r["model_command"] for r in out])):
        r["bleu4"] = 1.0 if r["command"] == r["model_command"] else b  # BLEU-4 of a short exact match is ~0
    return out


_SCHEMA = pa.schema(
    [
        ("clip_id", pa.string()),
        ("video_id", pa.string()),
        ("start_frame", pa.int64()),
        ("end_frame", pa.int64()),
        ("command", pa.string()),
        ("action", pa.string()),
        ("model_command", pa.string()),
        ("model_action", pa.string()),
        ("action_differs", pa.bool_()),
        ("bleu4", pa.float64()),
        ("confidence", pa.float64()),
        ("version", pa.int64()),
    ]
)


def compare_run(
    dataset: Dataset | str | os.PathLike,
    run: str | os.PathLike,
    *,
    checkpoint: str = CHECKPOINT_DEFAULT,
    device: str = "cpu",
) -> Path:
    """Write ``runs/<run>/disagreement.parquet`` for the dataset's clips as they are now; returns its path."""
    ds = Dataset.coerce(dataset)
    from ..model.predict import load_predictor
    from .run import check_run

    rdir = run_dir_for(ds, run)
    pr = load_predictor(rdir, checkpoint, device)
    check_run(ds, pr, rdir.name)
    v = current_version(ds)
    rows = [{**r, "version": v} for r in _rows(ds, pr)]
    table = pa.Table.from_pylist(rows, schema=_SCHEMA)
    path = rdir / FILE
    atomic_write_with(path, lambda tmp: pq.write_table(table, tmp), suffix=".parquet")
    return path


def rank_disagreement(items: list[dict[str, Any]], commands: Mapping[str, str]) -> list[dict[str, Any]]:
    """The compared clips that still exist (``commands``: clip id -> its command now), most
    disagreement first; ``stale``: edited since the comparison.

    >>> rows = [{"clip_id": "a", "command": "x", "action_differs": False, "bleu4": 0.2, "confidence": 0.9},
    ...         {"clip_id": "b", "command": "y", "action_differs": True, "bleu4": 0.8, "confidence": 0.5}]
    >>> [(r["clip_id"], r["stale"]) for r in rank_disagreement(rows, {"a": "x", "b": "z"})]
    [('b', True), ('a', False)]
    """
    out = [{**it, "stale": commands.get(it["clip_id"]) != it["command"]} for it in items if it["clip_id"] in commands]
    out.sort(key=disagreement_key)
    return out


def disagreement_key(item: Mapping[str, Any]) -> tuple:
    """How a compared clip ranks: a different action first, then low BLEU-4, then low confidence."""
    conf = item["confidence"]
    return (not item["action_differs"], item["bleu4"], conf if conf is not None else np.inf, item["clip_id"])


def comparison_path(dataset: Dataset | str | os.PathLike, run: str | os.PathLike) -> Path:
    """Where ``propose`` kept its comparison of ``run`` (a name under ``DS/runs/``, or a run
    folder) with the clips; ConfigError when there is none yet."""
    ds = Dataset.coerce(dataset)
    if id_problem(str(run)) is None and (ds.root / "runs" / str(run) / FILE).is_file():
        return ds.root / "runs" / str(run) / FILE  # the comparison outlives the run's checkpoints
    rdir = run_dir_for(ds, run)
    path = rdir / FILE
    if not path.exists():
        raise ConfigError(f"{rdir}: no comparison of run {rdir.name} with the clips yet; run propose with it first")
    return path


def compared_runs(dataset: Dataset | str | os.PathLike) -> list[str]:
    """The runs under ``DS/runs/`` that ``propose`` compared with the clips (a ``disagreement`` queue each)."""
    return sorted(p.parent.name for p in (Dataset.coerce(dataset).root / "runs").glob(f"*/{FILE}"))


def disagreement_queue(
    dataset: Dataset | str | os.PathLike, run: str | os.PathLike, limit: int | None = None
) -> list[dict[str, Any]]:
    """Clips ordered by disagreement (see the module docs); ``stale``: edited since the comparison."""
    ds = Dataset.coerce(dataset)
    items = pq.read_table(comparison_path(ds, run)).to_pylist()
    now = {c["clip_id"]: c["command"] for c in ds.read("clips").select(["clip_id", "command"]).to_pylist()}
    items = rank_disagreement(items, now)
    return items[:limit] if limit is not None else items


__all__ = [
    "compare_run",
    "disagreement_queue",
    "rank_disagreement",
    "disagreement_key",
    "comparison_path",
    "compared_runs",
    "sentence_bleu4",
    "FILE",
]
