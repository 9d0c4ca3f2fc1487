"""extract-features on Ray: decode tasks per video, the CNN in an actor pool, the store here.

The same three steps as the local runner, as one streaming Ray Data pipeline::

    from_items(one row per planned video [+ one for the padding frame])
      → flat_map(decode_rows)       CPU tasks, one per video (``decode_workers`` at once):
                                    decode_video(), chunks of <= batch_size uint8 frames
      → map_batches(_CnnActor)      actor pool (``cnn_workers`` actors, one GPU each when the
                                    cluster has GPUs, else CPU): FrameEncoder on one chunk
                                    per call, at most 2 chunks queued per actor
      → iter_rows() here            per-frame pooled features (float32, never frames)
                                    → ClipAssembler → the feature store

Ray does not keep row order, so every row carries its video number and frame position;
the assembler puts features where they belong and ignores a second copy (a retried task).
Only this process writes the store, shard by shard, so a killed driver loses at most the
unflushed clips and a rerun computes only what is missing. A killed decode task is rerun
by Ray (tasks retry on worker death); a killed CNN actor is restarted and its calls
retried (Ray Data's actor pools use ``max_restarts=-1``, ``max_task_retries=-1``).
Exceptions raised by our own code are not retried: a bug stops the run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ..errors import FeatureError, V2CError
from ..features.assemble import ClipAssembler
from ..features.decode import VideoEnd
from ..features.encode import FrameEncoder, ModelSource
from ..features.plan import ExtractPlan
from .ray_decode import PAD_VIDEO, decode_rows
from .ray_session import cluster_cpus, cluster_gpus, ensure_ray

#: Rows the CNN pool may hold per actor beyond the one it runs (bounds frames in flight).
IN_FLIGHT_PER_ACTOR = 2
#: Largest block a decode task emits: a few chunks, so the CNN starts on a video early.
BLOCK_BYTES = 16 * 1024 * 1024


class _CnnActor:
    """The CNN step in a Ray actor: builds the backbone once, runs one chunk per call."""

    def __init__(self, model: ModelSource, device: str, precision: str, threads: int):
        self.threads = threads
        self.encoder = FrameEncoder(model.build(), torch.device(device), precision)

    def __call__(self, batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        # As many torch threads as the local runner uses. Set here, not in __init__: the OpenMP
        # thread count belongs to the calling thread, and Ray may call from another one (where
        # its OMP_NUM_THREADS=1 would otherwise hold).
        if torch.get_num_threads() != self.threads:
            torch.set_num_threads(self.threads)
        if len(batch["video"]) != 1:
            raise AssertionError("the CNN pool expects one chunk per call (batch_size=1)")
        frames = np.asarray(batch["frames"][0])
        if len(frames):
            # Ray hands out read-only views of its object store; torch wants writable memory.
            feats = self.encoder.encode([np.require(frames, np.uint8, ["C", "W"])])
        else:  # an end-of-video row: nothing to compute
            feats = np.zeros((0, self.encoder.b.dim), np.float32)
        out = {k: batch[k] for k in ("video", "start", "end", "decoded", "delivered", "error")}
        out["feats"] = feats[None]
        return out


class RayExtraction:
    """Runs a planned extraction on Ray and feeds the results to ``assembler`` (see the module docs)."""

    def __init__(
        self,
        plan: ExtractPlan,
        assembler: ClipAssembler,
        model: ModelSource,
        *,
        device: torch.device,
        precision: str,
        batch_size: int,
        mean_bgr: tuple[int, int, int],
        decode_workers: int | None = None,
        cnn_workers: int | None = None,
        threads: int | None = None,
    ):
        self.plan, self.asm, self.model = plan, assembler, model
        self.device, self.precision, self.batch_size, self.mean_bgr = device, precision, batch_size, mean_bgr
        self.decode_workers, self.cnn_workers = decode_workers, cnn_workers
        self.threads = threads or torch.get_num_threads()
        for n, what in ((decode_workers, "decode workers"), (cnn_workers, "CNN workers")):
            if n is not None and n < 1:
                raise FeatureError(f"{what} must be at least 1")

    def run(self) -> None:
        ray = ensure_ray()
        ctx = ray.data.DataContext.get_current()
        old_block = ctx.target_max_block_size
        ctx.target_max_block_size = BLOCK_BYTES
        try:
            for row in self._dataset(ray).iter_rows():
                self._receive(row)
        except Exception as e:
            user = _user_error(e)
            if user is not None:
                raise user from None
            raise
        finally:
            ctx.target_max_block_size = old_block
        for v in self.plan.videos:
            self.asm.settle(v.no)
        left = self.asm.unfinished()
        if left:  # every video ended and every frame came back, so this is a bug
            raise FeatureError(f"{len(left)} clip(s) were neither computed nor failed: {', '.join(left[:5])}")

    def _dataset(self, ray: Any) -> Any:
        gpu = self.device.type == "cuda"
        n_cnn = self.cnn_workers or (cluster_gpus(ray) if gpu else 1)
        n_dec = self.decode_workers or max(1, cluster_cpus(ray) - n_cnn)
        items = [{"video": v.no, "path": str(v.path), "unique": v.unique} for v in self.plan.videos]
        if self.plan.needs_padding:
            items.append({"video": PAD_VIDEO, "path": "", "unique": np.zeros(0, np.int64)})
        backbone_input = self._input_size()
        ds = ray.data.from_items(items, override_num_blocks=len(items))  # one block, one decode task per video
        ds = ds.flat_map(
            decode_rows,
            fn_kwargs={"chunk": self.batch_size, "input_size": backbone_input, "mean_bgr": self.mean_bgr},
            num_cpus=1,
            compute=ray.data.TaskPoolStrategy(size=n_dec),
        )
        return ds.map_batches(
            _CnnActor,
            batch_size=1,
            batch_format="numpy",
            fn_constructor_kwargs={
                "model": self.model,
                "device": self.device.type,
                "precision": self.precision,
                "threads": self.threads,
            },
            compute=ray.data.ActorPoolStrategy(size=n_cnn, max_tasks_in_flight_per_actor=IN_FLIGHT_PER_ACTOR),
            num_cpus=1,
            num_gpus=1 if gpu else 0,
        )

    def _input_size(self) -> tuple[int, int]:
        if self.model.backbone is not None:
            return tuple(self.model.backbone.input_size)  # type: ignore[return-value]
        from ..features.backbones import SPECS

        return SPECS[self.model.cnn].input_size

    def _receive(self, row: dict[str, Any]) -> None:
        video = int(row["video"])
        if row["end"]:
            self.asm.end(VideoEnd(video, int(row["decoded"]), int(row["delivered"]), row["error"] or None))
        elif video == PAD_VIDEO:
            self.asm.set_padding(np.asarray(row["feats"], np.float32))
        else:
            self.asm.add(video, int(row["start"]), np.asarray(row["feats"], np.float32))
        self.asm.report()


def _user_error(e: BaseException) -> V2CError | None:
    """The V2CError a Ray task raised, the innermost one in the chain of Ray's wrappers, if any."""
    chain: list[BaseException] = []
    cur: BaseException | None = e
    while cur is not None and all(cur is not c for c in chain):
        chain.append(cur)
        cur = getattr(cur, "cause", None) or cur.__cause__
    return next((c for c in reversed(chain) if isinstance(c, V2CError)), None)
