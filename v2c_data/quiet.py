"""Silencing C libraries (FFmpeg, OpenCV) that print to file descriptor 2 directly.

Their messages about unavailable encoders or WebM's missing FourCC tags come from a bare
``fprintf(stderr, ...)`` that no Python or OpenCV log level controls; the only way to keep
them off the user's terminal is to point fd 2 at ``/dev/null`` for the call.

>>> import os
>>> with quiet_stderr():
...     _ = os.write(2, b"not shown\\n")
"""

from __future__ import annotations

import contextlib
import os
import threading
from typing import Iterator

# fd 2 belongs to the whole process: threads (the review server's preview workers) take
# turns; re-entrant so that a silenced call may silence again.
_LOCK = threading.RLock()


@contextlib.contextmanager
def quiet_stderr() -> Iterator[None]:
    """Point fd 2 at ``/dev/null`` for the body, then restore it; where fd 2 cannot be
    duplicated (closed), the body runs unsilenced."""
    with _LOCK:
        try:
            saved = os.dup(2)
        except OSError:
            yield
            return
        try:
            with open(os.devnull, "wb") as null:
                os.dup2(null.fileno(), 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
