"""Label Studio: video timeline segments (the ``TimelineLabels`` tag), both ways.

**Export** writes ``label-studio/tasks.json`` (one task per video, the clips as
*pre-annotations* in ``predictions``, so a team reviews them in Label Studio) and
``label-studio/label_config.xml`` (the labelling interface to paste into the project).
Each clip is one region, three results that share the region id (= the clip id):

* ``timelinelabels`` (from ``action``): ``ranges: [{start, end}]`` and the action class
  (``unlabelled`` before tag-actions);
* ``textarea`` (from ``command``, per region): the command;
* ``choices`` (from ``split``, per region): the split.

Frames: Label Studio numbers a video's frames from **1** and a range includes its end
frame; a clip ``[s, e)`` (0-based, end exclusive) is the range ``{start: s + 1, end: e}``.
The label config sets ``frameRate`` from each task's ``fps`` so the two frame counts agree.

**Import** reads Label Studio's JSON export (a list of tasks, or one task): per task the
newest annotation that was not cancelled (by ``id``), else the newest prediction. The
video id is ``data.video_id`` or the video file's name without extension. A region
without a ``command`` text uses its label as the command; beside a command, the label is
the clip's action class (so relabelling a region in Label Studio changes the class: an import
into the dataset says so, and applies it with ``--update``). Legacy audio-synced ``labels``
regions (``start``/``end`` in seconds) are read too, rounded to frames as in
:mod:`.timecode`. Other result types (``videorectangle`` …) are not segments and are skipped.
When a task's ``fps`` differs from the frame rate asked for, frames are converted
through time (nearest frame). The JSON_MIN export is refused with what it lacks.
"""

from __future__ import annotations

import json
import os
from fractions import Fraction
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import parse_qs, unquote, urlparse
from xml.sax.saxutils import quoteattr

from ..errors import Location
from ..fsutil import atomic_write_bytes
from .common import DocumentProblem, ParseResult, annotated_end, load_document, rows_by_video
from .segments import Segment, segments_to_records, tool_format
from .timecode import DEFAULT_FPS, fps_problem, seconds_to_frame

FORMAT = "label-studio"
#: The label of a region whose clip has no action class yet (before tag-actions).
UNLABELLED = "unlabelled"
MAX_BYTES = 512 * 2**20
#: What a Label Studio export does not carry (derived columns come back with tag-actions).
NOT_EXPORTED = (
    "verb/pos_tags (derived; rerun tag-actions)",
    "end_frame clamping by segment (the annotated end is exported)",
)


# -- export ------------------------------------------------------------------------------------
def export_label_studio(
    rows: list[dict[str, Any]], out: Path, videos: dict[str, dict[str, Any]], model_version: str
) -> list[Path]:
    """Write tasks.json + label_config.xml for ``rows`` (clips.parquet rows) into ``out/label-studio``."""
    d = out / "label-studio"
    d.mkdir(parents=True, exist_ok=True)
    tasks = []
    for vid, rs in rows_by_video(rows):
        v = videos.get(vid, {})
        result: list[dict[str, Any]] = []
        for r in sorted(rs, key=lambda r: (r["start_frame"], r["clip_id"])):
            rng = {"start": int(r["start_frame"]) + 1, "end": annotated_end(r)}
            base = {"id": r["clip_id"], "to_name": "video", "origin": "prediction"}
            result.append(
                {
                    **base,
                    "from_name": "action",
                    "type": "timelinelabels",
                    "value": {"ranges": [rng], "timelinelabels": [r.get("action") or UNLABELLED]},
                }
            )
            result.append({**base, "from_name": "command", "type": "textarea", "value": {"text": [r["command"]]}})
            if r.get("split"):
                result.append({**base, "from_name": "split", "type": "choices", "value": {"choices": [r["split"]]}})
        data = {
            "video": v.get("media_url") or v.get("path") or f"{vid}.avi",
            "video_id": vid,
            "fps": float(v.get("fps") or DEFAULT_FPS),
        }
        if v.get("frame_offset") is not None:  # a playable copy: the source frame of its first frame
            data["frame_offset"] = int(v["frame_offset"])
        tasks.append({"data": data, "predictions": [{"model_version": model_version, "result": result}]})
    labels = sorted({r.get("action") or UNLABELLED for r in rows})
    splits = sorted({r["split"] for r in rows if r.get("split")})
    p_tasks, p_conf = d / "tasks.json", d / "label_config.xml"
    atomic_write_bytes(p_tasks, (json.dumps(tasks, indent=1, ensure_ascii=False) + "\n").encode())
    atomic_write_bytes(p_conf, label_config(labels, splits).encode())
    return [p_tasks, p_conf]


def label_config(labels: list[str], splits: list[str]) -> str:
    """The labelling interface: video, timeline labels, a command text and a split per region."""
    lab = "\n".join(f"    <Label value={quoteattr(x)}/>" for x in labels)
    spl = "\n".join(f"    <Choice value={quoteattr(x)}/>" for x in splits)
    return (
        f'<View>\n  <Video name="video" value="$video" frameRate="$fps" timelineHeight="120"/>\n'
        f'  <TimelineLabels name="action" toName="video">\n{lab}\n  </TimelineLabels>\n'
        '  <TextArea name="command" toName="video" perRegion="true" editable="true" maxSubmissions="1"/>\n'
        f'  <Choices name="split" toName="video" perRegion="true">\n{spl}\n  </Choices>\n</View>\n'
    )


# -- import ------------------------------------------------------------------------------------
def _decode_json(data: bytes) -> Any:
    """The JSON document in ``data`` (UTF-8, a BOM tolerated); :class:`DocumentProblem` if none."""
    try:
        return json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as e:
        raise DocumentProblem(f"not valid UTF-8 (byte {e.start + 1})") from e
    except (json.JSONDecodeError, RecursionError) as e:
        line = getattr(e, "lineno", None)
        raise DocumentProblem(f"not valid JSON: {getattr(e, 'msg', 'nested too deeply')}", line) from e


def parse_label_studio(path: str | os.PathLike, split: str | None = None, fps: float | None = None) -> ParseResult:
    """Parse a Label Studio JSON export of video timeline segments (see the module docs)."""
    path = Path(path)
    res = ParseResult()
    name = path.name
    doc = load_document(path, MAX_BYTES, _decode_json, res)
    if doc is None:
        return res
    tasks = doc if isinstance(doc, list) else [doc]
    if tasks and all(isinstance(t, dict) and "data" not in t for t in tasks) and any(map(_looks_min, tasks)):
        res.problems.append((Location(name), JSON_MIN))
        return res
    segs: list[Segment] = []
    for i, task in enumerate(tasks, start=1):
        where = f"task {i}"
        if not isinstance(task, dict):
            res.problems.append((Location(name), f"{where}: expected a JSON object (a Label Studio task)"))
            continue
        if "id" in task and isinstance(task["id"], (int, str)):
            where = f"task {i} (id {str(task['id'])[:40]})"
        segs.extend(_task_segments(task, where, fps, name, res))
    segments_to_records(segs, FORMAT, name, split, res)
    return res


#: What a JSON_MIN export lacks (said instead of "no 'data' object" for each of its tasks).
JSON_MIN = (
    "this looks like Label Studio's JSON_MIN export (each task flattened: its data and one annotation's "
    "values side by side, no 'data', 'annotations' or region ids), which drops the region ids that name our "
    "clips and the link between a range and its command and split; export the project as JSON instead "
    "(Export → JSON, or GET /api/projects/ID/export?exportType=JSON)"
)


def _looks_min(task: dict[str, Any]) -> bool:
    """A JSON_MIN task: annotation fields at the top, a region list (``[{"ranges": …}]``) as a value, or
    (a task nobody annotated) the task's video at the top with no annotations or predictions."""
    if {"annotation_id", "annotator", "lead_time"} & set(task):
        return True
    if {"video", "video_id"} & set(task) and not {"annotations", "predictions"} & set(task):
        return True
    return any(
        isinstance(v, list) and v and all(isinstance(x, dict) and "ranges" in x for x in v) for v in task.values()
    )


def _task_segments(task: dict[str, Any], where: str, fps: float | None, name: str, res: ParseResult) -> list[Segment]:
    def bad(msg: str) -> list[Segment]:
        res.problems.append((Location(name), f"{where}: {msg}"))
        return []

    data = task.get("data")
    if not isinstance(data, dict):
        return bad("no 'data' object (the task's video)")
    video_id = data.get("video_id")
    if video_id is None:
        video_id = _stem_of_url(data.get("video"))
        if video_id is None:
            return bad("no data.video_id and no data.video file name to take the video id from")
    if not isinstance(video_id, str):
        return bad(f"data.video_id {video_id!r} is not text")
    own = data.get("fps")  # the task's frame rate, when it says (our export does)
    if own is not None and fps_problem(own):
        return bad(f"data.fps: {fps_problem(own)}")
    # convert the task's frames to the asked frame rate when the two differ
    scale = (own, fps) if fps is not None and own is not None and Fraction(str(own)) != Fraction(str(fps)) else None
    rate = fps or own or DEFAULT_FPS  # for regions timed in seconds
    result = _pick_result(task)
    if isinstance(result, str):
        return bad(result)
    by_id: dict[str, dict[str, Any]] = {}
    order: list[str] = []
    for j, r in enumerate(result, start=1):
        if not isinstance(r, dict) or not isinstance(r.get("value"), dict):
            return bad(f"result {j} is not an object with a 'value'")
        rid = r.get("id")
        rid = str(rid) if isinstance(rid, (str, int)) and not isinstance(rid, bool) else f"#{j}"
        if rid not in by_id:
            by_id[rid] = {}
            order.append(rid)
        by_id[rid].setdefault(str(r.get("type")), r)
    segs = []
    for rid in order:
        seg = _region_segment(rid, by_id[rid], video_id, scale, rate, f"{where} region {rid[:40]}", res, name)
        if seg is not None:
            segs.append(seg)
    return segs


#: A task of Label Studio's JSON export that holds only pre-annotations: ``"predictions": [1]``.
IDS_ONLY = (
    "it holds no annotations, and its predictions are ids only ('predictions': [1], as Label Studio's "
    "JSON export lists the pre-annotations of a task nobody annotated), so there are no segments to "
    "import: annotate (or accept the predictions of) the tasks in Label Studio first, or export a "
    "snapshot whose predictions are whole (POST /api/projects/ID/exports with serialization_options "
    '{"predictions": {"only_id": false}}) to import the predictions themselves'
)


def _pick_result(task: dict[str, Any]) -> list[Any] | str:
    anns = task.get("annotations") or []
    preds = task.get("predictions") or []
    if not isinstance(anns, list) or not isinstance(preds, list):
        return "'annotations' and 'predictions' must be lists"
    live = [a for a in anns if isinstance(a, dict) and not a.get("was_cancelled")]
    pool = live or [p for p in preds if isinstance(p, dict)]
    if not pool and preds and all(isinstance(p, int) and not isinstance(p, bool) for p in preds):
        return IDS_ONLY
    if not pool:
        return []
    pick = max(enumerate(pool), key=lambda ia: (_num(ia[1].get("id")), ia[0]))[1]
    result = pick.get("result", [])
    return result if isinstance(result, list) else "the annotation's 'result' is not a list"


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else -1.0


def _region_segment(
    rid: str,
    parts: dict[str, dict[str, Any]],
    video_id: str,
    scale: tuple[Any, Any] | None,
    rate: Any,
    where: str,
    res: ParseResult,
    name: str,
) -> Segment | None:
    def bad(msg: str) -> None:
        res.problems.append((Location(name), f"{where}: {msg}"))
        return None

    if "timelinelabels" in parts:
        v = parts["timelinelabels"]["value"]
        ranges, labels = v.get("ranges"), v.get("timelinelabels")
        if not isinstance(ranges, list) or len(ranges) != 1 or not isinstance(ranges[0], dict):
            return bad("expected 'ranges' with exactly one {start, end}")
        s, e = ranges[0].get("start"), ranges[0].get("end")
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in (s, e)):
            return bad(f"range start/end {s!r}/{e!r} are not whole frame numbers")
        if s < 1 or e < s:
            return bad(f"range {s}–{e} is not a range of frames numbered from 1 (start ≤ end)")
        start, end = s - 1, e
        if scale is not None:
            start = seconds_to_frame(Fraction(start) / Fraction(str(scale[0])), scale[1])
            end = seconds_to_frame(Fraction(end) / Fraction(str(scale[0])), scale[1])
    elif "labels" in parts and {"start", "end"} <= set(parts["labels"]["value"]):
        v = parts["labels"]["value"]
        labels = v.get("labels")
        try:
            start, end = seconds_to_frame(v["start"], rate), seconds_to_frame(v["end"], rate)
        except (ValueError, TypeError):
            return bad(f"start/end {v['start']!r}/{v['end']!r} are not times in seconds")
    else:
        return None  # not a timeline segment (a box track, a task-level choice …)
    command: Any = None
    action = None
    if "textarea" in parts:
        text = parts["textarea"]["value"].get("text")
        command = text[0] if isinstance(text, list) and len(text) == 1 else text
        if not isinstance(command, str):
            return bad(f"command text {text!r} is not one string")
        # with a command beside it, the region's label is its action class (as our export writes it)
        if isinstance(labels, list) and len(labels) == 1 and isinstance(labels[0], str) and labels[0] != UNLABELLED:
            action = labels[0]
        elif isinstance(labels, list) and len(labels) > 1:
            return bad(f"more than one action label ({labels!r}); a clip has one action class")
    elif isinstance(labels, list) and len(labels) == 1 and isinstance(labels[0], str):
        command = labels[0]
    else:
        return bad(f"no command text and not exactly one label ({labels!r})")
    split = None
    if "choices" in parts:
        ch = parts["choices"]["value"].get("choices")
        if not (isinstance(ch, list) and len(ch) == 1 and isinstance(ch[0], str)):
            return bad(f"split choice {ch!r} is not one value")
        split = ch[0]
    ours = rid if rid.startswith(video_id + "_") and rid[len(video_id) + 1 :].isdigit() else None
    return Segment(video_id, start, end, command, clip_id=ours, split=split, where=where, action=action)


def _stem_of_url(url: Any) -> str | None:
    """``P03_cam01_P03_coffee`` from ``/data/local-files/?d=x/P03_cam01_P03_coffee.mp4`` and the like."""
    if not isinstance(url, str) or not url:
        return None
    u = urlparse(url)
    target = parse_qs(u.query).get("d", [u.path])[0]
    stem = PurePosixPath(unquote(target).replace("\\", "/")).name
    stem = stem.rsplit(".", 1)[0] if "." in stem else stem
    return stem or None


ANNOTATION_FORMATS = (
    tool_format(
        "label-studio", parse_label_studio, "Label Studio JSON export of video TimelineLabels segments (--fps)"
    ),
)
