"""The local runner of extract-features: decode threads feed the CNN in this process.

``workers`` threads run the decode step (:func:`v2c_data.features.decode.decode_video`),
one video at a time each, into a bounded queue. The main thread packs frames from any
number of clips and videos into batches of ``batch_size`` for the CNN step
(:class:`v2c_data.features.encode.FrameEncoder`); on CUDA the next batch is prepared
while the previous one runs. Finished batches go to the store step
(:class:`v2c_data.features.assemble.ClipAssembler`).
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ..errors import FeatureError
from .assemble import ClipAssembler
from .decode import CHUNK, DecodeCrash, Frames, VideoEnd, decode_video
from .encode import FrameEncoder, group_by_size
from .plan import VideoPlan


@dataclass(frozen=True)
class _Piece:
    """Frames ``start .. start + count - 1`` of video ``video`` inside a packed batch."""

    video: int
    start: int
    count: int


@dataclass(frozen=True)
class _Batch:
    """A batch on the device: its result handle and where its frames belong."""

    result: Callable[[], np.ndarray]
    pieces: list[_Piece]


def _put(q: queue.Queue, item: object, stop: threading.Event) -> bool:
    while not stop.is_set():
        try:
            q.put(item, timeout=0.1)
            return True
        except queue.Full:
            continue
    return False


def _decode_into(v: VideoPlan, q: queue.Queue, stop: threading.Event) -> None:
    """Decode one video into the queue; a bug is handed to the main thread as a DecodeCrash."""
    try:
        for msg in decode_video(v.no, v.path, v.unique, chunk=CHUNK, stop=stop):
            if not _put(q, msg, stop):
                return
    except BaseException as e:  # a bug: the main thread re-raises it
        _put(q, DecodeCrash(v.no, e), stop)


def _decode_worker(jobs: Iterator[VideoPlan], lock: threading.Lock, q: queue.Queue, stop: threading.Event) -> None:
    while not stop.is_set():
        with lock:
            v = next(jobs, None)
        if v is None:
            return
        _decode_into(v, q, stop)


class LocalPipeline:
    """Decode threads → batches → CNN → store, in this process (see the module docs)."""

    def __init__(
        self, videos: list[VideoPlan], encoder: FrameEncoder, assembler: ClipAssembler, *, batch_size: int, workers: int
    ):
        self.videos, self.encoder, self.asm = videos, encoder, assembler
        self.batch_size, self.workers = batch_size, workers
        self.q: queue.Queue = queue.Queue(maxsize=max(8, 2 * math.ceil(batch_size / CHUNK) + 2 * workers))
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []
        self.pending: deque[Frames] = deque()
        self.pending_n = 0
        self.open_videos = len(videos)
        self.waited_s = 0.0

    def run(self) -> None:
        """Run until every video is decoded and every frame computed and stored."""
        job_iter, lock = iter(self.videos), threading.Lock()
        self.threads = [
            threading.Thread(
                target=_decode_worker, args=(job_iter, lock, self.q, self.stop), name=f"v2c-decode-{i}", daemon=True
            )
            for i in range(min(self.workers, len(self.videos)))
        ]
        for t in self.threads:
            t.start()
        inflight: _Batch | None = None
        try:
            while self.open_videos > 0 or self.pending_n > 0:
                if self.open_videos > 0 and self.pending_n < self.batch_size:
                    self._receive()
                    continue
                # A full batch (or the last frames): pack it, run it, finish the previous one.
                groups, pieces = self._take(min(self.batch_size, self.pending_n))
                handle = self.encoder.submit(group_by_size(groups))
                if inflight is not None:
                    self._finish(inflight)
                inflight = _Batch(handle, pieces)
            if inflight is not None:
                self._finish(inflight)
            for v in self.videos:
                self.asm.settle(v.no)
        finally:
            self.stop.set()
            for t in self.threads:
                t.join(timeout=5)

    def _receive(self) -> None:
        """Take one message from the decode threads (or notice that they all stopped)."""
        tw = time.monotonic()
        try:
            try:
                msg = self.q.get_nowait()
            except queue.Empty:
                msg = self.q.get(timeout=0.5)
        except queue.Empty:
            self.waited_s += time.monotonic() - tw
            if not any(t.is_alive() for t in self.threads) and self.q.empty():
                raise FeatureError("decode threads stopped unexpectedly") from None
            return
        self.waited_s += time.monotonic() - tw
        if isinstance(msg, Frames):
            self.pending.append(msg)
            self.pending_n += len(msg.frames)
        elif isinstance(msg, VideoEnd):
            self.open_videos -= 1
            self.asm.end(msg)
            self.asm.report()
        else:
            assert isinstance(msg, DecodeCrash)
            raise msg.error

    def _take(self, take: int) -> tuple[list[np.ndarray], list[_Piece]]:
        """The next ``take`` pending frames, and which video positions they are."""
        groups: list[np.ndarray] = []
        pieces: list[_Piece] = []
        got = 0
        while got < take:
            m = self.pending[0]
            k = min(len(m.frames), take - got)
            if k == len(m.frames):
                self.pending.popleft()
                arr = m.frames
            else:
                self.pending[0] = Frames(m.video, m.start + k, m.frames[k:])
                arr = m.frames[:k]
            if pieces and pieces[-1].video == m.video:
                pieces[-1] = _Piece(m.video, pieces[-1].start, pieces[-1].count + k)
            else:
                pieces.append(_Piece(m.video, m.start, k))
            groups.append(arr)
            got += k
        self.pending_n -= take
        return groups, pieces

    def _finish(self, batch: _Batch) -> None:
        out = batch.result()
        off = 0
        for p in batch.pieces:
            self.asm.add(p.video, p.start, out[off : off + p.count], settle=False)
            off += p.count
        for no in dict.fromkeys(p.video for p in batch.pieces):
            self.asm.settle(no)
        self.asm.report()
