"""The page's structural edits and what they need: create on a gap, split, merge, delete,
locate a frame of a video, preview a gap, and the dataset's vocabulary for completion.

Each write is one batch through the annotation API (:func:`v2c_data.gaps.create_in_gap`,
:func:`~v2c_data.annotate.split_clip`, :func:`~v2c_data.annotate.merge_clips`,
:func:`~v2c_data.annotate.delete_clip`) with the version the page read and the reviewer
as the actor, so history, undo and stale-edit refusal apply as to every other edit.

>>> from v2c_data.examples import example_dataset
>>> from v2c_data.review.service import ReviewService
>>> svc = ReviewService(example_dataset("v_1\\n0 9\\nrighthand carry spatula\\n\\n"), actor="rev")
>>> vocabulary(svc.ds)["agents"], vocabulary(svc.ds)["verbs"]
([['righthand', 1]], [['carry', 1]])
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Callable

import pyarrow.compute as pc
import pyarrow.parquet as pq
from starlette.routing import Route

from .. import annotate as an
from ..constants import AGENT_WORDS, simple_verb
from ..dataset import Dataset
from ..errors import ClipNotFound, ConfigError
from ..gaps import clip_gaps, create_in_gap
from ..propose.disagree import FILE
from .previews import ensure_preview
from .service import ReviewService

#: at most this many frames of a gap are previewed at once, around the frame asked for
GAP_WINDOW = 600


def vocabulary(ds: Dataset, commands: list[str] | None = None) -> dict[str, Any]:
    """The dataset's words for completion: agents, verbs, objects (most frequent first, with counts).

    ``commands``: the commands to count (the page gives those of its user's view: an annotator
    working blind on a video is not prompted with another annotator's words); default, every clip's."""
    agents, verbs, objects = Counter(), Counter(), Counter()
    for cmd in ds.read("clips").column("command").to_pylist() if commands is None else commands:
        words = cmd.split()
        verb = simple_verb(cmd) or ""
        vw = verb.split()
        for i, w in enumerate(words):
            if i == 0 and w in AGENT_WORDS:
                agents[w] += 1
            elif w in vw:
                verbs[w] += 1
            else:
                objects[w] += 1

    def ranked(c: Counter) -> list[list[Any]]:
        return [[w, n] for w, n in sorted(c.items(), key=lambda x: (-x[1], x[0]))]

    return {"agents": ranked(agents), "verbs": ranked(verbs), "objects": ranked(objects)}


def _frames(svc: ReviewService, video_id: str) -> int | None:
    """The video's frames; for a video known only from its tracks (no videos.parquet), their end."""
    n = svc._video_frames(video_id)
    if n is None:
        ends = [r["end_frame"] for r in svc.full_state().by_video.get(video_id, [])]
        n = max(ends) if ends else None
    return n


def locate(svc: ReviewService, video_id: str, frame: int) -> dict[str, Any]:
    """The clip of ``video_id`` covering ``frame``, or else the gap around it (with the video's clips)."""
    st = svc.state()
    clips = st.by_video.get(video_id, [])
    frames = _frames(svc, video_id)
    if not clips and frames is None:
        raise ConfigError(f"no video {video_id!r} in this dataset (add-videos registers one)")
    for r in clips:
        if r["start_frame"] <= frame < r["end_frame"]:
            return {"clip_id": r["clip_id"], "version": st.version}
    gaps = clip_gaps([(r["start_frame"], r["end_frame"]) for r in clips], frames, video_id)
    g = next((g for g in gaps if g.start <= frame < g.end), None)
    if g is None:
        raise ConfigError(f"frame {frame} is outside video {video_id} ({frames} frames)")
    return {
        "gap": g.to_json(),
        "version": st.version,
        "frames": frames,
        "refused": svc.refused_here(video_id),
        "neighbours": [{k: r[k] for k in ("clip_id", "start_frame", "end_frame", "command", "status")} for r in clips],
    }


def gap_preview(svc: ReviewService, video_id: str, start: int, end: int, frame: int) -> Any:
    """A preview of (a window of at most :data:`GAP_WINDOW` frames of) a gap, cut on demand like a clip's.

    ``start``-``end`` must lie in one gap of the video as it is now (``locate`` gives it):
    frames clips cover have their clips' previews, and a range that is no gap is refused
    before any work (it would cost seconds and megabytes for anyone asking)."""
    st = svc.state()
    clips = st.by_video.get(video_id, [])
    frames = _frames(svc, video_id)
    if not clips and frames is None:
        raise ConfigError(f"no video {video_id!r} in this dataset (add-videos registers one)")
    gaps = clip_gaps([(r["start_frame"], r["end_frame"]) for r in clips], frames, video_id)
    if not (start < end and any(g.start <= start and end <= g.end for g in gaps)):
        raise ConfigError(
            f"frames {start}-{end} of video {video_id} are not a gap (clips cover some of them): "
            "only a gap has a gap preview; open the clip there instead"
        )
    lo = max(start, min(frame, end) - GAP_WINDOW // 2)
    hi = min(end, lo + GAP_WINDOW)
    row = {"clip_id": f"{video_id}.gap", "video_id": video_id, "start_frame": lo, "end_frame": hi, "clip_path": None}
    return ensure_preview(svc.ds, row["clip_id"], context=0, clip=row)


def create(
    svc: ReviewService,
    video_id: str,
    *,
    start: int,
    end: int,
    command: str,
    base_version: int,
    action: str | None = None,
) -> dict[str, Any]:
    """Create a clip on a gap (refused as stale when another page created there since ``base_version``);
    ``action`` overrides the class the command's verb implies, as on an edit."""
    res = create_in_gap(
        svc.ds,
        video_id=video_id,
        start=start,
        end=end,
        command=command,
        action=action or None,
        base_version=base_version,
        actor=svc.actor,
        reason="created on the review page",
        track=svc.track_for(video_id),
    )
    return svc._written(res.clip_ids[0], res)


def split(svc: ReviewService, clip_id: str, *, at: int, base_version: int) -> dict[str, Any]:
    res = an.split_clip(
        svc.ds,
        clip_id,
        at=at,
        base_version=base_version,
        actor=svc.actor,
        reason="split at the playhead on the review page",
    )
    return svc._written(clip_id, res)


def next_clip(st: Any, clip_id: str) -> dict[str, Any] | None:
    """The clip of the same video that starts first at or after ``clip_id``'s end (None for
    the last clip or an unknown one): what merge-next joins it with. ``st``: the page's state."""
    row = st.by_id.get(clip_id)
    if row is None:
        return None
    after = [
        r for r in st.by_video[row["video_id"]] if r["start_frame"] >= row["end_frame"] and r["clip_id"] != clip_id
    ]
    return min(after, key=lambda r: (r["start_frame"], r["clip_id"])) if after else None


def merge_next(svc: ReviewService, clip_id: str, *, base_version: int) -> dict[str, Any]:
    """Merge the clip with the next clip of its video."""
    st = svc.state()
    row = st.by_id.get(clip_id)
    if row is None:
        raise ClipNotFound(f"no clip {clip_id!r}")
    nxt = next_clip(st, clip_id)
    if nxt is None:
        raise ConfigError(f"clip {clip_id} is the last clip of video {row['video_id']}: nothing to merge with")
    res = an.merge_clips(
        svc.ds,
        clip_id,
        nxt["clip_id"],
        base_version=base_version,
        actor=svc.actor,
        reason="merged with the next clip on the review page",
    )
    return {**svc._written(clip_id, res), "merged": nxt["clip_id"]}


def delete(svc: ReviewService, clip_id: str, *, base_version: int) -> dict[str, Any]:
    row = svc.state().by_id.get(clip_id) or {}
    res = an.delete_clip(
        svc.ds, clip_id, base_version=base_version, actor=svc.actor, reason="deleted on the review page"
    )
    return {
        "version": res.version,
        "batch_id": res.batch_id,
        "deleted": clip_id,
        "video_id": row.get("video_id"),
        "start_frame": row.get("start_frame"),
    }


def model_opinions(svc: ReviewService, clip_id: str) -> list[dict[str, Any]]:
    """What each run that ``propose`` compared with the clips said about ``clip_id`` (runs/*/disagreement.parquet)."""
    out = []
    for path in sorted((svc.ds.root / "runs").glob(f"*/{FILE}")):
        t = pq.read_table(path)
        for r in t.filter(pc.equal(t.column("clip_id"), clip_id)).to_pylist():
            out.append(
                {
                    "run": path.parent.name,
                    "command": r["model_command"],
                    "action": r["model_action"],
                    "bleu4": r["bleu4"],
                    "confidence": r["confidence"],
                    "annotated": r["command"],
                }
            )
    return out


def routes(
    svc: ReviewService,
    endpoint: Callable[..., Any],
    base: Callable[[dict], int],
    as_int: Callable[[Any, str], int | None],
    as_str: Callable[[Any, str], str | None],
    *,
    previews: Any = None,
) -> list[Any]:
    """The routes of these operations (``endpoint``, ``base`` … are the server's request helpers;
    ``previews``: the gate gap previews are made through, as clips' are)."""

    def need_int(body: dict, key: str) -> int:
        v = as_int(body.get(key), key)
        if v is None:
            raise ConfigError(f"{key} is required")
        return v

    def q(request: Any) -> dict:
        return dict(request.query_params)

    def r_vocab(request: Any, body: dict) -> Any:
        return vocabulary(svc.ds, [r["command"] for r in svc.state().rows])

    def r_locate(request: Any, body: dict) -> Any:
        return locate(svc, request.path_params["video_id"], need_int(q(request), "frame"))

    def r_gap_preview(request: Any, body: dict) -> Any:
        a = q(request)
        p = gap_preview(
            svc, request.path_params["video_id"], need_int(a, "start"), need_int(a, "end"), need_int(a, "frame")
        )
        rel = p.path.relative_to(svc.ds.root / "previews").as_posix()
        return p.to_json(f"/media/{rel}?s={p.meta.get('source_mtime_ns', 0)}")

    def r_model(request: Any, body: dict) -> Any:
        return {"opinions": model_opinions(svc, request.path_params["clip_id"])}

    def r_create(request: Any, body: dict) -> Any:
        return create(
            svc,
            request.path_params["video_id"],
            start=need_int(body, "start"),
            end=need_int(body, "end"),
            command=as_str(body.get("command"), "command") or "",
            base_version=base(body),
            action=as_str(body.get("action"), "action"),
        )

    def r_split(request: Any, body: dict) -> Any:
        return split(svc, request.path_params["clip_id"], at=need_int(body, "at"), base_version=base(body))

    def r_merge(request: Any, body: dict) -> Any:
        return merge_next(svc, request.path_params["clip_id"], base_version=base(body))

    def r_delete(request: Any, body: dict) -> Any:
        return delete(svc, request.path_params["clip_id"], base_version=base(body))

    return [
        Route("/api/vocabulary", endpoint(r_vocab), name="vocabulary"),
        Route("/api/video/{video_id}/locate", endpoint(r_locate), name="video.locate"),
        Route("/api/clip/{clip_id}/model", endpoint(r_model), name="clip.model"),
        Route("/api/video/{video_id}/gap-preview", endpoint(r_gap_preview, gate=previews), name="video.gap-preview"),
        Route("/api/video/{video_id}/create", endpoint(r_create, svc), methods=["POST"], name="video.create"),
        Route("/api/clip/{clip_id}/split", endpoint(r_split, svc), methods=["POST"], name="clip.split"),
        Route("/api/clip/{clip_id}/merge-next", endpoint(r_merge, svc), methods=["POST"], name="clip.merge-next"),
        Route("/api/clip/{clip_id}/delete", endpoint(r_delete, svc), methods=["POST"], name="clip.delete"),
    ]


__all__ = [
    "vocabulary",
    "model_opinions",
    "locate",
    "gap_preview",
    "create",
    "split",
    "merge_next",
    "delete",
    "routes",
    "GAP_WINDOW",
]
