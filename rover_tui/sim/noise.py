"""Seeded noise streams: one numpy ``Generator`` per named noise source.

Why one generator per source: turning on a dropout rate or an NLOS episode must not
change the range noise, the IMU noise or the wheel slip of an otherwise identical run.
Each source is seeded from the run's ``seed`` and a fixed hash of its name (CRC-32), so
the same seed always gives the same numbers, whatever else is configured.

Draws are taken from blocks of ``BLOCK`` values generated at once: a scalar numpy draw
costs ~0.6 us, a list pop ~0.05 us, and the simulator makes a few thousand per simulated
second. The values are the same as drawing one at a time from a block-generated stream.
"""

from __future__ import annotations

import zlib

import numpy as np

BLOCK = 512


class NoiseStream:
    """Standard normal and uniform [0, 1) draws from one seeded generator."""

    __slots__ = ("_gen", "_normals", "_uniforms", "name")

    def __init__(self, seed: int, name: str) -> None:
        self.name = name
        seq = np.random.SeedSequence(entropy=seed, spawn_key=(zlib.crc32(name.encode()),))
        self._gen = np.random.Generator(np.random.PCG64(seq))
        self._normals: list[float] = []
        self._uniforms: list[float] = []

    def normal(self) -> float:
        """One N(0, 1) draw."""
        if not self._normals:
            self._normals = self._gen.standard_normal(BLOCK).tolist()
            self._normals.reverse()  # pop() from the end keeps the generated order
        return self._normals.pop()

    def uniform(self) -> float:
        """One U[0, 1) draw."""
        if not self._uniforms:
            self._uniforms = self._gen.random(BLOCK).tolist()
            self._uniforms.reverse()
        return self._uniforms.pop()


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
