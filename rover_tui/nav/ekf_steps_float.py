"""The range EKF's steps on plain Python floats: the motion model, predict, updates, estimate.

A 4x4 filter on numpy arrays spends most of its time creating arrays: each small ``@`` or
``np.array`` costs about a microsecond, and a predict plus a range update take ~40 of
them. These versions do the same algebra on Python floats, using the structure of F
(identity but for five entries), H (two non-zero entries) and the symmetry of P, which
is kept as its upper triangle (``Sym4``). ``RangeEkf`` runs on them unless asked for
filterpy (its "float" engine, ``ekf_engines``); the tests check them against the array
versions in ``ekf_steps`` and against filterpy's class.

The boundary: this module is the float engine's arithmetic and nothing else, so it
never imports the array steps (``ekf_steps`` builds on ``motion_terms`` from here, and
re-exports every name of this module, so ``from rover_tui.nav.ekf_steps import ...`` keeps
working). The models and their equations are in the docstring of ``rover_tui.nav.ekf``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rover_tui.nav.ekf_types import ID, IV, IX, IY, EkfParams, FloatArray, SpeedTarget
from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.types import Estimate

# While delta is unknown the track direction is too: the position random walk assumes the
# rover keeps a direction for about this long (so its step is ~ speed * 1 s per sqrt(s)).
UNKNOWN_HEADING_CORRELATION_S = 1.0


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


def bootstrap_yaw_offset(dx_m: float, dy_m: float, sum_cos: float, sum_sin: float) -> float:
    """delta = direction of the track (dx, dy) minus the circular mean of the IMU yaw."""
    return wrap_angle(math.atan2(dy_m, dx_m) - math.atan2(sum_sin, sum_cos))
