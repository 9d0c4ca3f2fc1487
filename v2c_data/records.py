"""Typed manifest rows: :class:`ClipRecord` is one row of ``clips.parquet``.

Like lhotse's manifests, a clip is a small frozen record with named, typed fields instead
of a dict indexed by strings; ``from_row`` / ``to_row`` convert to and from the dict rows of
a pyarrow table (``Table.to_pylist()`` / ``ManifestSchema.table_from_rows``), with the
columns of ``schemas/clips.json`` in their order (a test keeps the two equal).

>>> r = ClipRecord.from_annotation(clip_id="P03_cam01_P03_coffee_2", video_id="P03_cam01_P03_coffee", start=40,
...                                end=90, command="righthand carry cup", split="train", fmt="iit-v2c",
...                                file="train.txt", line=5)
>>> r.person, r.camera, r.clip_index, r.where
('P03', 'cam01', 2, 'train.txt:5')
>>> ClipRecord.from_row(r.to_row()) == r
True
"""

from __future__ import annotations

import functools

from dataclasses import dataclass, fields
from typing import Any, Mapping

from .ids import parse_video_id, split_clip_id
from .schemas import get_schema


#: ``source_format`` of a clip added by hand (``annotate.add_clip``): it comes from no annotation
#: file, so its ``source_file`` is ``annotate:<actor>`` and its ``source_line`` the version that added it
ADDED_FORMAT = "annotate"
PROPOSED_FORMAT = "propose"  # source_format of a clip a run proposed (v2c_data.propose)


@dataclass(frozen=True)
class ClipRecord:
    """One clip: what the annotation says (ids, frames, command, split, source) and what later
    commands fill in (segment's status and clamping, tag-actions' verb and class)."""

    clip_id: str
    video_id: str
    clip_index: int | None
    person: str | None
    camera: str | None
    activity: str | None
    start_frame: int
    end_frame: int  # exclusive; segment may clamp it to the decodable frames
    command: str
    split: str | None
    released_split: str | None  # the split the annotation files gave
    source_format: str
    source_file: str
    source_line: int
    end_frame_original: int | None = None  # the annotated end, when segment clamped end_frame
    clip_status: str | None = None
    clip_reason: str | None = None
    clip_path: str | None = None
    clip_frames: int | None = None
    clip_write_mode: str | None = None  # copy / smart / encode (how segment wrote clip_path)
    verb: str | None = None
    action: str | None = None
    action_id: int | None = None
    pos_tags: str | None = None
    track: str | None = None  # whose annotation, when several people annotate the video; None: the video's own

    @classmethod
    def columns(cls) -> tuple[str, ...]:
        """The field names, in the column order of ``schemas/clips.json``."""
        return _columns(cls)

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> "ClipRecord":
        """A record from a dict row; columns the row lacks are None (required ones raise KeyError)."""
        return cls(**{name: row[name] if name in _REQUIRED else row.get(name) for name in cls.columns()})

    def to_row(self) -> dict[str, Any]:
        """The record as a dict row with every column of clips.parquet, in schema order."""
        return {name: getattr(self, name) for name in self.columns()}

    @classmethod
    def from_annotation(
        cls,
        *,
        clip_id: str,
        video_id: str,
        start: int,
        end: int,
        command: str,
        split: str | None,
        fmt: str,
        file: str,
        line: int,
    ) -> "ClipRecord":
        """A record as an importer makes it: person/camera/activity and the index derived from the ids."""
        parts = parse_video_id(video_id)
        ck = split_clip_id(clip_id)
        return cls(
            clip_id=clip_id,
            video_id=video_id,
            clip_index=ck[1] if ck and ck[0] == video_id and ck[1] < 2**31 else None,
            person=parts.person if parts else None,
            camera=parts.camera if parts else None,
            activity=parts.activity if parts else None,
            start_frame=start,
            end_frame=end,
            command=command,
            split=split,
            released_split=split,
            source_format=fmt,
            source_file=file,
            source_line=line,
        )

    @property
    def annotated_end(self) -> int:
        """The end frame as annotated (``segment`` may have clamped ``end_frame``)."""
        return int(self.end_frame_original if self.end_frame_original is not None else self.end_frame)

    @property
    def where(self) -> str:
        """``source_file:source_line``, where the clip came from."""
        return f"{self.source_file}:{self.source_line}"


# The columns clips.parquet never leaves empty.
_REQUIRED = frozenset(c.name for c in get_schema("clips").columns if not c.nullable)


@functools.lru_cache(maxsize=None)
def _columns(cls: type) -> tuple[str, ...]:
    # computed once per class: from_row / to_row ask for every record (11,000 in a validate)
    return tuple(f.name for f in fields(cls))
