"""Several annotators on one video: which of its clips are the data.

When a video is given to several people (``assign --overlap``), each one's clips carry their
name in the ``track`` column; they live in the journal like any clip (history, revert,
versions). A video's own clips have no track: the clips it was imported with, or the result a
reviewer adjudicated from the tracks. What is data of a video, for ``split``, training and
export (through :func:`v2c_data.annotations.proposed.without_proposed`):

* its clips without a track, when it has any (the tracks are then only kept for agreement);
* else its only track, when one person annotated it (and it was not given to several people:
  then that track is one person's work in progress);
* else nothing: two or more tracks nobody adjudicated are left out, and counted.

>>> import pyarrow as pa
>>> t = pa.table({"clip_id": ["a_1", "a_2", "b_1", "c_1", "c_2", "c_3"],
...               "video_id": ["a", "a", "b", "c", "c", "c"],
...               "track": ["ana", None, "ana", "ana", "ben", "ben"]})
>>> r = track_rule(t)
>>> sorted(r.left_out), r.videos_left_out
(['a_1', 'c_1', 'c_2', 'c_3'], ['c'])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import pyarrow as pa
import pyarrow.compute as pc


@dataclass(frozen=True)
class TrackRule:
    """What the rule leaves out: clip ids, and the videos whose tracks nobody adjudicated."""

    left_out: frozenset[str] = field(default_factory=frozenset)
    videos_left_out: list[str] = field(default_factory=list)


def tracked(clips: pa.Table) -> bool:
    """Whether any clip of ``clips`` belongs to a track (the common case, none, is one check)."""
    return "track" in clips.column_names and clips.column("track").null_count < clips.num_rows


#: dataset.json's list of the videos given to several annotators (``assign --overlap``): one
#: track of such a video is one person's work in progress, not the video's data.
OVERLAP_KEY = "overlap_videos"


def overlap_videos(meta: dict) -> frozenset[str]:
    """The videos ``assign --overlap`` gave to several people, from a dataset's ``meta``."""
    return frozenset(meta.get(OVERLAP_KEY) or ())


def track_rule(clips: pa.Table, overlap: frozenset[str] = frozenset()) -> TrackRule:
    """Apply the module's rule to ``clips`` (a table with ``clip_id``, ``video_id``, ``track``);
    ``overlap``: videos given to several people, whose single track is no data either."""
    if not tracked(clips):
        return TrackRule()
    t = clips.select(["clip_id", "video_id", "track"]).to_pydict()
    return rule_of_rows(zip(t["clip_id"], t["video_id"], t["track"]), overlap)


def rule_of_rows(rows: Iterable[tuple[str, str, str | None]], overlap: frozenset[str] = frozenset()) -> TrackRule:
    """The rule over ``(clip_id, video_id, track)`` triples (what :func:`track_rule` reads of a table)."""
    rows = list(rows)
    own: set[str] = set()
    tracks: dict[str, set[str]] = {}
    for _, vid, tr in rows:
        if tr is None:
            own.add(vid)
        else:
            tracks.setdefault(vid, set()).add(tr)
    unjudged = sorted(v for v, trs in tracks.items() if v not in own and (len(trs) > 1 or v in overlap))
    drop = set(unjudged)
    left = {cid for cid, vid, tr in rows if tr is not None and (vid in own or vid in drop)}
    return TrackRule(frozenset(left), unjudged)


def track_mask(clips: pa.Table, rule: TrackRule) -> pa.Array:
    """For each row of ``clips``: does ``rule`` leave it out?"""
    col = clips.column("clip_id").combine_chunks()
    if not rule.left_out:
        return pa.array([False] * len(col), pa.bool_())
    return pc.is_in(col, value_set=pa.array(sorted(rule.left_out), pa.string()))


def tracks_note(videos: int) -> str:
    """The one line a stage prints for the videos it left out ('' for none).

    >>> tracks_note(3)
    '3 video(s) annotated by several people that nobody adjudicated yet left out (agree --tracks; adjudicate on the review page)'
    """
    if not videos:
        return ""
    return (
        f"{videos} video(s) annotated by several people that nobody adjudicated yet left out "
        "(agree --tracks; adjudicate on the review page)"
    )


__all__ = [
    "TrackRule",
    "OVERLAP_KEY",
    "overlap_videos",
    "tracked",
    "track_rule",
    "rule_of_rows",
    "track_mask",
    "tracks_note",
]
