"""The range EKF's models as pure functions: parameters, motion step, updates, estimate.

``ekf.RangeEkf`` is the stateful filter built from these; keeping the equations here, each a
function of (x, P, inputs) returning new arrays, lets tests check the class against them
step by step (STYLE.md: "pure predict()/update() beside the class"). The models, their
equations and the reasoning behind the parameters are in the docstring of ``rover_tui.nav.ekf``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, StrEnum
from statistics import NormalDist
from typing import NamedTuple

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


class MotionTerms(NamedTuple):
    """The motion model over one interval as plain floats: f(x), the non-trivial entries of
    F = df/dx and of Q (everything else of F is the identity's, of Q zero)::

        F = [[1, 0, f02, f03],      Q = [[q00, q01, 0,   0  ],
             [0, 1, f12, f13],           [q01, q11, 0,   0  ],
             [0, 0, a,   0  ],           [0,   0,   q22, 0  ],
             [0, 0, 0,   1  ]]           [0,   0,   0,   q33]]
    """

    x: tuple[float, float, float, float]
    a: float
    f02: float
    f03: float
    f12: float
    f13: float
    q00: float
    q01: float
    q11: float
    q22: float
    q33: float


class MotionConstants(NamedTuple):
    """The parameters ``motion_terms`` uses, squared once (``motion_constants``)."""

    tau_s: float
    pos_m2_s: float
    speed_m2_s3: float
    offset_rad2_s: float
    imu_yaw_rad2: float


def motion_constants(params: EkfParams) -> MotionConstants:
    return MotionConstants(
        params.drivetrain_tau_s,
        params.position_noise_m_sqrt_s**2,
        params.speed_noise_m_s_sqrt_s**2,
        params.yaw_offset_noise_rad_sqrt_s**2,
        params.imu_yaw_sigma_rad**2,
    )


def motion_terms(
    x: Sequence[float],
    dt_s: float,
    dir_imu: tuple[float, float, int],
    target: SpeedTarget,
    params: EkfParams | MotionConstants,
    heading_known: bool = True,
) -> MotionTerms:
    """``motion_step`` as floats (the same arithmetic, so the same numbers). ``params``
    may be given as its ``motion_constants`` (what ``RangeEkf`` does, once)."""
    k = params if isinstance(params, MotionConstants) else motion_constants(params)
    px, py, v, delta = x
    c_imu, s_imu, n = dir_imu
    cd, sd = math.cos(delta), math.sin(delta)
    ux = c_imu * cd - s_imu * sd  # u = R(delta) m
    uy = c_imu * sd + s_imu * cd
    tau = k.tau_s
    q_v = k.speed_m2_s3 * dt_s
    vt = target.target_m_s
    if vt is not None:
        a = math.exp(-dt_s / tau)
        b = tau * (1.0 - a)  # d(distance)/dv
        dist = vt * dt_s + (v - vt) * b
        v_new = vt + (v - vt) * a
        q_v += (1.0 - a * a) * target.var_m2_s2
    else:
        a, b = 1.0, dt_s
        dist = v * dt_s
        v_new = v
    q_pos = k.pos_m2_s * dt_s
    q_delta = k.offset_rad2_s * dt_s
    if heading_known:
        # IMU yaw noise (averaged over n samples) moves the track along the normal of u.
        norm = math.sqrt(ux * ux + uy * uy)
        q_side = dist * dist * k.imu_yaw_rad2 / (max(1, n))
        nx, ny = (-uy / norm, ux / norm) if norm > 0.0 else (0.0, 0.0)
        return MotionTerms(
            (px + dist * ux, py + dist * uy, v_new, delta),
            a, b * ux, -dist * uy, b * uy, dist * ux,
            q_pos + q_side * nx * nx, q_side * nx * ny, q_pos + q_side * ny * ny, q_v, q_delta,
        )
    # Direction unknown: the position is a random walk at the current speed (per axis half
    # the squared distance covered in UNKNOWN_HEADING_CORRELATION_S), v and delta stay out.
    speed = max(abs(v), abs(target.target_m_s or 0.0))
    q_walk = q_pos + 0.5 * speed * speed * dt_s * UNKNOWN_HEADING_CORRELATION_S
    return MotionTerms(
        (px, py, v_new, delta), a, 0.0, 0.0, 0.0, 0.0, q_walk, 0.0, q_walk, q_v, q_delta
    )


def motion_matrices(m: MotionTerms) -> tuple[FloatArray, FloatArray]:
    """F and Q of ``m`` as arrays (what filterpy's ``predict`` takes)."""
    F = np.array(
        [
            [1.0, 0.0, m.f02, m.f03],
            [0.0, 1.0, m.f12, m.f13],
            [0.0, 0.0, m.a, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    Q = np.array(
        [
            [m.q00, m.q01, 0.0, 0.0],
            [m.q01, m.q11, 0.0, 0.0],
            [0.0, 0.0, m.q22, 0.0],
            [0.0, 0.0, 0.0, m.q33],
        ]
    )
    return F, Q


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
    m = motion_terms(x.tolist(), dt_s, dir_imu, target, params, heading_known)
    F, Q = motion_matrices(m)
    return np.array(m.x), F, Q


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


# -- the same steps on plain floats -------------------------------------------------------------
# A 4x4 filter on numpy arrays spends most of its time creating arrays: each small ``@`` or
# ``np.array`` costs about a microsecond, and a predict plus a range update take ~40 of
# them. These versions do the same algebra on Python floats, using the structure of F
# (identity but for five entries), H (two non-zero entries) and the symmetry of P, which
# is kept as its upper triangle. ``RangeEkf`` runs on them unless asked for filterpy; the
# tests check them against the array versions above and against filterpy's class.

_PACK16 = struct.Struct("=16d").pack  # native doubles: what np.frombuffer reads
Vec4 = tuple[float, float, float, float]
Sym4 = tuple[float, float, float, float, float, float, float, float, float, float]
"""A symmetric 4x4 matrix as its upper triangle, row by row: 00 01 02 03 11 12 13 22 23 33."""
SYM_INDEX = ((0, 1, 2, 3), (1, 4, 5, 6), (2, 5, 7, 8), (3, 6, 8, 9))
"""``SYM_INDEX[i][j]``: where element (i, j) of the full matrix is in a ``Sym4``."""


def sym_from_matrix(P: FloatArray) -> Sym4:
    """The upper triangle of a symmetric (4, 4) array."""
    r = np.asarray(P, dtype=np.float64).tolist()
    return (r[0][0], r[0][1], r[0][2], r[0][3], r[1][1], r[1][2], r[1][3], r[2][2], r[2][3],
            r[3][3])


def matrix_from_sym(P: Sym4) -> FloatArray:
    """The full (4, 4) array of a ``Sym4``."""
    p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = P
    return np.array(
        [[p00, p01, p02, p03], [p01, p11, p12, p13], [p02, p12, p22, p23], [p03, p13, p23, p33]]
    )


def predict_sym(P: Sym4, m: MotionTerms) -> Sym4:
    """P = F P F' + Q (2), with F and Q from ``motion_terms``."""
    p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = P
    a, f02, f03, f12, f13 = m.a, m.f02, m.f03, m.f12, m.f13
    # M = F P: rows 0 and 1 mix in rows 2 and 3, row 2 is scaled by a, row 3 is unchanged.
    m00 = p00 + f02 * p02 + f03 * p03
    m01 = p01 + f02 * p12 + f03 * p13
    m02 = p02 + f02 * p22 + f03 * p23
    m03 = p03 + f02 * p23 + f03 * p33
    m11 = p11 + f12 * p12 + f13 * p13
    m12 = p12 + f12 * p22 + f13 * p23
    m13 = p13 + f12 * p23 + f13 * p33
    # (M F')_ij for i <= j, plus Q.
    return (
        m00 + f02 * m02 + f03 * m03 + m.q00,
        m01 + f12 * m02 + f13 * m03 + m.q01,
        a * m02,
        m03,
        m11 + f12 * m12 + f13 * m13 + m.q11,
        a * m12,
        m13,
        a * a * p22 + m.q22,
        a * p23,
        p33 + m.q33,
    )


def scalar_update_sym(
    x: Vec4, P: Sym4, u: Vec4, S: float, y: float, R: float
) -> tuple[Vec4, Sym4]:
    """A scalar-measurement update with ``u = P H'`` and ``S = H P H' + R``: (4)-(6), Joseph.

    With K = u / S, (I - K H) P (I - K H)' + K R K' = P - K u' - w K' + R K K' where
    w = u - K (S - R): the Joseph form, evaluated without forming I - K H.
    """
    k0, k1, k2, k3 = u[0] / S, u[1] / S, u[2] / S, u[3] / S  # (4)
    x_post = (x[0] + k0 * y, x[1] + k1 * y, x[2] + k2 * y, x[3] + k3 * y)  # (5)
    hph = S - R
    u0, u1, u2, u3 = u
    w0, w1, w2, w3 = u0 - k0 * hph, u1 - k1 * hph, u2 - k2 * hph, u3 - k3 * hph
    p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = P
    return x_post, (  # (6)
        p00 - k0 * u0 - k0 * w0 + R * k0 * k0,
        p01 - k0 * u1 - k1 * w0 + R * k0 * k1,
        p02 - k0 * u2 - k2 * w0 + R * k0 * k2,
        p03 - k0 * u3 - k3 * w0 + R * k0 * k3,
        p11 - k1 * u1 - k1 * w1 + R * k1 * k1,
        p12 - k1 * u2 - k2 * w1 + R * k1 * k2,
        p13 - k1 * u3 - k3 * w1 + R * k1 * k3,
        p22 - k2 * u2 - k2 * w2 + R * k2 * k2,
        p23 - k2 * u3 - k3 * w2 + R * k2 * k3,
        p33 - k3 * u3 - k3 * w3 + R * k3 * k3,
    )


def range_update_sym(
    x: Vec4, P: Sym4, hx: float, hy: float, y: float, R: float
) -> tuple[Vec4, Sym4]:
    """The range update (H = [hx, hy, 0, 0], innovation ``y``, variance ``R``)."""
    u = (
        P[0] * hx + P[1] * hy,
        P[1] * hx + P[4] * hy,
        P[2] * hx + P[5] * hy,
        P[3] * hx + P[6] * hy,
    )
    return scalar_update_sym(x, P, u, hx * u[0] + hy * u[1] + R, y, R)


def zupt_update_sym(x: Vec4, P: Sym4, sigma_m_s: float) -> tuple[Vec4, Sym4]:
    """``zupt_update`` on floats: v = 0 with std ``sigma_m_s`` (H = e_v)."""
    R = sigma_m_s * sigma_m_s
    return scalar_update_sym(x, P, (P[2], P[5], P[7], P[8]), P[7] + R, -x[IV], R)


def zupt_needed_sym(x: Vec4, P: Sym4, sigma_m_s: float) -> bool:
    """``zupt_needed`` on floats."""
    return P[7] > 2.0 * sigma_m_s * sigma_m_s or abs(x[IV]) > sigma_m_s


def state_estimate_sym(
    t_s: float,
    x: Vec4,
    P: Sym4,
    yaw_imu_rad: float | None,
    params: EkfParams,
    heading_known: bool = True,
) -> Estimate:
    """``state_estimate`` on floats: cov = J P J' with J the Jacobian of (x, y, vx, vy)."""
    p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = P
    v, delta = x[IV], x[ID]
    heading: float | None
    heading_std: float | None
    if heading_known and yaw_imu_rad is not None:
        psi = yaw_imu_rad + delta
        c, s = math.cos(psi), math.sin(psi)
        vs, vc = v * s, v * c
        # IMU yaw noise on psi: sideways velocity variance v^2 sigma^2 along (-s, c).
        side = v * v * params.imu_yaw_sigma_rad**2
        c02, c03 = c * p02 - vs * p03, s * p02 + vc * p03
        c12, c13 = c * p12 - vs * p13, s * p12 + vc * p13
        r2 = (c * p22 - vs * p23, c * p23 - vs * p33)  # row 2 of J P, columns 2 and 3
        r3 = (s * p22 + vc * p23, s * p23 + vc * p33)
        c22 = r2[0] * c - r2[1] * vs + side * s * s
        c23 = r2[0] * s + r2[1] * vc - side * s * c
        c33 = r3[0] * s + r3[1] * vc + side * c * c
        heading = wrap_angle(psi)
        heading_std = math.sqrt(p33 + params.imu_yaw_sigma_rad**2)
        vx, vy = vc, vs
    else:
        # No heading: the speed's direction is unknown; report zero with the speed's spread.
        c02 = c03 = c12 = c13 = c23 = 0.0
        c22 = c33 = 0.5 * (v * v + p22)
        heading = heading_std = None
        vx = vy = 0.0
    # Read-only, like ``state_estimate``'s (an array over immutable bytes: the cheapest
    # way to make a 4x4 array from 16 floats).
    cov = np.frombuffer(
        _PACK16(p00, p01, c02, c03, p01, p11, c12, c13, c02, c12, c22, c23, c03, c13, c23, c33),
        dtype=np.float64,
    ).reshape(4, 4)
    return Estimate(
        t_s=t_s,
        x_m=x[IX],
        y_m=x[IY],
        vx_m_s=vx,
        vy_m_s=vy,
        cov=cov,
        heading_rad=heading,
        heading_std_rad=heading_std,
        yaw_offset_rad=wrap_angle(delta) if heading_known else None,
    )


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
