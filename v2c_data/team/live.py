"""Live updates: every committed batch, pushed to the open pages as server-sent events.

One poller per server (not per page) watches the dataset's version (a read of the log's
head, every ``interval`` seconds) and, when it moves, reads the events since and hands one
message per batch to every subscribed page: the version, the batch, who made it, the clips
and videos it touched and the fields it changed. A page subscribes for one video
(``/api/events?video=ID``) and hears only batches that touch it. Changes made by any
writer count (another server, a ``v2c-data edit`` in a terminal, ``segment``), because the
poller reads the dataset, not the server's own requests.

Nothing is missed across a reconnect: each ``change`` carries its version as the event
``id``, and a stream opened with ``Last-Event-ID: V`` (what a browser's EventSource sends by
itself when it reconnects, after a server restart too) or ``?since=V`` first replays every
batch after version V from the log, then goes on live without a gap or a repeat.

>>> changes([])
[]
"""

from __future__ import annotations

import asyncio
import json
from typing import Any, Callable

from starlette.concurrency import run_in_threadpool

from .. import annotate as an
from ..ids import split_clip_id

INTERVAL = 0.25  # seconds between looks at the dataset's version
KEEPALIVE = 15.0  # seconds: a comment line keeps proxies from closing a quiet stream


def changes(
    events: list[Any],
    video_of: Callable[[str], str | None] = lambda c: None,
    track_of: Callable[[str], str | None] = lambda c: None,
) -> list[dict[str, Any]]:
    """One message per batch of ``events`` (in order): version, batch, actor, clips, videos,
    fields, and ``tracks`` (clip -> its track, for the clips of an annotator's track: from the
    created or deleted row itself, else ``track_of``), by which a stream stays blind (auth.py)."""
    out: dict[str, dict[str, Any]] = {}
    for e in events:
        m = out.setdefault(
            e.batch_id,
            {
                "version": e.version,
                "batch_id": e.batch_id,
                "actor": e.actor,
                "command": e.command,
                "clips": [],
                "videos": [],
                "fields": [],
                "tracks": {},
            },
        )
        m["version"] = max(m["version"], e.version)
        row = e.new if isinstance(e.new, dict) else e.old if isinstance(e.old, dict) else None
        track = row.get("track") if row is not None and not e.is_review else track_of(e.clip_id)
        if track is not None:
            m["tracks"][e.clip_id] = track
        vid = video_of(e.clip_id) or (split_clip_id(e.clip_id) or (None,))[0]
        for key, value in (("clips", e.clip_id), ("videos", vid), ("fields", e.field)):
            if value is not None and value not in m[key]:
                m[key].append(value)
    return list(out.values())


class LiveFeed:
    """Fans the dataset's new batches out to subscribed queues (one poller while anyone listens)."""

    def __init__(self, svc: Any, *, interval: float = INTERVAL):
        self.svc = svc
        self.interval = float(interval)
        self._queues: set[asyncio.Queue] = set()
        self._task: asyncio.Task | None = None
        self.version: int | None = None

    def subscribe(self) -> asyncio.Queue:
        q: asyncio.Queue = asyncio.Queue(maxsize=1000)
        self._queues.add(q)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._poll())
        return q

    def unsubscribe(self, q: asyncio.Queue) -> None:
        self._queues.discard(q)

    async def close(self) -> None:
        """End every stream still open and stop the poller: the app's lifespan calls this as the
        server stops (a page reconnects by itself, EventSource's ``retry``)."""
        for q in list(self._queues):
            if q.full():
                q.get_nowait()
            q.put_nowait(None)
        self._queues.clear()
        if self._task is not None and not self._task.done():
            self._task.cancel()

    async def _poll(self) -> None:
        self.version = await run_in_threadpool(an.current_version, self.svc.ds)
        while self._queues:
            await asyncio.sleep(self.interval)
            v = await run_in_threadpool(an.current_version, self.svc.ds)
            if v == self.version:
                continue
            msgs = await run_in_threadpool(self._since, self.version)
            self.version = v
            for q in list(self._queues):
                for m in msgs:
                    if not q.full():
                        q.put_nowait(m)

    def _since(self, version: int) -> list[dict[str, Any]]:
        st = self.svc.full_state()
        return changes(
            an.history(self.svc.ds, since=version),
            lambda c: (st.by_id.get(c) or {}).get("video_id"),
            lambda c: (st.by_id.get(c) or {}).get("track"),
        )


async def stream(
    feed: LiveFeed,
    send: Callable,
    receive: Callable,
    *,
    video: str | None,
    alive: Callable[[], Any],
    headers: list[tuple[bytes, bytes]],
    since: int | None = None,
    visible: Callable[[dict[str, Any]], bool] = lambda m: True,
) -> None:
    """Answer one ``/api/events`` request: a ``text/event-stream`` until the page goes away or
    ``alive()`` (checked every few seconds, in a thread) says the session has ended; with
    ``since``, the batches after that version first (module docs). ``visible``: whether this
    person may hear of a batch (an annotator does not hear of another's track of a video)."""
    q = feed.subscribe()  # before the replay is read: what commits meanwhile is queued, not lost
    gone = asyncio.ensure_future(_disconnected(receive))
    await send(
        {
            "type": "http.response.start",
            "status": 200,
            "headers": [
                (b"content-type", b"text/event-stream; charset=utf-8"),
                (b"cache-control", b"no-store"),
                (b"x-accel-buffering", b"no"),
                *headers,
            ],
        }
    )
    try:
        hello = {"version": feed.version if feed.version is not None else an.current_version(feed.svc.ds)}
        sent = -1  # the newest version sent: a queued batch at or below it was in the replay
        if since is not None:
            hello["since"] = since
            replay = await run_in_threadpool(feed._since, since)
            await _event(send, "hello", hello, retry=1000)
            for m in replay:
                sent = max(sent, m["version"])
                if (video is None or video in m["videos"]) and visible(m):
                    await _event(send, "change", m, id=m["version"])
        else:
            await _event(send, "hello", hello, retry=1000)
        quiet = 0.0
        while not gone.done():
            try:
                m = await asyncio.wait_for(q.get(), timeout=3.0)
            except asyncio.TimeoutError:
                if not await run_in_threadpool(alive):
                    await _event(send, "bye", {"reason": "session ended"})
                    break
                quiet += 3.0
                if quiet >= KEEPALIVE:
                    await send({"type": "http.response.body", "body": b": keep-alive\n\n", "more_body": True})
                    quiet = 0.0
                continue
            if m is None:  # the server is stopping (:meth:`LiveFeed.close`): the page reconnects
                break
            if m["version"] <= sent:
                continue
            if (video is None or video in m["videos"]) and visible(m):
                await _event(send, "change", m, id=m["version"])
        if not gone.done():
            await send({"type": "http.response.body", "body": b"", "more_body": False})
    except OSError:  # the page went away mid-write
        pass
    finally:
        feed.unsubscribe(q)
        gone.cancel()


async def _event(
    send: Callable, name: str, data: dict[str, Any], retry: int | None = None, id: int | None = None
) -> None:
    head = (f"retry: {retry}\n" if retry is not None else "") + (f"id: {id}\n" if id is not None else "")
    body = f"{head}event: {name}\ndata: {json.dumps(data)}\n\n".encode()
    await send({"type": "http.response.body", "body": body, "more_body": True})


async def _disconnected(receive: Callable) -> None:
    while (await receive())["type"] != "http.disconnect":
        pass


def resume_version(last_event_id: str | None, since: str | None) -> int | None:
    """The version a stream resumes after: the ``Last-Event-ID`` header (a reconnect: newer than
    the URL's), else ``?since=V``; None for a new stream (or a value that is no version).

    >>> resume_version("12", "3"), resume_version(None, "7"), resume_version("x", None)
    (12, 7, None)
    """
    for v in (last_event_id, since):
        if v is not None and v.strip().isdigit():
            return int(v.strip())
    return None


__all__ = ["LiveFeed", "stream", "changes", "resume_version"]
