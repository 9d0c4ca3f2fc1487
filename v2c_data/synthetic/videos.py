"""Synthetic demonstration data that looks like Breakfast + IIT-V2C and can be learned.

Each clip shows a coloured object (colour = the object word) on the side of its agent
(``righthand`` right, ``lefthand`` left, ``bothhand`` centre) moving the way its verb says
(``carry`` moves right, ``take`` up, ``place`` down, ``open`` grows, ``close`` shrinks,
``pour`` tilts, ``stir`` circles, ``cut`` shakes; ``wait`` stands still; ``garbage`` is
noise), with a rim coloured by the verb and hand markers coloured by the agent. Videos are real AVI files (MJPG, 320×240, 15 fps) written with OpenCV in the
Breakfast layout, the flat IIT-V2C layout, or both; clips tile each video with shared
boundaries (and a few gaps), and the annotation files are IIT-V2C ``train.txt`` /
``test.txt`` with a per-clip ~70/30 split in shuffled order, as released.

>>> import tempfile
>>> s = make_synthetic(tempfile.mkdtemp(), n_videos=1, clips_per_video=3, seed=1, layouts=("flat",))
>>> len(s.clips), sorted(p.name for p in s.annotation_files)
(3, ['test.txt', 'train.txt'])
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

AGENTS = ("righthand", "lefthand", "bothhand")
VERBS = ("carry", "take", "place", "pour", "open", "close", "stir", "cut")
OBJECTS = {  # BGR colours
    "cup": (40, 40, 220),
    "spatula": (40, 200, 40),
    "egg": (60, 220, 230),
    "milk": (235, 235, 235),
    "knife": (220, 80, 30),
    "bowl": (180, 40, 180),
    "pan": (30, 30, 30),
    "bread": (60, 140, 200),
}
ACTIVITIES = ("coffee", "cereals", "friedegg", "juice", "milk", "pancake", "salat", "sandwich", "scrambledegg", "tea")
CAMERAS = ("cam01", "cam02", "webcam01", "webcam02", "stereo01")
# Colour cues survive the global pooling of a CNN (positions mostly do not), so the verb
# also paints the object's rim and the agent its hand marker: even random-weight features
# then tell commands apart.
VERB_RIMS = {
    "carry": (0, 255, 255),
    "take": (255, 0, 255),
    "place": (255, 255, 0),
    "pour": (0, 128, 255),
    "open": (128, 0, 255),
    "close": (255, 128, 0),
    "stir": (0, 255, 128),
    "cut": (128, 255, 0),
}
HAND_COLOURS = {"righthand": (90, 150, 240), "lefthand": (240, 150, 90)}
WIDTH, HEIGHT, FPS = 320, 240, 15


@dataclass(frozen=True)
class SynthClip:
    clip_id: str
    video_id: str
    start: int
    end: int
    command: str
    split: str


@dataclass
class SyntheticData:
    root: Path
    videos: dict[str, Path] = field(default_factory=dict)  # video id -> a written file
    clips: list[SynthClip] = field(default_factory=list)
    annotation_files: list[Path] = field(default_factory=list)

    @property
    def breakfast_root(self) -> Path:
        return self.root / "BreakfastII_15fps_qvga_sync"

    @property
    def flat_root(self) -> Path:
        return self.root / "avi_video"


def random_command(rng: np.random.Generator) -> str:
    """A command like the released ones: agent + verb + object(s), or 'wait' / 'garbage'."""
    r = rng.random()
    if r < 0.05:
        return "wait"
    if r < 0.10:
        return "garbage"
    agent = AGENTS[rng.integers(len(AGENTS))]
    verb = VERBS[rng.integers(len(VERBS))]
    objs = list(OBJECTS)
    obj = objs[rng.integers(len(objs))]
    if verb == "pour" and rng.random() < 0.4:
        return f"{agent} {verb} {obj} to {objs[rng.integers(len(objs))]}"
    return f"{agent} {verb} {obj}"


def render_frame(command: str, t: float, background: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The picture of ``command`` at relative time ``t`` in [0, 1)."""
    img = background.copy()
    words = command.split()
    if words[0] == "garbage":
        for _ in range(6):
            x, y = int(rng.integers(WIDTH)), int(rng.integers(HEIGHT))
            cv2.circle(img, (x, y), int(rng.integers(5, 25)), tuple(int(c) for c in rng.integers(0, 255, 3)), -1)
        return img
    if words[0] == "wait":
        cv2.rectangle(img, (140, 100), (180, 140), (128, 128, 128), -1)
        return img
    agent, verb = words[0], words[1]
    colour = OBJECTS.get(words[2] if len(words) > 2 else "cup", (0, 0, 255))
    cx = {"righthand": 230, "lefthand": 90, "bothhand": 160}.get(agent, 160)
    cy, size, angle = 120, 34.0, 0.0
    if verb == "carry":
        cx += int(-50 + 100 * t)
    elif verb == "take":
        cy += int(50 - 100 * t)
    elif verb == "place":
        cy += int(-50 + 100 * t)
    elif verb == "open":
        size = 18 + 34 * t
    elif verb == "close":
        size = 52 - 34 * t
    elif verb == "pour":
        angle = 120 * t
    elif verb == "stir":
        cx += int(35 * math.cos(2 * math.pi * 2 * t))
        cy += int(35 * math.sin(2 * math.pi * 2 * t))
    elif verb == "cut":
        cx += int(20 * math.sin(2 * math.pi * 6 * t))
    box = cv2.boxPoints(((float(cx), float(cy)), (2 * size, size), angle)).astype(np.int32)
    cv2.fillConvexPoly(img, box, colour)
    cv2.polylines(img, [box], True, VERB_RIMS.get(verb, (255, 255, 255)), 5)
    hands = ("righthand", "lefthand") if agent == "bothhand" else (agent,)
    for h in hands:
        hx = cx + (int(size) + 14 if h == "righthand" else -int(size) - 14)
        cv2.circle(img, (hx, cy), 10, HAND_COLOURS.get(h, (200, 200, 200)), -1)
    if len(words) > 4:  # a second object: a target marker
        cv2.circle(img, (cx, 200), 12, OBJECTS.get(words[4], (255, 0, 0)), -1)
    return img


def _write_video(path: Path, frames: list[np.ndarray] | np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (WIDTH, HEIGHT))
    if not w.isOpened():
        raise RuntimeError(f"OpenCV cannot write {path}")
    for f in frames:
        w.write(f)
    w.release()


def breakfast_path(root: Path, video_id: str, stereo_channel: str = "ch0") -> Path:
    """Where Breakfast keeps a video: ``<P>/<cam>/<P>_<activity>.avi`` (stereo: ``_ch0``)."""
    person, cam, _, activity = video_id.split("_", 3)
    if cam.startswith("stereo"):
        return root / person / "stereo" / f"{person}_{activity}_{stereo_channel}.avi"
    return root / person / cam / f"{person}_{activity}.avi"


def make_synthetic(
    out: str | os.PathLike,
    *,
    n_videos: int = 4,
    clips_per_video: int = 8,
    seed: int = 0,
    min_len: int = 8,
    max_len: int = 70,
    layouts: tuple[str, ...] = ("breakfast", "flat"),
    test_ratio: float = 0.3,
    gap_prob: float = 0.1,
) -> SyntheticData:
    """Write ``n_videos`` synthetic videos and IIT-V2C annotation files under ``out``.

    Deterministic for a given seed. Clip lengths are drawn in ``[min_len, max_len]`` frames
    (so some clips are shorter than 30 frames and need padding).
    """
    rng = np.random.default_rng(seed)
    data = SyntheticData(Path(out))
    data.root.mkdir(parents=True, exist_ok=True)
    for v in range(n_videos):
        person = f"P{3 + v % 52:02d}"
        cam = CAMERAS[v % len(CAMERAS)]
        activity = ACTIVITIES[(v // len(CAMERAS)) % len(ACTIVITIES)]
        video_id = f"{person}_{cam}_{person}_{activity}"
        background = np.clip(rng.normal(150, 8, (HEIGHT, WIDTH, 3)), 0, 255).astype(np.uint8)
        frames: list[np.ndarray] = []
        pos = 0
        for k in range(1, clips_per_video + 1):
            if k > 1 and rng.random() < gap_prob:  # some videos leave gaps between clips
                gap = int(rng.integers(1, 6))
                frames.extend(background.copy() for _ in range(gap))
                pos += gap
            length = int(rng.integers(min_len, max_len + 1))
            command = random_command(rng)
            frames.extend(render_frame(command, i / length, background, rng) for i in range(length))
            split = "test" if rng.random() < test_ratio else "train"
            data.clips.append(SynthClip(f"{video_id}_{k}", video_id, pos, pos + length, command, split))
            pos += length
        frames.extend(background.copy() for _ in range(3))  # a short tail after the last clip
        written: Path | None = None
        for layout in layouts:
            if layout == "breakfast":
                targets = [breakfast_path(data.breakfast_root, video_id)]
                if cam.startswith("stereo"):
                    targets.append(breakfast_path(data.breakfast_root, video_id, "ch1"))
            elif layout == "flat":
                targets = [data.flat_root / f"{video_id}.avi"]
            else:
                raise ValueError(f"unknown layout {layout!r}")
            for t in targets:
                if written is None:
                    _write_video(t, frames)
                    written = t
                else:
                    t.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(written, t)
        if written is not None:
            data.videos[video_id] = written
    order = rng.permutation(len(data.clips))  # released files are not in video order
    ann = data.root / "annotations"
    ann.mkdir(exist_ok=True)
    for split in ("train", "test"):
        recs = [data.clips[i] for i in order if data.clips[i].split == split]
        p = ann / f"{split}.txt"
        p.write_text("".join(f"{c.clip_id}\n{c.start} {c.end}\n{c.command}\n\n" for c in recs))
        data.annotation_files.append(p)
    return data
