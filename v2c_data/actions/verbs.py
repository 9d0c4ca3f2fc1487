"""Verb extraction for grammar-free robot commands (``righthand carry spatula`` → ``carry``).

POS taggers are trained on English sentences; a raw command is not one, and a tagger run
on it mislabels most verbs (``carry`` after ``righthand`` looks like a noun compound). So
the tagger never sees the raw command. Each command is:

1. **normalised**: lower case; Breakfast labels are split (``put_toppingOnTop`` →
   ``put topping on top``, ``put_egg2plate`` → ``put egg to plate``);
2. checked against :data:`NO_ACTION_LABELS` (``garbage`` and the Breakfast silence labels):
   such a clip has no verb by definition and goes to the ``garbage`` class;
3. stripped of its **agent**: leading words from :data:`AGENT_WORDS` (``righthand``,
   ``lefthand``, ``bothhand``, ``body``, any ``…hand``/``…hands`` compound), the two-word
   forms ``left|right|both hand(s)``, and agents joined by ``and`` (``righthand and
   lefthand``); these are the subject of the command, never its verb. A command may have
   no agent (``wait``);
4. stripped of a leading infinitive ``to`` (``righthand to carry spatula``);
5. **rephrased** into short sentences a tagger handles well, the first remaining word in
   the verb slot, an article before each object, a full stop at the end:
   ``I carry the spatula .``, ``I will carry the spatula .``, ``Please carry the spatula .``
   (``pour salt to pan`` → ``I pour the salt to the pan .``; a particle stays next to its
   verb: ``I turn on the stove .``);
6. **tagged** (all sentences of all commands in one batch). The slot word is the verb when
   most rephrasings tag it ``VB*``; its lemma (from the tagger) is the verb. A word the
   tagger's lexicon knows only as a noun is rejected (``righthand fridge``: the verb slot
   made it look like a verb) unless every rephrasing tags it ``VB*`` and an object follows
   it (``righthand juice orange`` → ``juice``, flagged ``unknown_verb``). An agent word or
   ``hand(s)`` is never the verb. When the slot word is rejected, the next word is tried
   (``righthand slowly pour milk``), and that case is flagged. When no word qualifies the
   command has **no verb** (→ ``garbage``, flagged for review).
7. a **particle**: a word of :data:`PARTICLES` right after the verb (``turn on stove``),
   confirmed when the tagger calls it ``RP`` in a rephrasing or with the particle moved
   behind the object (``I turn the stove on .``), or when nothing follows it and it is
   tagged ``RP``, ``RB`` or ``IN``. Otherwise (every rephrasing tags it ``IN`` and an object
   follows) it is a preposition and part of the object. The tagger decides, not the
   meaning: spaCy tags ``on`` in ``I put on the plate .`` ``RP``, so ``put on plate`` has
   verb ``put`` with particle ``on`` (class ``put`` under ``drop``, ``put on`` under
   ``keep``). Whether ``turn on`` is its own class is the caller's policy
   (:meth:`VerbResult.phrase`).
8. **verb-less commands guarded** (:func:`guard_verbless`): the agent and a lone noun
   (``righthand fridge``) or nouns joined by ``and`` (``bothhand cup and chocolate``) have
   no verb, though every rephrasing puts a word in the verb's place and the tagger calls it
   a verb there. In that shape the tagger's verb stands only with evidence from the data
   (it is the verb of a command with an object: ``lefthand spread`` next to ``righthand
   spread butter``) or the lexicon (a verb only: ``righthand pour``), or for the ``body``
   agent, whose commands are movements (``body turn``).

Uncertain results carry flags (see :data:`FLAGS`) for a curator's review list.

>>> r = extract_verb("righthand turn on stove", tagger="spacy")
>>> r.verb, r.particle, r.phrase("keep"), r.phrase("drop")
('turn', 'on', 'turn on', 'turn')
>>> verbs_for_commands(["lefthand pour juice to cup", "wait", "garbage"], tagger="spacy")
['pour', 'wait', None]
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

from ..constants import (
    AGENT_SIDES,
    AGENT_WORDS,
    HAND_WORDS,
    NO_ACTION_LABELS,
    PARTICLE_POLICIES,
    PARTICLES,
    command_words,
)
from .cache import TagCache
from .rules import (
    EXTRACTOR_VERSION,
    FLAGS,
    LINK_WORDS,
    MAX_VERB_SLOT,
    NO_ARTICLE,
    STATUS_NO_ACTION,
    STATUS_NO_VERB,
    STATUS_VERB,
    TEMPLATES,
    VerbResult,
    extractor_signature,
)
from .taggers import Notify, Tagger, TaggedWord, get_tagger


def normalize_command(command: str) -> list[str]:
    """The words of ``command`` as the extractor uses them.

    >>> normalize_command("righthand carry spatula")
    ['righthand', 'carry', 'spatula']
    >>> normalize_command("put_toppingOnTop"), normalize_command("put_egg2plate")
    (['put', 'topping', 'on', 'top'], ['put', 'egg', 'to', 'plate'])
    """
    return command_words(command)


def is_agent(word: str) -> bool:
    """Is ``word`` an agent (the subject of a command)?

    >>> [is_agent(w) for w in ("righthand", "bothhands", "body", "hand", "carry")]
    [True, True, True, False, False]
    """
    return word in AGENT_WORDS or (len(word) > 5 and re.fullmatch(r"[a-z]+hands?", word) is not None)


def is_verb_tag(tag: str) -> bool:
    """Penn Treebank verb tags (``VB``, ``VBD``, ``VBG``, ``VBN``, ``VBP``, ``VBZ``)."""
    return tag.startswith("VB")


# ---------------------------------------------------------------------------------
# rephrasing
# ---------------------------------------------------------------------------------
@dataclass
class _Sentence:
    words: list[str]
    verb_pos: int
    particle_pos: int | None = None
    # position in ``words`` of each word of the command's remainder (``rest``), or None
    rest_pos: list[int | None] = field(default_factory=list)


def _with_articles(obj: Sequence[str], start: int, rest_pos: list[int | None], offset: int) -> list[str]:
    """Object words with ``the`` where an object starts; fills ``rest_pos`` for them."""
    out: list[str] = []
    need = True
    for j, w in enumerate(obj):
        if need and w not in NO_ARTICLE and w not in LINK_WORDS and not w.isdigit():
            out.append("the")
        rest_pos[offset + j] = start + len(out)
        out.append(w)
        need = w in LINK_WORDS
    return out


def _rephrase(
    rest: Sequence[str], slot: int, prefix: Sequence[str], with_particle: bool, particle_after_object: bool = False
) -> _Sentence:
    words = list(prefix)
    rest_pos: list[int | None] = [None] * len(rest)
    for j in range(slot):  # words before the verb slot (adverbs), as they are
        rest_pos[j] = len(words)
        words.append(rest[j])
    verb_pos = len(words)
    rest_pos[slot] = verb_pos
    words.append(rest[slot])
    obj_start = slot + 1 + (1 if with_particle else 0)
    particle_pos = None
    if with_particle and not particle_after_object:
        particle_pos = len(words)
        rest_pos[slot + 1] = particle_pos
        words.append(rest[slot + 1])
    words.extend(_with_articles(rest[obj_start:], len(words), rest_pos, obj_start))
    if with_particle and particle_after_object:
        particle_pos = len(words)
        rest_pos[slot + 1] = particle_pos
        words.append(rest[slot + 1])
    words.append(".")
    return _Sentence(words, verb_pos, particle_pos, rest_pos)


@dataclass
class _Plan:
    """Everything needed to decide one command once its sentences are tagged."""

    command: str
    words: list[str]
    agent: str | None
    n_agent: int
    infinitive: bool
    rest: list[str]
    label: bool = False
    # per slot: (template sentences, shifted-particle sentence or None, has particle candidate)
    slots: dict[int, tuple[list[_Sentence], _Sentence | None, bool]] = field(default_factory=dict)
    # tagged sentences per slot (key -1 - slot: the particle-shifted sentence)
    tagged: dict[int, list[list[TaggedWord]]] = field(default_factory=dict)


def _agent_length(words: Sequence[str], i: int) -> int:
    """How many words at ``words[i]`` form one agent: 1 (``righthand``), 2 (``left hand``) or 0."""
    if i < len(words) and is_agent(words[i]):
        return 1
    if i + 1 < len(words) and words[i] in AGENT_SIDES and words[i + 1] in HAND_WORDS:
        return 2
    return 0


def strip_agent(words: Sequence[str]) -> int:
    """How many leading words of ``words`` are the agent.

    An agent is an agent word, ``left`` / ``right`` / ``both`` followed by ``hand(s)``, or
    several of these joined by ``and``.

    >>> [strip_agent(c.split()) for c in ("righthand and lefthand carry cup", "left hand carry cup",
    ...                                    "both hands take cup", "hand carry cup", "righthand and carry")]
    [3, 2, 2, 0, 1]
    """
    i = _agent_length(words, 0)
    if not i:
        return 0
    while i < len(words) and words[i] == "and":
        n = _agent_length(words, i + 1)
        if not n:
            break
        i += 1 + n
    return i


def _never_verb(word: str) -> bool:
    """Agent words and ``hand(s)`` are never taken as the verb, in any slot."""
    return is_agent(word) or word in HAND_WORDS


def _plan(command: str) -> _Plan:
    words = normalize_command(command)
    n_agent = strip_agent(words)
    agent = " ".join(words[:n_agent]) or None
    rest = words[n_agent:]
    infinitive = bool(rest) and rest[0] == "to"
    if infinitive:
        rest = rest[1:]
    p = _Plan(command, words, agent, n_agent, infinitive, rest)
    if " ".join(rest) in NO_ACTION_LABELS or (not rest and " ".join(words) in NO_ACTION_LABELS):
        p.label = True
    return p


def _slot_sentences(rest: list[str], slot: int) -> tuple[list[_Sentence], _Sentence | None, bool]:
    cand = slot + 1 < len(rest) and rest[slot + 1] in PARTICLES
    sents = [_rephrase(rest, slot, prefix, cand) for _name, prefix in TEMPLATES]
    shifted = None
    if cand and slot + 2 < len(rest):
        shifted = _rephrase(rest, slot, TEMPLATES[0][1], True, particle_after_object=True)
    return sents, shifted, cand


# ---------------------------------------------------------------------------------
# decision
# ---------------------------------------------------------------------------------
def _decide_slot(plan: _Plan, slot: int, tagger: Tagger) -> dict[str, Any]:
    """Votes, lemma, particle and verdict for the word in verb slot ``slot``."""
    sents, shifted, cand = plan.slots[slot]
    tlist = plan.tagged[slot]
    verb_tags = [t[s.verb_pos] for s, t in zip(sents, tlist)]
    votes = sum(is_verb_tag(tw.tag) for tw in verb_tags)
    lemmas = Counter(tw.lemma.lower() for tw in verb_tags if is_verb_tag(tw.tag))
    lemma = None
    if lemmas:  # most common; ties go to the earlier template
        best = max(lemmas.values())
        lemma = next(tw.lemma.lower() for tw in verb_tags if is_verb_tag(tw.tag) and lemmas[tw.lemma.lower()] == best)
    particle = None
    ptag = None
    if cand:
        ptags = [t[s.particle_pos].tag for s, t in zip(sents, tlist) if s.particle_pos is not None]
        if shifted is not None:
            ptags.append(plan.tagged[-1 - slot][0][shifted.particle_pos].tag)
        nothing_after = slot + 2 >= len(plan.rest)
        if "RP" in ptags or (nothing_after and any(t in ("RP", "RB", "IN") for t in ptags)):
            particle = plan.rest[slot + 1]
            ptag = "RP" if "RP" in ptags else next(t for t in ptags if t in ("RP", "RB", "IN"))
    majority = votes * 2 > len(TEMPLATES)
    unanimous = votes == len(TEMPLATES)
    lex = tagger.lexicon_pos(lemma) if (majority and lemma) else None
    # The tagger's own lexicon knows the word, but only as a noun (``fridge``, ``spatula``):
    # the verb slot of the rephrasing made it look like a verb; it is not one -- unless every
    # rephrasing tags it as a verb *and* an object follows it (``juice orange``): then the
    # tagger is trusted over the lexicon and the result is flagged ``unknown_verb`` for
    # review. A lone word (``righthand fridge``) is tagged a verb by its position alone.
    noun_only = lex is not None and "verb" not in lex and "noun" in lex
    trusted = unanimous and slot + 1 < len(plan.rest)
    word = plan.rest[slot]
    never = _never_verb(word)
    # which rephrasing to report: the first that tagged the word as a verb, else the first
    best_i = next((i for i, tw in enumerate(verb_tags) if is_verb_tag(tw.tag)), 0)
    return {
        "votes": votes,
        "lemma": lemma,
        "lemmas": lemmas,
        "particle": particle,
        "particle_tag": ptag,
        "best": best_i,
        "verb_tags": [tw.tag for tw in verb_tags],
        "lexicon": lex,
        "noun_only": noun_only,
        "never_verb": never,
        "accepted": majority and not never and (trusted or not noun_only),
    }


def _agent_tags(plan: _Plan) -> list[str]:
    """``NN`` for the agent's words, ``CC`` for an ``and`` joining two agents."""
    return ["CC" if w == "and" else "NN" for w in plan.words[: plan.n_agent]]


def _command_tags(
    plan: _Plan, sent: _Sentence, tags: list[TaggedWord], slot: int, particle_tag: str | None
) -> tuple[str, ...]:
    out = _agent_tags(plan)
    if plan.infinitive:
        out.append("TO")
    for j, pos in enumerate(sent.rest_pos):
        if particle_tag is not None and j == slot + 1:
            out.append(particle_tag)
        else:
            out.append(tags[pos].tag if pos is not None else "?")
    return tuple(out)


def _finish(plan: _Plan, tagger: Tagger) -> VerbResult:
    base = dict(command=plan.command, agent=plan.agent, words=tuple(plan.words))
    if plan.label:
        sent_tags = plan.tagged[0][0]
        tags = _agent_tags(plan) + (["TO"] if plan.infinitive else []) + [t.tag for t in sent_tags[:-1]]
        return VerbResult(
            verb=None,
            particle=None,
            status=STATUS_NO_ACTION,
            tags=tuple(tags),
            sentence=" ".join(plan.rest or plan.words) + " .",
            votes="",
            detail="no-action label",
            **base,
        )
    if not plan.rest:
        tags = tuple(_agent_tags(plan)) + (("TO",) if plan.infinitive else ())
        return VerbResult(
            verb=None,
            particle=None,
            status=STATUS_NO_VERB,
            tags=tags,
            flags=("no_verb",),
            detail="the command has no word after its agent" if plan.words else "empty command",
            **base,
        )
    n_t = len(TEMPLATES)
    decisions = {slot: _decide_slot(plan, slot, tagger) for slot in sorted(plan.slots)}
    chosen = next((s for s in sorted(decisions) if decisions[s]["accepted"]), None)
    shown = chosen if chosen is not None else 0
    d = decisions[shown]
    sents, _shifted, _cand = plan.slots[shown]
    sent = sents[d["best"] if chosen is not None else 0]
    sent_tags = plan.tagged[shown][d["best"] if chosen is not None else 0]
    votes = f"{d['votes']}/{n_t}"
    if chosen is None:
        tags = _command_tags(plan, sent, sent_tags, shown, None)
        d0 = decisions[0]
        why = f"'{plan.rest[0]}' tagged {'/'.join(d0['verb_tags'])} in the {n_t} rephrasings"
        if d0["never_verb"]:
            why += f"; '{plan.rest[0]}' names the agent, never the verb"
        elif d0["noun_only"]:
            why += f"; the {tagger.name} lexicon knows '{d0['lemma']}' only as a noun"
        more = [s for s in decisions if s > 0]
        if more:
            why += f"; nor is '{plan.rest[more[0]]}' a verb"
        return VerbResult(
            verb=None,
            particle=None,
            status=STATUS_NO_VERB,
            tags=tags,
            sentence=" ".join(sent.words),
            votes=votes,
            flags=("no_verb",),
            detail=why,
            **base,
        )
    tags = _command_tags(plan, sent, sent_tags, chosen, d["particle_tag"])
    flags: list[str] = []
    notes: list[str] = []
    if d["votes"] < n_t:
        flags.append("weak_tag")
        notes.append(f"'{plan.rest[chosen]}' tagged {'/'.join(d['verb_tags'])} in the {n_t} rephrasings")
    if chosen > 0:
        flags.append("verb_not_first")
        notes.append(f"verb is word {chosen + 1} after the agent, after {' '.join(plan.rest[:chosen])!r}")
    if len(d["lemmas"]) > 1:
        flags.append("lemma_disagree")
        notes.append("lemmas " + ", ".join(sorted(d["lemmas"])))
    lemma = d["lemma"]
    if d["lexicon"] is not None and "verb" not in d["lexicon"]:
        flags.append("unknown_verb")
        notes.append(
            f"the {tagger.name} lexicon knows '{lemma}' only as a noun"
            if d["noun_only"]
            else f"'{lemma}' is not in the {tagger.name} lexicon"
        )
    verb_index = plan.n_agent + (1 if plan.infinitive else 0) + chosen
    return VerbResult(
        verb=lemma,
        particle=d["particle"],
        status=STATUS_VERB,
        tags=tags,
        verb_index=verb_index,
        sentence=" ".join(sent.words),
        votes=votes,
        flags=tuple(flags),
        detail="; ".join(notes),
        **base,
    )


def _extract_uncached(commands: list[str], tagger: Tagger) -> list[VerbResult]:
    plans = [_plan(c) for c in commands]
    # round 1: slot 0 of every command (and the bare label of no-action commands)
    for slot in range(MAX_VERB_SLOT + 1):
        batch: list[list[str]] = []
        owners: list[tuple[_Plan, int]] = []  # (plan, number of sentences)
        for p in plans:
            if slot == 0 and p.label:
                batch.append(list(p.rest or p.words) + ["."])
                owners.append((p, 1))
                continue
            if p.label or slot >= len(p.rest):
                continue
            if slot > 0:
                if _decide_slot(p, slot - 1, tagger)["accepted"]:
                    continue
            sents, shifted, cand = _slot_sentences(p.rest, slot)
            p.slots[slot] = (sents, shifted, cand)
            group = [s.words for s in sents] + ([shifted.words] if shifted is not None else [])
            batch.extend(group)
            owners.append((p, len(group)))
        if not batch:
            break
        tagged = tagger.tag(batch)
        i = 0
        for p, n in owners:
            got = tagged[i : i + n]
            i += n
            store = p.tagged
            if p.label:
                store[0] = got
                continue
            sents, shifted, _cand = p.slots[slot]
            store[slot] = got[: len(sents)]
            if shifted is not None:
                store[-1 - slot] = [got[len(sents)]]
    return [_finish(p, tagger) for p in plans]


def verbless_shape(words: Sequence[str]) -> bool:
    """Is ``words`` (a command after its agent) one word, or single words joined by ``and``?

    That is the shape of a command without a verb: the agent and a lone noun
    (``righthand fridge``) or nouns joined by ``and`` (``bothhand cup and chocolate``).

    >>> [verbless_shape(c.split()) for c in ("fridge", "cup and chocolate", "pour milk", "cup and", "")]
    [True, True, False, False, False]
    """
    return len(words) % 2 == 1 and all(w == "and" for w in words[1::2]) and "and" not in words[0::2]


def verbs_with_objects(results: Iterable[VerbResult]) -> set[str]:
    """The verbs of ``results`` whose command goes on after the verb, other than with ``and``.

    These are verbs by their use in the data (``spread`` in ``righthand spread butter``), not
    by the position a rephrasing gave them: the evidence :func:`guard_verbless` accepts for a
    word standing alone after the agent. A command of :func:`verbless_shape` is no evidence
    for itself (``bothhand bowl and spoon`` does not make ``bowl`` a verb).
    """
    out = set()
    for r in results:
        if (
            r.verb is not None
            and r.verb_index is not None
            and r.verb_index + 1 < len(r.words)
            and not verbless_shape(r.words[r.verb_index :])
        ):
            out.add(r.verb)
    return out


def guard_verbless(
    results: Sequence[VerbResult], tagger: Tagger, known_verbs: Iterable[str] | None = None
) -> list[VerbResult]:
    """Take the verb away from commands of :func:`verbless_shape` that have no evidence of one.

    The rephrasings put the word after the agent in a verb's place, and a tagger then calls
    almost any word a verb (``I fridge .``, ``I cup and the chocolate .``). So in that shape
    a word the tagger accepted is kept as the verb only when the data or the lexicon says it
    is one, for every word joined by ``and``:

    - it is in ``known_verbs`` (default: :func:`verbs_with_objects` of ``results``, the
      verbs of the commands that have an object: ``righthand spread butter`` makes
      ``lefthand spread`` a verb), or
    - the tagger's lexicon knows it only as a verb (``righthand pour``), or
    - the agent is ``body`` and the word stands alone: the body's commands are movements
      without an object (``body turn``).

    - a lone word (not a list) that ``results`` never use as a noun (:func:`nouns_by_use`)
      and that the tagger reads as a verb even where a noun could stand
      (:meth:`~v2c_data.actions.taggers.Tagger.read_as_verbs`): ``bothhand search``, but not
      ``lefthand milk`` (an object in ``righthand pour milk``, and a noun to the tagger).
      Only when ``known_verbs`` is not given, that is when ``results`` are the whole data.

    Otherwise the command has no verb (flag ``no_verb``, the reason in ``detail``).
    Commands with another shape, a no-action label or a curator's override are unchanged.
    """
    if known_verbs is not None:
        known, alone_ok = set(known_verbs), set()
    else:
        known = verbs_with_objects(results)
        nouns = nouns_by_use(results)
        alone = {r.verb for r in results if _lone_word(r) and r.verb not in known and r.verb not in nouns}
        alone_ok = tagger.read_as_verbs(sorted(alone)) if alone else set()
    return [_guard_one(r, tagger, known, alone_ok) for r in results]


def nouns_by_use(results: Iterable[VerbResult]) -> set[str]:
    """Words ``results`` use as nouns: the words after a verb, and the words of a list.

    ``righthand pour milk`` makes ``milk`` a noun, ``righthand egg and pan`` makes ``egg`` and
    ``pan`` nouns (a list of several words after the agent names things).
    """
    out: set[str] = set()
    for r in results:
        if r.verb is not None and r.verb_index is not None:
            out.update(w for w in r.words[r.verb_index + 1 :] if w != "and")
        rest = _plan(r.command).rest
        if len(rest) > 1 and verbless_shape(rest):
            out.update(rest[0::2])
    return out


def _lone_word(r: VerbResult) -> bool:
    """Is ``r`` a tagger's verb standing alone after a hand agent (``bothhand search``)?"""
    if r.status != STATUS_VERB or r.source != "tagger" or r.verb_index is None:
        return False
    plan = _plan(r.command)
    return plan.agent is not None and plan.agent != "body" and len(plan.rest) == 1


def _guard_one(r: VerbResult, tagger: Tagger, known: set[str], alone_ok: set[str]) -> VerbResult:
    if r.status != STATUS_VERB or r.source != "tagger" or r.verb_index is None:
        return r
    plan = _plan(r.command)
    if plan.agent is None or not verbless_shape(plan.rest):
        return r
    words = plan.rest[0::2]
    lemmas = [r.verb] + words[1:]
    if len(words) == 1 and plan.agent == "body":
        return r
    if all(w in known or tagger.verb_only(w) for w in lemmas) or (len(words) == 1 and r.verb in alone_ok):
        return r
    tags = list(r.tags)
    first = r.verb_index
    for j in range(first, len(tags), 2):
        tags[j] = "NN"
    what = "a lone word" if len(words) == 1 else "words joined by 'and'"
    detail = (
        f"{what} after the agent ({' '.join(plan.rest)!r}): the rephrasings put any word there in a "
        f"verb's place; {r.verb!r} is not the verb of a command with an object here, nor a verb only "
        f"in the {tagger.name} lexicon, nor a word this data never uses as a noun that the tagger "
        f"reads as a verb on its own"
    )
    return r.with_changes(
        verb=None,
        particle=None,
        status=STATUS_NO_VERB,
        tags=tuple(tags),
        verb_index=None,
        flags=("no_verb",),
        detail=detail,
    )


def extract_verbs(
    commands: Iterable[str],
    tagger: "str | Tagger" = "auto",
    cache: "TagCache | None" = None,
    download: bool = False,
    notify: "Notify | None" = None,
    *,
    known_verbs: Iterable[str] | None = None,
) -> list[VerbResult]:
    """Extract the verb of every command; each distinct command is tagged once.

    ``tagger`` is a backend name (see :func:`v2c_data.actions.taggers.get_tagger`) or a
    :class:`~v2c_data.actions.taggers.Tagger`. With a ``cache`` (a
    :class:`~v2c_data.actions.cache.TagCache`), known commands are not tagged again and
    new results are added to it (the caller saves it). ``download`` lets a backend whose
    model is missing fetch it (``notify`` gets a line saying so). Commands without a verb
    (the agent and a lone noun, nouns joined by ``and``) are guarded by
    :func:`guard_verbless`, with ``known_verbs`` as its evidence (default: the verbs of
    these commands that have an object). Returns one result per input, in order.

    >>> [r.verb for r in extract_verbs(["righthand carry spatula", "body turn", "righthand fridge",
    ...                                 "bothhand cup and chocolate"], tagger="spacy")]
    ['carry', 'turn', None, None]
    """
    commands = list(commands)
    t = get_tagger(tagger)
    distinct = list(dict.fromkeys(commands))
    known: dict[str, VerbResult] = cache.lookup(t, distinct) if cache is not None else {}
    todo = [c for c in distinct if c not in known]
    if todo:
        t.load(download=download, notify=notify)
        fresh = _extract_uncached(todo, t)
        for r in fresh:
            known[r.command] = r
        if cache is not None:
            cache.store(t, fresh)  # the tagger's own results; the guard below depends on the batch
    guarded = dict(zip(distinct, guard_verbless([known[c] for c in distinct], t, known_verbs)))
    return [guarded[c] for c in commands]


def extract_verb(command: str, tagger: "str | Tagger" = "auto") -> VerbResult:
    """The verb of one command (lemma, particle, tags, flags).

    >>> r = extract_verb("righthand carry spatula", tagger="spacy")
    >>> r.verb, r.agent, r.pos_tags
    ('carry', 'righthand', 'righthand/NN carry/VBP spatula/NN')
    """
    return extract_verbs([command], tagger)[0]


def verbs_for_commands(
    commands: Sequence[str], tagger: "str | Tagger" = "auto", particles: str = "drop", cache: "TagCache | None" = None
) -> list[str | None]:
    """The verb of each command as an action-class name, None when it has no verb.

    The simple entry point for evaluation: run it on generated and reference commands and
    compare (None means the ``garbage`` class). ``particles`` is the particle policy:
    ``drop`` (``turn on stove`` → ``turn``) or ``keep`` (→ ``turn on``). Use the same
    tagger and policy the dataset was tagged with (``Dataset.meta["tagging"]``), or
    :func:`v2c_data.actions.tag.actions_for_commands`, which also applies its overrides.

    >>> verbs_for_commands(["righthand turn off stove", "garbage"], tagger="spacy", particles="keep")
    ['turn off', None]
    """
    return [r.phrase(particles) for r in extract_verbs(commands, tagger, cache=cache)]


__all__ = [
    "extract_verbs",
    "extract_verb",
    "verbs_for_commands",
    "guard_verbless",
    "verbless_shape",
    "nouns_by_use",
    "verbs_with_objects",
    "normalize_command",
    "strip_agent",
    "is_agent",
    "is_verb_tag",
    "VerbResult",
    "TagCache",
    # the rules and words, re-exported from rules.py and constants.py where they live
    "EXTRACTOR_VERSION",
    "FLAGS",
    "LINK_WORDS",
    "MAX_VERB_SLOT",
    "NO_ARTICLE",
    "TEMPLATES",
    "STATUS_VERB",
    "STATUS_NO_VERB",
    "STATUS_NO_ACTION",
    "extractor_signature",
    "AGENT_WORDS",
    "AGENT_SIDES",
    "HAND_WORDS",
    "NO_ACTION_LABELS",
    "PARTICLES",
    "PARTICLE_POLICIES",
]
