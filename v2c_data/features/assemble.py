"""The store step of extract-features: per-frame CNN features in, finished clips into the store.

:class:`ClipAssembler` receives the features of a video's sampled frames (by position in
the video's frame list, in any order, duplicates ignored) and the end of each video's
decode. As soon as every frame of a clip is there its ``(n, dim)`` array is written:
real frames first, then the padding feature. A clip whose frames can never come (the
video stopped decoding first) gets a failure reason saying where decoding stopped. Work
is identified by video number and frame position only, so the local runner (frames in
order) and the Ray runner (frames in any order, retried tasks sending some twice) write
the same clips.

>>> import tempfile
>>> from v2c_data import Dataset
>>> from v2c_data.features.plan import plan_video
>>> from v2c_data.features.store import FeatureWriter
>>> w = FeatureWriter(Dataset.create(tempfile.mkdtemp() + "/d"), "toy", {"frames": 2, "dim": 1})
>>> v = plan_video(0, "v", "v.avi", [("v_1", 0, 2), ("v_2", 2, 3)], n=2)
>>> asm = ClipAssembler(w, [v], frames=2, dim=1)
>>> asm.set_padding(np.full((1, 1), -1.0, np.float32))
>>> asm.add(0, 1, np.array([[1.0], [2.0]], np.float32)); asm.computed   # v_2 has its frame
1
>>> asm.add(0, 0, np.array([[0.0]], np.float32)); asm.computed          # and now v_1
2
>>> w.flush(); sorted(w.done)
['v_1', 'v_2']
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..progress import ProgressFn, reporter
from .decode import VideoEnd
from .plan import ClipPlan, VideoPlan
from .store import FeatureWriter


@dataclass(eq=False)
class _VideoState:
    plan: VideoPlan
    pending: list[ClipPlan]  # clips not written or failed yet, in ``need`` order
    feats: np.ndarray | None = None  # (len(unique), dim), allocated on the first features
    have: np.ndarray | None = None  # which positions have features
    computed: int = 0  # positions with features
    end: VideoEnd | None = None


@dataclass
class AssemblerCounts:
    computed: int = 0  # clips written
    failed: dict[str, str] = field(default_factory=dict)
    frames_computed: int = 0  # distinct frames with features (+1 for the padding frame)
    frames_decoded: int = 0


class ClipAssembler:
    """Collects frame features per video and writes each clip once all its frames are there.

    ``frames`` is n (frames per clip), ``dim`` the feature size. Clips shorter than n need
    the padding feature (:meth:`set_padding`) before they can be written.
    """

    def __init__(
        self,
        writer: FeatureWriter,
        videos: list[VideoPlan],
        *,
        frames: int,
        dim: int,
        progress: ProgressFn | None = None,
    ):
        self.writer, self.n, self.dim = writer, frames, dim
        self.videos = {v.no: _VideoState(v, list(v.clips)) for v in videos}
        self.counts = AssemblerCounts()
        self.pad: np.ndarray | None = None
        self._report = reporter("extract-features", progress, unit="clips")

    def start(self, total: int) -> None:
        """Progress: ``total`` clips are to do in this run (clips already failed count as done)."""
        self._report.start(total)
        self.report()

    def report(self) -> None:
        """Progress: send the clips finished since the last report, with the frame count."""
        if self.done > self._report.done:
            self._report.advance(self.done - self._report.done, metrics=self._metrics())

    def finish(self) -> None:
        self._report.finish(metrics=self._metrics())

    def _metrics(self) -> dict[str, float]:
        return {"frames": self.counts.frames_computed, "failed": len(self.counts.failed)}

    @property
    def computed(self) -> int:
        return self.counts.computed

    @property
    def done(self) -> int:
        """Clips written or failed by this assembler."""
        return self.counts.computed + len(self.counts.failed)

    def fail(self, reasons: dict[str, str]) -> None:
        """Record clips that failed before reaching the CNN."""
        if reasons:
            self.writer.add_failures(reasons)
            self.counts.failed.update(reasons)

    def set_padding(self, pad: np.ndarray) -> None:
        """The ``(1, dim)`` feature of the padding frame; settles clips that waited for it."""
        first = self.pad is None
        self.pad = pad
        if first:
            self.counts.frames_computed += 1
            for v in self.videos.values():
                self.settle(v.plan.no)

    def add(self, video: int, start: int, feats: np.ndarray, *, settle: bool = True) -> None:
        """Features of positions ``start .. start + len(feats) - 1`` of video ``video``'s frame list."""
        v = self.videos[video]
        if v.feats is None:
            if not v.pending:  # a late duplicate of a finished video
                return
            v.feats = np.empty((len(v.plan.unique), self.dim), np.float32)
            v.have = np.zeros(len(v.plan.unique), bool)
        assert v.have is not None
        stop = start + len(feats)
        new = ~v.have[start:stop]
        if new.all():
            v.feats[start:stop] = feats
        else:  # a retried task sent some of these again: keep the first copy
            v.feats[start:stop][new] = feats[new]
        k = int(new.sum())
        v.have[start:stop] = True
        v.computed += k
        self.counts.frames_computed += k
        if settle:
            self.settle(video)

    def end(self, msg: VideoEnd) -> None:
        """The video's decode is over (a duplicate end of a retried task is ignored)."""
        v = self.videos[msg.video]
        if v.end is not None:
            return
        v.end = msg
        self.counts.frames_decoded += msg.decoded
        self.settle(msg.video)

    def settle(self, video: int) -> None:
        """Write every clip of ``video`` whose frames are all done; fail those that can never be."""
        v = self.videos[video]
        if not v.pending:
            return
        if v.have is not None:
            keep = []
            for c in v.pending:
                if v.have[c.pos].all() and (self.pad is not None or c.sample.real == self.n):
                    self._write(v, c)
                else:
                    keep.append(c)
            v.pending = keep
        if v.end is not None and v.computed >= v.end.delivered:
            fails = {c.clip_id: self._reason(v, c) for c in v.pending if v.have is None or not v.have[c.pos].all()}
            v.pending = [c for c in v.pending if c.clip_id not in fails]  # whole clips waiting for the padding
            self.fail(fails)
        if not v.pending:
            v.feats = v.have = None  # free the video's features

    def unfinished(self) -> list[str]:
        """Clips neither written nor failed (empty once every video ended and was computed)."""
        return sorted(c.clip_id for v in self.videos.values() for c in v.pending)

    def _write(self, v: _VideoState, c: ClipPlan) -> None:
        assert v.feats is not None
        feat = np.empty((self.n, self.dim), np.float32)
        feat[: c.sample.real] = v.feats[c.pos]
        if c.sample.real < self.n:
            assert self.pad is not None
            feat[c.sample.real :] = self.pad
        self.writer.add(c.clip_id, feat, c.sample.real, frame_range=(c.start, c.end))
        self.counts.computed += 1

    @staticmethod
    def _reason(v: _VideoState, c: ClipPlan) -> str:
        assert v.end is not None
        err, delivered, unique = v.end.error, v.end.delivered, v.plan.unique
        if delivered == 0 and err:
            return f"video unreadable: {err}"
        first_missing = int(unique[delivered]) if delivered < len(unique) else c.end
        why = f" ({err})" if err else ""
        return (
            f"clip frames [{c.start}, {c.end}) run past the end of {v.plan.path.name}: decoding stopped at frame "
            f"{v.end.decoded}{why}, sampled frame {first_missing} is needed; run segment to clamp clips "
            "to the decodable frames"
        )
