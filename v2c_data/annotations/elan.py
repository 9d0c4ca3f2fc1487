"""ELAN ``.eaf`` (EAF 3.0 XML), both ways: one document per video, tiers per agent.

**Export** writes ``elan/<video id>.eaf``. Times are milliseconds in ``TIME_ORDER``
(``TIME_SLOT``, nearest millisecond of each frame boundary, see :mod:`.timecode`). Each
agent (``righthand``, ``lefthand``, ``bothhand``, ``body``; ``command`` for the rest) is a
tier of ``ALIGNABLE_ANNOTATION`` s whose value is the whole command. Two dependent tiers
per agent tier (``clip_id@<tier>``, ``split@<tier>``, symbolic associations) keep the clip
id and split, and ``HEADER`` properties ``v2c_data.video_id`` / ``v2c_data.fps`` keep the
video, so an export comes back to the same clips.

**Import** reads every time-alignable tier: each annotation with a value is a clip
(foreign files: tiers of other meanings are clips too; delete them in ELAN first). The
frame rate is the one asked for, else the file's ``v2c_data.fps``, else 15. The video id
is ``v2c_data.video_id``, else the media file's name, else the .eaf file's name.
Unaligned time slots, missing references and ``TIME_UNITS`` other than milliseconds are
located errors; a ``DOCTYPE`` (entities) is refused outright.
"""

from __future__ import annotations

import datetime as _dt
import os
import xml.parsers.expat
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import unquote, urlparse
from xml.sax.saxutils import escape, quoteattr

from ..errors import Location
from ..fsutil import atomic_write_bytes
from .common import DocumentProblem, ParseResult, annotated_end, load_document, rows_by_video
from .segments import Segment, agent_of, segments_to_records, tool_format
from .timecode import DEFAULT_FPS, fps_problem, frame_to_ms, ms_to_frame

FORMAT = "elan"
MAX_BYTES = 256 * 2**20
NOT_EXPORTED = (
    "action/verb/pos_tags (derived; rerun tag-actions)",
    "end_frame clamping by segment (the annotated end is exported)",
)


# -- export ------------------------------------------------------------------------------------
def export_elan(
    rows: list[dict[str, Any]], out: Path, videos: dict[str, dict[str, Any]], date: str | None = None
) -> list[Path]:
    """Write one ``elan/<video id>.eaf`` per video of ``rows`` into ``out``.

    ``date``: the documents' DATE (default now; the dataset's creation time keeps exports byte-stable).
    """
    d = out / "elan"
    d.mkdir(parents=True, exist_ok=True)
    written = []
    for vid, rs in rows_by_video(rows):
        p = d / f"{vid}.eaf"
        atomic_write_bytes(p, eaf_document(vid, rs, videos.get(vid, {}), date).encode("utf-8"))
        written.append(p)
    return written


def eaf_document(video_id: str, rows: list[dict[str, Any]], video: dict[str, Any], date: str | None = None) -> str:
    """The .eaf text of one video's clips."""
    fps = float(video.get("fps") or DEFAULT_FPS)
    rows = sorted(rows, key=lambda r: (r["start_frame"], r["clip_id"]))
    slots: dict[int, str] = {}
    for r in rows:
        for f in (int(r["start_frame"]), annotated_end(r)):
            slots.setdefault(frame_to_ms(f, fps), "")
    for i, ms in enumerate(sorted(slots), start=1):
        slots[ms] = f"ts{i}"
    tiers: dict[str, list[tuple[str, dict[str, Any]]]] = {}
    for i, r in enumerate(rows, start=1):
        tiers.setdefault(agent_of(r["command"]), []).append((f"a{i}", r))
    ref_no = len(rows)
    media = video.get("media_url") or video.get("path") or f"{video_id}.avi"
    relative = video.get("relative_media") or "./" + PurePosixPath(video.get("path") or media).name
    mime = video.get("mime") or "video/x-msvideo"
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ANNOTATION_DOCUMENT AUTHOR="v2c-data" DATE=' + quoteattr(date or _now()) + ' FORMAT="3.0" VERSION="3.0" '
        'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="http://www.mpi.nl/tools/elan/EAFv3.0.xsd">',
        '  <HEADER MEDIA_FILE="" TIME_UNITS="milliseconds">',
        f"    <MEDIA_DESCRIPTOR MEDIA_URL={quoteattr(media)} MIME_TYPE={quoteattr(mime)} "
        f"RELATIVE_MEDIA_URL={quoteattr(relative)}/>",
        f'    <PROPERTY NAME="v2c_data.video_id">{escape(video_id)}</PROPERTY>',
        f'    <PROPERTY NAME="v2c_data.fps">{fps!r}</PROPERTY>',
        f'    <PROPERTY NAME="lastUsedAnnotationId">{2 * len(rows) + ref_no}</PROPERTY>',
        "  </HEADER>",
        "  <TIME_ORDER>",
    ]
    out += [f'    <TIME_SLOT TIME_SLOT_ID="{ts}" TIME_VALUE="{ms}"/>' for ms, ts in sorted(slots.items())]
    out.append("  </TIME_ORDER>")
    for tier, anns in sorted(tiers.items()):
        out.append(f'  <TIER LINGUISTIC_TYPE_REF="v2c-command" TIER_ID={quoteattr(tier)}>')
        for aid, r in anns:
            t1, t2 = slots[frame_to_ms(int(r["start_frame"]), fps)], slots[frame_to_ms(annotated_end(r), fps)]
            out.append(
                f'    <ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="{aid}" TIME_SLOT_REF1="{t1}" '
                f'TIME_SLOT_REF2="{t2}"><ANNOTATION_VALUE>{escape(r["command"])}</ANNOTATION_VALUE>'
                "</ALIGNABLE_ANNOTATION></ANNOTATION>"
            )
        out.append("  </TIER>")
        for what in ("clip_id", "split"):
            out.append(
                f'  <TIER LINGUISTIC_TYPE_REF="v2c-ref" PARENT_REF={quoteattr(tier)} '
                f"TIER_ID={quoteattr(what + '@' + tier)}>"
            )
            for aid, r in anns:
                value = r["clip_id"] if what == "clip_id" else r.get("split")
                if value is None:
                    continue
                ref_no += 1
                out.append(
                    f'    <ANNOTATION><REF_ANNOTATION ANNOTATION_ID="r{ref_no}" ANNOTATION_REF="{aid}">'
                    f"<ANNOTATION_VALUE>{escape(value)}</ANNOTATION_VALUE></REF_ANNOTATION></ANNOTATION>"
                )
            out.append("  </TIER>")
    out += [
        '  <LINGUISTIC_TYPE GRAPHIC_REFERENCES="false" LINGUISTIC_TYPE_ID="v2c-command" TIME_ALIGNABLE="true"/>',
        '  <LINGUISTIC_TYPE CONSTRAINTS="Symbolic_Association" GRAPHIC_REFERENCES="false" '
        'LINGUISTIC_TYPE_ID="v2c-ref" TIME_ALIGNABLE="false"/>',
        '  <CONSTRAINT DESCRIPTION="1-1 association with a parent annotation" STEREOTYPE="Symbolic_Association"/>',
        "</ANNOTATION_DOCUMENT>",
        "",
    ]
    return "\n".join(out)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


# -- import: a tiny located XML tree ----------------------------------------------------------
@dataclass
class _El:
    tag: str
    attrs: dict[str, str]
    line: int
    children: list["_El"] = field(default_factory=list)
    text: str = ""

    def find(self, tag: str) -> list["_El"]:
        return [c for c in self.children if c.tag == tag]


def _parse_xml(data: bytes) -> _El:
    """Parse XML with expat, keeping each element's line; DOCTYPE (entities) refused.
    Raises :class:`DocumentProblem` when the bytes are not a well-formed, safe XML document."""
    p = xml.parsers.expat.ParserCreate()
    root: list[_El] = []
    stack: list[_El] = []

    def start(tag: str, attrs: dict[str, str]) -> None:
        el = _El(tag, attrs, p.CurrentLineNumber)
        (stack[-1].children if stack else root).append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    def chars(text: str) -> None:
        if stack:
            stack[-1].text += text

    def doctype(*_a: Any) -> None:
        raise DocumentProblem("the file has a DOCTYPE; EAF files have none (entities are refused for safety)", 1)

    p.StartElementHandler, p.EndElementHandler, p.CharacterDataHandler = start, end, chars
    p.StartDoctypeDeclHandler = doctype
    try:
        p.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        raise DocumentProblem(f"not well-formed XML: {xml.parsers.expat.ErrorString(e.code)}", e.lineno) from e
    except RecursionError as e:
        raise DocumentProblem("XML nested too deeply") from e
    return root[0]


def parse_elan(path: str | os.PathLike, split: str | None = None, fps: float | None = None) -> ParseResult:
    """Parse an ELAN .eaf file into clips (see the module docs)."""
    path = Path(path)
    res = ParseResult()
    root = load_document(path, MAX_BYTES, _parse_xml, res)
    if root is None:
        return res
    segs = _document_segments(root, path, split, fps, res)
    segments_to_records(segs, FORMAT, path.name, split, res)
    return res


def _document_segments(root: _El, path: Path, split: str | None, fps: float | None, res: ParseResult) -> list[Segment]:
    name = path.name

    def bad(line: int | None, msg: str) -> list[Segment]:
        res.problems.append((Location(name, line), msg))
        return []

    if root.tag != "ANNOTATION_DOCUMENT":
        return bad(root.line, f"root element is <{root.tag[:40]}>, not <ANNOTATION_DOCUMENT> (not an ELAN file)")
    header = (root.find("HEADER") or [None])[0]
    props = {}
    media = None
    if header is not None:
        units = header.attrs.get("TIME_UNITS", "milliseconds")
        if units != "milliseconds":
            return bad(header.line, f"TIME_UNITS {units!r}: only milliseconds are supported")
        props = {p.attrs.get("NAME"): p.text.strip() for p in header.find("PROPERTY")}
        md = header.find("MEDIA_DESCRIPTOR")
        media = md[0].attrs.get("MEDIA_URL") if md else None
    rate: Any = fps
    if rate is None and props.get("v2c_data.fps"):
        why = fps_problem(props["v2c_data.fps"])
        if why:
            return bad(header.line if header else None, f"property v2c_data.fps: {why}")
        rate = props["v2c_data.fps"]
    rate = rate or DEFAULT_FPS
    video_id = props.get("v2c_data.video_id") or _stem(media) or path.stem
    slots: dict[str, int | None] = {}
    for to in root.find("TIME_ORDER"):
        for ts in to.find("TIME_SLOT"):
            v = ts.attrs.get("TIME_VALUE")
            if v is not None and not (v.isascii() and v.isdigit()):
                return bad(
                    ts.line,
                    f"TIME_SLOT {ts.attrs.get('TIME_SLOT_ID', '?')[:40]}: TIME_VALUE {v[:40]!r} is "
                    "not a whole number of milliseconds",
                )
            slots[ts.attrs.get("TIME_SLOT_ID", "")] = int(v) if v is not None else None
    refs: dict[str, dict[str, str]] = {"clip_id": {}, "split": {}}
    for tier in root.find("TIER"):
        what = tier.attrs.get("TIER_ID", "").split("@", 1)[0]
        if what in refs and "@" in tier.attrs.get("TIER_ID", ""):
            for ann in tier.find("ANNOTATION"):
                for ra in ann.find("REF_ANNOTATION"):
                    refs[what][ra.attrs.get("ANNOTATION_REF", "")] = "".join(
                        v.text for v in ra.find("ANNOTATION_VALUE")
                    ).strip()
    segs = []
    for tier in root.find("TIER"):
        tid = tier.attrs.get("TIER_ID", "?")[:40]
        for ann in tier.find("ANNOTATION"):
            for aa in ann.find("ALIGNABLE_ANNOTATION"):
                seg = _annotation_segment(aa, tid, slots, rate, video_id, refs, res, name)
                if seg is not None:
                    segs.append(seg)
    return segs


def _annotation_segment(
    aa: _El,
    tier: str,
    slots: dict[str, int | None],
    rate: Any,
    video_id: str,
    refs: dict[str, dict[str, str]],
    res: ParseResult,
    name: str,
) -> Segment | None:
    aid = aa.attrs.get("ANNOTATION_ID", "")
    where = f"tier {tier} annotation {aid[:40] or '?'}"
    values = aa.find("ANNOTATION_VALUE")
    command = values[0].text if values else ""
    if not command.strip():
        return None  # an empty annotation is a placeholder in ELAN, not a clip
    times = []
    for key in ("TIME_SLOT_REF1", "TIME_SLOT_REF2"):
        ref = aa.attrs.get(key)
        if ref is None or ref not in slots:
            res.problems.append((Location(name, aa.line), f"{where}: {key} {str(ref)[:40]!r} names no TIME_SLOT"))
            return None
        if slots[ref] is None:
            res.problems.append(
                (
                    Location(name, aa.line),
                    f"{where}: time slot {ref[:40]} is unaligned (no TIME_VALUE); align it in ELAN",
                )
            )
            return None
        times.append(ms_to_frame(slots[ref], rate))
    return Segment(
        video_id,
        times[0],
        times[1],
        command,
        clip_id=refs["clip_id"].get(aid) or None,
        split=refs["split"].get(aid) or None,
        line=aa.line,
        where=where,
    )


def _stem(url: str | None) -> str | None:
    if not url:
        return None
    stem = PurePosixPath(unquote(urlparse(url).path).replace("\\", "/")).name
    return (stem.rsplit(".", 1)[0] if "." in stem else stem) or None


ANNOTATION_FORMATS = (tool_format("elan", parse_elan, "ELAN .eaf: every time-aligned annotation is a clip (--fps)"),)
