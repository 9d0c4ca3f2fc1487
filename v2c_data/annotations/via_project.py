"""VIA 3 project JSON (what VIA 3's "Open a VIA Project" loads), both ways.

VIA 3 opens only its own project JSON (and COCO / WebVTT); its CSV is export-only. The
project (the structure of ``_via_data.js`` in ox-vgg/via, ``data_format_version`` 3.1.1):

* ``project``: VIA's local-project markers (``__VIA_PROJECT_ID__`` …: any other ``pid`` makes
  VIA treat it as a shared project) and ``vid_list``, one view per video;
* ``config``: ``file.loc_prefix`` and the ``ui`` settings VIA reads when a view opens;
* ``attribute``: text attributes of temporal segments (anchor ``FILE1_Z2_XY0``): ``track``
  first (VIA draws one timeline row per value of the first attribute: all clips in one row),
  then ``command``, ``clip_id``, ``split``;
* ``file``: one per video (type 4, video): with ``--media-url`` a URL (``loc`` 2) VIA plays,
  else a local file (``loc`` 1) that VIA asks the user to pick;
* ``view``: ``{"fid_list": [fid]}``; ``metadata``: one item per clip, ``z = [t_start, t_end]``
  in seconds (each frame boundary, exact to 6 decimals), ``xy = []``, ``av`` the attributes.

``v2c`` (ignored by VIA) maps each file id to its video id, frame rate and, for a playable
copy, the source frame of its first frame. **Import** reads any VIA 3 project: segments are
metadata with two times and no region; a file's video from ``v2c``, else its segments' clip
ids, the Breakfast layout of its name, its name (:func:`.via.video_of_file`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..errors import Location
from ..ids import split_clip_id
from .common import DocumentProblem, ParseResult, annotated_end, load_document
from .segments import Segment, segments_to_records, tool_format
from .timecode import DEFAULT_FPS, fps_problem, frame_to_seconds, seconds_to_frame
from .via import ANCHOR, TEXT, parse_via, video_of_file

FORMAT = "via"
MAX_BYTES = 512 * 2**20
VIDEO, LOCAL, URL = 4, 1, 2  # VIA's _VIA_FILE_TYPE.VIDEO, _VIA_FILE_LOC.LOCAL / URIHTTP
TRACK = "clips"
ATTRIBUTES = {
    "1": {
        "aname": "track",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "one timeline row for the clips",
        "options": {},
        "default_option_id": "",
    },
    "2": {
        "aname": "command",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "the clip's command",
        "options": {},
        "default_option_id": "",
    },
    "3": {
        "aname": "clip_id",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "v2c-data clip id (leave empty on a new segment)",
        "options": {},
        "default_option_id": "",
    },
    "4": {
        "aname": "split",
        "anchor_id": ANCHOR,
        "type": TEXT,
        "desc": "train / test / …",
        "options": {},
        "default_option_id": "",
    },
}


def export_via_project(
    rows: list[dict[str, Any]],
    videos: dict[str, dict[str, Any]],
    media_of: dict[str, str],
    name: str = "v2c-data clips",
) -> bytes:
    """The VIA 3 project JSON of ``rows`` (clips.parquet rows).

    ``videos``: video id -> ``{fps, media_url?, path?, frame_offset?}`` (a playable copy's
    times start at its first frame); ``media_of``: video id -> the file name VIA shows.
    """
    vids = sorted({r["video_id"] for r in rows})
    file, view, meta, v2c = {}, {}, {}, {}
    for i, vid in enumerate(vids, start=1):
        v = videos.get(vid, {})
        fid = str(i)
        url = v.get("media_url")
        file[fid] = {"fid": fid, "fname": media_of[vid], "type": VIDEO, "loc": URL if url else LOCAL, "src": url or ""}
        view[fid] = {"fid_list": [fid]}
        fps = float(v.get("fps") or DEFAULT_FPS)
        v2c[fid] = {"video_id": vid, "fps": fps, "frame_offset": int(v.get("frame_offset") or 0)}
    fid_of = {vid: str(i) for i, vid in enumerate(vids, start=1)}
    for r in sorted(rows, key=lambda r: (r["video_id"], r["start_frame"], r["clip_id"])):
        fid = fid_of[r["video_id"]]
        fps, off = v2c[fid]["fps"], v2c[fid]["frame_offset"]
        z = [
            float(frame_to_seconds(int(r["start_frame"]) - off, fps)),
            float(frame_to_seconds(annotated_end(r) - off, fps)),
        ]
        av = {"1": TRACK, "2": r["command"], "3": r["clip_id"]}
        if r.get("split"):
            av["4"] = r["split"]
        meta[f"{fid}_{r['clip_id']}"] = {"vid": fid, "flg": 0, "z": z, "xy": [], "av": av}
    doc = {
        "project": {
            "pid": "__VIA_PROJECT_ID__",
            "rev": "__VIA_PROJECT_REV_ID__",
            "rev_timestamp": "__VIA_PROJECT_REV_TIMESTAMP__",
            "pname": name,
            "creator": "v2c-data, for VGG Image Annotator (http://www.robots.ox.ac.uk/~vgg/software/via)",
            "created": 0,
            "data_format_version": "3.1.1",
            "vid_list": list(view),
        },
        "config": {
            "file": {"loc_prefix": {"1": "", "2": "", "3": "", "4": ""}},
            "ui": {
                "file_content_align": "center",
                "file_metadata_editor_visible": True,
                "spatial_metadata_editor_visible": True,
                "temporal_segment_metadata_editor_visible": True,
                "spatial_region_label_attribute_id": "",
                "gtimeline_visible_row_count": "4",
            },
        },
        "attribute": ATTRIBUTES,
        "file": file,
        "view": view,
        "metadata": meta,
        "v2c": v2c,
    }
    return (json.dumps(doc, indent=1, ensure_ascii=False) + "\n").encode("utf-8")


def _decode(data: bytes) -> Any:
    try:
        return json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as e:
        raise DocumentProblem(f"not valid UTF-8 (byte {e.start + 1})") from e
    except (json.JSONDecodeError, RecursionError) as e:
        raise DocumentProblem(
            f"not valid JSON: {getattr(e, 'msg', 'nested too deeply')}", getattr(e, "lineno", None)
        ) from e


def _resolve_files(
    rows: list[tuple[str, str, dict[str, Any], list[Any]]], files: dict, ours: dict, fps: float | None
) -> tuple[dict[str, tuple[str | None, str, float, int]], dict[str, set[str]]]:
    """For each file of the segments: ``(video id, how it was found, fps, frame offset)``; and
    the files each video id was read from (more than one: the videos need naming)."""
    clip_videos: dict[str, set[str]] = {}
    for _, fid, values, _ in rows:
        ck = split_clip_id(values["clip_id"]) if isinstance(values.get("clip_id"), str) else None
        clip_videos.setdefault(fid, set()).update([ck[0]] if ck else [])
    resolved: dict[str, tuple[str | None, str, float, int]] = {}
    for fid in clip_videos:
        f = files.get(fid) if isinstance(files.get(fid), dict) else {}
        fname = str(f.get("fname") or fid)
        mine = ours.get(fid) if isinstance(ours.get(fid), dict) else {}
        named = {fname: mine} if isinstance(mine.get("video_id"), str) else {}
        vid, how = video_of_file(fname, clip_videos[fid], named)
        rate = fps or mine.get("fps") or DEFAULT_FPS
        if fps_problem(rate):
            rate = DEFAULT_FPS
        off = mine.get("frame_offset") if isinstance(mine.get("frame_offset"), int) else 0
        resolved[fid] = (vid, f"file {fname!r} ({how})", rate, off)
    by_video: dict[str, set[str]] = {}
    for fid, (vid, *_rest) in resolved.items():
        if vid:
            by_video.setdefault(vid, set()).add(fid)
    return resolved, by_video


def parse_via_project(path: str | os.PathLike, split: str | None = None, fps: float | None = None) -> ParseResult:
    """Parse a VIA 3 project JSON (see the module docs)."""
    path = Path(path)
    res = ParseResult()
    name = path.name
    doc = load_document(path, MAX_BYTES, _decode, res)
    if doc is None:
        return res

    def bad(msg: str) -> ParseResult:
        res.problems.append((Location(name), msg))
        return res

    if not isinstance(doc, dict) or not isinstance(doc.get("project"), dict):
        return bad("not a VIA 3 project (a JSON object with a 'project')")
    files, views, metas = (doc.get(k) or {} for k in ("file", "view", "metadata"))
    attrs = doc.get("attribute") or {}
    ours = doc.get("v2c") if isinstance(doc.get("v2c"), dict) else {}
    if not all(isinstance(x, dict) for x in (files, views, metas, attrs)):
        return bad("'file', 'view', 'metadata' and 'attribute' must be JSON objects")
    names = {str(k): (a.get("aname") if isinstance(a, dict) else str(a)) for k, a in attrs.items()}
    rows: list[tuple[str, str, dict[str, Any], list[Any]]] = []  # (metadata id, file id, attributes, z)
    for mid, m in metas.items():
        where = f"metadata {str(mid)[:40]}"
        if not isinstance(m, dict):
            res.problems.append((Location(name), f"{where}: not an object"))
            continue
        z, xy, av = m.get("z"), m.get("xy"), m.get("av") or {}
        if xy or not isinstance(z, list) or len(z) != 2:
            continue  # a region, a still frame or a file's attribute: not a temporal segment
        view = views.get(str(m.get("vid")))
        fids = view.get("fid_list") if isinstance(view, dict) else None
        if not isinstance(fids, list) or len(fids) != 1 or not isinstance(av, dict):
            res.problems.append((Location(name), f"{where}: its view {m.get('vid')!r} shows no single file"))
            continue
        rows.append((str(mid), str(fids[0]), {names.get(str(k), str(k)): v for k, v in av.items()}, z))
    resolved, by_video = _resolve_files(rows, files, ours, fps)
    segs = []
    for mid, fid, values, z in rows:
        vid, how, rate, off = resolved[fid]
        where = f"metadata {mid[:40]}"
        command = values.get("command")
        if command is None:
            rest = {k: v for k, v in values.items() if k not in ("track", "clip_id", "split")}
            command = next(iter(rest.values())) if len(rest) == 1 else None
        why = None
        if vid is None:
            why = f"{how}: no video id"
        elif len(by_video[vid]) > 1:
            why = f"files {', '.join(sorted(by_video[vid]))} all read as video {vid} ({how}): name the videos"
        elif not isinstance(command, str):
            why = f"no 'command' text among the attributes {', '.join(values)[:80] or 'none'}"
        else:
            try:
                if not all(isinstance(t, (int, float)) and not isinstance(t, bool) for t in z):
                    raise TypeError
                start, end = (seconds_to_frame(t, rate) + off for t in z)
            except (ValueError, TypeError, OverflowError):
                why = f"times {str(z)[:60]} are not seconds"
        if why:
            res.problems.append((Location(name), f"{where}: {why}"))
            continue
        cid, sp = values.get("clip_id"), values.get("split")
        segs.append(
            Segment(
                vid,
                start,
                end,
                command,
                clip_id=cid if isinstance(cid, str) and cid else None,
                split=sp if isinstance(sp, str) and sp else None,
                where=where,
            )
        )
    segments_to_records(segs, FORMAT, name, split, res)
    return res


def parse_via_any(path: str | os.PathLike, split: str | None = None, fps: float | None = None) -> ParseResult:
    """A VIA 3 project JSON (:func:`parse_via_project`) or VIA's CSV export (:func:`.via.parse_via`),
    told apart by the first character that is not white space."""
    try:
        with open(path, "rb") as f:
            head = f.read(64).lstrip(b"\xef\xbb\xbf \t\r\n")
    except OSError:
        head = b""
    return (parse_via_project if head.startswith(b"{") else parse_via)(path, split, fps)


ANNOTATION_FORMATS = (
    tool_format("via", parse_via_any, "VIA 3 project JSON (Project → Save) or its temporal-segment CSV export (--fps)"),
)
