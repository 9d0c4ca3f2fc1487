"""Clip and video ids: parsing, and the rule that keeps them safe to use in paths.

Ids come from annotation files, i.e. from strangers: they are data, not paths. Every id
must match :data:`SAFE_ID` (letters, digits, ``_ . -``; no ``/``, ``\\``, ``..``, NUL,
at most 200 characters) before the tool uses it in a file name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

MAX_ID_LEN = 200
SAFE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]*")
_BREAKFAST_VIDEO = re.compile(r"(?P<person>P\d+)_(?P<camera>[A-Za-z]+\d+)_(?P=person)_(?P<activity>[A-Za-z]+)")


def id_problem(value: str, what: str = "id") -> str | None:
    """Return why ``value`` is not a safe id, or None when it is.

    >>> id_problem("P03_cam01_P03_coffee_3") is None
    True
    >>> id_problem("../etc/passwd")
    "id '../etc/passwd' contains characters other than letters, digits, '_', '.', '-'"
    """
    if not value:
        return f"{what} is empty"
    if len(value) > MAX_ID_LEN:
        return f"{what} is {len(value)} characters long (at most {MAX_ID_LEN})"
    if not SAFE_ID.fullmatch(value):
        shown = value if len(value) <= 60 else value[:57] + "..."
        return f"{what} {shown!r} contains characters other than letters, digits, '_', '.', '-'"
    if ".." in value:
        return f"{what} {value!r} contains '..'"
    return None


def split_clip_id(clip_id: str) -> tuple[str, int] | None:
    """Split ``<video_id>_<k>`` on the last ``_``; None when there is no numeric suffix.

    >>> split_clip_id("P28_cam02_P28_sandwich_12")
    ('P28_cam02_P28_sandwich', 12)
    """
    video, sep, k = clip_id.rpartition("_")
    if not sep or not video or not k.isdigit() or not k.isascii():
        return None
    return video, int(k)


@dataclass(frozen=True)
class VideoParts:
    person: str
    camera: str
    activity: str


def parse_video_id(video_id: str) -> VideoParts | None:
    """Person, camera and activity of a Breakfast video id, or None for other ids.

    >>> parse_video_id("P38_stereo01_P38_juice")
    VideoParts(person='P38', camera='stereo01', activity='juice')
    """
    m = _BREAKFAST_VIDEO.fullmatch(video_id)
    if not m:
        return None
    return VideoParts(m["person"], m["camera"], m["activity"])
