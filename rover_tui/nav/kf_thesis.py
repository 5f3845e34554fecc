"""The thesis's navigation filter, reproduced faithfully: the baseline our EKF must beat.

This module owns "thesis mode": a linear constant-velocity Kalman filter (filterpy's
``KalmanFilter``) on the state ``x = [x, y, vx, vy]`` (m, m/s) fed by 2-D multilateration
fixes, and ``ThesisPipeline``, the thesis's whole chain from ranges to filter (average the
first N accepted FRE readings of every anchor, then one linear-least-squares fix, then one
filter step). It is kept apart from ``ekf`` so that nobody "improves" the baseline by
accident: what is here is what the thesis describes (chapter 4, sections 4.4 and 4.5.2),
only converted to SI and written down cleanly.

Model (thesis section 4.4, numbered as in its section 4.3)
-----------------------------------------------------------
::

    x = F x                     (1)   F = [[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]]
    P = F P F' + Q              (2)
    y = z - H x                 (3)   H = [[1, 0, 0, 0], [0, 1, 0, 0]]
    K = P H' (H P H' + R)^-1    (4)
    x = x + K y                 (5)
    P = (I - K H) P             (6)   here in Joseph form (I-KH) P (I-KH)' + K R K', which is
                                      the same for the optimal K and stays symmetric (STYLE.md)

Parameters as the thesis states them (section 4.5.2, the final indoor placement), in its
units, converted to SI by ``ThesisKfParams``:

* ``Q = 0.1 * I`` (4x4) -- see "How Q is read" below;
* ``R = diag(16, 100)`` cm^2 (x, y measurement variances of the LLS fix);
* ``P0 = diag(160000, 160000, 49, 49)`` in cm^2 and (cm/s)^2, i.e. sigma 4 m on position
  and sigma 7 cm/s (the top speed) on velocity;
* ``x0 = (0, 0, 0, 0)`` ("we set the Rover's position at (0,0)").

How Q is read
-------------
The thesis writes "Q is a 4x4 matrix and we assume for now that it has value 0.1 in the main
diagonal" and later tunes "Q = 1, 0.01, 0.001, 0.0001" as a scalar times I; it never
mentions a time step in Q. So the faithful reading, and the default here
(``q_model="diagonal"``), is ``Q = q * I`` added once per predict step whatever dt is, with
q = 0.1 in cm^2 on the position entries and 0.1 (cm/s)^2 on the velocity entries (a
per-step variance, so its effect depends on the fix rate). The filterpy book (Labbe,
chapter 7) instead builds Q with ``Q_discrete_white_noise(dim=2, dt, var, block_size=2)``,
piecewise-white acceleration with variance ``var`` per step, which scales with dt and
couples position and velocity. That variant is available as
``q_model="discrete_white_noise"`` (with ``var = q`` read as (cm/s^2)^2) for comparison,
but it is *not* what the thesis ran, so it is not the default.

Doubtful points in the thesis's description (kept as stated, noted here)
-------------------------------------------------------------------------
* Q mixes units (cm^2 beside (cm/s)^2) and has no dt: its meaning changes with the fix rate.
* R: section 4.5.2 gives R = (16, 100) cm^2 but says in the same paragraph that "the
  variance at the y-axis has dropped from 100 cm to 8 cm"; earlier runs used (5 cm)^2 and
  (23 cm)^2. The text also says the x and y noise are "not in any way independent" yet R is
  diagonal. We use diag(16, 100) cm^2 as the stated final value.
* P0 velocity: section 4.4.1 derives sigma_v^2 = 5.44 ((7/3 cm/s)^2, "+-3 sigma") but the
  final P0 uses 49 ((7 cm/s)^2). We use 49, the matrix printed for the final run.
* The anchor list of section 4.5.2 prints anchor2 at (0, 2300) mm; an equilateral triangle
  with apex (0, 3984) needs (2300, 0), which is what the site uses.
* Section 4.5.1 averages 7 valid readings per anchor, the ranging policy 6; the fix period
  is quoted as 1 s (section 3.3), 0.8 s (5.3), 0.4-2.1 s and 1.4-21 s (4.5.1): it was set by
  how many FRE readings were rejected, not by the radio rate.
* The predict step is run once per fix (the loop in section 5.2), with dt the time between
  fixes; a fix is used when it is computed, i.e. the estimate lags the averaging window.
* The printed equations are garbled ("P = FPTT + Q", "(HPH^T + R)-"): read as F P F' + Q
  and the inverse. Equation (1) has a control term B u; section 5.2 only *plans* the IMU's
  free acceleration as u, so B u = 0 here.
* R = diag(16, 100) cm^2 says sigma 4 cm in x and 10 cm in y, while the same section says
  the equilateral placement made the y error "only some centimeters". With Q = 0.1 per
  step the filter therefore trusts its CV model far more than the fixes and lags at every
  start, stop and turn: in ``bench/tracking.py`` the thesis KF output is ~3x worse than the
  averaged LLS fixes it is fed. This is kept: it is the baseline as published.
* Section 4.5.1 finds Q = 0.01 "had the best performance" for the earlier layout, yet 4.5.2
  uses Q = 0.1; we use 0.1, the value of the final placement.
* FRE is the radio's own range filter (section 2.6.1, item 10); the thesis chain therefore
  stacks three filters (FRE, averaging, KF). ``tracking_sim`` gives raw ranges, so on its
  data the thesis mode misses the FRE's lag and looks slightly better than it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from numpy.typing import NDArray

from rover_tui.errors import ConfigError, GeometryError, Issue
from rover_tui.nav.ranging import (
    POLICIES,
    AveragedRange,
    RangeAssessment,
    RangeAverager,
    RangePolicy,
    RangeReading,
    assess,
)
from rover_tui.nav.site import Site
from rover_tui.nav.trilateration import LocateResult, SiteLocator
from rover_tui.nav.types import Estimate

FloatArray = NDArray[np.float64]

CM = 0.01  # m per cm
CM2 = CM * CM  # m^2 per cm^2

QModel = Literal["diagonal", "discrete_white_noise"]


@dataclass(frozen=True, slots=True)
class ThesisKfParams:
    """The thesis filter's tuning, in the thesis's own units (cm), converted by the methods."""

    q_cm2: float = 0.1
    """Per-step process noise on the diagonal: cm^2 (position), (cm/s)^2 (velocity)."""
    q_model: QModel = "diagonal"
    """"diagonal": Q = q I per step (thesis). "discrete_white_noise": filterpy book's Q."""
    r_cm2: tuple[float, float] = (16.0, 100.0)
    """Variance of the LLS fix in x and y, cm^2 (thesis 4.5.2)."""
    p0_cm2: tuple[float, float, float, float] = (160000.0, 160000.0, 49.0, 49.0)
    """Initial variances of x, y (cm^2) and vx, vy ((cm/s)^2) (thesis 4.5.2)."""
    x0_cm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Initial state x, y (cm), vx, vy (cm/s): the thesis starts at (0, 0) at rest."""

    def __post_init__(self) -> None:
        issues: list[Issue] = []
        if not (math.isfinite(self.q_cm2) and self.q_cm2 >= 0.0):
            issues.append(Issue(f"must be finite and >= 0, got {self.q_cm2!r}", field="q_cm2"))
        if self.q_model not in ("diagonal", "discrete_white_noise"):
            issues.append(Issue(f"unknown Q model {self.q_model!r}", field="q_model"))
        for name, values in (("r_cm2", self.r_cm2), ("p0_cm2", self.p0_cm2)):
            if not all(math.isfinite(v) and v > 0.0 for v in values):
                issues.append(
                    Issue(f"variances must be finite and > 0, got {values!r}", field=name)
                )
        if len(self.r_cm2) != 2:
            issues.append(Issue(f"needs 2 values, got {len(self.r_cm2)}", field="r_cm2"))
        if len(self.p0_cm2) != 4:
            issues.append(Issue(f"needs 4 values, got {len(self.p0_cm2)}", field="p0_cm2"))
        if len(self.x0_cm) != 4 or not all(math.isfinite(v) for v in self.x0_cm):
            issues.append(Issue(f"needs 4 finite values, got {self.x0_cm!r}", field="x0_cm"))
        if issues:
            raise ConfigError(issues)

    def Q_si(self, dt_s: float) -> FloatArray:
        """Process noise for one predict step of ``dt_s``, in m^2, m^2/s, m^2/s^2."""
        if self.q_model == "diagonal":
            return np.eye(4) * (self.q_cm2 * CM2)  # per step, whatever dt is (thesis)
        # Piecewise white acceleration, var in (cm/s^2)^2 -> (m/s^2)^2; state order x, y, vx, vy.
        return np.asarray(
            Q_discrete_white_noise(
                dim=2, dt=dt_s, var=self.q_cm2 * CM2, block_size=2, order_by_dim=False
            ),
            dtype=np.float64,
        )

    def R_si(self) -> FloatArray:
        return np.diag(np.asarray(self.r_cm2, dtype=np.float64) * CM2)

    def P0_si(self) -> FloatArray:
        return np.diag(np.asarray(self.p0_cm2, dtype=np.float64) * CM2)

    def x0_si(self) -> FloatArray:
        return np.asarray(self.x0_cm, dtype=np.float64) * CM


THESIS_PARAMS = ThesisKfParams()

H_FIX = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
H_FIX.flags.writeable = False


def cv_transition(dt_s: float) -> FloatArray:
    """F of the constant-velocity model on (x, y, vx, vy) (thesis section 4.4.1)."""
    F = np.eye(4)
    F[0, 2] = dt_s
    F[1, 3] = dt_s
    return F


# -- pure steps, beside the class (STYLE.md); tested to agree with filterpy ------------------


def kf_predict(
    x: FloatArray, P: FloatArray, dt_s: float, params: ThesisKfParams = THESIS_PARAMS
) -> tuple[FloatArray, FloatArray]:
    """One predict step; returns new (x, P) and never modifies its inputs."""
    F = cv_transition(dt_s)
    Q = params.Q_si(dt_s)
    x_prior = F @ x  # (1)
    P_prior = F @ P @ F.T + Q  # (2)
    return x_prior, P_prior


@dataclass(frozen=True, slots=True)
class FixInnovation:
    """What one fix did to the thesis filter (residual y, its covariance S, NIS)."""

    t_s: float
    z_m: tuple[float, float]
    y_m: tuple[float, float]
    S: FloatArray
    nis: float


def kf_update(
    x: FloatArray, P: FloatArray, z_m: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One update with a fix ``z_m = (x, y)``; returns (x, P, y, S), inputs untouched."""
    H = H_FIX
    y = z_m - H @ x  # (3)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)  # (4)
    x_post = x + K @ y  # (5)
    I_KH = np.eye(4) - K @ H
    P_post = I_KH @ P @ I_KH.T + K @ R @ K.T  # (6), Joseph form
    return x_post, P_post, y, S


def cv_estimate(
    t_s: float, x: FloatArray, P: FloatArray, now_s: float, params: ThesisKfParams
) -> Estimate:
    """The CV state at ``t_s`` extrapolated to ``now_s`` (x + v dt, F P F' + Q), as an Estimate.

    Before ``t_s`` the mean is moved back along the velocity and P is left as is.
    """
    dt = now_s - t_s
    if dt > 0.0:
        x_now, P_now = kf_predict(x, P, dt, params)
    else:
        x_now, P_now = cv_transition(dt) @ x, P.copy()
    P_now = 0.5 * (P_now + P_now.T)
    P_now.flags.writeable = False
    return Estimate(
        t_s=now_s,
        x_m=float(x_now[0]),
        y_m=float(x_now[1]),
        vx_m_s=float(x_now[2]),
        vy_m_s=float(x_now[3]),
        cov=P_now,
    )


class ThesisTracker:
    """The thesis's CV Kalman filter on multilateration fixes, using filterpy's KalmanFilter.

    ``update_fix`` predicts from the last fix to ``t_s`` (once, dt = time since the last
    fix, as the thesis's loop did) and then updates. The first call has no previous time:
    it only updates, from ``x0``/``P0``. ``estimate(now_s)`` extrapolates to ``now_s``
    without touching the filter (the thesis's own loop used the last posterior as is; see
    ``estimate_held``).
    """

    def __init__(self, params: ThesisKfParams = THESIS_PARAMS) -> None:
        self.params = params
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x = params.x0_si().reshape(4, 1)
        kf.P = params.P0_si()
        kf.R = params.R_si()
        kf.H = H_FIX.copy()
        kf.F = np.eye(4)
        kf.Q = np.zeros((4, 4))
        self._kf = kf
        self._t_s: float | None = None
        self.fixes = 0

    @property
    def t_s(self) -> float | None:
        """Time of the filter's state (the last predict or fix), None before the first."""
        return self._t_s

    @property
    def x(self) -> FloatArray:
        """A copy of the state (x, y, vx, vy) in m, m/s."""
        return np.asarray(self._kf.x, dtype=np.float64).reshape(4).copy()

    @property
    def P(self) -> FloatArray:
        return np.asarray(self._kf.P, dtype=np.float64).copy()

    def predict(self, t_s: float) -> None:
        """Predict to ``t_s``; the first call only sets the time; earlier times are ignored."""
        if self._t_s is None:
            self._t_s = t_s
            return
        dt = t_s - self._t_s
        if dt <= 0.0:
            return
        self._kf.F = cv_transition(dt)
        self._kf.Q = self.params.Q_si(dt)
        self._kf.predict()
        self._t_s = t_s

    def update_fix(
        self, t_s: float, x_m: float, y_m: float, R: FloatArray | None = None
    ) -> FixInnovation:
        """Predict to ``t_s`` then update with the fix (x_m, y_m); ``R`` overrides the thesis's."""
        if not (math.isfinite(x_m) and math.isfinite(y_m) and math.isfinite(t_s)):
            raise ConfigError(Issue(f"a fix must be finite, got t={t_s!r} ({x_m!r}, {y_m!r})"))
        R_use = self.params.R_si() if R is None else np.asarray(R, dtype=np.float64)
        if R_use.shape != (2, 2):
            raise ConfigError(Issue(f"R must be (2, 2) = (dim_z, dim_z); got {R_use.shape}"))
        self.predict(t_s)  # only once the inputs are known good: a refused fix changes nothing
        z = np.array([[x_m], [y_m]])
        self._kf.update(z, R=R_use.copy())
        self.fixes += 1
        y = np.asarray(self._kf.y, dtype=np.float64).reshape(2)
        S = np.asarray(self._kf.S, dtype=np.float64).copy()
        S.flags.writeable = False
        nis = float(y @ np.asarray(self._kf.SI, dtype=np.float64) @ y)  # y' S^-1 y
        return FixInnovation(t_s, (x_m, y_m), (float(y[0]), float(y[1])), S, nis)

    def estimate(self, now_s: float) -> Estimate:
        """Extrapolated to ``now_s`` with the CV model; the filter is not changed."""
        t = self._t_s if self._t_s is not None else now_s
        return cv_estimate(t, self.x, self.P, now_s, self.params)

    def estimate_held(self) -> Estimate:
        """The last posterior as is, at the filter time: what the thesis's controller used."""
        if self._t_s is None:
            raise ConfigError(Issue("ThesisTracker.estimate_held before the first fix"))
        return cv_estimate(self._t_s, self.x, self.P, self._t_s, self.params)


@dataclass(frozen=True, slots=True, eq=False)
class ThesisFix:
    """One pass of the thesis chain: the averaged ranges, the LLS fix and the KF step."""

    t_s: float  # when the fix was made: the reading that completed the last average
    window_start_s: float  # the first reading that went into this fix
    averages: tuple[AveragedRange, ...]
    fix: LocateResult
    innovation: FixInnovation

    @property
    def age_s(self) -> float:
        """How old the data are on average when the fix is used: half the window."""
        return 0.5 * (self.t_s - self.window_start_s)


class ThesisPipeline:
    """The thesis's whole chain, reading by reading (sections 2.6.1, 2.5.2, 4, 5.2).

    Per anchor, a ``ranging.RangeAverager`` with the thesis policy averages the first N = 6
    accepted FRE readings; once every anchor of the site has an average, one linear
    least-squares fix (``SiteLocator(...).locate(..., method="lls")``: the 3-D ranges are
    first projected on the rover's plane with the site's heights, which the thesis does not
    describe but any comparison on a site with anchors above the rover needs) feeds one
    ``ThesisTracker.update_fix`` at the time of the completing reading. The fix rate is
    about ``rate / (N * anchors)`` (113 Hz / 18 = 6.3 Hz) when every reading is accepted,
    and each fix describes where the rover was about half a window earlier: the latency is
    part of the baseline.
    """

    def __init__(
        self,
        site: Site,
        params: ThesisKfParams = THESIS_PARAMS,
        policy: RangePolicy | None = None,
        method: str = "lls",
    ) -> None:
        self.site = site
        self.policy = policy if policy is not None else POLICIES["thesis"]
        self.method = method
        self.tracker = ThesisTracker(params)
        self._averager = RangeAverager(self.policy)
        self._locator = SiteLocator(site)
        self._ids = frozenset(site.anchor_ids)
        self._averages: dict[int, AveragedRange] = {}
        self._window_start_s: float | None = None
        self.last_fix: ThesisFix | None = None
        self.ignored = 0  # readings from anchors not on the site
        self.failed_fixes = 0  # geometry the solver refused

    def add_reading(self, t_s: float, reading: RangeReading) -> ThesisFix | None:
        """A RANGE_INFO as received: judged by the thesis policy, then averaged."""
        return self.add_assessment(t_s, assess(reading, self.policy))

    def add_range(
        self, t_s: float, anchor_id: int, range_m: float, sigma_m: float | None = None
    ) -> ThesisFix | None:
        """A range already in metres (e.g. ``tracking_sim``), taken as an accepted reading."""
        sigma = self.policy.sigma_floor_mm / 1000.0 if sigma_m is None else sigma_m
        ok = math.isfinite(range_m) and range_m >= 0.0
        return self.add_assessment(
            t_s,
            RangeAssessment(anchor_id, ok, range_m, sigma, "ok" if ok else "invalid", frozenset()),
        )

    def add_assessment(self, t_s: float, assessment: RangeAssessment) -> ThesisFix | None:
        if assessment.anchor_id not in self._ids:
            self.ignored += 1
            return None
        if assessment.accepted and self._window_start_s is None:
            self._window_start_s = t_s
        avg = self._averager.add(assessment)
        if avg is None:
            return None
        self._averages[avg.anchor_id] = avg
        if len(self._averages) < len(self._ids):
            return None
        averages = tuple(self._averages[a] for a in self.site.anchor_ids)
        window_start = self._window_start_s if self._window_start_s is not None else t_s
        self._averages.clear()
        self._window_start_s = None
        try:
            fix = self._locator.locate(
                {a.anchor_id: a.range_m for a in averages},
                {a.anchor_id: a.sigma_m for a in averages},
                self.method,
            )
        except GeometryError:
            self.failed_fixes += 1
            return None
        innovation = self.tracker.update_fix(t_s, float(fix.position[0]), float(fix.position[1]))
        out = ThesisFix(t_s, window_start, averages, fix, innovation)
        self.last_fix = out
        return out

    def estimate(self, now_s: float) -> Estimate:
        return self.tracker.estimate(now_s)
