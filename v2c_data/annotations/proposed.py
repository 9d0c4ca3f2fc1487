"""Which clips are annotations: a run's proposals that nobody accepted yet are not.

``propose`` adds clips in review status ``proposed`` (reviewer ``model:RUN``). Until a
person accepts one (``accepted``) or edits it (``fixed``) it is a model's guess, so
whatever uses the clips as data leaves it out and says how many it left out: ``split``
(:func:`v2c_data.split.split_dataset`), the training loader that ``train-baseline``,
``evaluate`` and the torch dataset share (:func:`v2c_data.model.data.load_clips`), and
``export``. They all ask here, so the rule lives in one place. The same goes for the tracks
of a video several people annotated and nobody adjudicated (:mod:`.tracks`).

>>> from v2c_data.examples import example_dataset
>>> from v2c_data import annotate as an
>>> root = example_dataset("v_1\\n0 9\\nwait\\n\\nv_2\\n9 20\\nwait\\n\\n")
>>> _ = an.set_review(root, "v_2", "proposed", actor="model:r", base_version=an.current_version(root))
>>> ds = Dataset.open(root)
>>> kept, left_out = without_proposed(ds, ds.read("clips"))
>>> kept.column("clip_id").to_pylist(), left_out
(['v_1'], 1)
"""

from __future__ import annotations

import pyarrow as pa
import pyarrow.compute as pc

from ..dataset import Dataset
from .tracks import TrackRule, overlap_videos, track_mask, track_rule

#: The review status of a clip a run proposed that no person accepted or edited yet.
PROPOSED = "proposed"


def proposed_ids(ds: Dataset) -> set[str]:
    """The ids of the clips in review status ``proposed`` now."""
    rv = ds.read("reviews").select(["clip_id", "status"])
    return set(rv.filter(pc.equal(rv.column("status"), PROPOSED)).column("clip_id").to_pylist())


def proposed_mask(ds: Dataset, clips: pa.Table) -> pa.Array:
    """For each row of ``clips`` (a table with ``clip_id``): is it a proposal nobody accepted?"""
    ids = proposed_ids(ds)
    col = clips.column("clip_id").combine_chunks()
    if not ids:
        return pa.array([False] * len(col), pa.bool_())
    return pc.is_in(col, value_set=pa.array(sorted(ids), pa.string()))


def dataset_track_rule(ds: Dataset) -> TrackRule:
    """The track rule (:mod:`.tracks`) over all the dataset's clips: a video's tracks are
    judged on the whole video, whatever part of the clips a caller holds."""
    return track_rule(ds.read("clips").select(["clip_id", "video_id", "track"]), overlap_videos(ds.meta))


def data_mask(ds: Dataset, clips: pa.Table) -> pa.Array:
    """For each row of ``clips``: is it no data (a proposal nobody accepted, or a track the
    rule of :mod:`.tracks` leaves out)?"""
    mask = proposed_mask(ds, clips)
    rule = dataset_track_rule(ds)
    return pc.or_(mask, track_mask(clips, rule)) if rule.left_out else mask


def without_proposed(ds: Dataset, clips: pa.Table) -> tuple[pa.Table, int]:
    """``clips`` without what is no data, and how many rows were left out: the proposals
    nobody accepted, and the tracks of videos several people annotated that nobody
    adjudicated (or whose own clips exist; see :mod:`.tracks`)."""
    kept = clips.filter(pc.invert(data_mask(ds, clips)))
    return kept, clips.num_rows - kept.num_rows


def tracks_left_out(ds: Dataset) -> int:
    """How many videos' tracks are no data because nobody adjudicated them."""
    return len(dataset_track_rule(ds).videos_left_out)


def proposed_count(ds: Dataset) -> int:
    """How many clips are proposals nobody accepted (what a stage that uses the clips leaves out)."""
    clips = ds.read("clips").select(["clip_id"])
    return clips.num_rows - clips.filter(pc.invert(proposed_mask(ds, clips))).num_rows


def left_out_note(n: int) -> str:
    """The one line that says how many proposals a stage left out ('' for none).

    >>> left_out_note(2)
    "2 clip(s) a run proposed that nobody accepted yet (review status 'proposed') left out"
    """
    return f"{n} clip(s) a run proposed that nobody accepted yet (review status 'proposed') left out" if n else ""


__all__ = [
    "PROPOSED",
    "proposed_ids",
    "proposed_mask",
    "data_mask",
    "without_proposed",
    "proposed_count",
    "tracks_left_out",
    "left_out_note",
]
