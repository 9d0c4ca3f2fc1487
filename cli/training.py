"""train-baseline / evaluate / predict: thin wrappers over :mod:`v2c_data.model`.

torch is imported only when one of these commands runs, so the other commands start fast.
"""

from __future__ import annotations

import json

import click
from rich.markup import escape
from rich.table import Table

from v2c_data.constants import (
    CHECKPOINT_DEFAULT,
    INIT_STATE_CHOICES,
    METRICS,
    POOL_LAST_CHOICES,
    RNN_CHOICES,
    VAL_CHOICES,
    WORD_INPUT_CHOICES,
)
from v2c_data.errors import ConfigError

from .common import console, dataset_arg, err_console, kv_table
from .progress import json_option, progress_renderer


def _channels(value: str) -> tuple[int, ...]:
    try:
        out = tuple(int(v) for v in value.split(",") if v.strip())
    except ValueError:
        raise click.BadParameter(f"{value!r}: expected numbers separated by commas, e.g. 2048,1024,512") from None
    if not out or min(out) < 1:
        raise click.BadParameter("give at least one positive channel count")
    return out


@click.command("train-baseline")
@dataset_arg()
@click.option(
    "--features",
    required=True,
    help="Feature set under DATASET/features/ (e.g. resnet50-f8-random); a bare CNN name "
    "(resnet50) picks that CNN's only set.",
)
@click.option(
    "--recipe",
    type=click.Choice(["paper"]),
    default=None,
    help="Insist on the paper's recipe: an option set to another value is an error. Without it the "
    "defaults are the paper's anyway, and the run records where it differs.",
)
@click.option("--rnn", type=click.Choice(RNN_CHOICES), default="lstm", show_default=True, help="Recurrent unit.")
@click.option("--no-classifier", is_flag=True, help="EDNet: the translation branch alone (the paper's ablation).")
@click.option("--epochs", default=300, show_default=True, help="Epochs to train (raise it with --resume to continue).")
@click.option("--batch-size", default=16, show_default=True)
@click.option("--lr", default=1e-4, show_default=True, help="Adam learning rate.")
@click.option("--seed", default=0, show_default=True)
@click.option(
    "--run", "run_name", default=None, help="Run name under DATASET/runs/. [default: <model>-<features>-<rnn>-s<seed>]"
)
@click.option("--resume", is_flag=True, help="Continue the run from its last checkpoint.")
@click.option("--hidden", default=512, show_default=True, help="RNN units per layer.")
@click.option("--embed", default=None, type=int, help="Word-embedding size. [default: = --hidden]")
@click.option(
    "--tcn-channels", default="2048,1024,512", show_default=True, help="Filters of the temporal convolutions."
)
@click.option("--tcn-kernel", default=3, show_default=True, help="Temporal kernel size (odd).")
@click.option("--fc", default=256, show_default=True, help="Units of the classification branch's FC layer.")
@click.option(
    "--dropout", default=0.0, show_default=True, help="Dropout on features and RNN outputs (the paper: none)."
)
@click.option("--mask-frames", is_flag=True, help="Zero the padded frames' features instead of reading them as stored.")
@click.option(
    "--normalize-features",
    is_flag=True,
    help="Standardise each feature dimension with training-set statistics (not in the paper; helps "
    "features with large or shifted values, e.g. from random-weight CNNs).",
)
@click.option("--min-count", default=1, show_default=True, help="Words seen fewer times in train become <unk>.")
@click.option(
    "--val",
    type=click.Choice(VAL_CHOICES),
    default="none",
    show_default=True,
    help="Validation: none (the paper: all of train is trained on), a held-out part of train "
    "(selects best.pt; trains on less), or the test split (monitoring only).",
)
@click.option("--val-fraction", default=0.1, show_default=True, help="Share of train held out with --val holdout.")
@click.option("--checkpoint-every", default=10, show_default=True, help="Keep checkpoints/epoch-N.pt every N epochs.")
@click.option("--device", default="auto", show_default=True, help="auto, cpu, cuda or cuda:N.")
@click.option(
    "--amp",
    type=click.Choice(["auto", "on", "off"]),
    default="auto",
    show_default=True,
    help="Mixed precision: auto = bf16 on a CPU with native bf16 units (AMX-BF16/AVX512-BF16), else "
    "fp32; bf16 (or fp16) on GPU; on = bf16 on the CPU too (refused where the CPU has no native bf16 "
    "units: V2C_NO_BF16=1 makes the probe say so); off = fp32. The pick and why go to config.json.",
)
@click.option(
    "--in-memory",
    type=click.Choice(["auto", "yes", "no"]),
    default="auto",
    show_default=True,
    help="Copy the features into (GPU) memory once, or read each batch from the memory-mapped shards.",
)
@click.option("--threads", default=None, type=click.IntRange(min=1), help="CPU threads for torch. [default: torch's]")
@click.option(
    "--init-state",
    type=click.Choice(INIT_STATE_CHOICES),
    default="uniform",
    show_default=True,
    help="First hidden state of both RNN layers: drawn once from U[-0.1, 0.1] (the paper) or zeros.",
)
@click.option(
    "--word-input",
    type=click.Choice(WORD_INPUT_CHOICES),
    default="embedding",
    show_default=True,
    help="Words into the second RNN layer: a learned embedding, or fixed one-hot vectors.",
)
@click.option(
    "--pool-last",
    type=click.Choice(POOL_LAST_CHOICES),
    default="on",
    show_default=True,
    help="Max-pool after the third temporal convolution too (on) or not (off): the paper's prose "
    "and equations read differently (docs/reproduce.md).",
)
@click.option(
    "--max-words",
    default=30,
    show_default=True,
    type=click.IntRange(min=1),
    help="Cap the training commands at this many words (the paper: 30).",
)
@json_option()
def train_baseline_cmd(
    dataset,
    features,
    recipe,
    rnn,
    no_classifier,
    epochs,
    batch_size,
    lr,
    seed,
    run_name,
    resume,
    hidden,
    embed,
    tcn_channels,
    tcn_kernel,
    fc,
    dropout,
    mask_frames,
    normalize_features,
    min_count,
    val,
    val_fraction,
    checkpoint_every,
    device,
    amp,
    in_memory,
    threads,
    init_state,
    word_input,
    pool_last,
    max_words,
    as_json,
):
    """Train V2CNet (or EDNet with --no-classifier) on a feature set of DATASET.

    The defaults are the paper's recipe: all of the training split, 300 epochs, Adam lr
    1e-4, batch 16, 2 x 512 LSTM units with the first hidden state drawn from U[-0.1, 0.1],
    TCN 2048/1024/512 + FC 256, commands capped at 30 words; evaluate scores the last
    checkpoint. The run's config.json records the recipe and where it differs.
    The run goes to DATASET/runs/<name>/ (config.json, vocab.json, metrics.jsonl,
    checkpoints/last.pt, best.pt, epoch-N.pt). Needs tag-actions (action classes) and a
    split; EDNet needs only the split.

    \b
    Examples:
      v2c-data train-baseline mydata --features resnet50 --recipe paper
      v2c-data train-baseline mydata --features resnet50 --no-classifier --run ednet
      v2c-data train-baseline mydata --features resnet50 --init-state zeros --run zeros
      v2c-data train-baseline mydata --features resnet50 --epochs 400 --resume
      v2c-data train-baseline mydata --features synth --epochs 5 --hidden 64 --tcn-channels 64,64,32
    """
    from v2c_data.model.train import TrainConfig, train_baseline

    cfg = TrainConfig(
        features=features,
        run=run_name,
        rnn=rnn,
        classifier=not no_classifier,
        epochs=epochs,
        batch_size=batch_size,
        lr=lr,
        seed=seed,
        hidden=hidden,
        embed=embed,
        tcn_channels=_channels(tcn_channels),
        tcn_kernel=tcn_kernel,
        fc=fc,
        dropout=dropout,
        mask_frames=mask_frames,
        normalize=normalize_features,
        min_count=min_count,
        val=val,
        val_fraction=val_fraction,
        checkpoint_every=checkpoint_every,
        device=device,
        amp=amp,
        in_memory=in_memory,
        threads=threads,
        init_state=init_state,
        word_input=word_input,
        pool_last=pool_last == "on",
        max_words=max_words,
    )
    if recipe == "paper":
        _insist_on_paper(cfg)
    with progress_renderer(as_json, message_console=console) as show:
        r = train_baseline(dataset, cfg, resume=resume, progress=show)
    if r.note:
        console.print(r.note)
    best = f"best epoch {r.best_epoch} (val loss {r.best_val_loss:.4f})" if r.best_epoch else "no validation"
    console.print(f"[green]done[/]: {r.epochs_done} epoch(s), {best}; {escape(str(r.run_dir))}", highlight=False)


def _insist_on_paper(cfg) -> None:
    from v2c_data.model.train import recipe_of

    differs = recipe_of(cfg)["differs"]
    if differs:
        shown = ", ".join(f"--{k.replace('_', '-')} {v['run']} (paper: {v['paper']})" for k, v in differs.items())
        raise click.UsageError(f"--recipe paper, but {shown}; drop those options or --recipe")


def _paper_table(metrics: dict, title: str) -> Table:
    t = Table(title=title, title_justify="left")
    for k in METRICS:
        t.add_column(k, justify="right")
    t.add_row(*("-" if metrics.get(k) is None else f"{metrics[k]:.3f}" for k in METRICS))
    return t


@click.command("evaluate")
@dataset_arg()
@click.option("--run", "run", required=True, help="Run name under DATASET/runs/ (or a run directory).")
@click.option(
    "--split", default="test", show_default=True, help="Split to score; 'holdout' = the run's held-out training clips."
)
@click.option(
    "--checkpoint",
    default=CHECKPOINT_DEFAULT,
    show_default=True,
    help="last (the paper: the final epoch), best, auto (best.pt if any and not selected on test, "
    "else last.pt), epoch-N or a .pt path.",
)
@click.option("--beam", default=1, show_default=True, help="Beam width; 1 = greedy decoding.")
@click.option("--batch-size", default=64, show_default=True)
@click.option("--device", default="auto", show_default=True)
@click.option("--no-meteor", is_flag=True, help="Skip METEOR (a Java program; skipped anyway without Java).")
@click.option(
    "--json", "as_json", is_flag=True, help="Print the metrics as JSON on stdout, and progress as JSON lines on stderr."
)
def evaluate_cmd(dataset, run, split, checkpoint, beam, batch_size, device, no_meteor, as_json):
    """Decode a split of DATASET with a trained run and score it like the paper.

    BLEU-1..4, METEOR, ROUGE_L, CIDEr (coco-caption / pycocoevalcap) and the action
    success rate from the classification branch and from the verb of the generated
    command. Writes metrics.json, predictions.parquet and per_class.csv under
    DATASET/runs/<run>/eval/<split>-<checkpoint>-<decoding>/.

    \b
    Examples:
      v2c-data evaluate mydata --run v2cnet-resnet50-lstm-s0
      v2c-data evaluate mydata --run ednet --checkpoint last --beam 5
    """
    from v2c_data.model.evaluate import evaluate_run

    with progress_renderer(as_json) as show:
        r = evaluate_run(
            dataset,
            run,
            split=split,
            checkpoint=checkpoint,
            beam=beam,
            batch_size=batch_size,
            device=device,
            meteor=False if no_meteor else None,
            progress=show,
        )
    m = r.metrics
    if as_json:
        click.echo(json.dumps(m, indent=2, sort_keys=True))
        return
    console.print(
        _paper_table(
            m,
            f"{m['model']} on {split} ({m['clips']} clips, {m['decoding']}, "
            f"{m['checkpoint']} = epoch {m['epoch']}, recipe {m['recipe']})",
        )
    )
    if m.get("recipe_differs"):
        differs = ", ".join(f"{k} {v['run']} (paper {v['paper']})" for k, v in m["recipe_differs"].items())
        console.print(f"recipe differs from the paper's: {escape(differs)}", highlight=False)

    def pct(v):
        return "-" if v is None else f"{100 * v:.1f}%"

    console.print(
        kv_table(
            "action success rate",
            [
                ("classification branch (Table 2)", pct(m["action_success_classifier"])),
                ("verb of the generated command (Table 2)", pct(m["action_success_command"])),
                ("classification branch, verb classes only", pct(m.get("action_success_classifier_verbs"))),
                ("generated verb, verb classes only", pct(m.get("action_success_command_verbs"))),
                ("exact command match", pct(m["exact_match"])),
                ("clips with an action label", m["clips_with_action"]),
            ],
        )
    )
    if r.per_class:
        t = Table(title="per class (most frequent first)", title_justify="left")
        for c in ("action", "clips", "classifier", "command"):
            t.add_column(c, justify="left" if c == "action" else "right")
        for row in sorted(r.per_class, key=lambda x: (-x["clips"], x["action"]))[:15]:
            t.add_row(
                escape(row["action"]), str(row["clips"]), pct(row["classifier_accuracy"]), pct(row["command_accuracy"])
            )
        console.print(t)
    for n in r.notes:
        err_console.print(f"[yellow]note[/]: {escape(n)}", highlight=False)
    console.print(f"wrote {escape(str(r.out_dir))}/{{metrics.json,predictions.parquet,per_class.csv}}", highlight=False)


@click.command("predict")
@click.option(
    "--run",
    "run_dir",
    required=True,
    type=click.Path(exists=True, file_okay=False),
    help="Run directory (DATASET/runs/<name>).",
)
@click.option("--clip", default=None, help="A clip id of the run's dataset (its stored features are used).")
@click.option("--video", default=None, type=click.Path(exists=True, dir_okay=False), help="A video file.")
@click.option("--start", default=None, type=int, help="With --video: first frame (0-based, inclusive).")
@click.option("--end", default=None, type=int, help="With --video: end frame (exclusive).")
@click.option(
    "--weights", default=None, help="With --video: the CNN weights, when the features came from a weights file."
)
@click.option("--checkpoint", default=CHECKPOINT_DEFAULT, show_default=True, help="As for evaluate.")
@click.option("--beam", default=1, show_default=True)
@click.option("--top", default=5, show_default=True, type=click.IntRange(min=1), help="Action classes shown.")
@click.option("--device", default="auto", show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def predict_cmd(run_dir, clip, video, start, end, weights, checkpoint, beam, top, device, as_json):
    """Print the command and the action of one clip.

    Either a clip of the run's dataset (--clip) or frames [START, END) of a video file,
    which are sampled and fed through the same CNN as the run's features.

    \b
    Examples:
      v2c-data predict --run mydata/runs/v2cnet-resnet50-lstm-s0 --clip P03_cam01_P03_coffee_4
      v2c-data predict --run mydata/runs/v2cnet-resnet50-lstm-s0 --video demo.avi --start 0 --end 45
    """
    if clip is None and video is None:
        raise ConfigError("give --clip CLIP_ID or --video FILE --start S --end E")
    from v2c_data.model.predict import predict

    p = predict(
        run_dir,
        clip=clip,
        video=video,
        start=start,
        end=end,
        checkpoint=checkpoint,
        beam=beam,
        top=top,
        device=device,
        weights=weights,
    )
    if as_json:
        click.echo(json.dumps(p.to_json(), indent=2))
        return
    console.print(
        f"[bold]{escape(p.command) or '(empty)'}[/]  (log-prob {p.log_prob:.2f}; {escape(p.source)}, "
        f"{p.real_frames} real frames)",
        highlight=False,
    )
    if p.reference is not None:
        console.print(f"annotated: {escape(p.reference)}", highlight=False)
    console.print(f"action from the command's verb: [bold]{escape(p.command_action or '-')}[/]", highlight=False)
    if p.actions:
        t = Table(title="classification branch", title_justify="left")
        t.add_column("action")
        t.add_column("probability", justify="right")
        for a, prob in p.actions:
            t.add_row(escape(a), f"{prob:.3f}")
        console.print(t)


__all__ = ["train_baseline_cmd", "evaluate_cmd", "predict_cmd"]
