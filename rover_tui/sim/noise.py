"""Seeded noise streams: one numpy ``Generator`` per named noise source.

Why one generator per source: turning on a dropout rate or an NLOS episode must not
change the range noise, the IMU noise or the wheel slip of an otherwise identical run.
Each source is seeded from the run's ``seed`` and a fixed hash of its name (CRC-32), so
the same seed always gives the same numbers, whatever else is configured.

Draws are taken from blocks of ``BLOCK`` values generated at once: a scalar numpy draw
costs ~0.6 us, and the simulator makes a thousand or more per simulated second. Each
stream's ``normal`` / ``uniform`` is the ``__next__`` of an iterator over the blocks, so a
draw is one C call (no Python frame). The values are those of drawing one at a time from
the block-generated stream, in order.
"""

from __future__ import annotations

import itertools
import zlib
from collections.abc import Callable, Iterator

import numpy as np
from numpy.typing import NDArray

BLOCK = 512


def _draws(block: Callable[[int], NDArray[np.float64]]) -> Iterator[float]:
    """One stream of draws: block after block, each generated only when reached."""
    return itertools.chain.from_iterable(block(BLOCK).tolist() for _ in itertools.count())


class NoiseStream:
    """Standard normal and uniform [0, 1) draws from one seeded generator."""

    __slots__ = ("_gen", "name", "normal", "uniform")

    def __init__(self, seed: int, name: str) -> None:
        self.name = name
        seq = np.random.SeedSequence(entropy=seed, spawn_key=(zlib.crc32(name.encode()),))
        self._gen = np.random.Generator(np.random.PCG64(seq))
        self.normal: Callable[[], float] = _draws(self._gen.standard_normal).__next__
        """One N(0, 1) draw."""
        self.uniform: Callable[[], float] = _draws(self._gen.random).__next__
        """One U[0, 1) draw."""


class NoiseBank:
    """Hands out one :class:`NoiseStream` per source name, all derived from ``seed``."""

    __slots__ = ("_streams", "seed")

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self._streams: dict[str, NoiseStream] = {}

    def stream(self, name: str) -> NoiseStream:
        """The stream of this source (created on first use, then the same object)."""
        s = self._streams.get(name)
        if s is None:
            s = self._streams[name] = NoiseStream(self.seed, name)
        return s
