"""Validation of edited clips: the rules import applies, plus the video's frames, a known video and
no new overlap (:func:`check_clip`, the one check every path that makes or moves a clip calls:
edit, add, split, merge, the page's create / edit / split / merge and the team API, which all go
through :mod:`.ops`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import pyarrow.compute as pc

from ..annotations.common import INT64_MAX, check_ids, command_problem, markup_problem
from ..dataset import read_parquet_checked
from ..journal import Live
from .errors import EditRefused
from .text import MAX_COMMAND, checked_text

_VIDEOS: dict[str, tuple[tuple, dict[str, int], frozenset[str]]] = {}


def normalise_command(command: str, clip_id: str | None = None) -> str:
    """A command as import stores it: one line, lower-case ASCII words, single spaces.

    >>> normalise_command("  Righthand  carry spatula ")
    'righthand carry spatula'
    """
    text = checked_text(command, "command", max_len=MAX_COMMAND, clip_id=clip_id)
    text = " ".join(text.split()).lower()
    if not text.isascii():
        raise EditRefused(f"command {text!r} is not ASCII (commands are lower-case English words)", clip_id)
    bad = command_problem(text) or markup_problem(text)
    if bad:
        raise EditRefused(bad, clip_id)
    return text


def frame(value: Any, what: str, clip_id: str | None) -> int:
    """A frame number: a non-negative integer that fits int64."""
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, str) and value.isascii() and value.isdigit():
            value = int(value)
        else:
            raise EditRefused(f"{what} {value!r} is not a non-negative integer", clip_id)
    if value < 0:
        raise EditRefused(f"{what} {value} is negative", clip_id)
    if value > INT64_MAX:
        raise EditRefused(f"{what} {value} does not fit in 64 bits", clip_id)
    return value


def _videos_file(root: Path) -> tuple[dict[str, int], frozenset[str]]:
    """``(video_id -> frames_decodable, every video id)`` of videos.parquet (cached while unchanged)."""
    p = Path(root) / "videos.parquet"
    if not p.exists():
        return {}, frozenset()
    st = p.stat()
    sig = (st.st_mtime_ns, st.st_size, st.st_ino)
    hit = _VIDEOS.get(str(p))
    if hit and hit[0] == sig:
        return hit[1], hit[2]
    t = read_parquet_checked(p, "videos")
    ids = t.column("video_id").to_pylist()
    out = {v: n for v, n in zip(ids, t.column("frames_decodable").to_pylist()) if n is not None}
    _VIDEOS[str(p)] = (sig, out, frozenset(ids))
    return out, frozenset(ids)


def decodable_frames(root: Path) -> dict[str, int]:
    """``video_id -> frames_decodable`` from videos.parquet (cached while the file is unchanged)."""
    return _videos_file(root)[0]


def known_videos(root: Path) -> frozenset[str]:
    """The video ids of videos.parquet (indexed by segment, or registered by add-videos)."""
    return _videos_file(root)[1]


def check_clip(
    lv: Live, root: Path, row: dict[str, Any], *, held: Iterable[tuple[int, int]] = (), ignore: Iterable[str] = ()
) -> None:
    """Refuse a clip row that breaks the dataset's clip rules (raises :class:`EditRefused`):

    * what import refuses (ids, frames, command) and frames past the video's decodable ones
      (:func:`check_row`);
    * a video the dataset does not know (neither in videos.parquet nor holding a clip);
    * an overlap with another clip of the video (of the same track: each annotator's track of
      a video is its own lane, and the video's own clips, track null, are another), unless the dataset already holds it: ``held``
      are the ranges the change replaces (an edited clip's old frames, a split or merged clip's),
      and an overlap one of them already had is kept; ``ignore`` are clips the change removes.

    Shared boundaries are no overlap (the end frame is exclusive).
    """
    check_row(row, root)
    cid, vid, s, e = row["clip_id"], row["video_id"], row["start_frame"], row["end_frame"]
    track = row.get("track")
    held = list(held)
    if any(hs <= s and e <= he for hs, he in held):
        now = lv.row(cid)
        if now is not None and now["video_id"] == vid:
            # within frames the change replaces (an edit of the command alone, a shrunk clip):
            # whatever it overlaps, one of those ranges overlapped already, and is kept (below);
            # the video holds this clip, so it is known. No scan of the video's clips.
            return
    with lv.lock:
        t = lv.table()
        same = t.filter(pc.equal(t.column("video_id"), vid))
        if same.num_rows:
            known = True
            lane = same.column("track")  # each annotator's track is its own lane: no overlap within one
            same = same.filter(pc.is_null(lane) if track is None else pc.equal(lane, track))
        else:
            known = False
        rows = same.select(["clip_id", "start_frame", "end_frame"]).to_pylist()
    if not known and vid not in known_videos(root):
        raise EditRefused(
            f"clip {cid}: video {vid!r} is not known to this dataset (no clip of it, not in "
            "videos.parquet); register it with `v2c-data add-videos` or import its annotations",
            cid,
        )
    skip = {cid, *ignore}
    for o in rows:
        if o["clip_id"] in skip or not (o["start_frame"] < e and s < o["end_frame"]):
            continue
        if any(hs < o["end_frame"] and o["start_frame"] < he for hs, he in held):
            continue  # an overlap the dataset already holds (imported so): kept, not made
        raise EditRefused(
            f"clip {cid}: frames [{s}, {e}) overlap clip {o['clip_id']} [{o['start_frame']}, "
            f"{o['end_frame']}) of video {vid}{f' (track {track})' if track else ''}; clips of a video "
            "do not overlap (move that clip's boundary first)",
            cid,
        )


def check_row(row: dict[str, Any], root: Path) -> None:
    """Refuse a clip row that import would refuse, or frames outside its decodable video."""
    cid = row["clip_id"]
    bad = check_ids(cid, row["video_id"])
    if bad:
        raise EditRefused(f"clip {cid}: {bad}", cid)
    if row.get("track") is not None:  # a team member's name: one line of printable text, as an actor's
        if checked_text(row["track"], "track", max_len=64, clip_id=cid) != row["track"] or not row["track"].strip():
            raise EditRefused(f"clip {cid}: track {row['track']!r} is not a name (one line, no outer spaces)", cid)
    s = frame(row["start_frame"], "start frame", cid)
    e = frame(row["end_frame"], "end frame", cid)
    if s >= e:
        raise EditRefused(f"clip {cid}: start frame {s} is not before end frame {e}", cid)
    limit = decodable_frames(root).get(row["video_id"])
    if limit is not None and e > limit:
        raise EditRefused(
            f"clip {cid}: end frame {e} is past the {limit} decodable frames of video {row['video_id']}", cid
        )
    normalise_command(row["command"], cid)
