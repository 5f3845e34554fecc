"""The range EKF's models as pure functions: parameters, motion step, updates, estimate.

``ekf.RangeEkf`` is the stateful filter built from these; keeping the equations here, each a
function of (x, P, inputs) returning new arrays, lets tests check the class against them
step by step (STYLE.md: "pure predict()/update() beside the class"). The models, their
equations and the reasoning behind the parameters are in the docstring of ``rover_tui.nav.ekf``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, StrEnum
from statistics import NormalDist

import numpy as np
from numpy.typing import NDArray

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.types import Estimate, WheelCommand

FloatArray = NDArray[np.float64]

IX, IY, IV, ID = 0, 1, 2, 3  # state indices: x, y, v, delta
DIM_X = 4
# While delta is unknown the track direction is too: the position random walk assumes the
# rover keeps a direction for about this long (so its step is ~ speed * 1 s per sqrt(s)).
UNKNOWN_HEADING_CORRELATION_S = 1.0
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


# -- pure steps (STYLE.md): tested to agree with RangeEkf -------------------------------------


def motion_step(
    x: FloatArray,
    dt_s: float,
    dir_imu: tuple[float, float, int],
    target: SpeedTarget,
    params: EkfParams,
    heading_known: bool = True,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The motion model over ``dt_s``: returns (f(x), F = df/dx, Q); inputs untouched.

    ``dir_imu = (c, s, n)``: mean of cos and sin of the ``n`` IMU yaw samples over the
    interval, in the IMU frame (not normalised: a turn within the interval shortens it).
    """
    px, py, v, delta = x.tolist()
    c_imu, s_imu, n = dir_imu
    cd, sd = math.cos(delta), math.sin(delta)
    ux = c_imu * cd - s_imu * sd  # u = R(delta) m
    uy = c_imu * sd + s_imu * cd
    tau = params.drivetrain_tau_s
    q_v = params.speed_noise_m_s_sqrt_s**2 * dt_s
    if target.target_m_s is not None:
        vt = target.target_m_s
        a = math.exp(-dt_s / tau)
        b = tau * (1.0 - a)  # d(distance)/dv
        dist = vt * dt_s + (v - vt) * b
        v_new = vt + (v - vt) * a
        q_v += (1.0 - a * a) * target.var_m2_s2
    else:
        a, b = 1.0, dt_s
        dist = v * dt_s
        v_new = v
    q_pos = params.position_noise_m_sqrt_s**2 * dt_s
    q_delta = params.yaw_offset_noise_rad_sqrt_s**2 * dt_s
    if heading_known:
        # IMU yaw noise (averaged over n samples) moves the track along the normal of u.
        norm = math.sqrt(ux * ux + uy * uy)
        q_side = dist * dist * params.imu_yaw_sigma_rad**2 / max(n, 1)
        nx, ny = (-uy / norm, ux / norm) if norm > 0.0 else (0.0, 0.0)
        Qxy = q_side * nx * ny
        x_new = np.array([px + dist * ux, py + dist * uy, v_new, delta])
        F = np.array(
            [
                [1.0, 0.0, b * ux, -dist * uy],
                [0.0, 1.0, b * uy, dist * ux],
                [0.0, 0.0, a, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        Q = np.array(
            [
                [q_pos + q_side * nx * nx, Qxy, 0.0, 0.0],
                [Qxy, q_pos + q_side * ny * ny, 0.0, 0.0],
                [0.0, 0.0, q_v, 0.0],
                [0.0, 0.0, 0.0, q_delta],
            ]
        )
        return x_new, F, Q
    # Direction unknown: the position is a random walk at the current speed (per axis half
    # the squared distance covered in UNKNOWN_HEADING_CORRELATION_S), v and delta stay out.
    speed = max(abs(v), abs(target.target_m_s or 0.0))
    q_walk = q_pos + 0.5 * speed * speed * dt_s * UNKNOWN_HEADING_CORRELATION_S
    x_new = np.array([px, py, v_new, delta])
    F = np.array(
        [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, a, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )
    Q = np.diag([q_walk, q_walk, q_v, q_delta])
    return x_new, F, Q


def ekf_predict(
    x: FloatArray,
    P: FloatArray,
    dt_s: float,
    dir_imu: tuple[float, float, int],
    target: SpeedTarget,
    params: EkfParams,
    heading_known: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """One EKF predict: x = f(x) (1), P = F P F' + Q (2). Returns new arrays."""
    x_new, F, Q = motion_step(x, dt_s, dir_imu, target, params, heading_known)
    return x_new, F @ P @ F.T + Q


_I4 = np.eye(DIM_X)
_I4.flags.writeable = False


def joseph_scalar_update(
    x: FloatArray, P: FloatArray, H: FloatArray, y: float, R: float
) -> tuple[FloatArray, FloatArray]:
    """Scalar-measurement update with row ``H`` (shape (4,)): (4)-(6), Joseph form."""
    PHt = P @ H
    S = float(H @ PHt) + R
    K = PHt / S  # (4)
    x_post = x + K * y  # (5)
    I_KH = _I4 - np.outer(K, H)
    P_post = I_KH @ P @ I_KH.T + np.outer(K, K) * R  # (6)
    return x_post, P_post


def zupt_update(x: FloatArray, P: FloatArray, sigma_m_s: float) -> tuple[FloatArray, FloatArray]:
    """Zero-velocity pseudo-measurement ``v = 0`` (H = e_v, std ``sigma_m_s``), Joseph form.

    The same as ``joseph_scalar_update`` with H = e_v, written out because it runs at every
    predict while the rover stands or turns: I - K H is the identity with column v minus K.
    """
    R = sigma_m_s * sigma_m_s
    K = P[:, IV] / (float(P[IV, IV]) + R)  # (4)
    x_post = x - K * float(x[IV])  # (5), y = 0 - v
    I_KH = _I4.copy()
    I_KH[:, IV] -= K
    P_post = I_KH @ P @ I_KH.T + np.outer(K, K) * R  # (6)
    return x_post, P_post


def zupt_needed(x: FloatArray, P: FloatArray, sigma_m_s: float) -> bool:
    """Whether a due zero-velocity update would say anything new.

    Right after one, var(v) <= sigma^2 and v ~ 0; it takes several predicts for var(v) to
    grow past 2 sigma^2 (q_v dt is ~0.15 sigma^2 per range at 113 Hz). Skipping the update
    until then gives the same pinning at a fraction of the cost.
    """
    return float(P[IV, IV]) > 2.0 * sigma_m_s * sigma_m_s or abs(float(x[IV])) > sigma_m_s


def range_model(x: FloatArray, anchor: tuple[float, float, float]) -> tuple[float, FloatArray]:
    """h(x) and its Jacobian row H for an anchor ``(ax, ay, dz)``."""
    dx = float(x[IX]) - anchor[0]
    dy = float(x[IY]) - anchor[1]
    h = math.sqrt(dx * dx + dy * dy + anchor[2] * anchor[2])
    if h > 0.0:
        return h, np.array([dx / h, dy / h, 0.0, 0.0])
    return h, np.zeros(DIM_X)


def ekf_update_range(
    x: FloatArray, P: FloatArray, anchor: tuple[float, float, float], range_m: float, R: float
) -> tuple[FloatArray, FloatArray, float, float, float]:
    """One range update, no gate; returns (x, P, predicted_m, innovation_m, S)."""
    h, H = range_model(x, anchor)
    y = range_m - h  # (3)
    S = float(H @ P @ H) + R
    x_post, P_post = joseph_scalar_update(x, P, H, y, R)
    return x_post, P_post, h, y, S


def state_estimate(
    t_s: float,
    x: FloatArray,
    P: FloatArray,
    yaw_imu_rad: float | None,
    params: EkfParams,
    heading_known: bool = True,
) -> Estimate:
    """An ``Estimate`` from the EKF state: (vx, vy) and their covariance via the Jacobian."""
    v, delta = float(x[IV]), float(x[ID])
    cov = np.zeros((4, 4))
    cov[:2, :2] = P[:2, :2]
    if heading_known and yaw_imu_rad is not None:
        psi = yaw_imu_rad + delta
        c, s = math.cos(psi), math.sin(psi)
        J = np.array(
            [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, c, -v * s],
                [0.0, 0.0, s, v * c],
            ]
        )
        cov = J @ P @ J.T
        # IMU yaw noise on psi: sideways velocity variance v^2 sigma^2.
        side = v * v * params.imu_yaw_sigma_rad**2
        cov[2:, 2:] += side * np.array([[s * s, -s * c], [-s * c, c * c]])
        heading: float | None = wrap_angle(psi)
        heading_std: float | None = math.sqrt(float(P[ID, ID]) + params.imu_yaw_sigma_rad**2)
        vx, vy = v * c, v * s
    else:
        # No heading: the speed's direction is unknown; report zero with the speed's spread.
        var = 0.5 * (v * v + float(P[IV, IV]))
        cov[2, 2] = cov[3, 3] = var
        heading = heading_std = None
        vx = vy = 0.0
    cov = 0.5 * (cov + cov.T)
    cov.flags.writeable = False
    return Estimate(
        t_s=t_s,
        x_m=float(x[IX]),
        y_m=float(x[IY]),
        vx_m_s=vx,
        vy_m_s=vy,
        cov=cov,
        heading_rad=heading,
        heading_std_rad=heading_std,
        yaw_offset_rad=wrap_angle(delta) if heading_known else None,
    )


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


def bootstrap_yaw_offset(dx_m: float, dy_m: float, sum_cos: float, sum_sin: float) -> float:
    """delta = direction of the track (dx, dy) minus the circular mean of the IMU yaw."""
    return wrap_angle(math.atan2(dy_m, dx_m) - math.atan2(sum_sin, sum_cos))
