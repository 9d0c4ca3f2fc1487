"""Annotation formats, one module per format family; :func:`parse_file` picks by format name.

The registry is built from the modules of this package: a module that defines
``ANNOTATION_FORMATS = (AnnotationFormat(name, parse, description), ...)`` adds its formats
to :data:`REGISTRY`, :data:`FORMATS` (the ``--format`` choices of ``import`` and
``segment``) and :func:`parse_file`. Adding a format is one new module plus its test; see
docs/architecture.md.

>>> FORMATS[:3]
('iit-v2c', 'breakfast-segments', 'breakfast-framewise')
>>> REGISTRY["csv"].description.split(":")[0]
'CSV with a header'
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from .breakfast import parse_breakfast_framewise, parse_breakfast_segments, read_mapping
from .common import AnnotationFormat, ParseOptions, ParseResult
from .iit_v2c import format_iit_v2c, parse_iit_v2c
from .tabular import parse_tabular

# The built-in modules first, so the order of the choices stays the same; any other module after.
_FIRST = ("iit_v2c", "breakfast", "tabular")
_NOT_FORMATS = {
    "common",
    "importer",
    "export",
    "validate",
    "proposed",  # the stages that use the formats
    "segments",
    "timecode",
}  # shared by the annotation-tool formats


def _discover() -> dict[str, AnnotationFormat]:
    names = [m.name for m in pkgutil.iter_modules(__path__) if m.name not in _NOT_FORMATS]
    found: dict[str, AnnotationFormat] = {}
    for name in sorted(names, key=lambda n: (_FIRST.index(n) if n in _FIRST else len(_FIRST), n)):
        module = importlib.import_module(f"{__name__}.{name}")
        for f in getattr(module, "ANNOTATION_FORMATS", ()):
            if f.name in found:
                raise RuntimeError(f"annotation format {f.name!r} is defined twice ({name})")
            found[f.name] = f
    return found


REGISTRY: dict[str, AnnotationFormat] = _discover()
FORMATS: tuple[str, ...] = tuple(REGISTRY)


def parse_file(
    path: str | Path,
    fmt: str,
    split: str | None = None,
    keep_silence: bool = False,
    mapping: dict[str, str] | None = None,
    video_id: str | None = None,
    fps: float | None = None,
) -> ParseResult:
    """Parse one annotation file of format ``fmt`` (one of :data:`FORMATS`).

    ``fps``: the videos' frame rate, for the formats that count time (ELAN, VIA, Label Studio).
    """
    if fmt not in REGISTRY:
        raise ValueError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return REGISTRY[fmt].parse(Path(path), ParseOptions(split, keep_silence, mapping, video_id, fps))


__all__ = [
    "FORMATS",
    "REGISTRY",
    "AnnotationFormat",
    "ParseOptions",
    "ParseResult",
    "parse_file",
    "parse_iit_v2c",
    "parse_breakfast_segments",
    "parse_breakfast_framewise",
    "parse_tabular",
    "read_mapping",
    "format_iit_v2c",
]
