"""The ground-truth trace of a simulated run: where the rover really was, and when.

``SimWorld`` appends a sample on a fixed time grid and at every wheel command; ``evaluate``
reads it to score a run against its plan. Kept apart from the world so that evaluation
(and a trace loaded back from a file) need nothing but this module.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.types import Pose2D

_PRUNE_EVERY = 4096  # samples between two cuts of a bounded trace
SERVED_TRACE_S = 60.0
"""The window a simulator that serves a client (a TUI, a runner on ptys) keeps: nobody
scores it, and it may run for days."""


@dataclass(frozen=True, slots=True)
class TruthSample:
    """The true pose at ``t_s`` and the wheel command in force then (signed PWM %)."""

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float  # site frame, CCW from +x, wrapped to (-pi, pi]
    left_pct: float
    right_pct: float


class TruthTrace:
    """Samples in time order (equal times allowed: a command sample follows a grid one).

    ``keep_s``: keep only about the last ``keep_s`` seconds (None: everything). A mission
    run is scored on its whole trace; a simulated rover serving the TUI for a day is not
    scored, and a whole trace would grow by ~15 MB an hour of simulated time."""

    __slots__ = ("_prune_at", "_samples", "_times", "keep_s")

    def __init__(self, samples: list[TruthSample] | None = None, *,
                 keep_s: float | None = None) -> None:
        if keep_s is not None and not keep_s >= 0.0:
            raise ValueError(f"keep_s must be >= 0 or None; got {keep_s}")
        self.keep_s = keep_s
        self._samples: list[TruthSample] = []
        self._times: list[float] = []
        self._prune_at = _PRUNE_EVERY
        for s in samples or ():
            self.append(s)

    def append(self, sample: TruthSample) -> None:
        if self._times and sample.t_s < self._times[-1]:
            raise ValueError(
                f"trace samples must be in time order: {sample.t_s} after {self._times[-1]}"
            )
        self._samples.append(sample)
        self._times.append(sample.t_s)
        if self.keep_s is not None and len(self._times) > self._prune_at:
            # Cut in blocks, not per sample: a cut moves the whole list.
            cut = bisect.bisect_left(self._times, sample.t_s - self.keep_s)
            del self._samples[:cut]
            del self._times[:cut]
            self._prune_at = len(self._times) + _PRUNE_EVERY

    def __len__(self) -> int:
        return len(self._samples)

    def __iter__(self) -> Iterator[TruthSample]:
        return iter(self._samples)

    def __getitem__(self, i: int) -> TruthSample:
        return self._samples[i]

    @property
    def samples(self) -> tuple[TruthSample, ...]:
        return tuple(self._samples)

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """Columns ``t_s, x_m, y_m, heading_rad, left_pct, right_pct`` as new arrays."""
        names = ("t_s", "x_m", "y_m", "heading_rad", "left_pct", "right_pct")
        return {
            n: np.array([getattr(s, n) for s in self._samples], dtype=np.float64) for n in names
        }

    def pose_at(self, t_s: float) -> Pose2D:
        """The pose at ``t_s``, linearly interpolated (heading wrap-safe); clamped to the ends."""
        if not self._samples:
            raise ValueError("the trace is empty")
        times = self._times
        i = bisect.bisect_right(times, t_s)
        if i == 0:
            s = self._samples[0]
            return Pose2D(s.x_m, s.y_m, s.heading_rad)
        if i == len(times):
            s = self._samples[-1]
            return Pose2D(s.x_m, s.y_m, s.heading_rad)
        a, b = self._samples[i - 1], self._samples[i]
        span = b.t_s - a.t_s
        f = 0.0 if span <= 0.0 else (t_s - a.t_s) / span
        dh = wrap_angle(b.heading_rad - a.heading_rad)
        return Pose2D(
            a.x_m + f * (b.x_m - a.x_m),
            a.y_m + f * (b.y_m - a.y_m),
            wrap_angle(a.heading_rad + f * dh),
        )

    def to_rows(self) -> list[dict[str, float]]:
        """Plain rows for JSON logs (rounded to 0.1 mm, 0.001 deg, 1 us)."""
        return [
            {
                "t_s": round(s.t_s, 6),
                "x_m": round(s.x_m, 4),
                "y_m": round(s.y_m, 4),
                "heading_deg": round(math.degrees(s.heading_rad), 3),
                "left_pct": s.left_pct,
                "right_pct": s.right_pct,
            }
            for s in self._samples
        ]
