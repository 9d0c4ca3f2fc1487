"""Shared words, choices and names of v2c-data, and the one simple verb rule (no torch, no pyarrow).

Everything that more than one stage needs to agree on lives here once: the agent words
and particles of IIT-V2C commands (tag-actions, evaluation, the synthetic data), the
``garbage`` class, the option choices of training and tagging (library and CLI) and the
metric names of ``evaluate``. Importing it loads nothing heavy.

>>> simple_verb("righthand turn on stove"), simple_verb("wait"), simple_verb("garbage")
('turn on', 'wait', None)
>>> simple_verb("righthand turn on stove", particles=False)
'turn'
"""

from __future__ import annotations

import re

#: Subject words of IIT-V2C commands; never a verb. Any other ``…hand`` / ``…hands``
#: compound (``onehand``) counts too (see :func:`v2c_data.actions.verbs.is_agent`).
AGENT_WORDS: frozenset[str] = frozenset({"righthand", "lefthand", "bothhand", "bothhands", "body"})

#: ``left hand``, ``right hands``, ``both hand``: two words that together are an agent.
AGENT_SIDES: frozenset[str] = frozenset({"left", "right", "both"})
HAND_WORDS: frozenset[str] = frozenset({"hand", "hands"})

#: Words taken as a verb particle right after the verb (``turn on stove``). ``in`` and ``to``
#: are left out on purpose: after a verb they start an object (``put in bowl``, ``reach to cup``).
PARTICLES: tuple[str, ...] = ("on", "off", "up", "down", "out", "away", "back", "over", "around")

#: Whole commands that mean "no action": the IIT-V2C ``garbage`` label and the Breakfast
#: silence labels (``SIL``, ``background``) when imported with ``--keep-silence``.
NO_ACTION_LABELS: frozenset[str] = frozenset({"garbage", "sil", "background"})

#: The CNNs extract-features knows; a feature set's name starts with one of them.
CNNS: tuple[str, ...] = ("resnet50", "vgg16", "inception_v3")

#: The action class of clips without a verb; counted apart, always the last class id.
GARBAGE = "garbage"

#: Particle policies of tag-actions: ``drop`` (``turn on`` → class ``turn``) or ``keep``.
PARTICLE_POLICIES: tuple[str, ...] = ("drop", "keep")

# -- training choices (TrainConfig and the train-baseline options) --------------------------
RNN_CHOICES: tuple[str, ...] = ("lstm", "gru")
VAL_CHOICES: tuple[str, ...] = ("holdout", "test", "none")
AMP_CHOICES: tuple[str, ...] = ("auto", "on", "off")
IN_MEMORY_CHOICES: tuple[str, ...] = ("auto", "yes", "no")
#: The first hidden state of both RNN layers: drawn once from U[-r, r] (the paper) or zeros.
INIT_STATE_CHOICES: tuple[str, ...] = ("uniform", "zeros")
#: What layer 2 reads for a word: a learned embedding, or the fixed one-hot vector.
WORD_INPUT_CHOICES: tuple[str, ...] = ("embedding", "onehot")
#: Max-pool after the third temporal convolution too (``on``) or not (``off``): the paper's
#: prose and equations read differently (``docs/reproduce.md``).
POOL_LAST_CHOICES: tuple[str, ...] = ("on", "off")
#: Which checkpoint ``evaluate`` scores by default: the last, as the paper reports.
CHECKPOINT_DEFAULT = "last"

# -- evaluation ---------------------------------------------------------------------------------
#: coco-caption metrics, in the order of the paper's Table 1.
METRICS: tuple[str, ...] = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr")
#: Action success rates as the paper's Table 2 reports them: correct over all testing clips.
SUCCESS_TABLE2: tuple[str, ...] = ("action_success_classifier", "action_success_command")
#: The same over the clips whose true class is a verb class (the no-verb ``garbage`` class left out).
SUCCESS_VERBS: tuple[str, ...] = ("action_success_classifier_verbs", "action_success_command_verbs")


def simple_verb(command: str, particles: bool = True) -> str | None:
    """The simple verb rule: the word after a leading agent word, else a bare first word.

    With ``particles`` a following particle is kept (``turn on``). ``None`` for ``garbage``
    (and the other no-action labels), an empty command or an agent alone. No tagger: the
    stand-in for datasets whose actions were filled in by hand, and for synthetic data.

    >>> [simple_verb(c) for c in ("righthand carry cup", "lefthand turn on tap", "righthand", "")]
    ['carry', 'turn on', None, None]
    """
    words = command.split()
    if words and words[0] in AGENT_WORDS:
        words = words[1:]
    if not words or words[0] in NO_ACTION_LABELS:
        return None
    if particles and len(words) > 1 and words[1] in PARTICLES:
        return f"{words[0]} {words[1]}"
    return words[0]


__all__ = [
    "AGENT_WORDS",
    "AGENT_SIDES",
    "HAND_WORDS",
    "PARTICLES",
    "NO_ACTION_LABELS",
    "GARBAGE",
    "PARTICLE_POLICIES",
    "RNN_CHOICES",
    "VAL_CHOICES",
    "AMP_CHOICES",
    "IN_MEMORY_CHOICES",
    "INIT_STATE_CHOICES",
    "WORD_INPUT_CHOICES",
    "POOL_LAST_CHOICES",
    "CHECKPOINT_DEFAULT",
    "METRICS",
    "SUCCESS_TABLE2",
    "SUCCESS_VERBS",
    "simple_verb",
]


_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])")
_LETTER_2_LETTER = re.compile(r"(?<=[a-zA-Z])2(?=[a-zA-Z])")


def command_words(text: str) -> list[str]:
    """The lower-case words of a command or a Breakfast label (``_`` and camel case split,
    ``2`` between letters read as ``to``).

    >>> command_words("put_toppingOnTop"), command_words("put_egg2plate"), command_words("SIL")
    (['put', 'topping', 'on', 'top'], ['put', 'egg', 'to', 'plate'], ['sil'])
    """
    text = _CAMEL.sub(" ", text.replace("_", " "))
    return _LETTER_2_LETTER.sub(" to ", text).lower().split()


#: clip_status of a clip whose frames were edited after segment cut its file (segment redoes it)
STALE_CLIP = "stale"

#: Video statuses whose frames can be annotated (``validate`` warns of such a video without
#: clips; :mod:`v2c_data.gaps` lists their unannotated frames).
ANNOTATABLE: tuple[str, ...] = ("ok", "truncated")
