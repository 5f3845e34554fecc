"""Our mode: a tightly coupled range EKF with IMU yaw and wheel commands in the prediction.

This module owns the filter the rover drives on. It replaces the thesis's chain (average six
FRE readings per anchor, one LLS fix, a linear KF: ``kf_thesis``) by one extended Kalman
filter (filterpy's ``ExtendedKalmanFilter``) that takes every single range as it arrives,
so there is no averaging delay and no waiting for all anchors. It is pure: time comes in as
``t_s``, inputs are never modified, verdicts and estimates are frozen.

State and models
----------------
``x = [x_m, y_m, v_m_s, delta_rad]``: position of the UWB antenna in the site frame, forward
speed along the heading (signed), and the offset between the IMU's yaw and the site frame,
``psi = yaw_imu + delta``. The IMU yaw is an *input*, not a state: it is much better than
anything the ranges say about heading (1 deg white noise at 100 Hz), and it only needs the
slowly varying offset delta, which the ranges make observable while the rover drives.

Prediction over ``dt`` (segments split at wheel-command changes)::

    u      = R(delta) m                 m: mean of the unit vectors of the IMU yaw samples
                                           over the interval (handles turns between ranges)
    d      = v dt                       (random walk), or, during a command transition,
    d      = v_t dt + (v - v_t) tau (1 - a),  a = exp(-dt / tau)      (first-order drivetrain)
    x'     = x + d u_x,   y' = y + d u_y
    v'     = v            (random walk) or  v_t + (v - v_t) a       (relaxing to target v_t)
    delta' = delta        (slow random walk)
    F = df/dx,  P' = F P F' + Q                                                         (2)
    Q = diag(q_pos dt, q_pos dt, q_v dt [+ (1 - a^2) var(v_t)], q_delta dt)
        + d^2 sigma_yaw^2 / n  along the normal of u     (IMU yaw noise moves the track sideways)

The wheel command picks the mode: both zero -> STOPPED, opposite signs -> TURNING in place,
otherwise DRIVING. On STOPPED/TURNING the speed relaxes to 0 and, once the drivetrain has
settled (``zupt_settle_s``), a zero-velocity pseudo-measurement ``v = 0`` (sigma
``zupt_sigma_m_s``) keeps it there, so a stopped or turning rover cannot drift. It is
applied at a predict whenever it still says something (var(v) > 2 sigma^2 or |v| > sigma,
``zupt_needed``: every ~7th range at 113 Hz), which pins v as well as every time would. On a change to DRIVING the speed relaxes to ``gain * mean PWM`` where the gain (m/s
per %) is learnt from the end of the previous driving segment (the first time:
``nominal_speed_m_s``, the thesis's 7 cm/s, with ``nominal_speed_std_m_s``).

Range update, 3-D geometry (anchor height minus rover antenna height = ``dz``)::

    h(x) = sqrt((x - ax)^2 + (y - ay)^2 + dz^2),   H = [(x - ax)/h, (y - ay)/h, 0, 0]
    y = z - h(x),  S = H P H' + R,  NIS = y^2 / S                                       (3)
    K = P H' / S,  x = x + K y,  P = (I - K H) P (I - K H)' + K R K'     (4-6, Joseph form)

Gate (never a lock-out)
-----------------------
A range is rejected when ``NIS > chi2.ppf(gate_probability, 1)`` (``"gate"``). After
``gate_reopen_count`` consecutive rejections of one anchor, its next range is accepted with
R inflated so that it sits exactly on the gate (``"gate_reopened"``): a bounded pull, so a
persistent NLOS bias cannot drag the estimate but a filter that is wrong keeps being
corrected. When more than half of the anchors are each in a streak of at least
``gate_reset_streak`` rejections, the filter is lost (one biased anchor cannot do that; a
kidnapped or slipped rover does, even if one anchor happens to agree): the position (and
speed) covariance is inflated until the innovation is 1 sigma, the range is accepted
(``"gate_reset"``) and every streak restarts. While the position std exceeds
``gate_open_position_std_m`` no gate is applied (``"gate_open"``): an uncertain filter
cannot judge a range. Unknown anchors, non-finite or non-positive ranges and sigmas, and
ranges before ``initialize`` are reported (``"unknown_anchor"``, ``"invalid"``,
``"not_initialized"``), never raised: they are remote data.

Time and latency
----------------
Each measurement carries the time it was taken. A range newer than the filter is processed
after predicting to its time. One older than the filter by at most ``late_window_s`` is
processed at the filter time with R inflated by the motion over the lag,
``(|v| lag)^2 + P_vv lag^2`` (``"late"``); older ones are dropped (``"stale"``). IMU yaw
samples and wheel commands are only buffered (``add_imu_yaw``, ``set_wheels``: no matrix
work), and consumed by the next predict, so the filter runs once per range (113 Hz), not
per IMU sample. ``estimate(now_s)`` extrapolates to ``now_s`` through the buffered inputs
without changing the filter: that is what the controller should stop on.

Heading prior
-------------
With a start heading and an IMU yaw, ``delta0 = heading - yaw`` with
``heading_prior_std_rad`` (5 deg). Without, delta is unknown (the IMU's yaw reference is
arbitrary to the site, e.g. magnetic north), and an EKF linearised at a wrong delta can
diverge: the filter then tracks position alone (a random walk at the nominal speed) until
the rover has driven ``bootstrap_distance_m`` in one DRIVING segment, sets delta from the
track direction minus the mean IMU yaw, and from then on estimates delta as above.

Estimate
--------
``(vx, vy) = v (cos psi, sin psi)``; its covariance is ``J P J'`` with ``J`` the Jacobian of
``(x, y, v cos psi, v sin psi)`` in ``(x, y, v, delta)``, plus the IMU yaw noise on psi.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.ekf_steps import (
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
    MotionTerms,
    RangeInnovation,
    Reason,
    SpeedTarget,
    Sym4,
    Vec4,
    bootstrap_yaw_offset,
    ekf_predict,
    ekf_update_range,
    matrix_from_sym,
    mean_pct,
    motion_constants,
    motion_matrices,
    motion_mode,
    motion_step,
    motion_terms,
    predict_sym,
    range_model,
    range_update_sym,
    rejected_innovation,
    state_estimate,
    state_estimate_sym,
    sym_from_matrix,
    zupt_needed,
    zupt_needed_sym,
    zupt_update,
    zupt_update_sym,
)
from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.site import Site
from rover_tui.nav.trilateration import LocateResult
from rover_tui.nav.types import STOP, Estimate, WheelCommand

__all__ = [
    "DIM_X",
    "ENGINES",
    "IV",
    "AnchorSpec",
    "EkfParams",
    "MotionMode",
    "RangeEkf",
    "RangeInnovation",
    "Reason",
    "SpeedTarget",
    "bootstrap_yaw_offset",
    "ekf_predict",
    "ekf_update_range",
    "motion_mode",
    "motion_step",
    "range_model",
    "state_estimate",
    "zupt_needed",
    "zupt_update",
]

# -- the filter -----------------------------------------------------------------------------


_STOPPED_TARGET = SpeedTarget(0.0, 0.0)  # relax to standstill


@dataclass(frozen=True, slots=True)
class _Drive:
    """What the motion model remembers about the wheels (replaced, never mutated)."""

    command: WheelCommand = STOP
    mode: MotionMode = MotionMode.STOPPED
    since_s: float = 0.0  # when the current mode / speed target began
    target: SpeedTarget = _STOPPED_TARGET
    gain_m_s_per_pct: float | None = None  # learnt PWM -> speed
    pct_at_target: float = 0.0


@dataclass(frozen=True, slots=True)
class _Bootstrap:
    """Track of one DRIVING segment while delta is unknown."""

    x_m: float
    y_m: float
    sum_cos: float = 0.0
    sum_sin: float = 0.0
    n: int = 0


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


class _FloatCore:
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


class _FilterpyCore:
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


AnchorSpec = Site | Mapping[int, tuple[float, float, float]]


class RangeEkf:
    """The tightly coupled range EKF (see the module docstring for the models).

    Feed it ``add_imu_yaw`` (every sample, cheap), ``set_wheels`` (on every change), and
    ``update_range`` (every range, in the order they arrive). ``initialize`` first.
    ``engine``: one of ``ENGINES`` (the same filter; "float" is the cheap one).
    """

    # IMU samples kept ahead of the filter time (2.5 s at 100 Hz). If ranges stop for longer,
    # the oldest samples are dropped: the mean direction then covers the newest 2.5 s. With
    # no IMU sample at all the yaw is taken as 0, so delta alone is the heading.
    IMU_BUFFER = 256

    def __init__(
        self,
        anchors: AnchorSpec,
        params: EkfParams | None = None,
        rover_antenna_height_m: float | None = None,
        *,
        engine: str = "float",
    ) -> None:
        """``anchors``: a Site (heights from it) or ``{id: (x_m, y_m, z_m)}`` with
        ``rover_antenna_height_m`` (default 0)."""
        if engine not in ENGINES:
            raise ConfigError(
                Issue(f"expected one of {', '.join(ENGINES)}; got {engine!r}", field="engine")
            )
        self.engine = engine
        self.params = params if params is not None else EkfParams()
        self.anchors: dict[int, tuple[float, float, float]] = {}
        if isinstance(anchors, Mapping):
            h = 0.0 if rover_antenna_height_m is None else rover_antenna_height_m
            for anchor_id, (ax, ay, az) in anchors.items():
                self.anchors[int(anchor_id)] = (float(ax), float(ay), float(az) - h)
        else:
            h = (
                anchors.rover_antenna_height_m
                if rover_antenna_height_m is None
                else rover_antenna_height_m
            )
            for a in anchors.anchors:
                self.anchors[a.id] = (a.x_m, a.y_m, a.z_m - h)
        if not self.anchors:
            raise ConfigError(Issue("a range EKF needs at least one anchor", field="anchors"))
        self._gate_nis = self.params.gate_nis
        self._motion = motion_constants(self.params)  # squared once
        self._core: _FloatCore | _FilterpyCore = (
            _FloatCore() if engine == "float" else _FilterpyCore()
        )
        self._t_s: float | None = None
        self._heading_known = False
        self._drive = _Drive()
        self._boot: _Bootstrap | None = None
        self._imu: deque[tuple[float, float]] = deque(maxlen=self.IMU_BUFFER)
        self._yaw_ref: float | None = None  # last IMU yaw at or before the filter time
        self._yaw_ref_t: float = -math.inf
        self._wheels: list[tuple[float, WheelCommand]] = []  # changes after the filter time
        self._last_wheels: WheelCommand = STOP
        self._rejections: dict[int, int] = {a: 0 for a in self.anchors}

    # -- state --------------------------------------------------------------------------------

    @property
    def initialized(self) -> bool:
        return self._t_s is not None

    @property
    def t_s(self) -> float | None:
        return self._t_s

    @property
    def x(self) -> FloatArray:
        """A copy of the state [x_m, y_m, v_m_s, delta_rad]."""
        if isinstance(self._core, _FilterpyCore):
            return np.asarray(self._core.ekf.x, dtype=np.float64).reshape(DIM_X).copy()
        return np.array(self._core.x, dtype=np.float64)

    @property
    def P(self) -> FloatArray:
        if isinstance(self._core, _FilterpyCore):
            return np.asarray(self._core.ekf.P, dtype=np.float64).copy()
        return matrix_from_sym(self._core.P)

    @property
    def heading_known(self) -> bool:
        return self._heading_known

    @property
    def mode(self) -> MotionMode:
        return self._drive.mode

    # -- inputs (buffered, O(1)) ----------------------------------------------------------------

    def add_imu_yaw(self, t_s: float, yaw_rad: float) -> None:
        """Buffer one IMU yaw sample taken at ``t_s``; out-of-order or non-finite are ignored."""
        if not (math.isfinite(t_s) and math.isfinite(yaw_rad)):
            return
        last_t = self._imu[-1][0] if self._imu else self._yaw_ref_t
        if t_s <= last_t:
            return
        if self._t_s is None or t_s <= self._t_s:
            self._yaw_ref, self._yaw_ref_t = yaw_rad, t_s
        else:
            self._imu.append((t_s, yaw_rad))

    def set_wheels(self, t_s: float, wheels: WheelCommand) -> None:
        """Record the wheel command applied from ``t_s`` on (only changes matter)."""
        if wheels == self._last_wheels:
            return
        self._last_wheels = wheels
        if self._t_s is None or t_s <= self._t_s:
            t_apply = self._t_s if self._t_s is not None else t_s
            self._drive = self._switch(self._drive, wheels, t_apply, self._core.get()[0])
        else:
            self._wheels.append((t_s, wheels))

    # -- initialisation -----------------------------------------------------------------------

    def initialize(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        heading_rad: float | None = None,
        yaw_imu_rad: float | None = None,
        position_cov_m2: FloatArray | None = None,
    ) -> None:
        """Start at (x_m, y_m) at rest; delta from ``heading_rad - yaw_imu_rad`` if both known,
        else unknown (bootstrap). ``yaw_imu_rad`` is the IMU yaw at ``t_s``; by default the
        last buffered sample at or before ``t_s`` (else the first after it)."""
        p = self.params
        # Samples at or before t_s become the reference; later ones stay buffered.
        while self._imu and self._imu[0][0] <= t_s:
            self._yaw_ref_t, self._yaw_ref = self._imu.popleft()
        if yaw_imu_rad is not None:
            self._yaw_ref, self._yaw_ref_t = yaw_imu_rad, max(t_s, self._yaw_ref_t)
        elif self._yaw_ref is not None:
            yaw_imu_rad = self._yaw_ref
        elif self._imu:
            yaw_imu_rad = self._imu[0][1]
        P = np.zeros((DIM_X, DIM_X))
        if position_cov_m2 is not None:
            cov = np.asarray(position_cov_m2, dtype=np.float64)
            if cov.shape != (2, 2):
                raise ConfigError(Issue(f"position_cov_m2 must be (2, 2); got {cov.shape}"))
            P[:2, :2] = 0.5 * (cov + cov.T)
        else:
            P[IX, IX] = P[IY, IY] = p.initial_position_std_m**2
        P[IV, IV] = (
            p.zupt_sigma_m_s**2
            if self._drive.mode is not MotionMode.DRIVING
            else p.nominal_speed_std_m_s**2
        )
        if heading_rad is not None and yaw_imu_rad is not None:
            delta = wrap_angle(heading_rad - yaw_imu_rad)
            P[ID, ID] = p.heading_prior_std_rad**2
            self._heading_known = True
        else:
            delta = 0.0
            P[ID, ID] = math.pi**2 / 3.0  # uniform on the circle
            self._heading_known = False
        self._core.set((float(x_m), float(y_m), 0.0, delta), sym_from_matrix(P))
        self._t_s = t_s
        self._boot = None
        self._drive = replace(self._drive, since_s=t_s)
        self._rejections = {a: 0 for a in self.anchors}

    def initialize_from_fix(
        self,
        t_s: float,
        fix: LocateResult,
        heading_rad: float | None = None,
        yaw_imu_rad: float | None = None,
    ) -> None:
        """``initialize`` at a multilateration fix, with its covariance as the position prior."""
        self.initialize(
            t_s,
            float(fix.position[0]),
            float(fix.position[1]),
            heading_rad,
            yaw_imu_rad,
            position_cov_m2=np.asarray(fix.covariance, dtype=np.float64)[:2, :2],
        )

    # -- prediction -----------------------------------------------------------------------------

    def predict(
        self, t_s: float, imu_yaw_rad: float | None = None, wheels: WheelCommand | None = None
    ) -> None:
        """Predict to ``t_s``. ``imu_yaw_rad`` is buffered as a sample at ``t_s``; ``wheels`` is
        taken as the command since the filter time. Times before the filter are ignored."""
        if self._t_s is None:
            raise ConfigError(Issue("RangeEkf.predict before initialize"))
        if wheels is not None:
            self.set_wheels(self._t_s, wheels)
        if imu_yaw_rad is not None:
            self.add_imu_yaw(t_s, imu_yaw_rad)
        if t_s > self._t_s:
            self._propagate(t_s)

    def _latest_yaw(self) -> float | None:
        return self._imu[-1][1] if self._imu else self._yaw_ref

    def _switch(
        self, drive: _Drive, wheels: WheelCommand, t_s: float, x: Sequence[float] | FloatArray
    ) -> _Drive:
        """The drive state after the command changes to ``wheels`` at ``t_s``."""
        p = self.params
        mode = motion_mode(wheels)
        pct = mean_pct(wheels)
        gain = drive.gain_m_s_per_pct
        # Leaving (or re-targeting) a settled driving segment: learn m/s per % of PWM.
        if (
            drive.mode is MotionMode.DRIVING
            and drive.pct_at_target != 0.0
            and (t_s - drive.since_s >= GAIN_LEARN_MIN_S)
        ):
            learnt = float(x[IV]) / drive.pct_at_target
            if learnt > 0.0:
                gain = learnt
        # (_Drive(...) spelled out rather than dataclasses.replace: this runs at every
        # wheel command change, i.e. every control tick while driving.)
        if mode is not MotionMode.DRIVING:
            if mode is drive.mode:
                return _Drive(wheels, mode, drive.since_s, drive.target, gain,
                              drive.pct_at_target)
            return _Drive(wheels, mode, t_s, _STOPPED_TARGET, gain, 0.0)
        if drive.mode is MotionMode.DRIVING and abs(pct - drive.pct_at_target) <= (
            p.speed_change_fraction * abs(drive.pct_at_target)
        ):
            # a steering tweak, not a new speed
            return _Drive(wheels, drive.mode, drive.since_s, drive.target,
                          drive.gain_m_s_per_pct, drive.pct_at_target)
        if gain is None:
            vt = math.copysign(p.nominal_speed_m_s, pct)
            var = p.nominal_speed_std_m_s**2
        else:
            vt = gain * pct
            var = p.learned_speed_std_m_s**2
        return _Drive(wheels, mode, t_s, SpeedTarget(vt, var), gain, pct)

    def _segments(
        self, t_from: float, t_to: float, drive: _Drive, x: Sequence[float] | FloatArray
    ) -> tuple[list[tuple[float, float, _Drive]], _Drive]:
        """Split (t_from, t_to] at buffered command changes: [(start, end, drive)], final drive."""
        if not self._wheels or self._wheels[0][0] > t_to:
            return [(t_from, t_to, drive)], drive  # the common case: no change in between
        out: list[tuple[float, float, _Drive]] = []
        t0 = t_from
        for t_change, cmd in self._wheels:
            if t_change > t_to:
                break
            if t_change > t0:
                out.append((t0, t_change, drive))
                t0 = t_change
            drive = self._switch(drive, cmd, t_change, x)
        if t_to > t0:
            out.append((t0, t_to, drive))
        return out, drive

    def _direction(
        self,
        t_from: float,
        t_to: float,
        ref: float | None,
        extra: tuple[float, float] | None = None,
    ) -> tuple[tuple[float, float, int], float | None]:
        """Mean of the IMU yaw unit vectors over (t_from, t_to], counting the reference sample
        ``ref`` (the last one at or before t_from); returns ((c, s, n), the last sample)."""
        c = s = 0.0
        n = 0
        if ref is not None:
            c, s, n = math.cos(ref), math.sin(ref), 1
        for t_smp, yaw in self._imu:
            if t_smp > t_to:
                break
            if t_smp > t_from:
                c += math.cos(yaw)
                s += math.sin(yaw)
                n += 1
                ref = yaw
        if extra is not None and t_from < extra[0] <= t_to and extra[0] > self._imu_last_t():
            c += math.cos(extra[1])
            s += math.sin(extra[1])
            n += 1
            ref = extra[1]
        if n == 0:
            return (1.0, 0.0, 0), None
        return (c / n, s / n, n), ref

    def _imu_last_t(self) -> float:
        return self._imu[-1][0] if self._imu else self._yaw_ref_t

    def _active_target(self, drive: _Drive, t_s: float) -> SpeedTarget:
        if drive.mode is MotionMode.DRIVING and t_s - drive.since_s > self.params.transition_s:
            return RANDOM_WALK
        return drive.target

    def _zupt_due(self, drive: _Drive, t_s: float) -> bool:
        return (
            drive.mode is not MotionMode.DRIVING
            and t_s - drive.since_s >= self.params.zupt_settle_s
        )

    def _propagate(self, t_s: float) -> None:
        """Predict the filter to ``t_s`` through buffered wheel changes and IMU samples."""
        assert self._t_s is not None
        p = self.params
        core = self._core
        x, P = core.get()
        segments, final = self._segments(self._t_s, t_s, self._drive, x)
        for t0, t1, drive in segments:
            dir_imu, _ = self._direction(t0, t1, self._yaw_ref)
            target = self._active_target(drive, t0)
            m = motion_terms(x, t1 - t0, dir_imu, target, self._motion, self._heading_known)
            core.predict(m)
            x, P = core.get()
            if self._zupt_due(drive, t1) and zupt_needed_sym(x, P, p.zupt_sigma_m_s):
                core.zupt(p.zupt_sigma_m_s)
                x, P = core.get()
            while self._imu and self._imu[0][0] <= t1:
                self._yaw_ref_t, self._yaw_ref = self._imu.popleft()
            if not self._heading_known:
                self._bootstrap_step(drive, x, P, dir_imu)
                x, P = core.get()
        while self._wheels and self._wheels[0][0] <= t_s:
            self._wheels.pop(0)
        self._drive = final
        self._t_s = t_s

    def _bootstrap_step(
        self, drive: _Drive, x: Vec4, P: Sym4, dir_imu: tuple[float, float, int]
    ) -> None:
        """While delta is unknown: set it from one straight DRIVING segment's track."""
        p = self.params
        c, s, n = dir_imu
        if drive.mode is not MotionMode.DRIVING:
            self._boot = None
            return
        if self._boot is None:
            self._boot = _Bootstrap(x[IX], x[IY])
            return
        b = self._boot
        b = _Bootstrap(b.x_m, b.y_m, b.sum_cos + c * n, b.sum_sin + s * n, b.n + n)
        self._boot = b
        dx, dy = x[IX] - b.x_m, x[IY] - b.y_m
        dist = math.hypot(dx, dy)
        if dist < p.bootstrap_distance_m or b.n == 0:
            return
        delta = bootstrap_yaw_offset(dx, dy, b.sum_cos, b.sum_sin)
        sigma = max(p.min_bootstrap_std_rad, math.sqrt(2.0 * (P[0] + P[4])) / dist)
        self._core.set_offset(delta, sigma * sigma)
        self._heading_known = True
        self._boot = None

    # -- range update -------------------------------------------------------------------------

    def update_range(
        self, t_s: float, anchor_id: int, range_m: float, sigma_m: float | None = None
    ) -> RangeInnovation:
        """Predict to the range's time ``t_s``, gate it, and update; returns the verdict."""
        sigma = self.params.range_sigma_m if sigma_m is None else sigma_m
        if self._t_s is None:
            return rejected_innovation(Reason.NOT_INITIALIZED, anchor_id, t_s, range_m, sigma)
        anchor = self.anchors.get(anchor_id)
        if anchor is None:
            return rejected_innovation(Reason.UNKNOWN_ANCHOR, anchor_id, t_s, range_m, sigma)
        if not (
            math.isfinite(range_m)
            and range_m > 0.0
            and math.isfinite(sigma)
            and sigma > 0.0
            and math.isfinite(t_s)
        ):
            return rejected_innovation(Reason.INVALID, anchor_id, t_s, range_m, sigma)
        p = self.params
        late = 0.0
        R = sigma * sigma
        if t_s > self._t_s:
            self._propagate(t_s)
        x, P = self._core.get()
        if t_s < self._t_s:
            late = self._t_s - t_s
            v = x[IV]
            R += (v * late) ** 2 + P[7] * late * late  # P[7]: P_vv
        # h(x) and H = [hx, hy, 0, 0] (range_model, on floats)
        dx = x[IX] - anchor[0]
        dy = x[IY] - anchor[1]
        h = math.sqrt(dx * dx + dy * dy + anchor[2] * anchor[2])
        if h <= 0.0:
            return rejected_innovation(Reason.INVALID, anchor_id, t_s, range_m, sigma)
        hx, hy = dx / h, dy / h
        pxx, pxy, pyy = P[0], P[1], P[4]
        HPHt = hx * hx * pxx + 2.0 * hx * hy * pxy + hy * hy * pyy
        S = HPHt + R
        y = range_m - h
        nis = y * y / S
        if late > p.late_window_s:
            return rejected_innovation(Reason.STALE, anchor_id, t_s, range_m, sigma, h, S, late)
        pos_std = math.sqrt(max(pxx, pyy))
        if pos_std > p.gate_open_position_std_m:
            reason = Reason.GATE_OPEN
        elif nis <= self._gate_nis:
            reason = Reason.LATE if late > 0.0 else Reason.OK
        else:
            self._rejections[anchor_id] += 1
            streaks = sum(n >= p.gate_reset_streak for n in self._rejections.values())
            if 2 * streaks > len(self.anchors):
                # Everything disagrees: the filter is lost. Inflate P until this is 1 sigma.
                hxy2 = hx**2 + hy**2
                grow = max(0.0, y * y - S) / max(hxy2, 1e-12)
                self._core.inflate(grow, p.nominal_speed_std_m_s**2)
                _, Pn = self._core.get()
                HPHt = hx * hx * Pn[0] + 2.0 * hx * hy * Pn[1] + hy * hy * Pn[4]
                S = HPHt + R
                reason = Reason.GATE_RESET
            elif self._rejections[anchor_id] >= p.gate_reopen_count:
                R = y * y / self._gate_nis - HPHt  # >= R: the range sits on the gate's edge
                S = HPHt + R
                reason = Reason.GATE_REOPENED
            else:
                return rejected_innovation(Reason.GATE, anchor_id, t_s, range_m, sigma, h, S, late)
        self._core.update_range(range_m, h, hx, hy, R)
        if reason is Reason.GATE_RESET:
            self._rejections = dict.fromkeys(self._rejections, 0)
        self._rejections[anchor_id] = 0
        return RangeInnovation(
            anchor_id, t_s, range_m, h, y, math.sqrt(S), y * y / S, True, reason, math.sqrt(R), late
        )

    # -- output -----------------------------------------------------------------------------------

    def estimate(self, now_s: float, imu_yaw_rad: float | None = None) -> Estimate:
        """The state extrapolated to ``now_s`` through the buffered inputs (and ``imu_yaw_rad``,
        a sample at ``now_s``); the filter is not changed. Before the filter time, the mean
        is moved back along the velocity and P is left as is."""
        if self._t_s is None:
            raise ConfigError(Issue("RangeEkf.estimate before initialize"))
        if isinstance(self._core, _FilterpyCore):
            return self._estimate_arrays(now_s, imu_yaw_rad)
        p = self.params
        x, P = self._core.get()
        extra = (now_s, imu_yaw_rad) if imu_yaw_rad is not None else None
        yaw_now = imu_yaw_rad if imu_yaw_rad is not None else self._latest_yaw()
        if now_s > self._t_s:
            ref = self._yaw_ref
            segments, _ = self._segments(self._t_s, now_s, self._drive, x)
            for t0, t1, drive in segments:
                dir_imu, last = self._direction(t0, t1, ref, extra)
                ref = last if last is not None else ref
                target = self._active_target(drive, t0)
                m = motion_terms(x, t1 - t0, dir_imu, target, self._motion, self._heading_known)
                x, P = m.x, predict_sym(P, m)
                if self._zupt_due(drive, t1) and zupt_needed_sym(x, P, p.zupt_sigma_m_s):
                    x, P = zupt_update_sym(x, P, p.zupt_sigma_m_s)
        elif now_s < self._t_s and self._heading_known and yaw_now is not None:
            back = (self._t_s - now_s) * x[IV]
            psi = yaw_now + x[ID]
            x = (x[IX] - back * math.cos(psi), x[IY] - back * math.sin(psi), x[IV], x[ID])
        return state_estimate_sym(now_s, x, P, yaw_now, p, self._heading_known)

    def _estimate_arrays(self, now_s: float, imu_yaw_rad: float | None) -> Estimate:
        """``estimate`` with the array steps (the filterpy engine: as it always was)."""
        assert self._t_s is not None
        p = self.params
        x, P = self.x, self.P
        extra = (now_s, imu_yaw_rad) if imu_yaw_rad is not None else None
        yaw_now = imu_yaw_rad if imu_yaw_rad is not None else self._latest_yaw()
        if now_s > self._t_s:
            ref = self._yaw_ref
            segments, _ = self._segments(self._t_s, now_s, self._drive, x)
            for t0, t1, drive in segments:
                dir_imu, last = self._direction(t0, t1, ref, extra)
                ref = last if last is not None else ref
                target = self._active_target(drive, t0)
                x, P = ekf_predict(x, P, t1 - t0, dir_imu, target, p, self._heading_known)
                if self._zupt_due(drive, t1) and zupt_needed(x, P, p.zupt_sigma_m_s):
                    x, P = zupt_update(x, P, p.zupt_sigma_m_s)
        elif now_s < self._t_s and self._heading_known and yaw_now is not None:
            back = (self._t_s - now_s) * float(x[IV])
            psi = yaw_now + float(x[ID])
            x[IX] -= back * math.cos(psi)
            x[IY] -= back * math.sin(psi)
        return state_estimate(now_s, x, P, yaw_now, p, self._heading_known)
