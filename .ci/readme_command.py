"""Print command N (1 or 2) of README.md's "Two commands" section, as written there.

.ci/run runs both from here, so what CI runs and what the README tells a newcomer cannot drift:
1 is the base install and the demo, 2 the test install and the suite. tests/test_readme.py
checks that the section holds exactly these two one-line bash blocks.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def two_commands(text: str) -> list[str]:
    """The one-line ``bash`` blocks of the ``## Two commands`` section, in order."""
    section = text.split("\n## Two commands\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```bash\n(.*?)^```$", section, flags=re.S | re.M)
    return [b.strip() for b in blocks]


if __name__ == "__main__":
    cmds = two_commands(README.read_text(encoding="utf-8"))
    if len(cmds) != 2 or any("\n" in c for c in cmds):
        sys.exit(f"{README}: the 'Two commands' section must hold two one-line bash blocks, found {cmds!r}")
    print(cmds[int(sys.argv[1]) - 1])
