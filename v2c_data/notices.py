"""Typed warnings: a message that says what it is about and how loud it should be.

Library functions hand warnings to a ``warn`` callback (or to :func:`warnings.warn`). A
:class:`Notice` is a ``str`` (callbacks that print or collect text keep working) that also
carries a stable ``code`` and a ``severity``, so a front end decides how to show it from
the type, not by matching words in the text.

>>> n = Notice("the CNN is RANDOMLY INITIALISED", code="random-weights", severity="danger")
>>> n.upper().startswith("THE CNN"), n.code, n.loud
(True, 'random-weights', True)
>>> severity_of("just text")
'warning'
"""

from __future__ import annotations

SEVERITIES = ("info", "warning", "danger")


class Notice(str):
    """A warning message with a ``code`` (stable, for programs) and a ``severity``.

    ``danger``: the results are not what a user would assume (e.g. random CNN weights);
    ``warning``: works, but likely not what is best here; ``info``: for the record.
    """

    code: str
    severity: str

    def __new__(cls, text: str, code: str = "", severity: str = "warning") -> "Notice":
        if severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {', '.join(SEVERITIES)}")
        self = super().__new__(cls, text)
        self.code = code
        self.severity = severity
        return self

    @property
    def loud(self) -> bool:
        """Whether a front end should make it impossible to miss."""
        return self.severity == "danger"

    def __reduce__(self):  # keep code and severity through pickling (worker processes)
        return (Notice, (str(self), self.code, self.severity))


def severity_of(message: str) -> str:
    """The severity of any warning message (plain strings are ``warning``)."""
    return message.severity if isinstance(message, Notice) else "warning"
