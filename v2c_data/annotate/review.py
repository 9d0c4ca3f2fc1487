"""Review states: ``unreviewed | accepted | rejected | fixed | proposed``, with reviewer and comment.

``proposed`` marks a clip a trained run made (``v2c-data propose``, reviewer ``model:RUN``);
accepting it makes it the person's, editing it makes it ``fixed``.

A review is a batch of ``review`` events (fields ``status``, ``reviewer``, ``comment``).
An edit of a clip that was accepted, rejected or proposed sets it to ``fixed`` (changed after a
review: it needs another look). The review queue lists what needs a look, the clips
tag-actions flagged as uncertain first.
"""

from __future__ import annotations

import csv
import os
from collections import Counter
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from ..actions.tag import REVIEW_FILE
from ..dataset import Dataset
from ..journal import REVIEW_OPERATION, Change, EditResult, live
from ..journal.group import queued
from .actor import resolve_actor
from .conflicts import check_base
from .errors import EditRefused
from .text import checked_text

REVIEW_STATUSES = ("unreviewed", "accepted", "rejected", "fixed", "proposed")
NEEDS_LOOK = ("rejected", "fixed", "unreviewed", "proposed")
#: the statuses a person's review sets (a comment keeps the status the clip has)
PERSON_STATUSES = ("accepted", "rejected")
#: the actor prefix of a trained run (``model:RUN``): the only one that may set ``proposed``
MODEL_ACTOR = "model:"
#: statuses an edit turns into ``fixed`` (a proposal a person edited is theirs, and was fixed)
_EDIT_FIXES = ("accepted", "rejected", "proposed")


def _review_change(
    clip_id: str, old: dict[str, Any] | None, status: str, reviewer: str, comment: str | None
) -> list[Change]:
    old = old or {"status": "unreviewed", "reviewer": None, "comment": None}
    new = {"status": status, "reviewer": reviewer, "comment": comment}
    return [Change(clip_id, REVIEW_OPERATION, k, old.get(k), v) for k, v in new.items() if old.get(k) != v]


def review_changes_for_edit(ds: Dataset, clip_id: str, actor: str, *, always: bool = False) -> list[Change]:
    """The review events an edit brings: an accepted or rejected clip becomes ``fixed``; with
    ``always`` (a reviewer's edit: changed at review) any clip not yet ``fixed`` does."""
    old = live(ds.root, "reviews").row(clip_id)
    status = (old or {}).get("status", "unreviewed")
    if status == "fixed" or not (always or status in _EDIT_FIXES):
        return []
    return _review_change(clip_id, old, "fixed", actor, (old or {}).get("comment"))


@queued
def set_review(
    ds: Dataset | str | os.PathLike,
    clip_id: str,
    status: str,
    *,
    base_version: int | None,
    actor: str | None = None,
    comment: str | None = None,
) -> EditResult:
    """Set the review status of a clip; refused when the clip changed after ``base_version``."""
    ds = Dataset.coerce(ds)
    if status not in REVIEW_STATUSES:
        raise EditRefused(f"review status must be one of {', '.join(REVIEW_STATUSES)}, not {status!r}", clip_id)
    current = (live(ds.root, "reviews").row(clip_id) or {}).get("status", "unreviewed")
    who = resolve_actor(actor)
    model = who.startswith(MODEL_ACTOR) and status == "proposed"  # a run's proposal (propose's own path)
    if status not in PERSON_STATUSES and status != current and not model:
        # the workflow: a person accepts, rejects or comments (keeping the status); ``proposed``
        # comes only from ``propose`` (reviewer model:RUN), ``fixed`` from an edit of a reviewed clip
        raise EditRefused(
            f"clip {clip_id}: a review accepts or rejects (or comments, keeping the status "
            f"{current!r}), it cannot set {status!r}: 'proposed' is set by `v2c-data propose`, "
            "'fixed' by an edit of a reviewed clip",
            clip_id,
        )
    if comment is not None:
        comment = checked_text(comment, "comment", clip_id=clip_id, allow_empty=True) or None
    with ds.lock():
        lv = live(ds.root)
        if not lv.has(clip_id):
            raise EditRefused(f"unknown clip {clip_id!r}", clip_id)
        check_base(ds, lv, clip_id, base_version, {"status": status}, review=True)
        old = live(ds.root, "reviews").row(clip_id)
        changes = _review_change(clip_id, old, status, who, comment)
        return ds.commit(
            changes,
            command={"accepted": "accept", "rejected": "reject"}.get(status, "review"),
            actor=who,
            reason=comment,
            base_version=base_version,
        )


def accept(
    ds: Dataset | str | os.PathLike,
    clip_id: str,
    *,
    base_version: int | None,
    actor: str | None = None,
    comment: str | None = None,
) -> EditResult:
    """Mark a clip accepted (a reviewer checked it as it is at ``base_version``)."""
    return set_review(ds, clip_id, "accepted", base_version=base_version, actor=actor, comment=comment)


def reject(
    ds: Dataset | str | os.PathLike,
    clip_id: str,
    *,
    base_version: int | None,
    actor: str | None = None,
    comment: str | None = None,
) -> EditResult:
    """Mark a clip rejected (it needs a fix); the comment says what is wrong."""
    return set_review(ds, clip_id, "rejected", base_version=base_version, actor=actor, comment=comment)


def uncertain_commands(ds: Dataset) -> dict[str, str]:
    """Commands tag-actions flagged for review (reports/tag-actions-review.csv) -> reasons."""
    p = ds.root / REVIEW_FILE
    if not p.exists():
        return {}
    with open(p, newline="", encoding="utf-8") as f:
        return {r["command"]: r.get("reasons", "") for r in csv.DictReader(f)}


def review_queue(
    ds: Dataset | str | os.PathLike,
    *,
    action: str | None = None,
    uncertain: bool = False,
    status: str | list[str] | None = None,
    limit: int | None = None,
) -> list[dict[str, Any]]:
    """Clips that need a look: uncertain tags first, then rejected, fixed, unreviewed.

    ``status`` (one or several) replaces the default statuses (everything but accepted);
    ``action`` keeps one class; ``uncertain`` keeps only clips tag-actions flagged. Each item
    has the clip's ids, frames, command, action, review state and ``flags``.
    """
    ds = Dataset.coerce(ds)
    wanted = NEEDS_LOOK if status is None else ((status,) if isinstance(status, str) else tuple(status))
    for s in wanted:
        if s not in REVIEW_STATUSES:
            raise EditRefused(f"review status must be one of {', '.join(REVIEW_STATUSES)}, not {s!r}")
    clips = ds.read("clips")
    if action is not None:
        clips = clips.filter(pc.equal(clips.column("action"), action))
    flagged = uncertain_commands(ds)
    if uncertain:
        clips = clips.filter(pc.is_in(clips.column("command"), value_set=pa.array(list(flagged), pa.string())))
    reviews = {r["clip_id"]: r for r in ds.read("reviews").to_pylist()}
    items = []
    cols = ("clip_id", "video_id", "start_frame", "end_frame", "command", "action", "split")
    for r in clips.select(list(cols)).to_pylist():
        rv = reviews.get(r["clip_id"]) or {}
        st = rv.get("status") or "unreviewed"
        if st not in wanted:
            continue
        items.append(
            {
                **r,
                "status": st,
                "reviewer": rv.get("reviewer"),
                "comment": rv.get("comment"),
                "flags": flagged.get(r["command"]) or None,
            }
        )
    rank = {s: i for i, s in enumerate(NEEDS_LOOK)}
    items.sort(
        key=lambda it: (
            it["flags"] is None,
            rank.get(it["status"], 9),
            it["video_id"],
            it["start_frame"],
            it["clip_id"],
        )
    )
    return items[:limit] if limit is not None else items


def review_progress(ds: Dataset | str | os.PathLike) -> dict[str, Any]:
    """Clips per review status and the share reviewed (accepted or rejected or fixed; a proposal is not)."""
    ds = Dataset.coerce(ds)
    ids = ds.read("clips").column("clip_id")
    rv = ds.read("reviews")
    rv = rv.filter(pc.is_in(rv.column("clip_id"), value_set=ids))
    counts = Counter(rv.column("status").to_pylist())
    counts["unreviewed"] += len(ids) - rv.num_rows
    out = {s: counts.get(s, 0) for s in REVIEW_STATUSES}
    n = len(ids)
    out["clips"] = n
    out["reviewed_share"] = round((n - out["unreviewed"] - out["proposed"]) / n, 4) if n else 0.0
    return out
