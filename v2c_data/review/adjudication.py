"""The page's side of consensus: every track of a video stacked, with where they differ and
how far they agree; an annotator's submit; a reviewer's adjudication (one audited batch,
:func:`v2c_data.annotate.consensus.adjudicate`).

>>> from v2c_data.examples import example_dataset
>>> from v2c_data import annotate as an
>>> from .service import ReviewService
>>> root = example_dataset("v_1\\n0 20\\nwait\\n\\n")
>>> for who, end in (("ana", 10), ("ben", 12)):
...     _ = an.add_clip(root, video_id="v", start=0, end=end, command="wait", track=who, actor=who, reason="r")
>>> t = video_tracks(ReviewService(root), "v")
>>> sorted(t["tracks"]), [c["clip_id"] for c in t["own"]], t["differ"], t["pairs"][0]["f1@50"]
(['ana', 'ben'], ['v_1'], [[10, 12]], 100.0)
"""

from __future__ import annotations

from itertools import combinations
from typing import Any, Callable

from starlette.routing import Route

from ..annotate.consensus import adjudicate, lane_labels
from ..annotate.segmetrics import segment_scores
from ..errors import ConfigError
from .service import ReviewService

#: What the page needs of each clip of a track.
FIELDS = ("clip_id", "start_frame", "end_frame", "command", "action", "track")


def _differ(labels: list[list[Any]]) -> list[list[int]]:
    """The frame ranges ``[start, end)`` where the tracks' frame-wise labels are not all equal."""
    out: list[list[int]] = []
    for f in range(min(map(len, labels)) if labels else 0):
        if len({lab[f] for lab in labels}) > 1:
            if out and out[-1][1] == f:
                out[-1][1] = f + 1
            else:
                out.append([f, f + 1])
    return out


def video_tracks(svc: ReviewService, video_id: str) -> dict[str, Any]:
    """Every track of ``video_id`` and its own clips, the ranges where the tracks differ, and the
    agreement of each pair (F1@10/25/50, Edit, frame accuracy of the commands)."""
    st = svc.full_state()
    rows = st.by_video.get(video_id, [])
    if not rows and svc._video_frames(video_id) is None:
        raise ConfigError(f"no video {video_id!r} in this dataset")
    tracks: dict[str, list[dict[str, Any]]] = {}
    own = []
    for r in rows:
        c = {k: r.get(k) for k in FIELDS}
        (tracks.setdefault(r["track"], []) if r.get("track") is not None else own).append(c)
    n = max([svc._video_frames(video_id) or 0] + [r["end_frame"] for r in rows])
    labels = lane_labels(tracks, n)
    pairs = []
    for a, b in combinations(sorted(tracks), 2):
        pairs.append({"a": a, "b": b, **segment_scores(labels[a], labels[b]).to_json()})
    return {
        "video_id": video_id,
        "version": st.version,
        "frames": n,
        "tracks": tracks,
        "own": own,
        "holders": svc.track_holders(video_id),
        "differ": _differ([labels[t] for t in sorted(tracks)]) if len(tracks) > 1 else [],
        "pairs": pairs,
    }


def _segments(body: dict[str, Any]) -> list[dict[str, Any]]:
    segs = body.get("segments")
    if not isinstance(segs, list) or not segs:
        raise ConfigError("segments must be a non-empty list of {start_frame, end_frame, command, track}")
    if len(segs) > 2000:
        raise ConfigError(f"{len(segs)} segments: at most 2000 in one adjudication")
    out = []
    for i, s in enumerate(segs):
        if not isinstance(s, dict):
            raise ConfigError(f"segment {i + 1} is not an object")
        extra = set(s) - {"start_frame", "end_frame", "command", "track", "action"}
        if extra:
            raise ConfigError(f"segment {i + 1}: unknown field(s) {', '.join(sorted(extra))}")
        if not isinstance(s.get("command"), str) or not (s.get("track") is None or isinstance(s["track"], str)):
            raise ConfigError(f"segment {i + 1}: command must be text, track text or null")
        out.append(s)
    return out


def routes(svc: ReviewService, endpoint: Callable[..., Any], base: Callable[[dict], int]) -> list[Any]:
    """The routes: ``GET /api/video/{id}/tracks``, ``POST …/adjudicate`` and ``POST …/submit``."""

    def r_tracks(request: Any, body: dict) -> Any:
        return video_tracks(svc, request.path_params["video_id"])

    def r_adjudicate(request: Any, body: dict) -> Any:
        vid = request.path_params["video_id"]
        res = adjudicate(svc.ds, vid, _segments(body), base_version=base(body), actor=svc.actor)
        return {"version": res.version, "batch_id": res.batch_id, "clip_ids": res.clip_ids, **video_tracks(svc, vid)}

    def r_submit(request: Any, body: dict) -> Any:
        return svc.submit_track(request.path_params["video_id"])

    return [
        Route("/api/video/{video_id}/tracks", endpoint(r_tracks), name="video.tracks"),
        Route(
            "/api/video/{video_id}/adjudicate", endpoint(r_adjudicate, svc), methods=["POST"], name="video.adjudicate"
        ),
        Route("/api/video/{video_id}/submit", endpoint(r_submit, svc), methods=["POST"], name="video.submit"),
    ]


__all__ = ["video_tracks", "routes", "FIELDS"]
