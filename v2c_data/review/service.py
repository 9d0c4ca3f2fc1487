"""What the review page can see and do, in library terms (the server only speaks HTTP over it).

Reads come from the dataset's current state (snapshot plus log, as :mod:`v2c_data.annotate`
replays it), kept per dataset version so that opening the next clip does not reread the
manifests. Every write goes through the annotation API: :func:`~v2c_data.annotate.edit_clip`,
:func:`~v2c_data.annotate.set_review`, :func:`~v2c_data.annotate.undo_batch`, each with the
version the page read (optimistic concurrency) and the reviewer as the actor.

>>> from v2c_data.examples import example_dataset
>>> root = example_dataset("v_1\\n0 9\\nrighthand carry spatula\\n\\nv_2\\n9 20\\nwait\\n\\n")
>>> svc = ReviewService(root, actor="rev")
>>> svc.queue("unreviewed")["ids"]
['v_1', 'v_2']
>>> v = svc.clip_view("v_1")["version"]
>>> svc.edit("v_1", base_version=v, reason="late end", end=8)["clip"]["end_frame"]
8
>>> [e["field"] for e in svc.history("v_1")["events"] if e["operation"] == "update"]
['end_frame']
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Sequence

from .. import annotate as an
from ..annotate.review import uncertain_commands
from ..actions.cache import TagCache
from ..actions.tag import CACHE_FILE, GARBAGE, REVIEW_FILE, actions_for_commands
from ..actions.taggers import Tagger, get_tagger
from ..actions.verbs import extract_verbs, normalize_command
from ..annotations.tracks import overlap_videos
from ..dataset import Dataset
from ..fsutil import pop_process_lock_wait, push_process_lock_wait
from ..journal.commit import coalesce_snapshot_writes, flush_coalesced
from ..journal.group import group_commits, stop_group_commits
from ..errors import ClipNotFound, ConfigError, V2CError
from . import permissions
from .principal import current_principal
from .previews import DEFAULT_CONTEXT, Preview, ensure_preview, video_rows
from .queues import QUEUES, QueueSpec, facet_counts, parse_queue, queue_counts, select
from .state import FlagCache, State, StateCache, ViewCache
from . import worklists

CLIP_FIELDS = (
    "clip_id",
    "video_id",
    "start_frame",
    "end_frame",
    "command",
    "action",
    "verb",
    "split",
    "person",
    "camera",
    "activity",
    "clip_status",
    "track",
)
#: Fields a stale-edit message shows (the others follow from them: verb, pos_tags, clip_status ...).
SHOWN_FIELDS = ("start_frame", "end_frame", "command", "action", "status", "comment")
#: The commands whose batches the page's undo may take back: what a person did on this page
#: or with the edit commands, one clip at a time. Pipeline batches (import, segment,
#: tag-actions, split, relabel, revert …) change many clips: ``v2c-data revert`` undoes them.
#: How long a running server's write waits for the dataset lock (a stage commits video by video,
#: a fair queue of the server's own writes ahead): long enough never to refuse a person's edit
#: for a lock, short of a request that never answers
SERVER_LOCK_WAIT_S = 120.0
#: The reason logged for an edit that gives none.
DEFAULT_REASON = "review page: edit"
PAGE_UNDOABLE = ("edit", "accept", "reject", "review", "add", "delete", "split-clip", "merge-clips")


class ReviewService:
    """The review page's view of one dataset, for one reviewer (``actor``).

    ``context`` frames are shown before and after each clip. The POS tagger that gives the
    implied action is loaded once, in the background, on first need.
    """

    def __init__(
        self,
        dataset: Dataset | str | os.PathLike,
        *,
        actor: str | None = None,
        context: int = DEFAULT_CONTEXT,
        default_queue: str = "unreviewed",
    ):
        self.ds = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
        self._actor = an.resolve_actor(actor)
        self.context = int(context)
        self.default_queue = parse_queue(default_queue).text()
        self._states = StateCache(self.ds)
        self._views = ViewCache()
        self._flags = FlagCache(self.ds)
        self._uncertain: tuple[int, frozenset[str]] | None = None
        self._waiting: tuple[int, list[tuple[str, float]]] | None = None
        self._uncertain_commands: tuple[tuple[int, int] | None, frozenset[str]] | None = None
        self._tagger: Tagger | None = None
        self._tagger_error: str | None = None
        self._tagger_lock = threading.Lock()
        self._prefetch = ThreadPoolExecutor(max_workers=1, thread_name_prefix="v2c-preview")
        self._batch_cache: dict[str, set[str]] = {}
        self._started = False

    @property
    def actor(self) -> str:
        """The audit log's actor for a write now: the principal of the request being served
        (what the app's authentication found, :mod:`.principal`), else this service's own."""
        p = current_principal()
        return p.actor if p is not None else self._actor

    def start(self) -> None:
        """What a running server needs, started by the app's lifespan (never by the constructor,
        so a CLI helper that builds a service starts nothing): snapshot files written behind
        the log (an edit is acknowledged once logged; the files follow within 0.5 s), and the
        warm-up (:meth:`warm_up`), waited for, so the first page does not pay for it."""
        coalesce_snapshot_writes(self.ds.root)
        group_commits(self.ds.root)  # the people's writes run in one thread, many per lock and fsync
        push_process_lock_wait(SERVER_LOCK_WAIT_S)  # a person's write waits behind a stage's commits
        self._started = True
        self.warm_up(wait=True)

    # -- reads -----------------------------------------------------------------------------
    def state(self) -> State:
        """The current clips and review states (followed incrementally, see :mod:`.state`): of a
        video several people annotated, its data (the track rule's, :mod:`v2c_data.annotations.tracks`)."""
        return self._views.get(self._states.get(), overlap=self.overlap())

    def overlap(self) -> frozenset[str]:
        """The videos given to several people (dataset.json; a team server adds its database's)."""
        return overlap_videos(self.ds.meta)

    def full_state(self) -> State:
        """Every clip, each track of every video included (what the adjudication view stacks)."""
        return self._states.get()

    def track_for(self, video_id: str) -> str | None:
        """The track a clip created on ``video_id`` now goes to (None: the video's own clips;
        a team server answers the user's name on a video given to them among several).
        Refused on a video with tracks: a clip of its own would stand in for the tracks
        (they are adjudicated, T, not added to)."""
        names = self.tracks_now().get(video_id)
        if names:
            raise an.EditRefused(
                f"video {video_id} is annotated by several people ({', '.join(sorted(names))}), each in "
                "their own track: adjudicate it (T on the page) rather than add clips of its own"
            )
        return None

    def tracks_now(self) -> dict[str, set[str]]:
        """``video -> names of its tracks`` (every clip, once per version)."""
        return self.full_state().tracks

    def gap_skip(self) -> frozenset[str]:
        """Videos whose gaps the ``unannotated`` queue leaves out: those with tracks."""
        return frozenset(self.tracks_now())

    def track_holders(self, video_id: str) -> dict[str, float | None]:
        """``name -> submitted_at`` of the people the video was given to (a team's; none here)."""
        return {}

    def submit_track(self, video_id: str) -> dict[str, Any]:
        """An annotator's track of the video is done (a team server's; refused here)."""
        raise ConfigError("only a team server's annotators submit tracks (v2c-data serve, assign --overlap)")

    def session(self) -> dict[str, Any]:
        """What the page needs once: dataset name, reviewer, actions, the default queue."""
        actions = sorted(r["name"] for r in self.ds.read("actions").to_pylist()) if self.ds.has("actions") else []
        return {
            "dataset": self.ds.meta.get("name", str(self.ds.root)),
            "actor": self.actor,
            "actions": actions,
            "default_queue": self.default_queue,
            "context": self.context,
            "routes": permissions.table(),  # the one permission table: the page's keys read it
        }

    def queue(self, spec: str | None) -> dict[str, Any]:
        """The clip ids of a queue in review order, with counts per status, facet and queue.

        The ``unannotated`` queue holds gaps: its ``ids`` are ``gap:VIDEO:START`` and ``gaps``
        maps each to its frames (see :mod:`.worklists`).
        """
        if (spec or "").strip() == worklists.TRACKS_QUEUE:
            return self._tracks_queue()
        q = parse_queue(spec)
        if q.unannotated:
            q = worklists.gap_spec(q)  # the clip terms do not apply to frames without clips
        st = self.state()
        sets = self._sets(q, st)
        skip = self.gap_skip()
        gaps = worklists.unannotated(self.ds, st.rows, q, skip) if q.unannotated else None
        extra, extra_counts = worklists.menu(self.ds, st, q, sets["changed"], gaps, skip)
        out = {
            "spec": q.text(),
            "menu": q.menu,
            "ids": select(st.rows, q, **sets),
            "facets": facet_counts(st.rows, q, **sets),
            "queue_counts": {**queue_counts(st.rows, q, **sets), **extra_counts},
            "queues": [list(x) for x in QUEUES] + extra,
            "tags": sorted(an.tags(self.ds)),
            "version": st.version,
        }
        waiting = self.waiting_videos()
        if waiting:
            out["queues"].append([worklists.TRACKS_QUEUE, "videos to adjudicate (lowest agreement first)"])
            out["queue_counts"][worklists.TRACKS_QUEUE] = len(waiting)
        if gaps is not None:
            out.update({k: v for k, v in gaps.items() if k != "count"})
        elif q.disagreement:
            out.update(worklists.disagreement(self.ds, st, q, sets))
        return out

    def waiting_videos(self) -> list[tuple[str, float]]:
        """Videos whose tracks wait for adjudication, lowest agreement first (once per version)."""
        st = self.full_state()
        if self._waiting is None or self._waiting[0] != st.version:
            tracked = bool(st.tracks)
            lengths = {v: self._video_frames(v) for v in st.by_video} if tracked else {}
            self._waiting = (st.version, worklists.waiting_videos(st.rows, lengths) if tracked else [])
        return self._waiting[1]

    def _tracks_queue(self) -> dict[str, Any]:
        out = self.queue("all")
        st = self.state()
        full = self.full_state().by_video
        lengths = {  # a video known only from its tracks (no videos.parquet): their end
            v: self._video_frames(v) or max([r["end_frame"] for r in full.get(v, [])] or [0])
            for v, _ in self.waiting_videos()
        }
        t = worklists.tracks_queue(self.waiting_videos(), st, lengths)
        out.update(t, spec=worklists.TRACKS_QUEUE, menu=worklists.TRACKS_QUEUE)
        return out

    def _sets(self, q: QueueSpec, st: State) -> dict[str, set[str] | None]:
        out: dict[str, set[str] | None] = {"uncertain": None, "flagged": None, "changed": None}
        # Counting every queue in the menu needs both sets; they are cached per version.
        out["uncertain"] = self.uncertain_ids(st)
        out["flagged"] = set(self.validate_flags(st))
        if q.since is not None:
            d = an.diff(self.ds, q.since, st.version)
            out["changed"] = set(d.added) | set(d.changed)
        return out

    def uncertain_ids(self, st: State | None = None) -> frozenset[str]:
        """Clips whose command tag-actions flagged for review (the same list ``review-queue --uncertain`` uses)."""
        st = self.full_state()  # every clip: the set is shared by everyone's views
        if self._uncertain is None or self._uncertain[0] != st.version:  # once per version, not per request
            commands = self.uncertain_command_set()
            self._uncertain = (st.version, frozenset(r["clip_id"] for r in st.rows if r["command"] in commands))
        return self._uncertain[1]

    def uncertain_command_set(self) -> frozenset[str]:
        """The commands tag-actions flagged (its review file, read again only when it changes):
        what one clip's view needs, without a pass over every clip after each edit."""
        p = self.ds.root / REVIEW_FILE
        try:
            st = p.stat()
            key: tuple[int, int] | None = (st.st_mtime_ns, st.st_size)
        except OSError:
            key = None
        if self._uncertain_commands is None or self._uncertain_commands[0] != key:
            self._uncertain_commands = (key, frozenset(uncertain_commands(self.ds)) if key else frozenset())
        return self._uncertain_commands[1]

    def validate_flags(self, st: State | None = None) -> dict[str, list[str]]:
        """``clip id -> problems`` that ``validate`` reports (the newest finished check, see :class:`FlagCache`)."""
        st = st or self.state()
        return self._flags.get(st.version)[1]

    def clip_view(self, clip_id: str) -> dict[str, Any]:
        """One clip for the page: its fields, review state, neighbours, video length, cached preview."""
        st = self.state()
        row = st.by_id.get(clip_id)
        if row is None:
            raise ClipNotFound(f"{self.ds.root}: no clip {clip_id!r}")
        rv = st.reviews.get(clip_id) or {}
        neighbours = [
            {
                "clip_id": r["clip_id"],
                "start_frame": r["start_frame"],
                "end_frame": r["end_frame"],
                "command": r["command"],
                "status": r["status"],
            }
            for r in st.by_video[row["video_id"]]
        ]
        return {
            "version": st.version,
            "clip": {k: row.get(k) for k in CLIP_FIELDS},
            # a comment alone is no review: the reviewer is shown for a status someone set
            "review": {
                "status": row["status"],
                "comment": rv.get("comment"),
                "reviewer": rv.get("reviewer") if row["status"] != "unreviewed" else None,
            },
            "neighbours": neighbours,
            "video": {"frames": self._video_frames(row["video_id"])},
            "flags": self.validate_flags(st).get(clip_id, []),
            "uncertain": row["command"] in self.uncertain_command_set(),
        }

    def refused_here(self, video_id: str, clip_id: str | None = None) -> dict[str, str]:
        """``{permission: reason}`` for the page's actions this user would be refused on the clip
        (without one: on a gap of the video). None here: the one-person page may do everything
        (the team server's service answers from its roles and assignments)."""
        return {}

    def _video_frames(self, video_id: str) -> int | None:
        r = video_rows(self.ds).get(video_id)
        return (r["frames_decodable"] or r["frames_reported"]) if r else None

    def preview(self, clip_id: str) -> Preview:
        """The clip's preview with context (made now when it is not cached)."""
        row = self.state().by_id.get(clip_id)
        if row is None:
            raise ClipNotFound(f"{self.ds.root}: no clip {clip_id!r}")
        return ensure_preview(self.ds, clip_id, context=self.context, clip=row)

    def prefetch(self, clip_ids: Sequence[str]) -> int:
        """Make the previews of ``clip_ids`` in the background (one at a time); returns how many were queued."""
        n = 0
        for cid in list(clip_ids)[:8]:
            if cid in self.state().by_id:
                self._prefetch.submit(self._quiet_preview, cid)
                n += 1
        return n

    def _quiet_preview(self, clip_id: str) -> None:
        try:
            self.preview(clip_id)
        except V2CError:
            pass  # the page shows the error when the reviewer opens that clip

    def history(self, clip_id: str) -> dict[str, Any]:
        """The clip's audit events, oldest first, and what ``U`` would undo: ``undo`` describes
        the newest batch that touched the clip (``batch``, ``command``, ``clips`` it changed,
        ``undoable`` and ``why`` not); ``last_batch`` is its id only when it is undoable here."""
        events = [e.to_json() for e in an.history(self.ds, clip_id)]
        undo = self._undo_target(clip_id, events)
        return {
            "clip_id": clip_id,
            "events": events,
            "undo": undo,
            "last_batch": undo["batch"] if undo and undo["undoable"] else None,
        }

    def _undo_target(self, clip_id: str, events: list[dict[str, Any]]) -> dict[str, Any] | None:
        """The newest batch of ``clip_id`` and whether the page may undo it (see :data:`PAGE_UNDOABLE`)."""
        if not events:
            return None
        last = events[-1]
        batch, command = last["batch_id"], last.get("command") or last["operation"]
        out = {
            "batch": batch,
            "command": command,
            "version": last["version"],
            "clips": None,
            "undoable": False,
            "why": None,
        }
        if command not in PAGE_UNDOABLE:
            out["why"] = (
                f"the newest change of this clip is {command}'s batch {batch} (version {last['version']}), "
                f"not an edit made here: undo it for the whole dataset with v2c-data revert --batch {batch}"
            )
            return out
        clips = self._batch_clips(batch)
        out["clips"] = len(clips)
        others = len(clips - {clip_id})
        if others:
            out["why"] = (
                f"batch {batch} ({command}) also changed {others} other clip(s): undo it with "
                f"v2c-data revert --batch {batch}"
            )
            return out
        out["undoable"] = True
        return out

    def _batch_clips(self, batch: str) -> set[str]:
        """The clips one batch changed (batches never change once written: read once)."""
        got = self._batch_cache.get(batch)
        if got is None:
            got = self._batch_cache[batch] = {e.clip_id for e in an.history(self.ds, batch=batch)}
        return got

    # -- the implied action ------------------------------------------------------------------
    def tagger(self) -> Tagger | None:
        """The dataset's own tagger (as tag-actions recorded it), loaded once; None when unavailable."""
        with self._tagger_lock:
            if self._tagger is None and self._tagger_error is None:
                meta = self.ds.meta.get("tagging") or {}
                try:
                    self._tagger = get_tagger(meta.get("tagger", "auto"), model=meta.get("model") or None)
                except V2CError as e:
                    self._tagger_error = str(e)
            return self._tagger

    def warm_up(self, *, wait: bool = False) -> None:
        """Read the clips, load the tagger and make the first ``validate`` check, in the
        background (``wait``: until done), so the first keystroke and the first clip do not
        wait for them."""
        threads = [
            threading.Thread(target=self.state, name="v2c-state", daemon=True),
            threading.Thread(target=self.tagger, name="v2c-tagger", daemon=True),
            threading.Thread(target=self.validate_flags, name="v2c-validate", daemon=True),
        ]
        for t in threads:
            t.start()
        for t in threads if wait else ():
            t.join()

    def implied_action(self, command: str) -> dict[str, Any]:
        """The action ``command`` implies under the dataset's tagging rules (the tag-actions code)."""
        text = " ".join(normalize_command(command))
        if not text:
            return {"command": text, "action": None, "verb": None, "flags": [], "error": "empty command"}
        tagger = self.tagger()
        if tagger is None:
            return {"command": text, "action": None, "verb": None, "flags": [], "error": self._tagger_error}
        r = extract_verbs([text], tagger, cache=TagCache(self.ds.root / CACHE_FILE))[0]
        if self.ds.meta.get("tagging"):
            action = actions_for_commands(self.ds, [text], tagger=tagger)[0]
            note = None
            classes = set(self.session()["actions"])
            if action is not None and classes and action not in classes:  # an edit to it is refused
                note = (
                    f"{action} is not an action class of this dataset: saving this command needs one of its "
                    "classes as the action (O), or tag-actions --override to add the class"
                )
        else:
            v = r.phrase("drop")
            action, note = (GARBAGE if v is None else v), "dataset not tagged yet: default rules"
        return {"command": text, "action": action, "verb": r.verb, "flags": list(r.flags), "error": note}

    # -- writes (all through the annotation API) ---------------------------------------------
    def edit(
        self,
        clip_id: str,
        *,
        base_version: int,
        reason: str | None,
        start: int | None = None,
        end: int | None = None,
        command: str | None = None,
        action: str | None = None,
        marks_fixed: bool = False,
    ) -> dict[str, Any]:
        """Change a clip's range, command or action as one batch; refused edits raise and change nothing.
        No ``reason`` (None) logs :data:`DEFAULT_REASON`; ``marks_fixed``: the clip becomes ``fixed``
        in the same batch (an edit made at review)."""
        kw = {
            k: v for k, v in (("start", start), ("end", end), ("command", command), ("action", action)) if v is not None
        }
        if not kw:
            raise ConfigError("nothing to change: give start, end, command or action")
        res = an.edit_clip(
            self.ds,
            clip_id,
            base_version=int(base_version),
            actor=self.actor,
            reason=DEFAULT_REASON if reason is None else reason,
            marks_fixed=marks_fixed,
            **kw,
        )
        return self._written(clip_id, res)

    def review(self, clip_id: str, *, status: str, base_version: int, comment: str | None = None) -> dict[str, Any]:
        """Accept or reject (or any review status) with an optional comment (logged as the reason)."""
        res = an.set_review(self.ds, clip_id, status, comment=comment, base_version=int(base_version), actor=self.actor)
        return self._written(clip_id, res)

    def comment(self, clip_id: str, *, comment: str, base_version: int) -> dict[str, Any]:
        """Set the review comment, keeping the status."""
        row = self.state().by_id.get(clip_id)
        status = row["status"] if row else "unreviewed"
        res = an.set_review(self.ds, clip_id, status, comment=comment, base_version=int(base_version), actor=self.actor)
        return self._written(clip_id, res)

    def undo_last(self, clip_id: str, *, base_version: int, reason: str | None = None) -> dict[str, Any]:
        """Undo the newest batch that touched this clip (an inverse batch; the log keeps both),
        only when a person made it here or with the edit commands and it changed this clip
        alone; a pipeline batch (tag-actions …) or one that changed other clips is refused,
        with the ``v2c-data revert`` that undoes it."""
        h = self.history(clip_id)
        undo = h["undo"]
        if undo is None:
            raise an.EditRefused(f"clip {clip_id}: nothing to undo", clip_id)
        newest = max(e["version"] for e in h["events"])
        if int(base_version) < newest:
            raise _stale_undo(clip_id, int(base_version), newest)
        if not undo["undoable"]:
            raise an.EditRefused(f"clip {clip_id}: not undone: {undo['why']}", clip_id)
        batch = undo["batch"]
        before = self.state().by_id.get(clip_id) or {}
        res = an.undo_batch(self.ds, batch, actor=self.actor, reason=reason or "review page: undo")
        if clip_id not in self.state().by_id:  # the undone batch created the clip (on the page, or a split)
            return {
                "version": res.version,
                "batch_id": res.batch_id,
                "undone": batch,
                "deleted": clip_id,
                "video_id": before.get("video_id"),
                "start_frame": before.get("start_frame"),
            }
        out = self._written(clip_id, res)
        out["undone"] = batch
        return out

    def stale_details(self, clip_id: str, base_version: int, wanted: dict[str, Any]) -> list[dict[str, Any]]:
        """For a refused stale edit: each field a reviewer cares about that changed since
        ``base_version``, with the value then, the value now, who changed it and the edit's own value."""
        changed: dict[str, dict[str, Any]] = {}
        for e in an.history(self.ds, clip_id, since=int(base_version)):
            if e.field in SHOWN_FIELDS:
                c = changed.setdefault(e.field, {"field": e.field, "base": e.old})
                c.update(current=e.new, changed_by=e.actor, version=e.version)
        for f in wanted:
            if f not in changed:  # unchanged by the other writer: shown for completeness
                now = (self.state().by_id.get(clip_id) or {}).get(f)
                changed[f] = {"field": f, "base": now, "current": now, "changed_by": None}
        return [{**c, "yours": wanted.get(c["field"])} for c in changed.values()]

    def _written(self, clip_id: str, res: Any) -> dict[str, Any]:
        view = self.clip_view(clip_id)
        return {
            "version": view["version"],
            "batch_id": getattr(res, "batch_id", None),
            "events": getattr(res, "events", None),
            "clip": view["clip"],
            "view": view,
        }

    def close(self) -> None:
        """Stop the preview worker and write the snapshot files a coalescing server has pending."""
        self._prefetch.shutdown(wait=False, cancel_futures=True)
        stop_group_commits(self.ds.root)
        flush_coalesced()
        if self._started:
            pop_process_lock_wait(SERVER_LOCK_WAIT_S)
            self._started = False


def _stale_undo(clip_id: str, base: int, newest: int) -> V2CError:
    return an.StaleEditError(clip_id, None, base_version=base, current_version=newest, yours="undo", theirs=None)


__all__ = ["ReviewService"]
