"""The rules of verb extraction and the record of one result (no tagger, no torch).

Shared by :mod:`v2c_data.actions.verbs` (which applies the rules) and
:mod:`v2c_data.actions.cache` (which keys cached results by :func:`extractor_signature`
and stores :class:`VerbResult` records), so neither imports the other.

>>> r = VerbResult("righthand carry cup", "carry", None, STATUS_VERB, words=("righthand", "carry", "cup"),
...                tags=("NN", "VBP", "NN"))
>>> r.phrase(), r.pos_tags, extractor_signature().startswith(f"x{EXTRACTOR_VERSION}-")
('carry', 'righthand/NN carry/VBP cup/NN', True)
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any

from ..constants import AGENT_SIDES, AGENT_WORDS, HAND_WORDS, NO_ACTION_LABELS, PARTICLE_POLICIES, PARTICLES
from ..errors import ConfigError

#: Bump when the extraction changes in a way that changes results (invalidates caches).
EXTRACTOR_VERSION = 3

#: Words after which an object starts again, so the rephrasing puts ``the`` after them.
LINK_WORDS: frozenset[str] = frozenset(
    {
        "to",
        "into",
        "onto",
        "in",
        "on",
        "from",
        "with",
        "over",
        "under",
        "inside",
        "off",
        "at",
        "of",
        "for",
        "and",
        "near",
        "behind",
        "beside",
        "across",
        "through",
        "towards",
        "toward",
    }
)

#: Words that need no article in front of them.
NO_ARTICLE: frozenset[str] = frozenset(
    {
        "the",
        "a",
        "an",
        "some",
        "any",
        "it",
        "them",
        "this",
        "that",
        "these",
        "those",
        "my",
        "your",
        "his",
        "her",
        "its",
        "their",
        "all",
        "both",
        "each",
        "every",
        "another",
        "other",
        "more",
    }
)

#: The rephrasings: name and the words put before the verb slot.
TEMPLATES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("declarative", ("I",)),
    ("modal", ("I", "will")),
    ("imperative", ("Please",)),
)

#: How many words after the agent may stand before the verb (adverbs etc.).
MAX_VERB_SLOT = 1

#: Review flags and what they mean.
FLAGS: dict[str, str] = {
    "no_verb": "no word of the command was tagged as a verb; the clip goes to the garbage class",
    "weak_tag": "the verb is not tagged as a verb in every rephrasing",
    "verb_not_first": "the verb is not the first word after the agent",
    "unknown_verb": "the tagger's lexicon does not list the lemma as a verb",
    "lemma_disagree": "the rephrasings give different lemmas",
    "backend_disagree": "other tagger backends found another verb",
}

STATUS_VERB = "verb"
STATUS_NO_VERB = "no_verb"
STATUS_NO_ACTION = "no_action"


def extractor_signature() -> str:
    """Identifies the extraction rules; part of every cache key."""
    rules = json.dumps(
        [
            EXTRACTOR_VERSION,
            sorted(AGENT_WORDS),
            sorted(AGENT_SIDES),
            sorted(HAND_WORDS),
            list(PARTICLES),
            sorted(NO_ACTION_LABELS),
            sorted(LINK_WORDS),
            sorted(NO_ARTICLE),
            [list(t) for t in TEMPLATES],
            MAX_VERB_SLOT,
        ]
    )
    return f"x{EXTRACTOR_VERSION}-{hashlib.sha256(rules.encode()).hexdigest()[:10]}"


@dataclass(frozen=True)
class VerbResult:
    """The verb of one command, with what the decision rests on.

    ``verb`` is the verb's lemma without its particle (None when there is no verb),
    ``particle`` the particle (``on`` in ``turn on stove``) or None. ``words`` are the
    normalised words and ``tags`` one Penn tag per word (agents ``NN``, an infinitive ``to``
    ``TO``, the rest as tagged in ``sentence``, the rephrasing the verb was read from).
    ``flags`` name the reasons to review it (see :data:`FLAGS`).
    """

    command: str
    verb: str | None
    particle: str | None
    status: str
    agent: str | None = None
    words: tuple[str, ...] = ()
    tags: tuple[str, ...] = ()
    verb_index: int | None = None
    sentence: str = ""
    votes: str = ""
    flags: tuple[str, ...] = ()
    detail: str = ""
    source: str = "tagger"

    def phrase(self, particles: str = "drop") -> str | None:
        """The verb as a class name: with its particle under ``keep`` (``turn on``), bare under ``drop``."""
        if particles not in PARTICLE_POLICIES:
            raise ConfigError(f"particle policy must be one of {', '.join(PARTICLE_POLICIES)}, not {particles!r}")
        if self.verb is None:
            return None
        if particles == "keep" and self.particle:
            return f"{self.verb} {self.particle}"
        return self.verb

    @property
    def pos_tags(self) -> str:
        """``word/TAG`` pairs separated by spaces (the ``pos_tags`` column)."""
        return " ".join(f"{w}/{t}" for w, t in zip(self.words, self.tags))

    @property
    def uncertain(self) -> bool:
        return bool(self.flags)

    def with_changes(self, **kw: Any) -> "VerbResult":
        d = asdict(self)
        d.update(kw)
        return VerbResult(**d)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("words", "tags", "flags"):
            d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "VerbResult":
        """Rebuild a result from :meth:`to_dict`; an entry of another shape raises TypeError or ValueError.

        >>> VerbResult.from_dict({"command": "x", "verb": ["x"], "particle": None, "status": "verb"})
        Traceback (most recent call last):
        ...
        TypeError: cache entry field 'verb' must be a string or null, not list
        """
        if not isinstance(d, dict):
            raise TypeError(f"cache entry must be an object, not {type(d).__name__}")
        d = dict(d)
        for k in ("command", "status"):
            if not isinstance(d.get(k), str):
                raise TypeError(f"cache entry field {k!r} must be a string, not {type(d.get(k)).__name__}")
        for k in ("verb", "particle", "agent"):
            if d.get(k) is not None and not isinstance(d[k], str):
                raise TypeError(f"cache entry field {k!r} must be a string or null, not {type(d[k]).__name__}")
        for k in ("sentence", "votes", "detail", "source"):
            if k in d and not isinstance(d[k], str):
                raise TypeError(f"cache entry field {k!r} must be a string, not {type(d[k]).__name__}")
        vi = d.get("verb_index")
        if vi is not None and (isinstance(vi, bool) or not isinstance(vi, int)):
            raise TypeError(f"cache entry field 'verb_index' must be an integer or null, not {type(vi).__name__}")
        for k in ("words", "tags", "flags"):
            v = d.get(k) or ()
            if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
                raise TypeError(f"cache entry field {k!r} must be a list of strings")
            d[k] = tuple(v)
        return cls(**d)
