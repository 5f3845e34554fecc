"""The range EKF's models as pure functions on numpy arrays: motion step, updates, estimate.

``ekf.RangeEkf`` is the stateful filter built from these; keeping the equations here, each a
function of (x, P, inputs) returning new arrays, lets tests check the class against them
step by step (STYLE.md: "pure predict()/update() beside the class"). The models, their
equations and the reasoning behind the parameters are in the docstring of ``rover_tui.nav.ekf``.

The same steps on plain floats (the "float" engine's) are in ``ekf_steps_float``, the
parameters and verdicts in ``ekf_types``; this module re-exports both (``__all__``), so
everything the EKF's steps ever offered is still importable from here.
"""

from __future__ import annotations

import math

import numpy as np

from rover_tui.nav.ekf_steps_float import (
    SYM_INDEX,
    UNKNOWN_HEADING_CORRELATION_S,
    MotionConstants,
    MotionTerms,
    Sym4,
    Vec4,
    bootstrap_yaw_offset,
    matrix_from_sym,
    motion_constants,
    motion_terms,
    predict_sym,
    range_update_sym,
    scalar_update_sym,
    state_estimate_sym,
    sym_from_matrix,
    zupt_needed_sym,
    zupt_update_sym,
)
from rover_tui.nav.ekf_types import (
    DIM_X,
    GAIN_LEARN_MIN_S,
    ID,
    IV,
    IX,
    IY,
    RANDOM_WALK,
    EkfParams,
    FloatArray,
    MotionMode,
    RangeInnovation,
    Reason,
    SpeedTarget,
    mean_pct,
    motion_mode,
    rejected_innovation,
)
from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.types import Estimate

__all__ = [
    "DIM_X",
    "GAIN_LEARN_MIN_S",
    "ID",
    "IV",
    "IX",
    "IY",
    "RANDOM_WALK",
    "SYM_INDEX",
    "UNKNOWN_HEADING_CORRELATION_S",
    "EkfParams",
    "FloatArray",
    "MotionConstants",
    "MotionMode",
    "MotionTerms",
    "RangeInnovation",
    "Reason",
    "SpeedTarget",
    "Sym4",
    "Vec4",
    "bootstrap_yaw_offset",
    "ekf_predict",
    "ekf_update_range",
    "joseph_scalar_update",
    "matrix_from_sym",
    "mean_pct",
    "motion_constants",
    "motion_matrices",
    "motion_mode",
    "motion_step",
    "motion_terms",
    "predict_sym",
    "range_model",
    "range_update_sym",
    "rejected_innovation",
    "scalar_update_sym",
    "state_estimate",
    "state_estimate_sym",
    "sym_from_matrix",
    "zupt_needed",
    "zupt_needed_sym",
    "zupt_update",
    "zupt_update_sym",
]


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
