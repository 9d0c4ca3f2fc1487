"""``v2c-data evaluate``: decode a split with a trained run and score it as the paper does.

Caption metrics are coco-caption's (pycocoevalcap): BLEU-1..4 (corpus level, the
"closest" reference length), METEOR 1.5, ROUGE_L (β = 1.2) and CIDEr (CIDEr-D, IDF from
the evaluated references). Captions are tokenized first, as coco-caption's
``COCOEvalCap`` does, with its PTBTokenizer (Stanford CoreNLP, Java); without Java the
tokenizer falls back to lower-casing, splitting on spaces and dropping the punctuation
tokens PTBTokenizer drops (identical for IIT-V2C's lower-case commands) and METEOR is
skipped with a note (it is a Java program) — never a crash.

Action success rate, as the paper's Table 2: the share of all scored clips whose action
is right, for the classification branch (its top class) and for the translation branch
(the class of the generated command's verb), against the clip's ``action`` (from
tag-actions); also over the verb classes only (``garbage`` left out). See
:mod:`v2c_data.model.success`.

Outputs, in ``runs/<name>/eval/<split>-<checkpoint>-<decoding>/``: ``metrics.json``,
``predictions.parquet`` (one row per clip) and ``per_class.csv``; the metrics are also
merged into ``runs/<name>/metrics.json`` under that tag.

>>> s = caption_scores({"a": ["righthand carry cup"]}, {"a": "righthand carry spatula"}, meteor=False,
...                    tokenizer="simple")
>>> round(s["BLEU-1"], 6), round(s["BLEU-2"], 6), round(s["ROUGE_L"], 6)
(0.666667, 0.57735, 0.666667)
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import torch

from ..actions.tag import actions_for_commands
from ..constants import CHECKPOINT_DEFAULT, METRICS, SUCCESS_TABLE2, SUCCESS_VERBS, simple_verb
from ..dataset import Dataset
from ..errors import ConfigError
from ..features.store import open_features
from ..fsutil import atomic_write_bytes, atomic_write_with
from ..progress import ProgressFn, reporter
from .data import ClipList, FeatureTable, check_store, epoch_batches, load_clips
from .success import TABLE2_DEFINITION, correct, success_rates
from .train import TrainConfig, load_run_model, recipe_of
from .v2cnet import IGNORE_ACTION, V2CNet

# the punctuation tokens coco-caption's PTBTokenizer removes
_PTB_PUNCT = {"''", "'", "``", "`", "-LRB-", "-RRB-", "-LCB-", "-RCB-", ".", "?", "!", ",", ":", "-", "--", "...", ";"}

VerbExtractor = Callable[[Sequence[str]], Sequence["str | None"]]  # commands -> verbs (None: no verb)
CommandActions = Callable[[Sequence[str]], Sequence["str | None"]]  # commands -> action class names


# -- verbs and actions -------------------------------------------------------------------
def fallback_verbs(commands: Sequence[str]) -> list[str | None]:
    """:func:`v2c_data.constants.simple_verb` of each command: the word after an agent word,
    else a bare first word; a following particle is kept (``turn on``); ``None`` for
    ``garbage`` and empty commands.

    >>> fallback_verbs(["righthand carry cup", "wait", "garbage", "lefthand turn on tap", ""])
    ['carry', 'wait', None, 'turn on', None]
    """
    return [simple_verb(c) for c in commands]


def command_action_resolver(ds: Dataset, verb_extractor: VerbExtractor | None = None) -> tuple[CommandActions, str]:
    """How generated commands get their action class, and a description of it.

    - ``verb_extractor`` given: its verbs, mapped to classes by :func:`verbs_to_actions`;
    - else, for a dataset tagged by ``tag-actions``: its own rules
      (:func:`v2c_data.actions.tag.actions_for_commands`: the same tagger, particle policy
      and overrides as the dataset's labels);
    - else (e.g. actions filled in by hand): :func:`fallback_verbs` + :func:`verbs_to_actions`.
    """
    rows = ds.read("actions").select(["name", "verb", "kind"]).to_pylist()
    if verb_extractor is not None:
        name = getattr(verb_extractor, "__name__", "custom verb extractor")
        return (lambda cmds: verbs_to_actions(list(verb_extractor(cmds)), rows)), name
    if ds.meta.get("tagging"):
        return (
            lambda cmds: list(actions_for_commands(ds, cmds))
        ), "v2c_data.actions.tag.actions_for_commands (the dataset's tag-actions rules)"
    return (
        lambda cmds: verbs_to_actions(fallback_verbs(cmds), rows)
    ), "fallback: the word after the agent word (v2c_data.model.evaluate.fallback_verbs)"


def verbs_to_actions(verbs: Sequence[str | None], classes: Sequence[Mapping[str, Any]]) -> list[str | None]:
    """Map verbs to action class names with the ``actions`` table rows (name, verb, kind).

    Exact verb first, then the verb without its particle; no verb → the garbage class
    (when there is one); a verb of no class → None (a failure).

    >>> rows = [{"name": "carry", "verb": "carry", "kind": "verb"}, {"name": "garbage", "verb": None, "kind": "garbage"}]
    >>> verbs_to_actions(["carry", "carry over", None, "fly"], rows)
    ['carry', 'carry', 'garbage', None]
    """
    by_verb = {r["verb"]: r["name"] for r in classes if r.get("verb")}
    garbage = next((r["name"] for r in classes if r.get("kind") == "garbage"), None)
    out: list[str | None] = []
    for v in verbs:
        if not v:
            out.append(garbage)
        elif v in by_verb:
            out.append(by_verb[v])
        else:
            out.append(by_verb.get(v.split()[0]))
    return out


# -- caption metrics ------------------------------------------------------------------------
def java_available() -> bool:
    return shutil.which("java") is not None


def simple_tokenize(caption: str) -> str:
    """PTBTokenizer's result for plain word captions: lower case, punctuation split off and dropped."""
    s = re.sub(r"([.,!?;:()\[\]{}\"`])", r" \1 ", caption.lower())
    return " ".join(t for t in s.split() if t not in _PTB_PUNCT and t not in '()[]{}"')


def tokenize(captions: Mapping[str, Sequence[str]], tokenizer: str = "auto") -> tuple[dict[str, list[str]], str]:
    """Tokenize ``{id: [captions]}`` like coco-caption; returns the result and the tokenizer used."""
    if tokenizer not in ("auto", "ptb", "simple"):
        raise ConfigError(f"tokenizer must be auto, ptb or simple, not {tokenizer!r}")
    if tokenizer == "ptb" or (tokenizer == "auto" and java_available()):
        if not java_available():
            raise ConfigError("the PTB tokenizer needs Java (install a JRE, or use tokenizer 'simple')")
        keys = [(k, i) for k, v in captions.items() for i in range(len(v))]
        flat = [captions[k][i] for k, i in keys]
        toks = ptb_tokenize(flat)
        out: dict[str, list[str]] = {k: [""] * len(v) for k, v in captions.items()}
        for (k, i), t in zip(keys, toks):
            out[k][i] = t
        return out, "ptb"
    return {k: [simple_tokenize(c) for c in v] for k, v in captions.items()}, "simple"


def ptb_tokenize(sentences: Sequence[str]) -> list[str]:
    """coco-caption's tokenization: Stanford PTBTokenizer (``-preserveLines -lowerCase``),
    then its punctuation tokens dropped. The same Java program and flags as
    ``pycocoevalcap.tokenizer.PTBTokenizer``, run on a temporary file outside the package
    folder, with its chatter discarded; empty sentences stay empty without a round trip.
    """
    import subprocess
    import tempfile

    from pycocoevalcap.tokenizer import ptbtokenizer as ptb

    jar = Path(ptb.__file__).with_name(ptb.STANFORD_CORENLP_3_4_1_JAR)
    live = [i for i, s in enumerate(sentences) if s.strip()]
    out = [""] * len(sentences)
    if not live:
        return out
    text = "\n".join(sentences[i].replace("\n", " ") for i in live)
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "captions.txt"
        f.write_text(text, encoding="utf-8")
        r = subprocess.run(
            ["java", "-cp", str(jar), "edu.stanford.nlp.process.PTBTokenizer", "-preserveLines", "-lowerCase", str(f)],
            capture_output=True,
            check=False,
        )
    lines = r.stdout.decode("utf-8").split("\n")
    if r.returncode != 0 or len(lines) < len(live):
        raise ConfigError(f"PTBTokenizer failed (exit {r.returncode}): {r.stderr.decode(errors='replace')[-300:]}")
    for i, line in zip(live, lines):
        out[i] = " ".join(w for w in line.rstrip().split(" ") if w and w not in ptb.PUNCTUATIONS)
    return out


def caption_scores(
    references: Mapping[str, Sequence[str]],
    predictions: Mapping[str, str],
    meteor: bool | None = None,
    tokenizer: str = "auto",
    notes: list[str] | None = None,
) -> dict[str, float | None]:
    """coco-caption scores of ``predictions`` (one per id) against ``references`` (a list per id).

    ``meteor``: None = when Java is available; METEOR is None (and a note is added to
    ``notes``) when it cannot run. Keys: :data:`METRICS`.
    """
    from pycocoevalcap.bleu.bleu import Bleu
    from pycocoevalcap.cider.cider import Cider
    from pycocoevalcap.rouge.rouge import Rouge

    notes = notes if notes is not None else []
    if set(references) != set(predictions):
        raise ConfigError("references and predictions must have the same ids")
    if not references:
        raise ConfigError("nothing to score (no clips)")
    ids = sorted(references)
    both = {**{f"r|{k}": list(references[k]) for k in ids}, **{f"p|{k}": [predictions[k]] for k in ids}}
    tok, used = tokenize(both, tokenizer)
    gts = {k: tok[f"r|{k}"] for k in ids}
    res = {k: tok[f"p|{k}"] for k in ids}
    if used == "simple":
        notes.append("tokenized with the simple rule (no Java for PTBTokenizer)")
    out: dict[str, float | None] = {}
    with contextlib.redirect_stdout(io.StringIO()):
        bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    for i, b in enumerate(bleu):
        out[f"BLEU-{i + 1}"] = float(b)
    out["METEOR"] = None
    if meteor is None:
        meteor = java_available()
        if not meteor:
            notes.append("METEOR skipped: no 'java' on PATH (METEOR 1.5 is a Java program)")
    if meteor:
        out["METEOR"] = _meteor(gts, res, notes)
    out["ROUGE_L"] = float(Rouge().compute_score(gts, res)[0])
    out["CIDEr"] = float(Cider().compute_score(gts, res)[0])
    return {k: out[k] for k in METRICS}


def _meteor(gts: dict[str, list[str]], res: dict[str, list[str]], notes: list[str]) -> float | None:
    from pycocoevalcap.meteor.meteor import Meteor

    try:
        m = Meteor()  # starts the Java process; its __del__ stops it
        return float(m.compute_score(gts, res)[0])
    except (OSError, ValueError) as e:
        notes.append(f"METEOR failed ({type(e).__name__}: {e}); reported as null")
        return None


def paper_row(metrics: Mapping[str, float | None]) -> str:
    """The metrics laid out like a row of the paper's Table 1.

    >>> paper_row({"BLEU-1": .5, "BLEU-2": .4, "BLEU-3": .3, "BLEU-4": .2, "METEOR": None, "ROUGE_L": .4, "CIDEr": 1.6})
    'BLEU-1 0.500  BLEU-2 0.400  BLEU-3 0.300  BLEU-4 0.200  METEOR -  ROUGE_L 0.400  CIDEr 1.600'
    """
    return "  ".join(f"{k} {'-' if metrics.get(k) is None else f'{metrics[k]:.3f}'}" for k in METRICS)


# -- decoding a split -------------------------------------------------------------------------
@torch.no_grad()
def decode_clips(
    model: V2CNet, vocab, table: FeatureTable, max_len: int, beam: int = 1, batch_size: int = 64
) -> tuple[list[str], np.ndarray, np.ndarray | None]:
    """Commands (greedy, or beam search with ``beam`` > 1), their log-probs, action probabilities."""
    cmds: list[str] = []
    scores, probs = [], []
    for idx in epoch_batches(len(table), batch_size, 0, 0, shuffle=False):
        x, m = table.batch(idx)
        tokens, sc = model.greedy(x, m, max_len) if beam == 1 else model.beam_search(x, m, max_len, beam)
        cmds.extend(vocab.decode(t) for t in tokens.cpu().tolist())
        scores.append(sc.float().cpu().numpy())
        p = model.classify(x, m)
        if p is not None:
            probs.append(p.float().cpu().numpy())
    return cmds, np.concatenate(scores) if scores else np.zeros(0), (np.concatenate(probs) if probs else None)


@dataclass
class EvalResult:
    metrics: dict[str, Any]
    out_dir: Path
    per_class: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _resolve_run(ds: Dataset, run: str | os.PathLike) -> Path:
    """``DS/runs/NAME`` first, else a run folder's path (:meth:`Dataset.run_dir`)."""
    return ds.run_dir(run)


def _trained_clips(run_dir: Path) -> set[str] | None:
    p = run_dir / "train_clips.json"
    if not p.exists():
        return None
    try:
        return set(json.loads(p.read_text())["clip_ids"])
    except (ValueError, KeyError, TypeError):
        raise ConfigError(f"{p}: damaged; it lists the clips the run trained on") from None


def _scored_clips(
    ds: Dataset, run_dir: Path, conf: dict[str, Any], store: Any, split: str
) -> tuple[ClipList, list[str]]:
    """The clips to score (``holdout``: the run's held-out training clips) and notes about them."""
    if split == "holdout":
        hp = run_dir / "holdout.json"
        if not hp.exists():
            raise ConfigError(f"{run_dir}: the run has no held-out clips (trained with --val test/none)")
        held = set(json.loads(hp.read_text())["clip_ids"])
        clips, missing = load_clips(ds, conf["train"].get("train_split", "train"), store)
        clips = clips.subset(np.array([i for i, c in enumerate(clips.clip_ids) if c in held], dtype=np.int64))
    else:
        clips, missing = load_clips(ds, split, store)
    if not len(clips):
        raise ConfigError(f"{ds.root}: no '{split}' clips with features in features/{store.dir.name}")
    notes: list[str] = []
    if conf.get("features", {}).get("weights") != store.meta.get("weights"):
        notes.append(
            f"WARNING: features/{store.dir.name} was made with other CNN weights than the run was "
            "trained on (re-extracted since?)"
        )
    trained_on = _trained_clips(run_dir)
    overlap = len(trained_on.intersection(clips.clip_ids)) if trained_on is not None else 0
    if overlap:
        notes.append(
            f"WARNING: {overlap} of the {len(clips)} scored clips were trained on (the split changed "
            "since training?); these scores are not held-out results"
        )
    if missing:
        notes.append(f"{len(missing)} '{split}' clip(s) have no features and are not scored")
    return clips, notes


@dataclass
class ActionScores:
    """Per clip: the classifier's class (None for EDNet), the generated command's class, both verdicts."""

    classifier: list[str | None] | None
    command: list[str | None]
    classifier_ok: np.ndarray
    command_ok: np.ndarray
    labelled: np.ndarray


def _score_actions(
    clips: ClipList,
    preds: list[str],
    probs: np.ndarray | None,
    classes: list[str],
    resolve: CommandActions,
    resolver_name: str,
    notes: list[str],
) -> ActionScores:
    cmd_actions = list(resolve(preds))
    if len(cmd_actions) != len(preds):
        raise ConfigError(f"{resolver_name} returned {len(cmd_actions)} actions for {len(preds)} commands")
    cls_pred: list[str | None] | None = None
    if probs is not None:
        # By name, not id: tag-actions may have been rerun since training and renumbered.
        cls_pred = [classes[i] if i < len(classes) else None for i in probs.argmax(1)]
        if not {a for a in clips.action_names if a is not None} <= set(classes):
            notes.append(
                "the split has action classes the run was not trained on (tag-actions changed?); "
                "those clips count as failures for the classifier"
            )
    truth = clips.action_names
    cls_ok = np.array(correct(truth, cls_pred) if cls_pred is not None else [False] * len(truth), dtype=bool)
    return ActionScores(
        cls_pred,
        cmd_actions,
        cls_ok,
        np.array(correct(truth, cmd_actions), dtype=bool),
        np.array([a is not None for a in truth], dtype=bool),
    )


def _per_class(clips: ClipList, acts: ActionScores) -> list[dict[str, Any]]:
    out = []
    for name in sorted({a for a in clips.action_names if a is not None}):
        sel = np.array([a == name for a in clips.action_names])
        out.append(
            {
                "action": name,
                "clips": int(sel.sum()),
                "classifier_accuracy": float(acts.classifier_ok[sel].mean()) if acts.classifier is not None else None,
                "command_accuracy": float(acts.command_ok[sel].mean()),
            }
        )
    return out


def _write_outputs(
    run_dir: Path,
    tag: str,
    clips: ClipList,
    decoded: tuple[list[str], np.ndarray, np.ndarray | None],
    acts: ActionScores,
    metrics: dict[str, Any],
    per_class: list[dict[str, Any]],
    split: str,
) -> Path:
    """predictions.parquet, per_class.csv, metrics.json, and the run's metrics.json summary."""
    out_dir = run_dir / "eval" / tag
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_predictions(out_dir / "predictions.parquet", clips, decoded, acts, split=split)
    pc = pa.table(
        {
            "action": pa.array([r["action"] for r in per_class], pa.string()),
            "clips": pa.array([r["clips"] for r in per_class], pa.int64()),
            "classifier_accuracy": pa.array([r["classifier_accuracy"] for r in per_class], pa.float64()),
            "command_accuracy": pa.array([r["command_accuracy"] for r in per_class], pa.float64()),
        }
    )
    atomic_write_with(out_dir / "per_class.csv", lambda p: pacsv.write_csv(pc, p), suffix=".csv")
    atomic_write_bytes(out_dir / "metrics.json", (json.dumps(metrics, indent=2, sort_keys=True) + "\n").encode())
    summary_path = run_dir / "metrics.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    summary[tag] = {k: v for k, v in metrics.items() if k != "notes"}
    atomic_write_bytes(summary_path, (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode())
    return out_dir


def _run_recipe(conf: dict[str, Any]) -> dict[str, Any]:
    """The recipe recorded in the run, or (a run made before recipes were recorded) rebuilt from it."""
    if conf.get("recipe"):
        return conf["recipe"]
    return recipe_of(TrainConfig.from_json(conf["train"]))


def evaluate_run(
    dataset: Dataset | str | os.PathLike,
    run: str | os.PathLike,
    split: str = "test",
    *,
    checkpoint: str = CHECKPOINT_DEFAULT,
    beam: int = 1,
    batch_size: int = 64,
    device: str = "auto",
    verb_extractor: VerbExtractor | None = None,
    meteor: bool | None = None,
    tokenizer: str = "auto",
    progress: ProgressFn | None = None,
) -> EvalResult:
    """Decode ``split`` with the run's checkpoint and write metrics, predictions, per-class table.

    ``progress`` gets :class:`~v2c_data.progress.ProgressEvent` values: four steps (decode,
    caption metrics, action success, write).

    ``run``: a run name under ``runs/`` or a run directory. ``split``: a split name, or
    ``holdout`` for the run's held-out training clips. ``checkpoint``: ``last`` (the
    default, as the paper reports its final epoch), ``best``, ``auto`` (best when there is
    one not selected on the test split), ``epoch-N`` or a path. ``verb_extractor`` maps
    commands to verbs (default: the dataset's tag-actions rules, see
    :func:`command_action_resolver`). The metrics name the checkpoint and the run's recipe.
    """
    ds = Dataset.coerce(dataset)
    run_dir = _resolve_run(ds, run)
    model, conf, vocab, ckpt = load_run_model(run_dir, checkpoint, device)
    dev = next(model.parameters()).device
    store = open_features(ds, conf["train"]["features"])
    check_store(store, model.cfg.frames, model.cfg.feature_dim)
    clips, notes = _scored_clips(ds, run_dir, conf, store, split)
    report = reporter("evaluate", progress, unit="steps")
    report.start(4)
    table = FeatureTable(store, clips.clip_ids, "auto", dev)
    decoded = decode_clips(model, vocab, table, int(conf["max_len"]), beam, batch_size)
    preds = decoded[0]
    report.advance(item="decode", metrics={"clips": len(clips)})
    refs = {c: [cmd] for c, cmd in zip(clips.clip_ids, clips.commands)}
    metrics: dict[str, Any] = dict(caption_scores(refs, dict(zip(clips.clip_ids, preds)), meteor, tokenizer, notes))
    report.advance(item="caption metrics")

    resolve, resolver_name = command_action_resolver(ds, verb_extractor)
    acts = _score_actions(clips, preds, decoded[2], conf.get("classes") or [], resolve, resolver_name, notes)
    metrics.update(success_rates(clips.action_names, classifier=acts.classifier, command=acts.command))
    n_lab = int(acts.labelled.sum())
    if not n_lab:
        notes.append("no clip of the split has an action label (run tag-actions): no action success rate")
    ckpt_name = Path(ckpt["path"]).stem
    tag = f"{split}-{ckpt_name}-{'greedy' if beam == 1 else f'beam{beam}'}"
    recipe = _run_recipe(conf)
    metrics.update(
        {
            "split": split,
            "clips": len(clips),
            "clips_with_action": n_lab,
            "model": model.cfg.name,
            "checkpoint": Path(ckpt["path"]).name,
            "epoch": int(ckpt["epoch"]),
            "recipe": recipe["name"],
            "recipe_differs": recipe["differs"],
            "action_success_definition": TABLE2_DEFINITION,
            "decoding": "greedy" if beam == 1 else f"beam search, beam {beam}",
            "command_action_rule": resolver_name,
            "exact_match": float(np.mean([p == r for p, r in zip(preds, clips.commands)])),
            "notes": notes,
        }
    )
    if not n_lab:
        for k in (*SUCCESS_TABLE2, *SUCCESS_VERBS):
            metrics[k] = None
    report.advance(item="action success")
    per_class = _per_class(clips, acts)
    out_dir = _write_outputs(run_dir, tag, clips, decoded, acts, metrics, per_class, split)
    report.advance(item="write")
    report.finish()
    return EvalResult(metrics, out_dir, per_class, notes)


def _write_predictions(
    path: Path,
    clips: ClipList,
    decoded: tuple[list[str], np.ndarray, np.ndarray | None],
    acts: ActionScores,
    *,
    split: str,
) -> None:
    preds, scores, probs = decoded
    n = len(clips)
    cls_pred = acts.classifier if acts.classifier is not None else [None] * n
    cols = {
        "clip_id": pa.array(clips.clip_ids, pa.string()),
        "split": pa.array([split] * n, pa.string()),
        "reference": pa.array(clips.commands, pa.string()),
        "prediction": pa.array(preds, pa.string()),
        "log_prob": pa.array(scores.astype(np.float32), pa.float32()),
        "exact_match": pa.array([p == r for p, r in zip(preds, clips.commands)], pa.bool_()),
        "action": pa.array(clips.action_names, pa.string()),
        "action_id": pa.array([None if a == IGNORE_ACTION else int(a) for a in clips.actions], pa.int32()),
        "predicted_action": pa.array(cls_pred, pa.string()),
        "predicted_action_id": pa.array(
            [None] * n if probs is None else probs.argmax(1).astype(np.int32).tolist(), pa.int32()
        ),
        "predicted_action_prob": pa.array(
            [None] * n if probs is None else probs.max(1).astype(np.float32).tolist(), pa.float32()
        ),
        "action_probs": pa.array(
            [None] * n if probs is None else [list(map(float, r)) for r in probs], pa.list_(pa.float32())
        ),
        "command_action": pa.array(acts.command, pa.string()),
        "classifier_correct": pa.array(
            [bool(c) if lab and probs is not None else None for c, lab in zip(acts.classifier_ok, acts.labelled)],
            pa.bool_(),
        ),
        "command_correct": pa.array(
            [bool(c) if lab else None for c, lab in zip(acts.command_ok, acts.labelled)], pa.bool_()
        ),
    }
    t = pa.table(cols)
    atomic_write_with(path, lambda p: pq.write_table(t, p, compression="zstd"), suffix=".parquet")


def most_frequent_baseline(
    train_commands: Sequence[str],
    references: Mapping[str, Sequence[str]],
    meteor: bool | None = False,
    tokenizer: str = "simple",
) -> dict[str, float | None]:
    """Scores of predicting the most frequent training command for every clip (a floor)."""
    vals, counts = np.unique(np.asarray(list(train_commands)), return_counts=True)
    best = str(vals[counts.argmax()])
    return caption_scores(references, {k: best for k in references}, meteor, tokenizer)
