"""The one seed rule of every campaign: a random stream is a child of the base seed by keys.

``stream(seed, *keys)`` is ``numpy.random.default_rng(SeedSequence([seed, *keys]))``, where a key
is a non-negative int (a run, an iteration, a sample size) or a name (a string, mapped to a stable
32-bit int by CRC-32, so ``"disturbance"`` means the same stream on every machine and Python).
``seed`` itself may be a sequence ``(base, *keys)``: a campaign passes a run's key tuple down and
the run derives its own streams from it.

Why one rule: streams derived this way are statistically independent for distinct key tuples
(SeedSequence hashes the whole tuple), so no stride or prime multiplier can make two runs share
numbers, and a run's numbers depend only on its keys, not on how many runs there are or which
worker draws them. ``stream(seed)`` with no keys equals ``default_rng(seed)``.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np

from ..errors import InvalidArgumentError

__all__ = ["stream", "seed_sequence", "key"]


def key(k) -> int:
    """The int a key stands for: itself for a non-negative int, CRC-32 of the UTF-8 name for a string."""
    if isinstance(k, str):
        return zlib.crc32(k.encode("utf-8"))
    if isinstance(k, (bool, float)) or not isinstance(k, (int, np.integer)) or int(k) < 0:
        raise InvalidArgumentError(f"a seed key is a non-negative int or a name, not {k!r}")
    return int(k)


def _flat(seed) -> list[int]:
    if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence):
        return [key(seed)]
    out: list[int] = []
    for s in seed:
        out += _flat(s)
    if not out:
        raise InvalidArgumentError("a seed needs at least a base value")
    return out


def seed_sequence(seed, *keys) -> np.random.SeedSequence:
    """The SeedSequence of ``keys`` under ``seed`` (for plants and cameras that take a seed)."""
    return np.random.SeedSequence(_flat(seed) + [key(k) for k in keys])


def stream(seed, *keys) -> np.random.Generator:
    """The random generator of ``keys`` under ``seed`` (see the module docstring)."""
    return np.random.default_rng(seed_sequence(seed, *keys))
