"""Scoring a run: how far the true trajectory was from the plan (pure functions).

Inputs are the truth trace (``trace.TruthTrace``), the ``nav.mission.Plan`` that was
executed and the clock times at which its legs ended (as the executor reported them;
fewer than the plan's legs when the run stopped early: only completed legs are scored).
The runner prints the resulting numbers in its JSON summary.

* ``stop_errors_cm``: per forward leg (``forward`` and the drive of a ``goto``), the
  distance from the true position when the leg ended to the leg's target.
* ``cross_track_rmse_cm``: RMS of the true position's signed distance from each forward
  leg's planned segment, sampled every ``sample_dt_s`` while on that leg.
* ``heading_errors_deg``: per turn leg, true heading when it ended minus the planned
  absolute heading, wrapped to (-180, 180].
* ``final_error_cm``: distance from the true position when the last completed leg ended to
  that leg's planned end (the plan's end when every leg was completed).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from rover_tui.nav.geometry import angle_diff
from rover_tui.nav.mission import LegKind, Plan
from rover_tui.sim.trace import TruthTrace


@dataclass(frozen=True, slots=True)
class Evaluation:
    stop_errors_cm: tuple[float, ...]
    cross_track_rmse_cm: float | None  # None: no forward leg was driven
    heading_errors_deg: tuple[float, ...]
    final_error_cm: float | None  # None: no leg completed
    legs_scored: int

    def as_dict(self) -> dict[str, object]:
        """JSON-ready, rounded to 0.01 cm / 0.01 deg."""
        def r(v: float | None) -> float | None:
            return None if v is None else round(v, 2)

        return {
            "stop_errors_cm": [round(v, 2) for v in self.stop_errors_cm],
            "cross_track_rmse_cm": r(self.cross_track_rmse_cm),
            "heading_errors_deg": [round(v, 2) for v in self.heading_errors_deg],
            "final_error_cm": r(self.final_error_cm),
            "legs_scored": self.legs_scored,
        }


def cross_track_m(x_m: float, y_m: float, x0: float, y0: float, x1: float, y1: float) -> float:
    """Signed distance of (x, y) from the line through (x0, y0)->(x1, y1); left positive."""
    dx, dy = x1 - x0, y1 - y0
    length = math.hypot(dx, dy)
    if length == 0.0:
        return math.hypot(x_m - x0, y_m - y0)
    return (dx * (y_m - y0) - dy * (x_m - x0)) / length


def evaluate(
    trace: TruthTrace,
    plan: Plan,
    leg_end_s: Sequence[float],
    *,
    start_s: float | None = None,
    sample_dt_s: float = 0.05,
) -> Evaluation:
    """Score a run; ``start_s`` is when the first leg began (default: the trace's start)."""
    if len(trace) == 0:
        raise ValueError("cannot evaluate an empty truth trace")
    if len(leg_end_s) > len(plan.legs):
        raise ValueError(f"{len(leg_end_s)} leg end times for a plan of {len(plan.legs)} legs")
    if any(b < a for a, b in itertools.pairwise(leg_end_s)):
        raise ValueError("leg end times must be in time order")
    if not sample_dt_s > 0:
        raise ValueError(f"sample_dt_s must be positive; got {sample_dt_s}")
    begin = trace[0].t_s if start_s is None else start_s
    stops: list[float] = []
    turns: list[float] = []
    squares, count = 0.0, 0
    for leg, end in zip(plan.legs, leg_end_s):
        truth = trace.pose_at(end)
        if leg.kind is LegKind.FORWARD:
            stops.append(100.0 * math.hypot(truth.x_m - leg.end.x_m, truth.y_m - leg.end.y_m))
            n = max(1, int((end - begin) / sample_dt_s))
            for k in range(1, n + 1):
                p = trace.pose_at(begin + (end - begin) * k / n)
                e = cross_track_m(p.x_m, p.y_m, leg.start.x_m, leg.start.y_m, leg.end.x_m,
                                  leg.end.y_m)
                squares += e * e
                count += 1
        elif leg.kind is LegKind.TURN:
            turns.append(math.degrees(angle_diff(truth.heading_rad, leg.end.heading_rad)))
        begin = end
    final: float | None = None
    if leg_end_s:
        last = plan.legs[len(leg_end_s) - 1]
        truth = trace.pose_at(leg_end_s[-1])
        final = 100.0 * math.hypot(truth.x_m - last.end.x_m, truth.y_m - last.end.y_m)
    rmse = 100.0 * math.sqrt(squares / count) if count else None
    return Evaluation(tuple(stops), rmse, tuple(turns), final, len(leg_end_s))
