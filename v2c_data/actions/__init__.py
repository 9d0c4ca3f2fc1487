"""Action classes from commands: POS-tagger backends, verb extraction, ``tag-actions``.

>>> from v2c_data.actions import verbs_for_commands
>>> verbs_for_commands(["righthand carry spatula", "garbage"], tagger="spacy")
['carry', None]
"""

from .tag import GARBAGE, Overrides, TagResult, actions_for_commands, load_overrides, tag_actions
from .taggers import AUTO_ORDER, Tagger, TaggerUnavailable, get_tagger
from .verbs import VerbResult, extract_verb, extract_verbs, normalize_command, verbs_for_commands

__all__ = [
    "tag_actions",
    "TagResult",
    "Overrides",
    "load_overrides",
    "actions_for_commands",
    "GARBAGE",
    "get_tagger",
    "Tagger",
    "TaggerUnavailable",
    "AUTO_ORDER",
    "VerbResult",
    "extract_verb",
    "extract_verbs",
    "verbs_for_commands",
    "normalize_command",
]
