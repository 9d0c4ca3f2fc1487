"""The annotation tools' formats (Label Studio, ELAN, VIA) and Hugging Face, for export.

Their parsers register themselves like every format (``ANNOTATION_FORMATS`` in
``label_studio``, ``elan``, ``via``; ``hf`` here, so that ``datasets`` is imported only
when used). ``EXPORTERS[fmt](dataset, rows, out, **options)`` writes an export and
returns the files; ``NOT_EXPORTED[fmt]`` says what the format cannot carry (the CLI
prints it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable
from urllib.parse import quote

from .. import __version__
from ..fsutil import atomic_write_bytes
from . import elan, label_studio, via, via_project
from .common import AnnotationFormat, ParseOptions, ParseResult
from ..review.previews import playable_copy


def _videos(ds: Any) -> dict[str, dict[str, Any]]:
    return {v["video_id"]: v for v in ds.read("videos").select(["video_id", "path", "fps"]).to_pylist()}


def _dicts(rows: list[Any]) -> list[dict[str, Any]]:
    return [r.to_row() if hasattr(r, "to_row") else dict(r) for r in rows]


#: Options of the tool exports that point the tool at the videos (see :func:`media_videos`).
MEDIA_OPTIONS = ("media_url", "playable")


def media_url(prefix: str, path: str) -> str:
    """``prefix`` and a relative media ``path`` joined (a ``/`` added unless ``prefix`` ends in
    ``/`` or ``=``, as Label Studio's ``/data/local-files/?d=`` does).

    >>> media_url("http://host/videos", "P03/cam01/P03 coffee.avi"), media_url("/data/local-files/?d=", "a/b.webm")
    ('http://host/videos/P03/cam01/P03%20coffee.avi', '/data/local-files/?d=a/b.webm')
    """
    sep = "" if prefix.endswith(("/", "=")) else "/"
    return prefix + sep + quote(path)


def media_videos(
    ds: Any, rows: list[Any], out: Path, media_url_prefix: str | None = None, playable: bool = False
) -> dict[str, dict[str, Any]]:
    """``video id -> {path, fps, ...}`` for a tool export, with where the tool finds the video.

    ``playable``: each video of ``rows`` is copied as VP8 WebM to ``out/media/<id>.webm``
    (:func:`v2c_data.review.previews.playable_copy`; ``frame_offset``: the source frame of
    the copy's first frame, the frames in ``<id>.json``), and ``path`` is that copy,
    relative to ``out``. ``media_url_prefix``: ``media_url`` is the prefix joined with
    ``path`` (relative to the video root, or to ``out`` for copies).
    """
    vids = _videos(ds)
    if playable:
        for vid in sorted({r["video_id"] for r in _dicts(rows)}):
            meta = playable_copy(ds, vid, out / "media" / f"{vid}.webm")
            vids.setdefault(vid, {"video_id": vid}).update(
                path=f"media/{vid}.webm",
                fps=meta["fps"],
                mime="video/webm",
                frame_offset=meta["frames"][0],
                relative_media=f"../media/{vid}.webm",
            )
    if media_url_prefix:
        for v in vids.values():
            if v.get("path"):
                v["media_url"] = media_url(media_url_prefix, v["path"])
    return vids


def _export_ls(
    ds: Any, rows: list[Any], out: Path, media_url: str | None = None, playable: bool = False, **_: Any
) -> list[Path]:
    return label_studio.export_label_studio(
        _dicts(rows), out, media_videos(ds, rows, out, media_url, playable), f"v2c-data {__version__}"
    )


def _export_elan(
    ds: Any, rows: list[Any], out: Path, media_url: str | None = None, playable: bool = False, **_: Any
) -> list[Path]:
    return elan.export_elan(_dicts(rows), out, media_videos(ds, rows, out, media_url, playable), ds.meta.get("created"))


def _export_via(
    ds: Any, rows: list[Any], out: Path, media_url: str | None = None, playable: bool = False, **_: Any
) -> list[Path]:
    """``via/project.json`` (VIA 3 opens it: Project → Open a VIA Project) and ``via/clips.csv``
    (VIA's own CSV export format, which VIA cannot open but other scripts read)."""
    rows = _dicts(rows)
    d = out / "via"
    d.mkdir(parents=True, exist_ok=True)
    videos = media_videos(ds, rows, out, media_url, playable)
    vids = sorted({r["video_id"] for r in rows})
    media_of = {v: (videos.get(v, {}).get("path") if playable else None) for v in vids}
    names = via.media_files(vids, _videos(ds))
    media_of = {v: media_of[v] or names[v] for v in vids}
    p_json, p_csv = d / "project.json", d / "clips.csv"
    atomic_write_bytes(p_json, via_project.export_via_project(rows, videos, media_of))
    atomic_write_bytes(p_csv, via.export_via(rows, out, _videos(ds)))
    return [p_json, p_csv]


def _export_hf(ds: Any, rows: list[Any], out: Path, **options: Any) -> list[Path]:
    from ..hf import export_hf

    return export_hf(ds, out, **options)


def _export_lerobot(ds: Any, rows: list[Any], out: Path, **options: Any) -> list[Path]:
    from ..lerobot import export_lerobot, update_lerobot

    if options.pop("update", False):  # the language of the LeRobot dataset in out, only
        return update_lerobot(ds, rows, out)
    return export_lerobot(ds, rows, out, **options)


def _parse_hf(path: Path, o: ParseOptions) -> ParseResult:
    from ..hf import parse_hf

    return parse_hf(path, o.split)


ANNOTATION_FORMATS = (
    AnnotationFormat("hf", _parse_hf, "a Hugging Face dataset folder written by 'export --format hf'"),
)
EXPORTERS: dict[str, Callable[..., list[Path]]] = {
    "label-studio": _export_ls,
    "elan": _export_elan,
    "via": _export_via,
    "hf": _export_hf,
    "lerobot": _export_lerobot,
}
NOT_EXPORTED: dict[str, tuple[str, ...]] = {
    "label-studio": label_studio.NOT_EXPORTED,
    "elan": elan.NOT_EXPORTED,
    "via": via.NOT_EXPORTED,
    "hf": ("pos_tags, source_file/source_line, clip_status (dataset-internal columns)",),
    "lerobot": (
        "verb, action and split as frame features (they are in meta/v2c_clips.parquet; LeRobot reads the "
        "command as each frame's task)",
    ),
}
