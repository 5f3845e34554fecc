"""The simulation's virtual clock: one ``now_s`` that only moves forward.

Everything in ``rover_tui.sim`` takes time from here (or as an explicit ``now_s``), never
from the wall clock, so a run is a pure function of its inputs and can go as fast as the
CPU allows. Only ``pty_bridge`` maps wall time onto this clock.
"""

from __future__ import annotations

import math

from rover_tui.errors import RoverError


class ClockError(RoverError, ValueError):
    """The clock was asked to go backwards or to a non-finite time."""


class VirtualClock:
    """Seconds on the simulation's time line; ``advance_to`` never goes backwards.

    ``now_s`` is a plain attribute (read ~2000 times per simulated second, where a property
    call is measurable): read it freely, move it only with ``advance_to``.
    """

    __slots__ = ("now_s",)

    def __init__(self, start_s: float = 0.0) -> None:
        if not math.isfinite(start_s):
            raise ClockError(f"start_s must be finite; got {start_s!r}")
        self.now_s = float(start_s)

    def advance_to(self, t_s: float) -> None:
        """Move to ``t_s``; equal times are a no-op, earlier or non-finite ones raise."""
        if not t_s >= self.now_s:  # also catches NaN
            if not math.isfinite(t_s):
                raise ClockError(f"cannot advance to a non-finite time {t_s!r}")
            raise ClockError(f"clock cannot go backwards: now {self.now_s!r} s, asked {t_s!r} s")
        if t_s == math.inf:
            raise ClockError(f"cannot advance to a non-finite time {t_s!r}")
        self.now_s = float(t_s)

    def __repr__(self) -> str:
        return f"VirtualClock(now_s={self.now_s!r})"
