"""The range EKF's two arithmetic engines: where x and P live and which code updates them.

``RangeEkf`` (``ekf``) owns the filter's logic (inputs, modes, gate, time); it hands each
predict, range update, zero-velocity update, offset reset and inflation to a core:
``FloatCore`` (x and P as Python floats, the ``*_sym`` steps of ``ekf_steps_float``) or
``FilterpyCore`` (filterpy's ``ExtendedKalmanFilter`` on numpy arrays). Both run the same
equations (tests check steps against each other to 1e-12, whole runs to 1e-9); "float"
is several times cheaper.

The boundary is filterpy itself: it imports scipy.stats, about a second of start-up (more on
the BeagleBone), so it is imported here on first use of the "filterpy" engine only, never
at module import (``tests/nav/test_ekf.py`` checks the float engine never loads it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rover_tui.nav.ekf_steps import motion_matrices, zupt_update
from rover_tui.nav.ekf_steps_float import (
    MotionTerms,
    Sym4,
    Vec4,
    matrix_from_sym,
    predict_sym,
    range_update_sym,
    sym_from_matrix,
    zupt_update_sym,
)
from rover_tui.nav.ekf_types import DIM_X, ID, IV, IX, IY, FloatArray

ENGINES = ("float", "filterpy")
"""Where x and P live and which code does the matrix algebra (same equations, see
``ekf_steps``): "float" on Python floats (``*_sym`` steps, ~5x cheaper per range), or
"filterpy": filterpy's ``ExtendedKalmanFilter`` ``predict`` / ``update`` on numpy arrays."""

_FILTERPY_CLASS: type | None = None


def _filterpy_class() -> type:
    """filterpy's EKF with the state prediction supplied by the caller (imported on first
    use: filterpy imports scipy.stats, a second of start-up the float engine does not need).

    filterpy's ``predict`` computes ``x = F x + B u``; its docstring says to override
    ``predict_x`` when the motion is nonlinear. Here ``u`` *is* f(x), computed by
    ``motion_terms`` together with F (the Jacobian) and Q, so P = F P F' + Q is filterpy's.
    """
    global _FILTERPY_CLASS
    if _FILTERPY_CLASS is None:
        from filterpy.kalman import ExtendedKalmanFilter

        class FilterpyEkf(ExtendedKalmanFilter):  # type: ignore[misc]  # filterpy is untyped
            def predict_x(self, u: FloatArray) -> None:
                self.x = u.reshape(DIM_X, 1)

        _FILTERPY_CLASS = FilterpyEkf
    return _FILTERPY_CLASS


_P0: Sym4 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0)


class FloatCore:
    """x and P as Python floats; P symmetric by construction (its upper triangle)."""

    __slots__ = ("P", "x")

    def __init__(self) -> None:
        self.x: Vec4 = (0.0, 0.0, 0.0, 0.0)
        self.P: Sym4 = _P0

    def get(self) -> tuple[Vec4, Sym4]:
        return self.x, self.P

    def set(self, x: Vec4, P: Sym4) -> None:
        self.x, self.P = x, P

    def predict(self, m: MotionTerms) -> None:
        self.x, self.P = m.x, predict_sym(self.P, m)  # (1), (2)

    def update_range(self, range_m: float, h: float, hx: float, hy: float, R: float) -> None:
        self.x, self.P = range_update_sym(self.x, self.P, hx, hy, range_m - h, R)

    def zupt(self, sigma_m_s: float) -> None:
        self.x, self.P = zupt_update_sym(self.x, self.P, sigma_m_s)

    def set_offset(self, delta_rad: float, var_rad2: float) -> None:
        """delta := ``delta_rad`` with variance ``var_rad2``, uncorrelated."""
        x0, x1, x2, _ = self.x
        p00, p01, p02, _, p11, p12, _, p22, _, _ = self.P
        self.x = (x0, x1, x2, delta_rad)
        self.P = (p00, p01, p02, 0.0, p11, p12, 0.0, p22, 0.0, var_rad2)

    def inflate(self, position_m2: float, speed_m2_s2: float) -> None:
        """Add to the position variances (both) and the speed variance."""
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = self.P
        self.P = (p00 + position_m2, p01, p02, p03, p11 + position_m2, p12, p13,
                  p22 + speed_m2_s2, p23, p33)


class FilterpyCore:
    """x and P inside filterpy's ``ExtendedKalmanFilter``; its ``predict`` and ``update``."""

    __slots__ = ("ekf",)

    def __init__(self) -> None:
        self.ekf: Any = _filterpy_class()(dim_x=DIM_X, dim_z=1)

    def get(self) -> tuple[Vec4, Sym4]:
        x0, x1, x2, x3 = self.ekf.x.ravel().tolist()
        return (x0, x1, x2, x3), sym_from_matrix(self.ekf.P)

    def set(self, x: Vec4, P: Sym4) -> None:
        self.ekf.x = np.array(x, dtype=np.float64).reshape(DIM_X, 1)
        self.ekf.P = matrix_from_sym(P)

    def predict(self, m: MotionTerms) -> None:
        self.ekf.F, self.ekf.Q = motion_matrices(m)
        self.ekf.predict(u=np.array(m.x))  # P = F P F' + Q (filterpy)

    def update_range(self, range_m: float, h: float, hx: float, hy: float, R: float) -> None:
        H = np.array([[hx, hy, 0.0, 0.0]])
        self.ekf.update(
            np.array([[range_m]]), lambda _x: H, lambda _x: np.array([[h]]), R=np.array([[R]])
        )

    def zupt(self, sigma_m_s: float) -> None:
        xz, self.ekf.P = zupt_update(self.ekf.x.reshape(DIM_X), self.ekf.P, sigma_m_s)
        self.ekf.x = xz.reshape(DIM_X, 1)

    def set_offset(self, delta_rad: float, var_rad2: float) -> None:
        P = np.asarray(self.ekf.P, dtype=np.float64).copy()
        P[ID, :] = 0.0
        P[:, ID] = 0.0
        P[ID, ID] = var_rad2
        xs = np.asarray(self.ekf.x, dtype=np.float64).reshape(DIM_X).copy()
        xs[ID] = delta_rad
        self.ekf.x = xs.reshape(DIM_X, 1)
        self.ekf.P = P

    def inflate(self, position_m2: float, speed_m2_s2: float) -> None:
        P = self.ekf.P.copy()
        P[IX, IX] += position_m2
        P[IY, IY] += position_m2
        P[IV, IV] += speed_m2_s2
        self.ekf.P = P
