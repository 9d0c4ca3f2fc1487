"""Times ↔ frames for the annotation tools that count in seconds or milliseconds (ELAN, VIA).

Clips are frame ranges ``[start, end)``; frame ``k`` starts at ``k / fps`` seconds. A
clip is written as the times of its boundaries (start ``start / fps``, end ``end / fps``),
so an unchanged export comes back to the same frames. A time that does not fall on a
frame boundary (a segment drawn by hand) goes to the **nearest** boundary, a time exactly
half-way between two boundaries to the later one: ``frame = floor(t × fps + ½)``. The
arithmetic is exact (decimal text → fraction), so the rule does not depend on float
rounding. A segment that rounds to no frame at all is reported by the importer.

>>> seconds_to_frame("2.5", 15), seconds_to_frame("0.1", 15), seconds_to_frame("0.0999", 15)
(38, 2, 1)
>>> frame_to_ms(7, 15), ms_to_frame(467, 15)
(467, 7)
"""

from __future__ import annotations

import math
from decimal import Decimal, InvalidOperation
from fractions import Fraction

#: IIT-V2C / Breakfast videos are 15 fps: the rate assumed when neither file nor user says.
DEFAULT_FPS = 15.0


def _exact(value: str | int | float | Decimal | Fraction) -> Fraction:
    if isinstance(value, Fraction):
        return value
    if isinstance(value, float):
        value = repr(value)  # the decimal the file wrote, not the binary neighbour
    try:
        return Fraction(Decimal(str(value)))
    except (InvalidOperation, ValueError, OverflowError):
        raise ValueError(f"{value!r} is not a finite number") from None


def seconds_to_frame(t: str | int | float | Decimal, fps: float) -> int:
    """The frame boundary nearest ``t`` seconds (halves go to the later frame)."""
    return math.floor(_exact(t) * _exact(fps) + Fraction(1, 2))


def ms_to_frame(ms: str | int, fps: float) -> int:
    """The frame boundary nearest ``ms`` milliseconds (ELAN's TIME_VALUE)."""
    return math.floor(_exact(ms) * _exact(fps) / 1000 + Fraction(1, 2))


def frame_to_ms(frame: int, fps: float) -> int:
    """The start of ``frame`` in whole milliseconds (nearest; comes back to ``frame`` below 500 fps)."""
    return math.floor(Fraction(frame) * 1000 / _exact(fps) + Fraction(1, 2))


def frame_to_seconds(frame: int, fps: float) -> str:
    """The start of ``frame`` in seconds, as decimal text with 6 places (exact enough to come back)."""
    return _fmt6(Fraction(frame) / _exact(fps))


def _fmt6(x: Fraction) -> str:
    scaled = math.floor(x * 10**6 + Fraction(1, 2))
    s = f"{scaled // 10**6}.{scaled % 10**6:06d}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def fps_problem(fps: object) -> str | None:
    """Why ``fps`` is not a usable frame rate, or None."""
    try:
        f = _exact(fps)  # type: ignore[arg-type]
    except (ValueError, TypeError):
        return f"frame rate {fps!r} is not a number"
    if not 0 < f <= 1000:
        return f"frame rate {fps!r} is not in (0, 1000] frames per second"
    return None
