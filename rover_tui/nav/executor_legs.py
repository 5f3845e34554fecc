"""How the mission executor drives one leg: a forward leg along its line, a turn to a heading.

``MissionExecutor`` owns the plan, the run states, the timeouts and the events. A leg run
owns what one leg needs from cycle to cycle (a forward leg's settle timer and line
diagnostics, a turn's controller) and says each cycle what to do: the wheel command, and
whether the leg is done (with its completion figures), must fault, or passed its target
(``LegStep``); and when it next needs a cycle to decide on time (``wake_s``).

Pure like the rest of ``nav``: time comes in as ``t_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rover_tui.nav.control import (
    ControlParams,
    LineDiagnostics,
    LineFollower,
    TurnController,
    TurnDiagnostics,
    line_errors,
)
from rover_tui.nav.executor_types import ExecutorParams, FaultKind
from rover_tui.nav.geometry import angle_diff, wrap_angle
from rover_tui.nav.mission import Leg
from rover_tui.nav.types import STOP, Estimate, WheelCommand


@dataclass(frozen=True, slots=True)
class LegStep:
    """One cycle of a leg: ``command``; ``done`` (the completion message) once the leg is
    over, with its errors; ``fault`` to stop the run; ``overshoot`` (message, how far past
    the target in m) when the rover passed its stop point by more than is worth a note."""

    command: WheelCommand
    done: str | None = None
    along_track_error_m: float | None = None
    cross_track_error_m: float | None = None
    heading_error_rad: float | None = None
    fault: tuple[FaultKind, str] | None = None
    overshoot: tuple[str, float] | None = None


class ForwardRun:
    """A forward leg: follow the line to the stop point, then settle for ``stop_settle_s``.
    ``follower`` is the run's (its trim carries over from leg to leg)."""

    __slots__ = ("control", "diag", "follower", "leg", "params", "settle_since_t_s")

    def __init__(self, leg: Leg, follower: LineFollower, params: ExecutorParams,
                 control: ControlParams) -> None:
        self.leg = leg
        self.follower = follower
        self.params = params
        self.control = control
        self.settle_since_t_s: float | None = None
        self.diag: LineDiagnostics | None = None

    def paused(self, seconds: float) -> None:
        """A pause of ``seconds`` ended: a settle in progress resumes where it was."""
        if self.settle_since_t_s is not None:
            self.settle_since_t_s += seconds

    def step(self, est: Estimate, heading_rad: float, t_s: float, last: WheelCommand,
             dt: float) -> LegStep:
        """``heading_rad``: the site heading, wrapped."""
        leg, p = self.leg, self.params
        if self.settle_since_t_s is None:
            out = self.follower.update(leg, est, heading_rad, t_s, last, dt)
            self.diag = out.diagnostics
            if abs(out.diagnostics.cross_track_m) > p.max_cross_track_m:
                reason = (
                    f"{abs(out.diagnostics.cross_track_m) * 100:.0f} cm off the line (limit "
                    f"{p.max_cross_track_m * 100:.0f} cm)"
                )
                return LegStep(STOP, fault=(FaultKind.OFF_PATH, reason))
            if not out.arrived:
                return LegStep(out.command)
            self.settle_since_t_s = t_s
            if out.overshoot_m > p.overshoot_report_m:
                msg = f"passed the target by {out.overshoot_m * 100:.1f} cm before stopping"
                if out.overshoot_m > p.max_overshoot_m:
                    return LegStep(STOP, fault=(FaultKind.OVERSHOOT, msg))
                return LegStep(STOP, overshoot=(msg, out.overshoot_m))
            return LegStep(STOP)
        diag = line_errors(leg, est, heading_rad, t_s, self.control, self.follower.trim)
        self.diag = diag
        if t_s - self.settle_since_t_s < p.stop_settle_s:
            return LegStep(STOP)
        return LegStep(
            STOP,
            f"reached ({leg.end.x_m * 100:.1f}, {leg.end.y_m * 100:.1f}) cm, "
            f"{diag.along_remaining_m * 100:+.1f} cm along, "
            f"{diag.cross_track_m * 100:+.1f} cm across",
            along_track_error_m=diag.along_remaining_m,
            cross_track_error_m=diag.cross_track_m,
            heading_error_rad=angle_diff(heading_rad, leg.end.heading_rad),
        )

    def wake_s(self, t_s: float) -> float:
        """Every ``fine_period_s`` once the stop point is within ``fine_horizon_s`` (plus
        the stopping lag) at the current speed; the settle's end while settling."""
        p = self.params
        if self.settle_since_t_s is not None:
            return self.settle_since_t_s + p.stop_settle_s
        diag = self.diag
        if diag is None:
            return t_s + p.fine_period_s
        speed = max(self.leg.speed_m_s, diag.along_speed_m_s)
        horizon = speed * (p.fine_horizon_s + self.control.stop_lag_s)
        return t_s + p.fine_period_s if diag.along_remaining_m <= horizon else math.inf


class TurnRun:
    """A turn leg: turn as written (270 stays 270), corrected by where the rover actually
    points when it starts, so it ends on the plan's absolute heading."""

    __slots__ = ("control", "diag", "leg", "params", "turn")

    def __init__(self, leg: Leg, params: ExecutorParams, control: ControlParams) -> None:
        self.leg = leg
        self.params = params
        self.control = control
        self.turn: TurnController | None = None
        self.diag: TurnDiagnostics | None = None

    def step(self, heading_rad: float, rate_rad_s: float, t_s: float, last: WheelCommand,
             dt: float) -> LegStep:
        """``heading_rad``: the continuous (unwrapped) site heading."""
        leg = self.leg
        if self.turn is None:
            rotation = leg.turn_rad + angle_diff(leg.start.heading_rad, wrap_angle(heading_rad))
            self.turn = TurnController(self.control, heading_rad + rotation)
        out = self.turn.update(heading_rad, rate_rad_s, t_s, last, dt)
        self.diag = out.diagnostics
        if not out.done:
            return LegStep(out.command)
        error = angle_diff(wrap_angle(heading_rad), leg.end.heading_rad)
        return LegStep(
            STOP,
            f"turned to {math.degrees(leg.end.heading_rad):.1f} deg "
            f"({math.degrees(error):+.2f} deg)",
            heading_error_rad=error,
        )

    def wake_s(self, t_s: float) -> float:
        """Every ``fine_period_s`` within the stop window (the aim plus what the current
        rate covers in the stopping lag and ``fine_horizon_s``) and during a nudge; the
        settle's end once stopped."""
        turn, diag, c, p = self.turn, self.diag, self.control, self.params
        fine = t_s + p.fine_period_s
        if turn is None or diag is None or turn.done:
            return fine
        since = turn.stopped_since_s
        if since is not None:
            return since + c.turn_settle_s
        if turn.nudges:
            return fine  # a nudge starts from rest: its rate says nothing yet
        window = c.turn_aim_rad + abs(diag.rate_rad_s) * (c.turn_stop_lag_s + p.fine_horizon_s)
        return fine if abs(diag.remaining_rad) <= window else math.inf
