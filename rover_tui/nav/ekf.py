"""Our mode: a tightly coupled range EKF with IMU yaw and wheel commands in the prediction.

This module owns the filter the rover drives on. It replaces the thesis's chain (average six
FRE readings per anchor, one LLS fix, a linear KF: ``kf_thesis``) by one extended Kalman
filter (filterpy's ``ExtendedKalmanFilter``) that takes every single range as it arrives,
so there is no averaging delay and no waiting for all anchors. It is pure: time comes in as
``t_s``, inputs are never modified, verdicts and estimates are frozen.
The filter's logic is here; its vocabulary is in ``ekf_types``, its equations in
``ekf_steps`` (arrays) and ``ekf_steps_float``, its two cores in ``ekf_engines`` and its
input bookkeeping in ``ekf_drive``. This module re-exports their public API (``__all__``).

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
``zupt_needed``: every ~7th range at 113 Hz), which pins v as well as every time would. On a
change to DRIVING the speed relaxes to ``gain * mean PWM`` where the gain (m/s per %) is
learnt from the end of the previous driving segment (the first time: ``nominal_speed_m_s``,
the thesis's 7 cm/s, with ``nominal_speed_std_m_s``).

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
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import TypeVar

import numpy as np

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.ekf_drive import (
    Bootstrap,
    Drive,
    active_target,
    bootstrap_step,
    drive_segments,
    imu_direction,
    switch_drive,
    zupt_due,
)
from rover_tui.nav.ekf_engines import ENGINES, FilterpyCore, FloatCore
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

# The filter and its steps' API, and (GAIN_LEARN_MIN_S, RANDOM_WALK, MotionTerms, Sym4, Vec4,
# mean_pct, motion_matrices, range_update_sym) names importable here before the split.
__all__ = [
    "DIM_X",
    "ENGINES",
    "GAIN_LEARN_MIN_S",
    "IV",
    "RANDOM_WALK",
    "AnchorSpec",
    "EkfParams",
    "MotionMode",
    "MotionTerms",
    "RangeEkf",
    "RangeInnovation",
    "Reason",
    "SpeedTarget",
    "Sym4",
    "Vec4",
    "bootstrap_yaw_offset",
    "ekf_predict",
    "ekf_update_range",
    "mean_pct",
    "motion_matrices",
    "motion_mode",
    "motion_step",
    "range_model",
    "range_update_sym",
    "state_estimate",
    "zupt_needed",
    "zupt_update",
]

AnchorSpec = Site | Mapping[int, tuple[float, float, float]]
# x and P in one engine's form (``estimate``'s extrapolation runs on either).
_X = TypeVar("_X", Vec4, FloatArray)
_P = TypeVar("_P", Sym4, FloatArray)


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
        self._core: FloatCore | FilterpyCore = FloatCore() if engine == "float" else FilterpyCore()
        self._t_s: float | None = None
        self._heading_known = False
        self._drive = Drive()
        self._boot: Bootstrap | None = None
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
        if isinstance(self._core, FilterpyCore):
            return np.asarray(self._core.ekf.x, dtype=np.float64).reshape(DIM_X).copy()
        return np.array(self._core.x, dtype=np.float64)

    @property
    def P(self) -> FloatArray:
        if isinstance(self._core, FilterpyCore):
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
            x = self._core.get()[0]
            self._drive = switch_drive(self._drive, wheels, t_apply, x, self.params)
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

    def _propagate(self, t_s: float) -> None:
        """Predict the filter to ``t_s`` through buffered wheel changes and IMU samples."""
        assert self._t_s is not None
        p = self.params
        core = self._core
        x, P = core.get()
        segments, final = drive_segments(self._wheels, self._t_s, t_s, self._drive, x, p)
        for t0, t1, drive in segments:
            dir_imu, _ = imu_direction(self._imu, self._yaw_ref_t, t0, t1, self._yaw_ref)
            target = active_target(drive, t0, p)
            m = motion_terms(x, t1 - t0, dir_imu, target, self._motion, self._heading_known)
            core.predict(m)
            x, P = core.get()
            if zupt_due(drive, t1, p) and zupt_needed_sym(x, P, p.zupt_sigma_m_s):
                core.zupt(p.zupt_sigma_m_s)
                x, P = core.get()
            while self._imu and self._imu[0][0] <= t1:
                self._yaw_ref_t, self._yaw_ref = self._imu.popleft()
            if not self._heading_known:
                self._boot, offset = bootstrap_step(self._boot, drive, x, P, dir_imu, p)
                if offset is not None:  # delta is known from here on
                    core.set_offset(*offset)
                    self._heading_known = True
                x, P = core.get()
        while self._wheels and self._wheels[0][0] <= t_s:
            self._wheels.pop(0)
        self._drive = final
        self._t_s = t_s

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
        p = self.params
        yaw_now = imu_yaw_rad if imu_yaw_rad is not None else self._latest_yaw()
        if isinstance(self._core, FilterpyCore):  # the array steps (as it always was)
            xa, Pa = self._extrapolate(
                now_s, imu_yaw_rad, self.x, self.P, self._predict_arrays, zupt_needed, zupt_update
            )
            if (back := self._moved_back(now_s, xa, yaw_now)) is not None:
                xa[IX], xa[IY] = back
            return state_estimate(now_s, xa, Pa, yaw_now, p, self._heading_known)
        x, P = self._core.get()
        x, P = self._extrapolate(
            now_s, imu_yaw_rad, x, P, self._predict_sym, zupt_needed_sym, zupt_update_sym
        )
        if (back := self._moved_back(now_s, x, yaw_now)) is not None:
            x = (back[0], back[1], x[IV], x[ID])
        return state_estimate_sym(now_s, x, P, yaw_now, p, self._heading_known)

    def _extrapolate(
        self,
        now_s: float,
        imu_yaw_rad: float | None,
        x: _X,
        P: _P,
        predict: Callable[[_X, _P, float, tuple[float, float, int], SpeedTarget], tuple[_X, _P]],
        needed: Callable[[_X, _P, float], bool],
        zupt: Callable[[_X, _P, float], tuple[_X, _P]],
    ) -> tuple[_X, _P]:
        """``estimate``'s prediction of (x, P) from the filter time to ``now_s`` (if later)
        through the buffered inputs, with one engine's steps; the filter is not changed."""
        assert self._t_s is not None
        if now_s <= self._t_s:
            return x, P
        p = self.params
        extra = (now_s, imu_yaw_rad) if imu_yaw_rad is not None else None
        ref = self._yaw_ref
        segments, _ = drive_segments(self._wheels, self._t_s, now_s, self._drive, x, p)
        for t0, t1, drive in segments:
            dir_imu, last = imu_direction(self._imu, self._yaw_ref_t, t0, t1, ref, extra)
            ref = last if last is not None else ref
            x, P = predict(x, P, t1 - t0, dir_imu, active_target(drive, t0, p))
            if zupt_due(drive, t1, p) and needed(x, P, p.zupt_sigma_m_s):
                x, P = zupt(x, P, p.zupt_sigma_m_s)
        return x, P

    def _predict_sym(
        self, x: Vec4, P: Sym4, dt_s: float, dir_imu: tuple[float, float, int], target: SpeedTarget
    ) -> tuple[Vec4, Sym4]:
        m = motion_terms(x, dt_s, dir_imu, target, self._motion, self._heading_known)
        return m.x, predict_sym(P, m)

    def _predict_arrays(
        self,
        x: FloatArray,
        P: FloatArray,
        dt_s: float,
        dir_imu: tuple[float, float, int],
        target: SpeedTarget,
    ) -> tuple[FloatArray, FloatArray]:
        return ekf_predict(x, P, dt_s, dir_imu, target, self.params, self._heading_known)

    def _moved_back(
        self, now_s: float, x: Vec4 | FloatArray, yaw_now: float | None
    ) -> tuple[float, float] | None:
        """The position at ``now_s`` before the filter time, moved back along the velocity
        (None when ``now_s`` is not earlier, or the heading is unknown)."""
        assert self._t_s is not None
        if not (now_s < self._t_s and self._heading_known and yaw_now is not None):
            return None
        back = (self._t_s - now_s) * float(x[IV])
        psi = yaw_now + float(x[ID])
        return float(x[IX]) - back * math.cos(psi), float(x[IY]) - back * math.sin(psi)
