"""The range EKF's vocabulary: state indices, parameters, motion modes and range verdicts.

These are what ``ekf.RangeEkf``, its two sets of pure steps (``ekf_steps`` on numpy arrays,
``ekf_steps_float`` on Python floats) and the runner share: the tuning (``EkfParams``), the
classification of wheel commands (``MotionMode``), the drivetrain's speed target and the
verdict on one range (``RangeInnovation``, ``Reason``). They live apart from the steps so
that neither engine's arithmetic has to import the other's to name them. No algebra here;
the models and their equations are in the docstring of ``rover_tui.nav.ekf``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, StrEnum
from statistics import NormalDist

import numpy as np
from numpy.typing import NDArray

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.types import WheelCommand

FloatArray = NDArray[np.float64]

IX, IY, IV, ID = 0, 1, 2, 3  # state indices: x, y, v, delta
DIM_X = 4
# A driving segment teaches the PWM -> speed gain only if it lasted this long (settled speed).
GAIN_LEARN_MIN_S = 1.0


@dataclass(frozen=True, slots=True)
class EkfParams:
    """Tuning of ``RangeEkf``; SI units, noise densities per sqrt(second)."""

    range_sigma_m: float = 0.023
    """Default range std when ``update_range`` gets none (P410 at PII 5, spec: ~2.3 cm)."""
    position_noise_m_sqrt_s: float = 0.001
    """Position random walk: wheel slip, antenna lever arm, model error."""
    speed_noise_m_s_sqrt_s: float = 0.004
    """Speed random walk: the cruise speed wanders with load and the PWM heading loop."""
    yaw_offset_noise_rad_sqrt_s: float = math.radians(0.05)
    """IMU yaw drift against the site frame (MTi-3 indoors: a fraction of a deg per min)."""
    imu_yaw_sigma_rad: float = math.radians(1.0)
    """White noise of one IMU yaw sample (MTi-3 spec: 1 deg)."""
    drivetrain_tau_s: float = 0.07
    """Time constant of the speed's response to a new command (Rover 5: ~0.15 s to 7 cm/s)."""
    transition_s: float = 0.5
    """How long after a command change the speed relaxes to the target (then random walk)."""
    nominal_speed_m_s: float = 0.07
    """First guess of the speed on a forward command (thesis: 7 cm/s)."""
    nominal_speed_std_m_s: float = 0.03
    learned_speed_std_m_s: float = 0.01
    """Spread of the cruise speed between legs once the PWM->speed gain has been learnt."""
    speed_change_fraction: float = 0.2
    """A mean PWM change beyond this fraction while driving counts as a new transition."""
    zupt_settle_s: float = 0.3
    """Delay after a stop / turn-in-place command before the zero-velocity update applies."""
    zupt_sigma_m_s: float = 0.001
    gate_probability: float = 0.999
    """chi-square(1) probability of the NIS gate: 0.999 -> NIS 10.8 (3.3 sigma)."""
    gate_reopen_count: int = 10
    """Consecutive rejections of one anchor before its next range is accepted (softly)."""
    gate_reset_streak: int = 3
    """When more than half of the anchors are each in a streak of this many consecutive
    rejections, the filter (not the anchors) is wrong: P is inflated and the range used."""
    gate_open_position_std_m: float = 0.25
    """Above this position std the gate is not applied."""
    late_window_s: float = 0.1
    """Ranges up to this much older than the filter are used (R inflated); older dropped."""
    initial_position_std_m: float = 0.05
    """Position std at initialisation when no fix covariance is given."""
    heading_prior_std_rad: float = math.radians(5.0)
    """Std of delta when a start heading is given (how well the rover is placed)."""
    bootstrap_distance_m: float = 0.15
    """Straight travel needed to set delta from the track when no start heading is given."""
    min_bootstrap_std_rad: float = math.radians(2.0)

    def __post_init__(self) -> None:
        issues: list[Issue] = []
        for name in (
            "range_sigma_m",
            "drivetrain_tau_s",
            "zupt_sigma_m_s",
            "gate_open_position_std_m",
            "initial_position_std_m",
            "heading_prior_std_rad",
            "bootstrap_distance_m",
            "nominal_speed_std_m_s",
            "learned_speed_std_m_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                issues.append(Issue(f"must be finite and > 0, got {v!r}", field=name))
        for name in (
            "position_noise_m_sqrt_s",
            "speed_noise_m_s_sqrt_s",
            "yaw_offset_noise_rad_sqrt_s",
            "imu_yaw_sigma_rad",
            "transition_s",
            "zupt_settle_s",
            "late_window_s",
            "speed_change_fraction",
            "min_bootstrap_std_rad",
            "nominal_speed_m_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                issues.append(Issue(f"must be finite and >= 0, got {v!r}", field=name))
        if not 0.0 < self.gate_probability < 1.0:
            issues.append(
                Issue(f"must be in (0, 1), got {self.gate_probability!r}", field="gate_probability")
            )
        for name in ("gate_reopen_count", "gate_reset_streak"):
            if getattr(self, name) < 1:
                issues.append(Issue(f"must be >= 1, got {getattr(self, name)!r}", field=name))
        if issues:
            raise ConfigError(issues)

    @property
    def gate_nis(self) -> float:
        # chi-square with 1 dof is a squared standard normal: ppf(p) = z((1 + p) / 2)^2.
        return NormalDist().inv_cdf(0.5 * (1.0 + self.gate_probability)) ** 2


class MotionMode(Enum):
    STOPPED = "stopped"
    TURNING = "turning"  # in place: left and right of opposite signs
    DRIVING = "driving"


def motion_mode(wheels: WheelCommand) -> MotionMode:
    """Classify a wheel command (see the module docstring)."""
    if wheels.left_pct == 0.0 and wheels.right_pct == 0.0:
        return MotionMode.STOPPED
    if wheels.left_pct * wheels.right_pct < 0.0:
        return MotionMode.TURNING
    return MotionMode.DRIVING


def mean_pct(wheels: WheelCommand) -> float:
    return 0.5 * (wheels.left_pct + wheels.right_pct)


class Reason(StrEnum):
    """Why a range was used or not; shown in the TUI's range table."""

    OK = "ok"
    LATE = "late"  # accepted, taken before the filter time (R inflated)
    GATE = "gate"  # rejected: NIS above the gate
    GATE_REOPENED = "gate_reopened"  # accepted on the gate's edge after repeated rejections
    GATE_RESET = "gate_reset"  # accepted after inflating P (all anchors rejected)
    GATE_OPEN = "gate_open"  # accepted without gating: the filter is too uncertain
    STALE = "stale"  # dropped: older than the late window
    UNKNOWN_ANCHOR = "unknown_anchor"
    INVALID = "invalid"  # non-finite or non-positive range or sigma
    NOT_INITIALIZED = "not_initialized"


@dataclass(frozen=True, slots=True)
class RangeInnovation:
    """The verdict on one range: what was measured, predicted, and what the filter did."""

    anchor_id: int
    t_s: float  # when the range was taken
    measured_m: float
    predicted_m: float  # h(x) at the filter's prior (nan when not computed)
    innovation_m: float  # measured - predicted
    innovation_std_m: float  # sqrt(S)
    nis: float  # innovation^2 / S
    accepted: bool
    reason: Reason
    sigma_m: float  # range std used (after any inflation)
    late_s: float = 0.0  # filter time minus t_s when the range was late


@dataclass(frozen=True, slots=True)
class SpeedTarget:
    """The drivetrain's commanded speed while a transition lasts (None: random walk)."""

    target_m_s: float | None = None
    var_m2_s2: float = 0.0


RANDOM_WALK = SpeedTarget(None, 0.0)  # no transition under way: v is a random walk


def rejected_innovation(
    reason: Reason,
    anchor_id: int,
    t_s: float,
    range_m: float,
    sigma_m: float,
    predicted_m: float = math.nan,
    S: float = math.nan,
    late_s: float = 0.0,
) -> RangeInnovation:
    """The verdict on a range that was not used."""
    y = range_m - predicted_m
    return RangeInnovation(
        anchor_id,
        t_s,
        range_m,
        predicted_m,
        y,
        math.sqrt(S),
        y * y / S,
        False,
        reason,
        sigma_m,
        late_s,
    )
