"""Edit operations: edit, add, delete, split, merge, relabel — each one batch in the log.

Every operation validates its result exactly as import does (:mod:`.rules`) before
anything is written, checks the ``base_version`` it was given against the clip's events
(:class:`StaleEditError`), and holds the dataset lock only to check and append.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Iterable

import pyarrow as pa
import pyarrow.compute as pc

from ..annotations.common import make_record
from ..dataset import Dataset
from ..ids import split_clip_id
from ..records import ADDED_FORMAT
from ..journal import Change, EditResult, Live, live
from ..journal.group import queued
from .actor import resolve_actor
from .conflicts import check_base
from .consequences import checked_action, range_consequences, retag
from .errors import EditRefused
from .review import review_changes_for_edit
from .rules import check_clip, frame, normalise_command
from .text import checked_text

CONTENT = (
    "start_frame",
    "end_frame",
    "command",
    "verb",
    "action",
    "action_id",
    "pos_tags",
    "video_id",
    "split",
    "end_frame_original",
    "clip_status",
    "clip_reason",
)


def _begin(
    ds: Dataset | str | os.PathLike, reason: str, actor: str | None, clip_id: str | None = None
) -> tuple[Dataset, str, str]:
    """What every logged edit checks first, before it takes the lock: the dataset opens, the
    reason is valid text (a refusal names ``clip_id``), and who makes the change."""
    ds = Dataset.coerce(ds)
    return ds, checked_text(reason, "reason", clip_id=clip_id), resolve_actor(actor)


def _current(lv: Live, clip_id: str) -> dict[str, Any]:
    row = lv.row(clip_id)
    if row is None:
        raise EditRefused(f"unknown clip {clip_id!r}", clip_id)
    return row


def _updates(clip_id: str, old: dict[str, Any], new: dict[str, Any], op: str) -> list[Change]:
    return [Change(clip_id, op, k, old.get(k), new.get(k)) for k in CONTENT if old.get(k) != new.get(k)]


def _apply_command(ds: Dataset, new: dict[str, Any], command: str, action: str | None) -> None:
    new["command"] = normalise_command(command, new["clip_id"])
    if action is None:
        tags = retag(ds, [new["command"]]).get(new["command"])
        if tags:
            if tags.get("action") is not None and tags.get("action_id") is None:  # not a class: refused
                raise EditRefused(
                    f"the command {new['command']!r} implies the action {tags['action']!r}, which is not "
                    "an action class of this dataset; give one of its classes as the action too, or "
                    "add the class with tag-actions --override",
                    new["clip_id"],
                )
            new.update(tags)


@queued
def edit_clip(
    ds: Dataset | str | os.PathLike,
    clip_id: str,
    *,
    start: int | None = None,
    end: int | None = None,
    command: str | None = None,
    action: str | None = None,
    base_version: int | None,
    actor: str | None = None,
    reason: str,
    marks_fixed: bool = False,
) -> EditResult:
    """Change a clip's frames, command and/or action class: one batch, one new version.

    A changed command is re-tagged (its verb and action follow, as tag-actions sets them)
    unless ``action`` is given; changed frames mark a cut clip file and its features stale.
    An accepted or rejected clip becomes ``fixed``; with ``marks_fixed`` (an edit made at
    review) any clip does, in the same batch.

    >>> import tempfile
    >>> from v2c_data.annotations.importer import import_annotations
    >>> d = tempfile.mkdtemp(); _ = open(d + "/train.txt", "w").write("v_1\\n0 9\\nwait\\n\\n")
    >>> _ = import_annotations(d + "/ds", [d + "/train.txt"], "iit-v2c")
    >>> edit_clip(d + "/ds", "v_1", command="Lefthand  open lid", base_version=1, reason="typo").events
    1
    """
    ds, why, who = _begin(ds, reason, actor, clip_id)
    if start is None and end is None and command is None and action is None:
        raise EditRefused("nothing to change: give a start, end, command or action", clip_id)
    with ds.lock():
        lv = live(ds.root)
        old = _current(lv, clip_id)
        new = dict(old)
        if start is not None:
            new["start_frame"] = frame(start, "start frame", clip_id)
        if end is not None:
            new["end_frame"] = frame(end, "end frame", clip_id)
        if command is not None:
            _apply_command(ds, new, command, action)
        if action is not None:
            new["action"], new["action_id"] = checked_action(
                ds, checked_text(action, "action", clip_id=clip_id), clip_id
            )
        range_consequences(old, new)
        asked = [
            k
            for k, v in (("start_frame", start), ("end_frame", end), ("command", command), ("action", action))
            if v is not None
        ]
        check_base(ds, lv, clip_id, base_version, {k: new[k] for k in asked})  # a stale edit says so first
        check_clip(lv, ds.root, new, held=[(old["start_frame"], old["end_frame"])])
        changes = _updates(clip_id, old, new, "update")
        if changes:
            changes += review_changes_for_edit(ds, clip_id, who, always=marks_fixed)
        return ds.commit(changes, command="edit", actor=who, reason=why, base_version=base_version)


def plan_updates(ds: Dataset, lv: Live, updates: dict[str, dict[str, Any]], who: str) -> list[Change]:
    """The changes that set the given fields of existing clips, each checked as :func:`edit_clip`
    checks an edit (an import's ``--update``): ``updates`` maps a clip id to any of
    ``start_frame``, ``end_frame``, ``command``, ``action``, ``split``. Nothing is written; a
    refusal (:class:`EditRefused`) names the clip. Call under ``ds.lock()`` and commit the
    result with :meth:`Dataset.commit` in the same lock.
    """
    olds = {cid: _current(lv, cid) for cid in updates}
    news: dict[str, dict[str, Any]] = {}
    for cid, want in updates.items():
        old = olds[cid]
        new = dict(old)
        unknown = set(want) - {"start_frame", "end_frame", "command", "action", "split"}
        if unknown:
            raise EditRefused(f"clip {cid}: cannot update {', '.join(sorted(unknown))}", cid)
        for k in ("start_frame", "end_frame"):
            if k in want:
                new[k] = frame(want[k], k.replace("_", " "), cid)
        if "command" in want:
            _apply_command(ds, new, want["command"], want.get("action"))
        if want.get("action") is not None:
            new["action"], new["action_id"] = checked_action(
                ds, checked_text(want["action"], "action", clip_id=cid), cid
            )
        if "split" in want:
            new["split"] = checked_text(want["split"], "split", max_len=50, clip_id=cid)
        range_consequences(old, new)
        news[cid] = new
    moved = [
        cid
        for cid in news
        if (olds[cid]["start_frame"], olds[cid]["end_frame"]) != (news[cid]["start_frame"], news[cid]["end_frame"])
    ]
    for cid in moved:  # each against the dataset, the other moved clips in their new places
        new = news[cid]
        check_clip(
            lv,
            ds.root,
            new,
            held=[(olds[cid]["start_frame"], olds[cid]["end_frame"])],
            ignore=[c for c in moved if c != cid],
        )
        for other in moved:
            o = news[other]
            if (
                other != cid
                and o["video_id"] == new["video_id"]
                and o["start_frame"] < new["end_frame"]
                and new["start_frame"] < o["end_frame"]
            ):
                raise EditRefused(
                    f"clip {cid}: frames [{new['start_frame']}, {new['end_frame']}) would overlap "
                    f"clip {other} [{o['start_frame']}, {o['end_frame']}), also updated",
                    cid,
                )
    changes: list[Change] = []
    for cid, new in news.items():
        ch = _updates(cid, olds[cid], new, "update")
        if ch:
            changes += ch + review_changes_for_edit(ds, cid, who)
    return changes


def _next_clip_id(lv: Live, video_id: str, taken: Iterable[str] = ()) -> str:
    """``<video_id>_<k>`` with k past every k the video's clips ever had (ids are never reused)."""
    return lv.fresh_clip_ids(video_id, 1, taken)[0]


def _video_rows(lv: Live, video_id: str) -> list[dict[str, Any]]:
    t = lv.table()
    return t.filter(pc.equal(t.column("video_id"), video_id)).to_pylist()


def _neighbour(lv: Live, video_id: str, start: int) -> dict[str, Any] | None:
    """The clip of ``video_id`` starting last before ``start`` (the new clip's place in exports)."""
    rows = _video_rows(lv, video_id)
    before = [r for r in rows if r["start_frame"] <= start] or rows
    return max(before, key=lambda r: (r["start_frame"], r["clip_id"])) if before else None


@queued
def add_clip(
    ds: Dataset | str | os.PathLike,
    *,
    video_id: str,
    start: int,
    end: int,
    command: str,
    split: str | None = None,
    clip_id: str | None = None,
    action: str | None = None,
    base_version: int | None = None,
    actor: str | None = None,
    reason: str,
    track: str | None = None,
) -> EditResult:
    """Add a clip of ``video_id`` (id ``<video_id>_<k>`` with the next free k unless given).

    ``track``: the annotator whose track of the video the clip belongs to (several people
    annotating one video, see :mod:`v2c_data.annotations.tracks`); None for the video's own clips.
    """
    ds, why, who = _begin(ds, reason, actor)
    with ds.lock():
        lv = live(ds.root)
        cid = clip_id or _next_clip_id(lv, video_id)
        if lv.row(cid) is not None:
            raise EditRefused(f"clip {cid} already exists", cid)
        if cid in lv.retired:
            raise EditRefused(
                f"clip id {cid} belonged to a deleted clip, and ids are never reused (its review "
                "state and history stay its own): leave the id out to get a new one, or revert "
                "the delete to bring that clip back",
                cid,
            )
        if split is not None:
            split = checked_text(split, "split", max_len=50, clip_id=cid)
        first = frame(start, "start frame", cid)
        nb = _neighbour(lv, video_id, first)
        # an added clip comes from no annotation file: its source is who added it, in which version
        row = make_record(
            clip_id=cid,
            video_id=video_id,
            start=first,
            end=frame(end, "end frame", cid),
            command=normalise_command(command, cid),
            split=split if split is not None else (nb or {}).get("split"),
            fmt=ADDED_FORMAT,
            file=f"{ADDED_FORMAT}:{who}",
            line=lv.version + 1,
        ).to_row()
        row["released_split"] = None
        row["track"] = track
        check_clip(lv, ds.root, row)
        _apply_command(ds, row, row["command"], action)
        if action is not None:
            row["action"], row["action_id"] = checked_action(ds, action, cid)
        if base_version is not None:
            check_base(ds, lv, cid, base_version, {})
        return ds.commit(
            [Change(cid, "create", None, None, row)], command="add", actor=who, reason=why, base_version=base_version
        )


@queued
def delete_clip(
    ds: Dataset | str | os.PathLike, clip_id: str, *, base_version: int | None, actor: str | None = None, reason: str
) -> EditResult:
    """Delete a clip (its whole row is kept in the log, so revert brings it back)."""
    ds, why, who = _begin(ds, reason, actor, clip_id)
    with ds.lock():
        lv = live(ds.root)
        old = _current(lv, clip_id)
        check_base(ds, lv, clip_id, base_version, {}, whole_clip=True)
        return ds.commit(
            [Change(clip_id, "delete", None, old, None)],
            command="delete",
            actor=who,
            reason=why,
            base_version=base_version,
        )


@queued
def split_clip(
    ds: Dataset | str | os.PathLike,
    clip_id: str,
    *,
    at: int,
    base_version: int | None,
    actor: str | None = None,
    reason: str,
) -> EditResult:
    """Cut a clip in two at frame ``at``: it keeps ``[start, at)``, a new clip gets ``[at, end)``.

    The new clip keeps the command, action and split (both halves stay on the same side,
    so the rules of ``split`` — e.g. whole videos in one split — still hold).
    """
    ds, why, who = _begin(ds, reason, actor, clip_id)
    with ds.lock():
        lv = live(ds.root)
        old = _current(lv, clip_id)
        at = frame(at, "split frame", clip_id)
        if not old["start_frame"] < at < old["end_frame"]:
            raise EditRefused(
                f"clip {clip_id}: split frame {at} is not inside ({old['start_frame']}, {old['end_frame']})", clip_id
            )
        check_base(ds, lv, clip_id, base_version, {"end_frame": at})
        first = {**old, "end_frame": at}
        second = {
            **old,
            "clip_id": _next_clip_id(lv, old["video_id"]),
            "start_frame": at,
            "clip_index": None,
            "clip_path": None,
            "clip_frames": None,
            "clip_write_mode": None,
        }
        p = split_clip_id(second["clip_id"])
        second["clip_index"] = p[1] if p and p[1] < 2**31 else None
        first["end_frame_original"] = None
        range_consequences(old, first)
        for r in (first, second):
            check_clip(lv, ds.root, r, held=[(old["start_frame"], old["end_frame"])], ignore=[clip_id])
        if old.get("clip_status") is not None:
            second["clip_status"], second["clip_reason"] = first["clip_status"], first["clip_reason"]
        changes = _updates(clip_id, old, first, "split") + [Change(second["clip_id"], "split", None, None, second)]
        changes += review_changes_for_edit(ds, clip_id, who)
        return ds.commit(changes, command="split-clip", actor=who, reason=why, base_version=base_version)


@queued
def merge_clips(
    ds: Dataset | str | os.PathLike, a: str, b: str, *, base_version: int | None, actor: str | None = None, reason: str
) -> EditResult:
    """Merge clip ``b`` into ``a`` (same video, same split): ``a`` spans both, ``b`` is deleted.

    ``a`` keeps its command and action.
    """
    ds, why, who = _begin(ds, reason, actor, a)
    if a == b:
        raise EditRefused(f"cannot merge clip {a} with itself", a)
    with ds.lock():
        lv = live(ds.root)
        ra, rb = _current(lv, a), _current(lv, b)
        if ra["video_id"] != rb["video_id"]:
            raise EditRefused(f"clips {a} and {b} are from different videos ({ra['video_id']}, {rb['video_id']})", a)
        if ra.get("track") != rb.get("track"):
            raise EditRefused(
                f"clips {a} (track {ra.get('track') or 'none'}) and {b} (track {rb.get('track') or 'none'}) "
                "belong to different annotators' tracks; only clips of one track merge",
                a,
            )
        if ra.get("split") != rb.get("split"):
            raise EditRefused(
                f"clips {a} ({ra.get('split')}) and {b} ({rb.get('split')}) are in different splits; "
                "merging would move frames across the split",
                a,
            )
        merged = {
            **ra,
            "start_frame": min(ra["start_frame"], rb["start_frame"]),
            "end_frame": max(ra["end_frame"], rb["end_frame"]),
        }
        between = [
            r["clip_id"]
            for r in _video_rows(lv, ra["video_id"])
            if r["clip_id"] not in (a, b)
            and r.get("track") == ra.get("track")
            and r["start_frame"] >= merged["start_frame"]
            and r["end_frame"] <= merged["end_frame"]
        ]
        if between:
            raise EditRefused(
                f"clips {a} and {b} are not neighbours: {', '.join(sorted(between)[:5])} lies between them", a
            )
        if rb["end_frame"] >= ra["end_frame"]:
            merged["end_frame_original"] = rb.get("end_frame_original")
        check_clip(
            lv,
            ds.root,
            merged,
            held=[(ra["start_frame"], ra["end_frame"]), (rb["start_frame"], rb["end_frame"])],
            ignore=[a, b],
        )
        range_consequences(ra, merged)
        check_base(ds, lv, a, base_version, {k: merged[k] for k in ("start_frame", "end_frame")})
        check_base(ds, lv, b, base_version, {}, whole_clip=True)
        changes = _updates(a, ra, merged, "merge") + [Change(b, "merge", None, rb, None)]
        changes += review_changes_for_edit(ds, a, who)
        return ds.commit(changes, command="merge-clips", actor=who, reason=why, base_version=base_version)


# -- relabel ----------------------------------------------------------------------------------
def check_mapping(mapping: dict[str, str] | list[tuple[str, str]], what: str = "map") -> dict[str, str]:
    """A relabel map without duplicates, self-maps, chains or cycles (they are ambiguous).

    >>> check_mapping([("take", "grab"), ("grab", "take")])
    Traceback (most recent call last):
    ...
    v2c_data.annotate.errors.EditRefused: map: 'grab' is mapped and also a target ('take' -> 'grab' -> 'take'): chains and cycles are ambiguous; map each value straight to its final label
    """
    pairs = list(mapping.items()) if isinstance(mapping, dict) else list(mapping)
    out: dict[str, str] = {}
    for old, new in pairs:
        old = checked_text(old, f"{what}: old label", max_len=500)
        new = checked_text(new, f"{what}: new label", max_len=500)
        if old in out:
            raise EditRefused(f"{what}: {old!r} is mapped twice ({out[old]!r} and {new!r})")
        if old == new:
            raise EditRefused(f"{what}: {old!r} is mapped to itself")
        out[old] = new
    for old, new in out.items():
        if new in out:
            raise EditRefused(
                f"{what}: {new!r} is mapped and also a target ({old!r} -> {new!r} -> {out[new]!r}): "
                "chains and cycles are ambiguous; map each value straight to its final label"
            )
    return out


def parse_map_file(path: str | os.PathLike) -> dict[str, str]:
    """Read ``OLD=NEW`` lines (``#`` comments, blank lines ignored); errors name the line."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise EditRefused(f"{p}: cannot read the map file ({e})") from None
    pairs = []
    for i, line in enumerate(text.split("\n"), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        old, sep, new = s.partition("=")
        if not sep or not old.strip() or not new.strip():
            raise EditRefused(f"{p}:{i}: expected OLD=NEW, got {s[:80]!r}")
        pairs.append((old.strip(), new.strip()))
    if not pairs:
        raise EditRefused(f"{p}: no OLD=NEW lines")
    try:
        return check_mapping(pairs, what=str(p))
    except EditRefused as e:
        raise EditRefused(str(e)) from None


def _relabelled(value: str, mapping: dict[str, str], patterns: re.Pattern | None) -> str:
    if patterns is None:
        return mapping.get(value, value)
    return patterns.sub(lambda m: mapping[m.group(0)], value)


def relabel(
    ds: Dataset | str | os.PathLike,
    mapping: dict[str, str] | list[tuple[str, str]],
    *,
    field: str = "command",
    whole_word: bool = False,
    base_version: int | None = None,
    actor: str | None = None,
    reason: str,
) -> EditResult:
    """Relabel commands or action classes in one batch: exact values, or whole words/phrases.

    ``field="command"``: commands equal to OLD (or, with ``whole_word``, the word or phrase
    OLD inside commands) become NEW; changed commands are re-tagged. ``field="action"``:
    clips of class OLD move to class NEW (which must exist). Every new value is validated
    before anything is written; with ``base_version`` a clip changed since is refused.
    """
    ds = Dataset.coerce(ds)
    if field not in ("command", "action"):
        raise EditRefused(f"relabel works on 'command' or 'action', not {field!r}")
    why = checked_text(reason, "reason")
    who = resolve_actor(actor)
    m = check_mapping(mapping)
    if field == "command":
        m = {normalise_command(k): normalise_command(v) for k, v in m.items()}
    else:
        for new in m.values():
            checked_action(ds, new)
    pat = (
        re.compile(r"(?<![^ ])(?:" + "|".join(re.escape(k) for k in sorted(m, key=len, reverse=True)) + r")(?![^ ])")
        if whole_word and field == "command"
        else None
    )
    with ds.lock():
        lv = live(ds.root)
        t = lv.table()
        ids = t.column("clip_id").to_pylist()
        values = t.column(field).to_pylist()
        hits = [(cid, v, _relabelled(v, m, pat)) for cid, v in zip(ids, values) if v is not None]
        hits = [(c, o, n) for c, o, n in hits if o != n]
        changes: list[Change] = []
        hit_ids = pa.array([c for c, _, _ in hits], pa.string())
        rows = {r["clip_id"]: r for r in t.filter(pc.is_in(t.column("clip_id"), value_set=hit_ids)).to_pylist()}
        if field == "action":
            ids_of = {n: checked_action(ds, n)[1] for n in {n for _, _, n in hits}}
            for cid, _old, new in hits:
                row = rows[cid]
                changes += _updates(cid, row, {**row, "action": new, "action_id": ids_of[new]}, "update")
        else:
            tags = retag(ds, sorted({n for _, _, n in hits}))
            for cid, _old, new in hits:
                row = rows[cid]
                nrow = {**row, "command": normalise_command(new, cid), **tags.get(new, {})}
                changes += _updates(cid, row, nrow, "update")
        if base_version is not None:
            for c in changes:
                if c.field == field:
                    check_base(ds, lv, c.clip_id, base_version, {field: c.new})
        return ds.commit(changes, command="relabel", actor=who, reason=why, base_version=base_version)
