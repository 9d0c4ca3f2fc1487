"""Proposals on unseen videos (issue #22): boundary P/R/F1 at tIoU >= 0.5, command BLEU-4, verb accuracy.

Builds :func:`v2c_data.synthetic.proposals.make_proposal_setup`: synthetic videos with known
clips are imported, segmented, their clips' features extracted by ResNet50 (random weights,
small input: the features keep only what a random CNN keeps) and a small V2CNet trained on
the train split. ``--held-out`` more synthetic videos, never seen, are registered with
``add_videos`` and ``propose`` runs on them three times (copies of the dataset): boundaries
by change points, by the learnt boundary model, and ``auto`` (both measured on held-out
*annotated* videos, the better kept: what the command does by default). For each:

- boundary precision / recall / F1: proposed clips matched one to one with the true clips
  at temporal IoU >= 0.5;
- command BLEU-4 and BLEU-1 (coco-caption, corpus; the synthetic commands are mostly three
  words, so BLEU-4 has few 4-grams to find and stays near 0) and verb accuracy of the matched proposals against
  the true commands; and the same for the true clips themselves (``oracle`` boundaries,
  the run's commands on the right frames), and for the most frequent training command
  (the baseline a run must beat).

Run:  python bench/bench_propose.py [--videos 8] [--held-out 4] [--clips 8] [--epochs 60]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import drop_scratch  # noqa: E402
from proposal_common import proposal_setup, results as emit  # noqa: E402

from v2c_data import Dataset  # noqa: E402
from v2c_data.model.evaluate import caption_scores  # noqa: E402
from v2c_data.model.predict import load_predictor, video_features  # noqa: E402
from v2c_data.propose import propose, segment_scores  # noqa: E402
from v2c_data.propose.boundaries import prf  # noqa: E402
from v2c_data.annotate.agree import temporal_iou  # noqa: E402
from v2c_data.synthetic.features import simple_verb  # noqa: E402
from v2c_data.video.register import add_videos  # noqa: E402


def _matched(pred: list[tuple[int, int, str]], truth: list) -> list[tuple[str, str]]:
    """(true command, proposed command) of the proposals matched to a true clip at tIoU >= 0.5."""
    pairs = sorted(((temporal_iou((p[0], p[1]), (t.start, t.end)), i, j) for i, p in enumerate(pred)
                    for j, t in enumerate(truth)), reverse=True)
    used_p, used_t, out = set(), set(), []
    for iou, i, j in pairs:
        if iou >= 0.5 and i not in used_p and j not in used_t:
            used_p.add(i), used_t.add(j)
            out.append((truth[j].command, pred[i][2]))
    return out


def _command_scores(pairs: list[tuple[str, str]]) -> tuple[float, float, float]:
    """Corpus BLEU-4, verb accuracy and BLEU-1 of (reference, prediction) pairs."""
    if not pairs:
        return 0.0, 0.0, 0.0
    refs = {str(i): [t] for i, (t, _) in enumerate(pairs)}
    preds = {str(i): p for i, (_, p) in enumerate(pairs)}
    sc = caption_scores(refs, preds, meteor=False, tokenizer="simple")
    verbs = sum(simple_verb(t) == simple_verb(p) for t, p in pairs) / len(pairs)
    return float(sc["BLEU-4"] or 0.0), float(verbs), float(sc["BLEU-1"] or 0.0)


def _evaluate(ds_root: Path, truth: dict) -> dict[str, float]:
    clips = Dataset.open(ds_root).read("clips").to_pylist()
    tp = n_pred = n_true = 0
    pairs: list[tuple[str, str]] = []
    for vid, tr in truth.items():
        pred = sorted((c["start_frame"], c["end_frame"], c["command"]) for c in clips if c["video_id"] == vid)
        s = segment_scores([(a, b) for a, b, _ in pred], [(t.start, t.end) for t in tr])
        tp, n_pred, n_true = tp + s["tp"], n_pred + s["n_pred"], n_true + s["n_true"]
        pairs += _matched(pred, tr)
    out = prf(tp, n_pred, n_true)
    out["bleu4"], out["verb_acc"], out["bleu1"] = _command_scores(pairs)
    return out


def _oracle(setup) -> tuple[float, float, float]:
    pr = load_predictor(setup.dataset / "runs" / setup.run, "last", "cpu")
    pairs = []
    for vid, tr in setup.truth.items():
        for t in tr:
            x, m = video_features(setup.held_out[vid], t.start, t.end, pr.store.meta, setup.backbone)
            pairs.append((t.command, pr(x, m)[0]))
    return _command_scores(pairs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--videos", type=int, default=8, help="annotated synthetic videos (the run trains on their train clips)")
    ap.add_argument("--held-out", type=int, default=4, help="unseen videos to propose on")
    ap.add_argument("--clips", type=int, default=8, help="clips per video")
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--input-size", type=int, default=64)
    ap.add_argument("--keep", action="store_true", help="keep the scratch folder")
    a = ap.parse_args()
    work, s = proposal_setup("bench-propose-", n_videos=a.videos, held_out=a.held_out, clips_per_video=a.clips,
                             epochs=a.epochs, input_size=a.input_size)
    add_videos(s.dataset, list(s.held_out.values()))
    results = {}
    for method in ("changepoint", "model", "auto"):
        d = work / f"ds-{method}"
        shutil.copytree(s.dataset, d)
        t = time.perf_counter()
        r = propose(d, s.run, method=method, backbone=s.backbone)
        sec = time.perf_counter() - t
        results[method] = {**_evaluate(d, s.truth), "seconds": sec, "chosen": r.detector["method"]}
        held = r.detector.get("scores", {}).get("held_out")
        shown = ", ".join(f"{k} {v['f1']:.2f}" for k, v in (held or {}).items())
        print(f"{method}: chose {r.detector['method']}, {len(r.proposed)} proposals in {sec:.1f} s"
              + (f"; held-out annotated F1 {shown}" if held else ""))
    ob, ov, o1 = _oracle(s)
    clips = Dataset.open(s.dataset).read("clips").to_pylist()
    common = Counter(c["command"] for c in clips if c["split"] == "train").most_common(1)[0][0]
    pairs = [(t.command, common) for tr in s.truth.values() for t in tr]
    baseline = _command_scores(pairs)
    for m, r in results.items():
        emit(f"propose_{m}", {**{f"boundary_{k}": (r[k], "ratio") for k in ("precision", "recall", "f1")},
                              "bleu4": (r["bleu4"], "bleu"), "bleu1": (r["bleu1"], "bleu"),
                              "verb_accuracy": (r["verb_acc"], "ratio"), "seconds": (r["seconds"], "s", 1)})
    for name, (b4, verb, b1) in (("oracle_boundaries", (ob, ov, o1)), ("most_frequent_command", baseline)):
        emit(f"propose_{name}", {"bleu4": (b4, "bleu"), "verb_accuracy": (verb, "ratio"), "bleu1": (b1, "bleu")})
    drop_scratch(work, keep=a.keep)


if __name__ == "__main__":
    main()
