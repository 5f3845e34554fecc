"""What the mission state machine takes in and gives out, and the limit checks on its inputs.

``executor.MissionExecutor`` is the state machine; this module holds its vocabulary: the
limits (``ExecutorParams``), the runner's sensor health, the events, command results,
per-cycle outputs and snapshots it returns, and the two rules it applies to its inputs
with those limits (``stale_sensors``, ``expected_duration_s``). They are apart from the
machine because the runner's telemetry, the run log and the TUI read them without driving
a mission; ``executor`` re-exports every name, so imports from there keep working.
Pure like the rest of ``nav``: time comes in as ``t_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import Enum

from rover_tui.errors import ConfigError
from rover_tui.nav.control import ControlParams, LineDiagnostics, TurnDiagnostics
from rover_tui.nav.mission import Leg, LegKind
from rover_tui.nav.types import Pose2D, RunState, WheelCommand


@dataclass(frozen=True, slots=True)
class ExecutorParams:
    """Safety limits and timing of the mission state machine."""

    position_timeout_s: float = 1.5
    """No valid position fix for this long during a forward leg is a fault (s). The thesis's
    fixes took ~0.8 s each, so this tolerates about one missed fix."""
    imu_timeout_s: float = 0.25
    """No IMU sample for this long during a forward or turn leg is a fault (s); the MTi-3
    sends at 100 Hz."""
    step_timeout_factor: float = 2.0
    """A leg may take this many times its expected duration..."""
    step_timeout_margin_s: float = 5.0
    """...plus this (s), before it is a fault."""
    start_tolerance_m: float = 0.25
    """START is refused when the rover is farther than this from the plan's start (m)."""
    stop_settle_s: float = 0.4
    """After a forward stop, wait this long for the rover to stop rolling before measuring
    the achieved error and starting the next leg (s)."""
    overshoot_report_m: float = 0.01
    """A forward leg that finds itself past its target by more than this when it stops
    emits an OVERSHOOT event (m); smaller ones are estimate noise."""
    max_overshoot_m: float = 0.10
    """Overshooting a target by more than this (a late fix passed it) is a fault (m)."""
    max_cross_track_m: float = 0.5
    """Being farther than this from the leg's line is a fault (m)."""
    max_dt_s: float = 0.15
    """The rate limit never uses more than this as the time since the last command (s), so
    a stalled loop cannot license a big PWM jump (above the 0.1 s cycle of a 10 Hz loop)."""
    fine_period_s: float = 0.02
    """Close to a decision (a stop, a turn's end, a nudge) the executor asks to be updated
    at least this often (s; 50 Hz), whatever the loop's control rate
    (``MissionExecutor.next_update_s``)."""
    fine_horizon_s: float = 0.25
    """How early before a decision the fine updates begin: this long before a forward
    leg's stop point at its speed, or before a turn's stop point at its rate (s); more
    than a slow loop's period, so its last tick before the stop is never too late."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value <= 0:
                raise ConfigError(
                    f"ExecutorParams.{f.name}: expected a finite value > 0, got {value!r}"
                )


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """When the runner last had good data, on the same clock as ``t_s`` (None: never)."""

    last_position_t_s: float | None = None
    """Time of the last valid position fix / range update the estimate used."""
    last_imu_t_s: float | None = None
    """Time of the last IMU sample."""
    position_lost: str = ""
    """Why the ranging device is gone now (its port was lost), "" while it is there: a
    forward leg stops at once instead of driving on dead reckoning to its timeout."""
    imu_lost: str = ""
    """The same for the IMU."""


class EventKind(Enum):
    LOADED = "loaded"
    STARTED = "started"
    STEP_STARTED = "step_started"
    STEP_COMPLETED = "step_completed"
    OVERSHOOT = "overshoot"
    PAUSED = "paused"
    RESUMED = "resumed"
    ABORTED = "aborted"
    ESTOPPED = "estopped"
    RESET = "reset"
    COMPLETED = "completed"
    FAULT = "fault"


class FaultKind(Enum):
    POSITION_LOST = "position_lost"
    IMU_SILENT = "imu_silent"
    STEP_TIMEOUT = "step_timeout"
    OVERSHOOT = "overshoot"
    OFF_PATH = "off_path"


@dataclass(frozen=True, slots=True)
class ExecutorEvent:
    t_s: float
    kind: EventKind
    message: str
    step_index: int | None = None
    """0-based index into the mission's steps."""
    leg_index: int | None = None
    along_track_error_m: float | None = None
    """STEP_COMPLETED after a forward/goto: distance still to go (+ short, - past)."""
    cross_track_error_m: float | None = None
    heading_error_rad: float | None = None
    """STEP_COMPLETED: achieved minus planned heading."""
    fault: FaultKind | None = None


@dataclass(frozen=True, slots=True)
class CommandResult:
    accepted: bool
    reason: str
    """Why it was refused, or what happened."""
    state: RunState
    events: tuple[ExecutorEvent, ...] = ()


@dataclass(frozen=True, slots=True)
class ExecutorOutput:
    t_s: float
    state: RunState
    command: WheelCommand
    """What to send to the motors this cycle: STOP unless RUNNING."""
    step_index: int | None
    step_count: int
    leg_index: int | None
    leg_count: int
    leg: Leg | None
    target: Pose2D | None
    line: LineDiagnostics | None
    turn: TurnDiagnostics | None
    events: tuple[ExecutorEvent, ...]


@dataclass(frozen=True, slots=True)
class ExecutorSnapshot:
    """A small view for telemetry and the TUI."""

    state: RunState
    plan_id: int | None
    step_index: int | None
    step_count: int
    leg_index: int | None
    leg_count: int
    leg_kind: LegKind | None
    target: Pose2D | None
    cross_track_m: float | None
    along_remaining_m: float | None
    heading_error_rad: float | None
    fault: FaultKind | None
    fault_reason: str | None


def stale_sensors(
    health: SensorHealth,
    have_estimate: bool,
    have_yaw: bool,
    t_s: float,
    params: ExecutorParams,
    *,
    need_position: bool,
    need_imu: bool,
) -> tuple[FaultKind, str] | None:
    """The fault, and why, when a sensor the leg needs is missing or older than its limit."""
    h = health
    p = params
    if need_position and h.position_lost:
        return FaultKind.POSITION_LOST, h.position_lost
    if need_imu and h.imu_lost:
        return FaultKind.IMU_SILENT, h.imu_lost
    if need_position:
        if not have_estimate or h.last_position_t_s is None:
            return FaultKind.POSITION_LOST, "no position estimate yet"
        age = t_s - h.last_position_t_s
        if age > p.position_timeout_s:
            return (
                FaultKind.POSITION_LOST,
                f"no valid position fix for {age:.2f} s (limit {p.position_timeout_s} s)",
            )
    if need_imu:
        if not have_yaw or h.last_imu_t_s is None:
            return FaultKind.IMU_SILENT, "no IMU yaw yet"
        age = t_s - h.last_imu_t_s
        if age > p.imu_timeout_s:
            return (
                FaultKind.IMU_SILENT,
                f"IMU silent for {age:.2f} s (limit {p.imu_timeout_s} s)",
            )
    return None


def expected_duration_s(leg: Leg, control: ControlParams, params: ExecutorParams) -> float:
    """How long ``leg`` should take (s): its timeout is a multiple of this plus a margin."""
    c = control
    if leg.kind is LegKind.FORWARD:
        ramp_s = max(c.left_base_pct / c.left_rate_pct_s, c.right_base_pct / c.right_rate_pct_s)
        return leg.distance_m / max(leg.speed_m_s, 1e-3) + ramp_s + params.stop_settle_s
    if leg.kind is LegKind.TURN:
        return abs(leg.turn_rad) / c.nominal_turn_rate_rad_s + c.turn_settle_s + 1.0
    return leg.duration_s
