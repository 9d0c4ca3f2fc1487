"""Which videos make which LeRobot episode: one per video, or one per recording (its cameras).

``--cameras video`` (the default): every video with clips is an episode with one camera key.
``--cameras recording``: where the layout names the cameras of one recording (Breakfast:
``P03_cam01_P03_coffee`` and ``P03_cam02_P03_coffee`` are cameras ``cam01`` and ``cam02`` of
recording ``P03_coffee``), a recording is an episode with a key per camera
(``observation.images.cam01`` …). Every recording must then have every camera (LeRobot's
features are the dataset's, not an episode's), its cameras are cut to the frames they all
have, and its clips (the language of its frames) must come from one camera, or be the same
on each.

>>> [(p.video_id, p.cameras) for p in per_video(["a", "b"], "observation.images.camera")]
[('a', {'observation.images.camera': 'a'}), ('b', {'observation.images.camera': 'b'})]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from ..ids import parse_video_id
from ..records import ClipRecord

CAMERA_MODES = ("video", "recording")
KEY_PREFIX = "observation.images."


@dataclass(frozen=True)
class EpisodePlan:
    """One episode: the video whose clips are its language, and its videos by camera key."""

    video_id: str
    cameras: dict[str, str]
    frames: int | None = None  # every camera cut to this many frames (None: the video's own)


def per_video(order: list[str], key: str) -> list[EpisodePlan]:
    """One episode per video, ``order`` kept."""
    return [EpisodePlan(v, {key: v}) for v in order]


def per_recording(
    order: list[str], by_video: dict[str, list[ClipRecord]], videos: dict[str, dict[str, Any]]
) -> list[EpisodePlan]:
    """One episode per recording of the videos in ``order`` (module docs); raises
    :class:`~v2c_data.errors.ConfigError` naming the recording that cannot be one."""
    recordings: dict[str, dict[str, str]] = {}
    for vid, row in videos.items():
        parts = parse_video_id(vid)
        if parts is not None and row.get("status") in (None, "ok"):
            recordings.setdefault(f"{parts.person}_{parts.activity}", {})[parts.camera] = vid
    plans: list[EpisodePlan] = []
    seen: set[str] = set()
    for vid in order:
        parts = parse_video_id(vid)
        if parts is None:
            raise ConfigError(
                f"video {vid}: its id names no recording and camera (--cameras recording needs the Breakfast layout)"
            )
        rec = f"{parts.person}_{parts.activity}"
        if rec in seen:
            continue
        seen.add(rec)
        cams = recordings[rec]
        annotated = [v for v in cams.values() if by_video.get(v)]
        ref = sorted(annotated)[0]
        for other in annotated:
            if _clip_key(by_video[other]) != _clip_key(by_video[ref]):
                raise ConfigError(
                    f"recording {rec}: the clips of {ref} and {other} differ; annotate one camera, or export "
                    "with --cameras video (an episode per video)"
                )
        n = min(int(videos[v].get("frames_decodable") or videos[v].get("frames_reported") or 0) for v in cams.values())
        plans.append(EpisodePlan(ref, {KEY_PREFIX + c: v for c, v in sorted(cams.items())}, n or None))
    keys = {k for p in plans for k in p.cameras}
    for p in plans:
        if set(p.cameras) != keys:
            missing = ", ".join(sorted(k.removeprefix(KEY_PREFIX) for k in keys - set(p.cameras)))
            raise ConfigError(
                f"recording of {p.video_id}: no video of camera {missing}; every episode of a LeRobot dataset "
                "has every camera (export with --cameras video, one episode per video)"
            )
    return plans


def _clip_key(clips: list[ClipRecord]) -> list[tuple[int, int, str]]:
    return sorted((c.start_frame, c.end_frame, c.command) for c in clips)


__all__ = ["EpisodePlan", "per_video", "per_recording", "CAMERA_MODES"]
