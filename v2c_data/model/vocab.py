"""The word vocabulary of a training run, saved with the run as ``vocab.json``.

Four special tokens with distinct ids come first: ``<pad>`` (0, ignored by the loss),
``<bos>`` (1, the decoder's first input), ``<eos>`` (2, the end-of-command token the
decoder learns to emit) and ``<unk>`` (3, every word not in the vocabulary). The public
V2C code reuses one id for padding and start and silently drops unknown words; here an
unseen test word becomes ``<unk>`` and stays visible.

Words come from the training split only, ordered by count (descending) then
alphabetically, so the same commands always give the same ids.

>>> v = Vocab.build(["righthand carry cup", "righthand take cup", "wait"])
>>> v.words[:6]
['<pad>', '<bos>', '<eos>', '<unk>', 'cup', 'righthand']
>>> v.encode("righthand carry knife")
[5, 6, 3, 2]
>>> v.decode([5, 6, 4, 2, 0])
'righthand carry cup'
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

from ..errors import ConfigError
from ..fsutil import atomic_write_bytes

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)
PAD_ID, BOS_ID, EOS_ID, UNK_ID = 0, 1, 2, 3


@dataclass
class Vocab:
    """Id ↔ word mapping; ``words[i]`` is the word of id ``i``; ids 0–3 are the specials."""

    words: list[str]
    counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if tuple(self.words[:4]) != SPECIALS:
            raise ConfigError(f"vocabulary must start with {', '.join(SPECIALS)}")
        if len(set(self.words)) != len(self.words):
            raise ConfigError("vocabulary has duplicate words")
        self.index = {w: i for i, w in enumerate(self.words)}

    def __len__(self) -> int:
        return len(self.words)

    @classmethod
    def build(cls, commands: Iterable[str], min_count: int = 1) -> "Vocab":
        """Vocabulary of the words of ``commands`` seen at least ``min_count`` times."""
        c = Counter(w for cmd in commands for w in cmd.split())
        kept = sorted((w for w, n in c.items() if n >= min_count and w not in SPECIALS), key=lambda w: (-c[w], w))
        return cls(list(SPECIALS) + kept, {w: c[w] for w in kept})

    def encode(self, command: str, eos: bool = True) -> list[int]:
        """Word ids of ``command`` (unknown words → ``<unk>``), ending with ``<eos>``."""
        ids = [self.index.get(w, UNK_ID) for w in command.split()]
        return ids + [EOS_ID] if eos else ids

    def decode(self, ids: Sequence[int]) -> str:
        """The command of ``ids``: stops at ``<eos>``, skips ``<pad>``/``<bos>``, keeps ``<unk>``."""
        out = []
        for i in ids:
            i = int(i)
            if i == EOS_ID:
                break
            if i in (PAD_ID, BOS_ID):
                continue
            out.append(self.words[i] if 0 <= i < len(self.words) else UNK)
        return " ".join(out)

    def unknown_rate(self, commands: Iterable[str]) -> float:
        """Fraction of the words of ``commands`` that are not in the vocabulary."""
        n = unk = 0
        for cmd in commands:
            for w in cmd.split():
                n += 1
                unk += w not in self.index
        return unk / n if n else 0.0

    @property
    def fingerprint(self) -> str:
        """sha256 of the word list: checkpoints record it to refuse a different vocabulary."""
        return hashlib.sha256("\n".join(self.words).encode()).hexdigest()

    def to_json(self) -> dict:
        return {
            "format": "v2c-vocab",
            "version": 1,
            "specials": {"pad": PAD_ID, "bos": BOS_ID, "eos": EOS_ID, "unk": UNK_ID},
            "words": self.words,
            "counts": self.counts,
            "sha256": self.fingerprint,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write ``vocab.json`` atomically."""
        atomic_write_bytes(Path(path), (json.dumps(self.to_json(), indent=1) + "\n").encode())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Vocab":
        """Read a ``vocab.json`` written by :meth:`save`."""
        p = Path(path)
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
            v = cls(list(d["words"]), dict(d.get("counts", {})))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ConfigError(f"{p}: not a readable vocabulary ({e})") from None
        if d.get("sha256") and d["sha256"] != v.fingerprint:
            raise ConfigError(f"{p}: word list does not match its recorded sha256 (file edited?)")
        return v
