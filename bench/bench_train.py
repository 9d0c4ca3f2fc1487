"""Benchmark: one training epoch of V2CNet at IIT-V2C size, against a public-style reference.

Both train the same model (paper sizes: 2048-d features, 30 frames, TCN 2048/1024/512,
FC 256, 2 × 512 LSTM; Adam, batch 16) on the same synthetic features
(:mod:`v2c_data.synthetic.features`, default 7,700 training clips × 30 × 2048 float32 =
1.9 GB in a real feature store):

- **ours**: :func:`v2c_data.model.train.train_epoch` — features copied once from the
  memory-mapped store into one array, whole-sequence RNN calls (teacher forcing, no Python
  loop over time), im2col temporal convolutions, captions padded per batch;
- **reference**: :mod:`v2c_data.model.reference` — ``LSTMCell`` stepped in a Python loop,
  per-step output layer and loss, captions padded to a global maximum, ``Conv1d`` TCN,
  clip-by-clip ``Dataset`` + ``DataLoader``.

A full epoch at paper size takes minutes on a small CPU, so by default each is timed on
``--batches`` batches (after a warm-up batch), interleaved in rounds so that machine load
hits both alike, and the epoch time is extrapolated to ``ceil(clips / 16)`` batches (the
output says so). ``--full`` times a real full epoch of ours.

    python bench/bench_train.py                         # IIT size, 24 batches each
    python bench/bench_train.py --clips 2000 --batches 10 --threads 1
    python bench/bench_train.py --device cuda --full    # see bench/gpu_train.sh

Ends with ``RESULT epoch_seconds``, ``RESULT reference_epoch_seconds`` and
``RESULT speedup`` lines.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from v2c_data.errors import ConfigError  # noqa: E402
from v2c_data.features.store import open_features  # noqa: E402
from v2c_data.model.data import load_clips  # noqa: E402
from v2c_data.model.reference import ClipFeatures, reference_from, reference_train  # noqa: E402
from v2c_data.model.train import Batches, amp_dtype, make_optimizer, resolve_device, train_epoch  # noqa: E402
from v2c_data.model.v2cnet import ModelConfig, V2CNet  # noqa: E402
from v2c_data.model.vocab import Vocab  # noqa: E402
from v2c_data.synthetic.features import make_command_dataset, write_synthetic_features  # noqa: E402


def sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=7700, help="training clips (IIT-V2C: 7,699)")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--dim", type=int, default=2048)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--rnn", choices=["lstm", "gru"], default="lstm")
    ap.add_argument("--batches", type=int, default=24, help="timed batches of each implementation")
    ap.add_argument("--rounds", type=int, default=4, help="interleaved rounds the timed batches are split into")
    ap.add_argument("--full", action="store_true", help="time a full epoch of ours (the reference stays sampled)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch CPU threads, the same for both (default 1: on a small shared machine more threads "
                         "spin against other load; 0 = torch's default)")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or auto")
    ap.add_argument("--no-amp", action="store_true", help="skip the mixed-precision variant of ours")
    ap.add_argument("--workdir", default=None, help="where the synthetic dataset goes (default: a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the workdir")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    dev = resolve_device(args.device)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="bench-train-"))
    from machine import print_machine  # bench/machine.py (bench/ is on sys.path when run as a script)

    print_machine(precision="fp32 and " + ("bf16" if dev.type == "cpu" else "autocast"), device=dev.type)
    try:
        run(args, dev, work)
    finally:
        if not args.keep and args.workdir is None:
            shutil.rmtree(work, ignore_errors=True)


def run(args: argparse.Namespace, dev: torch.device, work: Path) -> None:
    t = time.perf_counter()
    ds_root = work / "ds"
    if (ds_root / "features" / "bench" / "meta.json").exists():
        from v2c_data import Dataset
        ds = Dataset.open(ds_root)
    else:
        ds = make_command_dataset(ds_root, n_train=args.clips, n_test=10, seed=0, videos=400)
        write_synthetic_features(ds, "bench", frames=args.frames, dim=args.dim, seed=0, noise=0.5)
    store = open_features(ds, "bench")
    gb = len(store) * args.frames * args.dim * 4 / 1e9
    print(f"data: {len(store)} clips × {args.frames} × {args.dim} float32 = {gb:.2f} GB "
          f"(made in {time.perf_counter() - t:.1f}s)")

    clips, _ = load_clips(ds, "train", store)
    vocab = Vocab.build(clips.commands)
    classes = int(clips.actions.max()) + 1
    cfg = ModelConfig(feature_dim=args.dim, frames=args.frames, vocab_size=len(vocab), num_classes=classes,
                      rnn=args.rnn)
    torch.manual_seed(0)
    model = V2CNet(cfg)
    ref = reference_from(model).to(dev)
    model = model.to(dev)
    n_batches = math.ceil(len(clips) / args.batch_size)

    t = time.perf_counter()
    data = Batches.from_clips(clips, store, vocab, dev, "auto")
    load_s = time.perf_counter() - t
    print(f"ours: features {data.table.mode}, loaded once per run in {load_s:.1f}s")
    opt = make_optimizer(model, 1e-4)
    global_max = max(len(c.split()) for c in clips.commands) + 1
    ref_data = ClipFeatures(store, clips.clip_ids, clips.commands, clips.actions, vocab, max_len=global_max)
    ref_opt = torch.optim.Adam(ref.parameters(), lr=1e-4)

    # like for like: both in float32 (TF32 allowed on GPU for neither); then ours with mixed precision
    variants: dict[str, tuple] = {"ours": (None,)}
    mixed = None
    if not args.no_amp:
        # "on" refuses where the hardware has no fast mixed precision (a CPU without bf16
        # units): the bench then times fp32 only and says so, instead of ending in a traceback.
        try:
            mixed = amp_dtype(dev, "on")
        except ConfigError as e:
            print(f"mixed precision skipped: {e}")
    if mixed is not None:
        variants["ours_amp"] = (mixed,)
    scalers = {k: (torch.amp.GradScaler("cuda") if v[0] == torch.float16 else None) for k, v in variants.items()}

    def ours(name: str, k: int, epoch: int) -> float:
        sync(dev)
        t0 = time.perf_counter()
        train_epoch(model, opt, data, args.batch_size, 0, epoch, autocast_dtype=variants[name][0], scaler=scalers[name],
                    max_batches=k)
        sync(dev)
        return time.perf_counter() - t0

    def reference(k: int, seed: int) -> float:
        return reference_train(ref, ref_data, args.batch_size, seed=seed, max_batches=k, device=str(dev),
                               opt=ref_opt)[0]

    for name in variants:  # warm-up (allocations, kernel selection)
        ours(name, 1, 1000)
    reference(1, 1000)
    rounds = max(1, min(args.rounds, args.batches))
    per = [args.batches // rounds + (1 if r < args.batches % rounds else 0) for r in range(rounds)]
    tot = {name: 0.0 for name in variants}
    t_ref = 0.0
    for r, k in enumerate(per):  # interleaved, so machine load hits every variant alike
        for name in variants:
            tot[name] += ours(name, k, r + 1)
        t_ref += reference(k, r + 1)
        so_far = ", ".join(f"{n} {v:.1f}s" for n, v in tot.items())
        print(f"  round {r + 1}/{rounds}: {k} batches each; {so_far}, reference {t_ref:.1f}s so far", flush=True)
    epoch = {name: v / args.batches * n_batches for name, v in tot.items()}
    ref_epoch = t_ref / args.batches * n_batches
    how = f"extrapolated from {args.batches} timed batches of {n_batches}"
    if args.full:
        best = "ours_amp" if "ours_amp" in variants and dev.type == "cuda" else "ours"
        sync(dev)
        t0 = time.perf_counter()
        train_epoch(model, opt, data, args.batch_size, 0, 2000, autocast_dtype=variants[best][0], scaler=scalers[best])
        sync(dev)
        epoch[best] = time.perf_counter() - t0
        how = (f"{best}: one full epoch of {n_batches} batches measured; the rest extrapolated from "
               f"{args.batches} timed batches")
    per_batch = ", ".join(f"{n} {1000 * v / args.batches:.0f} ms" for n, v in tot.items())
    print(f"per batch (batch {args.batch_size}, {args.rnn}): {per_batch}, reference {1000 * t_ref / args.batches:.0f} ms")
    if "ours_amp" in variants:
        print(f"ours_amp = ours under {str(mixed).replace('torch.', '')} autocast "
              f"({'cuDNN RNNs in float32' if dev.type == 'cuda' else 'oneDNN LSTM in bfloat16'}); reference in float32")
    print(f"epoch = {n_batches} batches; {how}")
    print(f"RESULT epoch_seconds {epoch['ours']:.1f} s")
    print(f"RESULT reference_epoch_seconds {ref_epoch:.1f} s")
    print(f"RESULT speedup {ref_epoch / epoch['ours']:.2f} x")
    if "ours_amp" in variants:
        print(f"RESULT epoch_seconds_amp {epoch['ours_amp']:.1f} s")
        print(f"RESULT speedup_amp {ref_epoch / epoch['ours_amp']:.2f} x")


if __name__ == "__main__":
    main()
