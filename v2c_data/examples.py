"""Tiny datasets for the library's examples (the ``>>>`` lines in docstrings) and quick trials.

>>> root = example_dataset("v_1\\n0 9\\nrighthand carry spatula\\n\\n")
>>> sorted(p.name for p in root.glob("*.parquet"))
['clips.parquet']
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from .annotations.importer import import_annotations


def example_dataset(iit_v2c_text: str, split: str = "train") -> Path:
    """Import IIT-V2C annotation text (blocks of clip id, ``start end`` frames, command and a
    blank line) as the ``split`` annotations of a new dataset in a fresh temporary folder;
    returns the dataset's folder (``<tmp>/ds``, so ``root.parent`` is free for outputs).

    >>> root = example_dataset("v_1\\n0 9\\nwait\\n\\n", split="test")
    >>> root.name, (root.parent / "test.txt").exists()
    ('ds', True)
    """
    tmp = Path(tempfile.mkdtemp())
    src = tmp / f"{split}.txt"
    src.write_text(iit_v2c_text)
    import_annotations(tmp / "ds", [src], "iit-v2c")
    return tmp / "ds"
