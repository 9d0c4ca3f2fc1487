"""``v2c-data tag-actions``: tag each command, take its verb, derive the action classes.

The library side of the command. For every distinct command of ``clips.parquet`` the verb
is extracted (:mod:`v2c_data.actions.verbs`; results cached in ``cache/tag-actions.json``),
a curator's overrides are applied, and then:

- ``clips.parquet`` gets ``verb`` (lemma; with its particle under ``particles="keep"``),
  ``action`` (the class name), ``action_id`` and ``pos_tags``;
- ``actions.parquet`` gets the vocabulary: one row per verb class, **sorted by name** and
  numbered from 0, then the ``garbage`` class (clips with no verb) **last**, always present
  and marked ``kind="garbage"`` so it is counted apart. The same inputs give the same ids
  (and byte-identical files);
- a review list of uncertain commands (no verb found, verb not tagged as a verb in every
  rephrasing, verb unknown to the tagger's lexicon, backends that disagree) is written as
  CSV to ``reports/tag-actions-review.csv``;
- ``dataset.json`` records the tagger, its model and version, the rules and the overrides
  under ``meta["tagging"]``.

Particle policy (``particles``): ``drop`` (default) — ``turn on stove`` and ``turn off
stove`` are both class ``turn``, as when the paper took the verb a POS tagger marks and
left its particle; ``keep`` — ``turn on`` and ``turn off`` are classes of their own.

Overrides (``override``, a curator's file; JSON or lines):

.. code-block:: text

    # command -> verb: the verb of that exact command ("none" or "-" for no verb)
    command: righthand stirfry egg -> fry
    command: righthand xyz -> none
    # verb -> class: merge or rename classes ("garbage" sends clips to the garbage class)
    verb: place -> put

or ``{"commands": {"righthand stirfry egg": "fry"}, "verbs": {"place": "put"}}``.

>>> from v2c_data.examples import example_dataset
>>> root = example_dataset("v_1\\n0 9\\nrighthand carry spatula\\n\\nv_2\\n9 20\\ngarbage\\n\\n")
>>> r = tag_actions(root, tagger="spacy")
>>> [(a["action_id"], a["name"], a["kind"], a["count_total"]) for a in r.actions]
[(0, 'carry', 'verb', 1), (1, 'garbage', 'garbage', 1)]
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import pyarrow as pa
import pyarrow.compute as pc

from ..dataset import Dataset
from ..errors import ConfigError, DatasetError
from ..fsutil import atomic_write_bytes, sha256_file
from ..progress import ProgressFn, reporter
from ..constants import GARBAGE, PARTICLE_POLICIES, PARTICLES
from .cache import TagCache
from .rules import FLAGS, STATUS_VERB, VerbResult, extractor_signature
from .taggers import Notify, Tagger, get_tagger
from .verbs import extract_verbs

CACHE_FILE = "cache/tag-actions.json"
REVIEW_FILE = "reports/tag-actions-review.csv"
#: the clip fields tag-actions derives from a clip's command
TAG_FIELDS = ("verb", "action", "action_id", "pos_tags")
REVIEW_COLUMNS = ("command", "clips", "verb", "action", "reasons", "detail", "pos_tags", "sentence", "other_taggers")
_NONE_VALUES = {"none", "-", "", "null", GARBAGE}


# ---------------------------------------------------------------------------------
# overrides
# ---------------------------------------------------------------------------------
@dataclass
class Overrides:
    """A curator's decisions: ``commands`` (command → verb, None = no verb), ``verbs`` (verb → class)."""

    commands: dict[str, str | None] = field(default_factory=dict)
    verbs: dict[str, str] = field(default_factory=dict)
    source: str | None = None
    sha256: str | None = None

    def __bool__(self) -> bool:
        return bool(self.commands or self.verbs)

    def to_json(self) -> dict[str, Any]:
        return {
            "file": self.source,
            "sha256": self.sha256,
            "commands": dict(sorted(self.commands.items())),
            "verbs": dict(sorted(self.verbs.items())),
        }


def _norm_key(text: str) -> str:
    return " ".join(text.strip().lower().split())


def load_overrides(path: str | os.PathLike) -> Overrides:
    """Read an override file (JSON or ``command: … -> …`` / ``verb: … -> …`` lines).

    Bad lines raise :class:`ConfigError` naming the file and line.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "o.txt"
    >>> _ = p.write_text("command: righthand stirfry egg -> fry\\nverb: place -> put\\n")
    >>> o = load_overrides(p); o.commands, o.verbs
    ({'righthand stirfry egg': 'fry'}, {'place': 'put'})
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: override file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read override file ({e})") from None
    ov = Overrides(source=path.name, sha256=sha256_file(path))
    if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        _overrides_from_json(path, text, ov)
    else:
        _overrides_from_lines(path, text, ov)
    return ov


def _add(ov: Overrides, where: str, kind: str, key: str, value: str | None) -> None:
    key = _norm_key(key)
    if not key:
        raise ConfigError(f"{where}: empty {kind}")
    if kind == "command":
        val = None if value is None or _norm_key(value) in _NONE_VALUES else _norm_key(value)
        if key in ov.commands and ov.commands[key] != val:
            raise ConfigError(f"{where}: command {key!r} is overridden twice ({ov.commands[key]!r} and {val!r})")
        ov.commands[key] = val
    else:
        val = _norm_key(value or "")
        if not val:
            raise ConfigError(f"{where}: verb {key!r} needs a class name (use 'garbage' for the garbage class)")
        if key in ov.verbs and ov.verbs[key] != val:
            raise ConfigError(f"{where}: verb {key!r} is mapped twice ({ov.verbs[key]!r} and {val!r})")
        ov.verbs[key] = val


def _overrides_from_json(path: Path, text: str, ov: Overrides) -> None:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}:{e.lineno}: not valid JSON ({e.msg})") from None
    if not isinstance(data, dict) or set(data) - {"commands", "verbs"}:
        raise ConfigError(
            f"{path}: expected an object with 'commands' (command -> verb) and/or "
            f"'verbs' (verb -> class); got keys {sorted(data) if isinstance(data, dict) else type(data).__name__}"
        )
    for kind, section in (("command", "commands"), ("verb", "verbs")):
        m = data.get(section, {})
        if not isinstance(m, dict):
            raise ConfigError(f"{path}: '{section}' must be an object")
        for k, v in m.items():
            if v is not None and not isinstance(v, str):
                raise ConfigError(f"{path}: {section}[{k!r}] must be a string or null, not {v!r}")
            _add(ov, f"{path} ({section}[{k!r}])", kind, k, v)


def _overrides_from_lines(path: Path, text: str, ov: Overrides) -> None:
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{path}:{n}"
        kind, sep, rest = line.partition(":")
        kind = kind.strip().lower()
        if not sep or kind not in ("command", "verb") or "->" not in rest:
            raise ConfigError(
                f"{where}: expected 'command: <command> -> <verb>' or 'verb: <verb> -> <class>', got {raw.strip()!r}"
            )
        key, _, value = rest.partition("->")
        _add(ov, where, kind, key, value)


def _override_result(r: VerbResult, value: str | None) -> VerbResult:
    if value is None:
        return r.with_changes(
            verb=None, particle=None, status="no_verb", flags=(), source="override", detail="override: no verb"
        )
    words = value.split()
    particle = words[-1] if len(words) > 1 and words[-1] in PARTICLES else None
    verb = " ".join(words[:-1]) if particle else value
    return r.with_changes(
        verb=verb, particle=particle, status=STATUS_VERB, flags=(), source="override", detail=f"override: {value}"
    )


# ---------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------
@dataclass
class ReviewItem:
    """One uncertain command for the curator."""

    command: str
    clips: int
    verb: str | None
    action: str
    reasons: tuple[str, ...]
    detail: str
    pos_tags: str
    sentence: str
    other_taggers: str = ""


@dataclass
class TagResult:
    """What :func:`tag_actions` did."""

    tagger: dict[str, str]
    auto: bool
    particles: str
    clips: int
    commands: int
    cached: int
    tagged: int
    seconds: float
    actions: list[dict[str, Any]]
    review: list[ReviewItem]
    review_path: Path
    overrides_applied: int = 0
    overrides_unused: list[str] = field(default_factory=list)
    compared: list[dict[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def verb_classes(self) -> int:
        """Number of verb classes (the garbage class not counted)."""
        return sum(1 for a in self.actions if a["kind"] == "verb")

    @property
    def garbage_clips(self) -> int:
        return sum(a["count_total"] for a in self.actions if a["kind"] == GARBAGE)

    def review_counts(self) -> dict[str, int]:
        c: Counter[str] = Counter()
        for item in self.review:
            c.update(item.reasons)
        return dict(sorted(c.items()))


# ---------------------------------------------------------------------------------
# compute classes (pure)
# ---------------------------------------------------------------------------------
@dataclass
class ActionClasses:
    """The verbs and action classes of a set of commands: what :func:`compute_classes` decides.

    ``by_command`` holds each distinct command's result (overrides applied), ``verb_of`` its
    verb as a class name under the particle policy, ``action_of`` its class; ``ids`` numbers
    the classes (verb classes by name, then ``garbage``) and ``actions`` holds the rows of
    ``actions.parquet``.
    """

    by_command: dict[str, VerbResult]
    verb_of: dict[str, str | None]
    action_of: dict[str, str]
    ids: dict[str, int]
    actions: list[dict[str, Any]]
    overrides_applied: int = 0
    overrides_unused: list[str] = field(default_factory=list)

    @property
    def verb_classes(self) -> int:
        return len(self.ids) - 1

    @property
    def garbage_clips(self) -> int:
        return next(a["count_total"] for a in self.actions if a["kind"] == GARBAGE)


def compute_classes(
    commands: Sequence[str],
    splits: Sequence[str | None],
    results: Sequence[VerbResult],
    overrides: Overrides | None = None,
    particles: str = "drop",
) -> ActionClasses:
    """Verbs, classes and the class vocabulary of ``commands`` (one per clip) from ``results``
    (one per distinct command), a curator's ``overrides`` and the ``particles`` policy. Pure.

    Only verbs become verb classes: a command without a verb (and a verb a curator sent to
    ``garbage``) goes to the ``garbage`` class, which is always present and always last.

    >>> from v2c_data.actions.rules import VerbResult
    >>> rs = [VerbResult("righthand carry cup", "carry", None, "verb"), VerbResult("garbage", None, None, "no_action")]
    >>> c = compute_classes(["righthand carry cup", "garbage", "garbage"], ["train", "test", "test"], rs)
    >>> c.ids, [(a["name"], a["count_total"]) for a in c.actions]
    ({'carry': 0, 'garbage': 1}, [('carry', 1), ('garbage', 2)])
    """
    ov = overrides or Overrides()
    per_command = Counter(commands)
    by_command: dict[str, VerbResult] = {}
    applied = 0
    used_cmd: set[str] = set()
    for r in results:
        key = _norm_key(r.command)
        if key in ov.commands:
            r = _override_result(r, ov.commands[key])
            applied += per_command[r.command]
            used_cmd.add(key)
        by_command[r.command] = r
    verb_of = {c: r.phrase(particles) for c, r in by_command.items()}
    used_verbs = {v for v in verb_of.values() if v in ov.verbs}
    action_of = {c: GARBAGE if v is None else ov.verbs.get(v, v) for c, v in verb_of.items()}
    unused = [f"command: {k}" for k in sorted(set(ov.commands) - used_cmd)] + [
        f"verb: {k}" for k in sorted(set(ov.verbs) - used_verbs)
    ]
    # vocabulary: verb classes sorted by name, then garbage (always present, last)
    names = sorted({a for a in action_of.values() if a != GARBAGE})
    ids = {n: i for i, n in enumerate(names)}
    ids[GARBAGE] = len(names)
    counts = count_by_split([action_of[c] for c in commands], splits)
    class_verbs: dict[str, set[str]] = defaultdict(set)
    for cmd, a in action_of.items():
        if verb_of[cmd] is not None and a != GARBAGE:
            class_verbs[a].add(verb_of[cmd])  # type: ignore[arg-type]
    actions = []
    for n in [*names, GARBAGE]:
        vs = sorted(class_verbs.get(n, ()))
        actions.append(
            {
                "action_id": ids[n],
                "name": n,
                "verb": None if n == GARBAGE else (n if n in vs or not vs else ", ".join(vs)),
                "kind": GARBAGE if n == GARBAGE else "verb",
                **count_columns(counts[n]),
            }
        )
    return ActionClasses(by_command, verb_of, action_of, ids, actions, applied, unused)


# ---------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------
def _is_auto(spec: "str | Tagger") -> bool:
    return isinstance(spec, str) and spec.split(":")[0].strip().lower() == "auto"


def _may_download(spec: "str | Tagger", download: bool | None) -> bool:
    """A named backend may download its model, ``auto`` never, none with ``V2C_OFFLINE`` set."""
    if download is not None:
        return download
    return not _is_auto(spec) and not os.environ.get("V2C_OFFLINE")


def _compare_taggers(
    primary: Tagger, compare: Sequence["str | Tagger"], download: bool | None
) -> list[tuple[Tagger, bool]]:
    """The ``compare`` backends other than ``primary``, each with whether it may download."""
    others: list[tuple[Tagger, bool]] = []
    for c in compare:
        o = get_tagger(c)
        if (o.name, o.model) != (primary.name, primary.model):
            others.append((o, _may_download(c, download)))
    return others


def tag_actions(
    dataset: Dataset | str | os.PathLike,
    tagger: "str | Tagger" = "auto",
    *,
    particles: str = "drop",
    override: str | os.PathLike | Overrides | None = None,
    review_out: str | os.PathLike | None = None,
    compare: Sequence["str | Tagger"] = (),
    model: str | None = None,
    use_cache: bool = True,
    download: bool | None = None,
    notify: Notify | None = None,
    wait: bool = False,
    progress: ProgressFn | None = None,
) -> TagResult:
    """Tag the commands of ``dataset`` and write verbs, action classes and the vocabulary.

    ``tagger``: ``auto`` (first installed of spacy, stanza, nltk), a backend name, or a
    :class:`~v2c_data.actions.taggers.Tagger`; ``model`` names its model. ``particles``:
    ``drop`` or ``keep`` (see the module docstring). ``override``: a curator's file (or
    :class:`Overrides`). ``review_out``: where the review CSV goes (default
    ``reports/tag-actions-review.csv`` in the dataset). ``compare``: other backends to run
    too; commands where they find another verb are listed for review (the classes still
    come from ``tagger``). ``download``: let a named backend download a missing model
    (default: yes for a named backend unless ``V2C_OFFLINE`` is set, never for ``auto``);
    ``notify`` gets progress lines.
    ``progress`` gets :class:`~v2c_data.progress.ProgressEvent` values: distinct commands
    tagged, per tagger (the progress lines come as notes).
    Rerunning with the same inputs reuses the cache and writes identical files.
    """
    if particles not in PARTICLE_POLICIES:
        raise ConfigError(f"particles must be one of {', '.join(PARTICLE_POLICIES)}, not {particles!r}")
    ds = Dataset.coerce(dataset)
    ov = override if isinstance(override, Overrides) else (load_overrides(override) if override else Overrides())
    auto = _is_auto(tagger)
    primary = get_tagger(tagger, model=model)
    primary_download = _may_download(tagger, download)  # decided per backend
    others = _compare_taggers(primary, compare, download)

    t0 = time.perf_counter()
    # Tagging runs without the dataset lock, on the clips as of ``base_version``; the result
    # is committed against that version (write_tagging), so edits made meanwhile stay.
    clips, base_version = ds.read_versioned("clips")
    if clips.num_rows == 0:
        raise DatasetError(f"{ds.root}: no clips to tag; import annotations first ('v2c-data import')")
    commands = clips.column("command").to_pylist()
    distinct = sorted(set(commands))
    notes: list[str] = []
    cache = TagCache(ds.root / CACHE_FILE) if use_cache else None
    if cache is not None and cache.ignored_reason:
        notes.append(cache.ignored_reason)
    hits_before = cache.hits if cache is not None else 0
    report = reporter("tag-actions", progress, unit="commands")
    report.start(len(distinct) * (1 + len(others)))

    def say(msg: str) -> None:
        report.note(msg)
        if notify is not None:
            notify(msg)

    results = extract_verbs(distinct, primary, cache=cache, download=primary_download, notify=say)
    report.advance(len(distinct), item=primary.name)
    cached = (cache.hits - hits_before) if cache is not None else 0
    if cache is not None:
        cache.save()  # keep the work even if a --compare backend fails below
    other_results = {}
    for o, o_download in others:
        other_results[o.name + (f":{o.model}" if o.model else "")] = extract_verbs(
            distinct, o, cache=cache, download=o_download, notify=say
        )
        report.advance(len(distinct), item=o.name)
    if cache is not None:
        cache.save()
    classes = compute_classes(commands, clips.column("split").to_pylist(), results, ov, particles)
    review = _review_items(classes, Counter(commands), other_results, particles)
    review_path = Path(review_out) if review_out else ds.root / REVIEW_FILE
    meta = {
        **primary.info,
        "selected_by": "auto" if auto else "name",
        "extractor": extractor_signature(),
        "particles": particles,
        "compare": [o.info for o, _ in others],
        "overrides": ov.to_json() if ov else None,
        "verb_classes": classes.verb_classes,
        "garbage_clips": classes.garbage_clips,
        "review_items": len(review),
    }
    with ds.lock(wait=True):  # milliseconds: the commit only (``wait`` is kept for callers)
        write_tagging(ds, clips, classes, review, review_path, meta, base_version=base_version)
    report.finish()
    return TagResult(
        tagger=primary.info,
        auto=auto,
        particles=particles,
        clips=len(commands),
        commands=len(distinct),
        cached=cached,
        tagged=len(distinct) - cached,
        seconds=time.perf_counter() - t0,
        actions=classes.actions,
        review=review,
        review_path=review_path,
        overrides_applied=classes.overrides_applied,
        overrides_unused=classes.overrides_unused,
        compared=[o.info for o, _ in others],
        notes=notes,
    )


# ---------------------------------------------------------------------------------
# write manifests
# ---------------------------------------------------------------------------------
def write_tagging(
    ds: Dataset,
    clips: pa.Table,
    classes: ActionClasses,
    review: list[ReviewItem],
    review_path: Path,
    meta: dict[str, Any],
    *,
    base_version: int | None = None,
) -> None:
    """Write the review list, the clips' verb columns, ``actions.parquet`` and ``meta["tagging"]``.

    The review list first (a bad ``review_path`` stops here, before anything of the dataset
    changed), then the manifests, then ``dataset.json``, so they never disagree. The caller
    holds the dataset lock. ``clips`` are the clips as of ``base_version``: the tags are
    merged with edits made since (an action set by hand is kept; a clip whose command was
    edited is tagged again under the new settings).
    """
    try:
        atomic_write_bytes(review_path, _review_csv(review).encode())
    except OSError as e:
        raise ConfigError(
            f"{review_path}: cannot write the review list ({e.strerror or e}); nothing was changed"
        ) from None
    commands = clips.column("command").to_pylist()
    base = clips
    clips = _set_column(clips, "verb", pa.array([classes.verb_of[c] for c in commands], pa.string()))
    clips = _set_column(clips, "action", pa.array([classes.action_of[c] for c in commands], pa.string()))
    clips = _set_column(clips, "action_id", pa.array([classes.ids[classes.action_of[c]] for c in commands], pa.int32()))
    clips = _set_column(
        clips, "pos_tags", pa.array([classes.by_command[c].pos_tags or None for c in commands], pa.string())
    )
    done = ds.commit_table(
        "clips",
        clips,
        command="tag-actions",
        base=base,
        base_version=base_version,
        derived=TAG_FIELDS,
        inputs=("command",),
    )
    ds.write("actions", pa.Table.from_pylist(classes.actions))
    ds.meta["tagging"] = meta
    ds.save_meta()
    if done.merged.recompute:
        _retag_edited(ds, sorted(done.merged.recompute))


def _retag_edited(ds: Dataset, clip_ids: list[str]) -> None:
    """Tag again the clips whose command was edited while tag-actions ran (one more batch)."""
    now, version = ds.read_versioned("clips")
    rows = now.filter(pc.is_in(now.column("clip_id"), value_set=pa.array(clip_ids, pa.string())))
    commands = rows.column("command").to_pylist()
    derived = derive_tags(ds, commands)
    new = rows
    for f in TAG_FIELDS:
        new = _set_column(new, f, pa.array([derived[c][f] for c in commands], rows.schema.field(f).type))
    ds.commit_table(
        "clips", new, command="tag-actions", base=rows, base_version=version, derived=TAG_FIELDS, inputs=("command",)
    )


def count_by_split(actions: Sequence[str | None], splits: Sequence[str | None]) -> dict[str, Counter[str]]:
    """Clips per action class and split bucket (``train``, ``test``, ``other``: any other split or none).

    >>> c = count_by_split(["a", "a", "b"], ["train", None, "test"])
    >>> dict(c["a"]), dict(c["b"])
    ({'train': 1, 'other': 1}, {'test': 1})
    """
    counts: dict[str, Counter[str]] = defaultdict(Counter)
    for a, sp in zip(actions, splits):
        counts[a][sp if sp in ("train", "test") else "other"] += 1
    return counts


def count_columns(c: Counter[str]) -> dict[str, int]:
    """The ``count_*`` columns of an actions.parquet row from one class's :func:`count_by_split` counter."""
    return {
        "count_train": c["train"],
        "count_test": c["test"],
        "count_other": c["other"],
        "count_total": c["train"] + c["test"] + c["other"],
    }


def recount_actions(actions: pa.Table, clips: pa.Table) -> pa.Table:
    """``actions`` (an actions.parquet table) with its ``count_*`` columns recomputed from ``clips``.

    Ids, names, verbs and kinds are kept; only the counts change (e.g. after a new split).
    Clips are matched to classes by ``action_id`` when the clips table has one, else by
    ``action`` name.

    >>> acts = pa.table({"action_id": [0, 1], "name": ["carry", "garbage"], "count_train": [9, 9],
    ...                  "count_test": [9, 9], "count_other": [9, 9], "count_total": [27, 27]})
    >>> clips = pa.table({"action_id": [0, 0, 1], "split": ["train", "test", "test"]})
    >>> recount_actions(acts, clips).column("count_test").to_pylist()
    [1, 1]
    """
    splits = clips.column("split").to_pylist() if "split" in clips.column_names else [None] * clips.num_rows
    by_id = (
        "action_id" in clips.column_names
        and "action_id" in actions.column_names
        and clips.column("action_id").null_count < clips.num_rows
    )
    if by_id:
        keys = actions.column("action_id").to_pylist()
        counts = count_by_split(clips.column("action_id").to_pylist(), splits)
    else:
        keys = actions.column("name").to_pylist()
        counts = count_by_split(
            clips.column("action").to_pylist() if "action" in clips.column_names else [None] * clips.num_rows, splits
        )
    cols = {
        k: [count_columns(counts.get(key, Counter()))[k] for key in keys]
        for k in ("count_train", "count_test", "count_other", "count_total")
    }
    out = actions
    for name, values in cols.items():
        if name not in out.column_names:
            continue
        i = out.schema.get_field_index(name)
        f = out.schema.field(name)
        out = out.set_column(i, f, pa.array(values).cast(f.type))
    return out


def _set_column(table: pa.Table, name: str, arr: pa.Array) -> pa.Table:
    i = table.schema.get_field_index(name)
    field_ = table.schema.field(name)
    return table.set_column(i, field_, arr.cast(field_.type))


def _review_items(
    classes: ActionClasses, per_command: Counter, other_results: dict[str, list[VerbResult]], particles: str
) -> list[ReviewItem]:
    by_command, verb_of = classes.by_command, classes.verb_of
    others_by_cmd: dict[str, list[str]] = defaultdict(list)
    for name, rs in other_results.items():
        for r in rs:
            if by_command[r.command].source == "override":
                continue
            theirs = r.phrase(particles)
            if theirs != verb_of[r.command]:
                others_by_cmd[r.command].append(f"{name}: {theirs or 'no verb'}")
    items = []
    for cmd, r in by_command.items():
        if r.source == "override":
            continue
        reasons = list(r.flags)
        if cmd in others_by_cmd:
            reasons.append("backend_disagree")
        if not reasons:
            continue
        items.append(
            ReviewItem(
                cmd,
                per_command[cmd],
                verb_of[cmd],
                classes.action_of[cmd],
                tuple(reasons),
                r.detail,
                r.pos_tags,
                r.sentence,
                "; ".join(others_by_cmd.get(cmd, [])),
            )
        )
    order = {f: i for i, f in enumerate(FLAGS)}
    items.sort(key=lambda it: (min(order.get(x, 99) for x in it.reasons), -it.clips, it.command))
    return items


def _review_csv(items: list[ReviewItem]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(REVIEW_COLUMNS)
    for it in items:
        w.writerow(
            [
                it.command,
                it.clips,
                it.verb or "",
                it.action,
                ";".join(it.reasons),
                it.detail,
                it.pos_tags,
                it.sentence,
                it.other_taggers,
            ]
        )
    return buf.getvalue()


# ---------------------------------------------------------------------------------
# for evaluation
# ---------------------------------------------------------------------------------
def class_verbs(ds: Dataset) -> set[str]:
    """The verbs of the dataset's verb classes (``actions.parquet``), without particles."""
    out: set[str] = set()
    for row in ds.read("actions").select(["verb", "kind"]).to_pylist():
        if row["kind"] != GARBAGE and row["verb"]:
            out.update(v.strip().split()[0] for v in row["verb"].split(","))
    return out


def actions_for_commands(
    dataset: Dataset | str | os.PathLike, commands: Sequence[str], tagger: "str | Tagger | None" = None
) -> list[str]:
    """The action class of each command under the rules ``dataset`` was tagged with.

    Uses the tagger, model, particle policy and overrides recorded in ``dataset.json`` by
    :func:`tag_actions` (and its cache, read only), so generated commands are classed
    exactly as the dataset's own. A command without a verb gives ``"garbage"``; a verb the
    dataset has no class for gives the verb itself (it matches no class id).

    >>> from v2c_data.examples import example_dataset
    >>> root = example_dataset("v_1\\n0 9\\nrighthand carry spatula\\n\\n", split="test")
    >>> _ = tag_actions(root, tagger="spacy")
    >>> actions_for_commands(root, ["lefthand carry cup", "garbage", "righthand pour milk"])
    ['carry', 'garbage', 'pour']
    """
    return [a for a, _r in _classified(Dataset.coerce(dataset), commands, tagger)]


def _classified(ds: Dataset, commands: Sequence[str], tagger: "str | Tagger | None") -> list[tuple[str, VerbResult]]:
    """Each command's action class and its verb result (a curator's override applied), one
    tagging pass for both (:func:`actions_for_commands`, :func:`derive_tags`)."""
    meta = ds.meta.get("tagging")
    if not meta:
        raise DatasetError(f"{ds.root}: not tagged yet; run 'v2c-data tag-actions {ds.root}' first")
    t = tagger if tagger is not None else get_tagger(meta["tagger"], model=meta.get("model") or None)
    particles = meta.get("particles", "drop")
    ov = meta.get("overrides") or {}
    cmd_ov = ov.get("commands") or {}
    verb_ov = ov.get("verbs") or {}
    cache = TagCache(ds.root / CACHE_FILE)  # read only: never saved here
    # a verb-less-looking command has a verb only when it is one of the dataset's verbs
    results = extract_verbs(list(commands), t, cache=cache, known_verbs=class_verbs(ds))
    out = []
    for r in results:
        key = _norm_key(r.command)
        if key in cmd_ov:
            r = _override_result(r, cmd_ov[key])
        v = r.phrase(particles)
        out.append((GARBAGE if v is None else verb_ov.get(v, v), r))
    return out


__all__ = [
    "tag_actions",
    "TagResult",
    "ReviewItem",
    "Overrides",
    "load_overrides",
    "actions_for_commands",
    "GARBAGE",
    "ActionClasses",
    "compute_classes",
    "write_tagging",
    "count_by_split",
    "count_columns",
    "recount_actions",
]


def derive_tags(ds: Dataset, commands: list[str]) -> dict[str, dict[str, Any]]:
    """Verb, action, action_id and pos_tags of each command, as tag-actions would set them.

    Same tagger, particle policy, overrides and cache as the dataset's last tag-actions;
    empty when the dataset was never tagged (then only the command changes).
    """
    meta = ds.meta.get("tagging")
    if not meta or not commands:
        return {}
    ids = action_ids(ds)
    out = {}
    for cmd, (a, r) in zip(commands, _classified(ds, commands, None)):
        out[cmd] = {
            "verb": None if a == GARBAGE else r.phrase(meta.get("particles", "drop")),
            "action": a,
            "action_id": ids.get(a),
            "pos_tags": r.pos_tags or None,
        }
    return out


def action_ids(ds: Dataset) -> dict[str, int]:
    """``action name -> action_id`` from actions.parquet (empty before tag-actions)."""
    if not ds.has("actions"):
        return {}
    a = ds.read("actions")
    return dict(zip(a.column("name").to_pylist(), a.column("action_id").to_pylist()))
