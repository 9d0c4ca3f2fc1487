"""Action success rates, as the paper's Table 2 defines them and over the verb classes only.

The paper reports, for the classification branch and for the translation branch
separately, the share of **all testing clips** whose action is predicted correctly. The
translation branch's action is the class of the generated command's verb; the
classification branch's is its top class. A clip without an action label counts as a
failure (the paper has none: every IIT-V2C clip has a class, ``garbage`` included).

The verb-only variant leaves the clips of the no-verb ``garbage`` class out of the
denominator; it is *not* the Table 2 figure, but shows how well verbs are recognised
when ``garbage`` is common.

>>> truth = ["carry", "pour", "garbage", "carry"]
>>> r = success_rates(truth, classifier=["carry", "carry", "garbage", "carry"],
...                   command=["carry", "pour", "carry", None])
>>> r["action_success_classifier"], r["action_success_command"]
(0.75, 0.5)
>>> r["action_success_classifier_verbs"], r["action_success_command_verbs"]
(0.6666666666666666, 0.6666666666666666)
"""

from __future__ import annotations

from typing import Sequence

from ..constants import GARBAGE, SUCCESS_TABLE2, SUCCESS_VERBS

#: How the Table 2 rates are defined (written into every ``metrics.json``).
TABLE2_DEFINITION = (
    "correct predictions over all scored clips (the paper's Table 2), for the classification "
    "branch (action_success_classifier) and the translation branch: the class of the generated "
    "command's verb (action_success_command); *_verbs: over clips of verb classes only "
    "(garbage left out), not in the paper"
)


def correct(truth: Sequence[str | None], predicted: Sequence[str | None]) -> list[bool]:
    """Per clip: is there a label, and does the prediction equal it (by class name)?

    >>> correct(["a", None, "b"], ["a", None, "c"])
    [True, False, False]
    """
    if len(truth) != len(predicted):
        raise ValueError(f"{len(predicted)} predictions for {len(truth)} clips")
    return [t is not None and p == t for t, p in zip(truth, predicted)]


def _rate(ok: Sequence[bool], keep: Sequence[bool]) -> float | None:
    n = sum(keep)
    return sum(o for o, k in zip(ok, keep) if k) / n if n else None


def success_rates(
    truth: Sequence[str | None],
    *,
    classifier: Sequence[str | None] | None,
    command: Sequence[str | None],
    garbage: str = GARBAGE,
) -> dict[str, float | None]:
    """The four action success rates of :data:`SUCCESS_TABLE2` and :data:`SUCCESS_VERBS`.

    ``truth``: each clip's action class (None: no label, a failure); ``classifier``: the
    classification branch's class per clip (None for EDNet: its rates are None);
    ``command``: the class of each generated command's verb. A rate is None when there is
    no clip to take it over.
    """
    everything = [True] * len(truth)
    verbs = [t is not None and t != garbage for t in truth]
    cmd_ok = correct(truth, command)
    out: dict[str, float | None] = {}
    cls_ok = correct(truth, classifier) if classifier is not None else None
    out[SUCCESS_TABLE2[0]] = _rate(cls_ok, everything) if cls_ok is not None else None
    out[SUCCESS_TABLE2[1]] = _rate(cmd_ok, everything)
    out[SUCCESS_VERBS[0]] = _rate(cls_ok, verbs) if cls_ok is not None else None
    out[SUCCESS_VERBS[1]] = _rate(cmd_ok, verbs)
    return out


__all__ = ["success_rates", "correct", "TABLE2_DEFINITION"]
