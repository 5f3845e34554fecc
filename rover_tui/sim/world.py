"""The ground truth: a skid-steer Rover 5 on the site floor, on the virtual clock.

This module owns where the rover really is. Devices sample it (``truth_at``), the motor
driver commands it (``set_wheels`` / ``set_motor_pwm``), evaluation reads its trace. It
knows nothing of bytes or ports.

Model (thesis 3.0-3.3)
----------------------
* Four DC motors, numbered as in the thesis: motor1 front-right, motor2 front-left,
  motor3 rear-right, motor4 rear-left. Motor i's steady wheel speed is
  ``u_i = gain_i * pwm_i`` (``motor_gain`` in mm/s per %), or 0 when
  ``|pwm_i| < motor_deadband_pct`` (stiction). Each follows ``u_i`` with a first-order lag
  ``motor_lag_s``: s_i(t) = u_i + (s_i(0) - u_i) exp(-t / T).
* The two motors of a side share a track, so a side moves at their mean speed, times a
  slip factor (1 + N(0, wheel_slip_sigma)) redrawn every ``SLIP_INTERVAL_S`` per side.
* Skid steer: v = (vl + vr) / 2, omega = (vr - vl) / track_eff, where
  track_eff = track_width * (1 + (turn_slip - 1) * f) and f = |ur - ul| / (|ul| + |ur|) is
  the share of turning in the command (1 when turning in place, 0 straight).
* The UWB antenna and the IMU sit on the turning centre (no lever arm).

Integration is piecewise exact: the state is a list of checkpoints, each with its own
constant targets and slip. From a checkpoint the heading and the distance travelled are
closed-form (sums of exponentials); the position uses the chord of the arc, which is exact
once the motors have settled (|s - u| < 1 um/s, then snapped) and good to O(dt^3) during a
transient, when checkpoints are at most ``max_step_s`` apart (20 ms: within ~1 um of a 0.5 ms
integration over 30 s of 10 Hz commands, tests/sim/test_world.py). Checkpoints fall at command
times, slip boundaries and (during transients) every ``max_step_s`` after a checkpoint, so
the trajectory does not depend on how often the world is asked about it. A short history
(``history_s``) lets a device sample the truth at a conversation or sample time that is
already past.
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple

from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.site import Site
from rover_tui.nav.types import Pose2D, WheelCommand
from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.config import SimConfig
from rover_tui.sim.noise import NoiseStream
from rover_tui.sim.trace import TruthSample, TruthTrace

SLIP_INTERVAL_S = 0.1
_new_tuple = tuple.__new__  # NamedTuple construction without its Python-level __new__
_SETTLED_M_S = 1e-6


class TruthState(NamedTuple):
    """The true state at ``t_s`` in the site frame (SI). A NamedTuple: made ~200x a second."""

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float  # wrapped to (-pi, pi]
    speed_m_s: float  # signed forward speed
    yaw_rate_rad_s: float
    vx_m_s: float
    vy_m_s: float
    ax_m_s2: float  # acceleration in the site frame (tangential + centripetal)
    ay_m_s2: float

    @property
    def pose(self) -> Pose2D:
        return Pose2D(self.x_m, self.y_m, self.heading_rad)


class _Checkpoint(NamedTuple):
    t: float
    x: float
    y: float
    th: float  # unwrapped
    ml0: float  # side motor speeds at t (m/s, before slip)
    mr0: float
    ml: float  # side targets (m/s, before slip)
    mr: float
    fl: float  # slip factors
    fr: float
    te: float  # effective track (m)
    settled: bool


class SimWorld:
    """The true rover; see the module docstring for the model."""

    def __init__(
        self,
        site: Site,
        config: SimConfig,
        start: Pose2D,
        clock: VirtualClock,
        *,
        max_step_s: float = 0.02,
        history_s: float = 5.0,
        trace_keep_s: float | None = None,
    ) -> None:
        self.site = site
        self.config = config
        self._clock = clock
        self._lag_s = config.motor_lag_s
        self._gain = tuple(g / 1000.0 for g in config.motor_gain)  # m/s per %
        self._deadband = config.motor_deadband_pct
        self._track_m = config.track_width_mm / 1000.0
        self._turn_slip = config.turn_slip
        self._slip_sigma = config.wheel_slip_sigma
        self._slip = NoiseStream(config.seed, "world.wheel_slip")
        self._max_step_s = max_step_s
        self._history_s = history_s
        self._trace_dt = config.trace_interval_s
        t0 = clock.now_s
        self._t0 = t0
        self._t = t0
        self._pwm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._sides = (0.0, 0.0)  # wheel_command's (left, right), for trace samples
        self._f_turn = 0.0
        self._slip_index = 0
        self._next_slip_s = t0 + SLIP_INTERVAL_S
        fl, fr = self._draw_slip()
        cp = _Checkpoint(t0, start.x_m, start.y_m, start.heading_rad, 0.0, 0.0, 0.0, 0.0,
                         fl, fr, self._track_m, True)
        self._cps: list[_Checkpoint] = [cp]
        self._times: list[float] = [t0]
        self._prune_at = 4096
        self._cp_end = self._end_of(cp)
        self.trace = TruthTrace(keep_s=trace_keep_s)  # None: the whole run, for scoring
        self._grid_k = 0
        self._grid_next = t0
        # advance_to has work (a trace sample or a checkpoint) only from here on
        self._stop_s = min(self._grid_next, self._cp_end)

    # ------------------------------------------------------------------ commands
    @property
    def motor_pwm_pct(self) -> tuple[float, float, float, float]:
        """PWM of motor1..motor4 now in force (signed %)."""
        return self._pwm

    @property
    def wheel_command(self) -> WheelCommand:
        """The command in force as a per-side mean (left = motor2/4, right = motor1/3)."""
        p = self._pwm
        return WheelCommand((p[1] + p[3]) / 2.0, (p[0] + p[2]) / 2.0)

    def set_wheels(self, cmd: WheelCommand) -> None:
        """Apply a per-side command at the clock's now: left drives motor2/4, right 1/3."""
        self.set_motor_pwm(cmd.right_pct, cmd.left_pct, cmd.right_pct, cmd.left_pct)

    def set_motor_pwm(self, m1: float, m2: float, m3: float, m4: float) -> None:
        """Apply per-motor signed PWM (%) at the clock's now (or the world's time if later)."""
        now = max(self._clock.now_s, self._t)
        self.advance_to(now)
        pwm = (max(-100.0, min(100.0, float(m1))), max(-100.0, min(100.0, float(m2))),
               max(-100.0, min(100.0, float(m3))), max(-100.0, min(100.0, float(m4))))
        if pwm == self._pwm:
            return
        self._pwm = pwm
        self._sides = ((pwm[1] + pwm[3]) / 2.0, (pwm[0] + pwm[2]) / 2.0)
        u = [g * p if abs(p) >= self._deadband else 0.0 for g, p in zip(self._gain, pwm)]
        ml, mr = (u[1] + u[3]) / 2.0, (u[0] + u[2]) / 2.0
        total = abs(ml) + abs(mr)
        if total > 0.0:
            self._f_turn = abs(mr - ml) / total
        te = self._track_m * (1.0 + (self._turn_slip - 1.0) * self._f_turn)
        self._push(self._state_of(self._cps[-1], now, ml, mr, None, te))
        self.trace.append(self._sample(now))

    # ------------------------------------------------------------------ time
    @property
    def now_s(self) -> float:
        """How far the world has been integrated (>= every time it was asked about)."""
        return self._t

    def advance_to(self, t_s: float) -> None:
        """Integrate up to ``t_s``; earlier times are a no-op (the world never rewinds)."""
        if t_s <= self._t:
            return
        if t_s < self._stop_s:  # the usual step: no trace sample, no checkpoint on the way
            self._t = t_s
            return
        while True:
            end = self._cp_end
            upto = min(t_s, end)
            while self._grid_next <= upto:
                self.trace.append(self._sample(self._grid_next))
                self._grid_k += 1
                self._grid_next = self._t0 + self._grid_k * self._trace_dt
            if end > t_s:
                break
            self._roll(end)
        self._t = t_s
        self._stop_s = min(self._grid_next, self._cp_end)

    # ------------------------------------------------------------------ truth
    def truth_at(self, t_s: float) -> TruthState:
        """The true state at ``t_s`` (advancing if it is ahead; within ``history_s`` behind)."""
        if t_s > self._t:
            self.advance_to(t_s)
        times = self._times
        if t_s >= times[-1]:  # the usual case: within the latest checkpoint
            cp = self._cps[-1]
        else:
            i = bisect.bisect_right(times, t_s) - 1
            if i < 0:
                raise ValueError(
                    f"truth at {t_s:.6f} s is older than the world's history (from "
                    f"{times[0]:.6f} s; history_s={self._history_s})"
                )
            cp = self._cps[i]
        # The motion from the checkpoint (closed form, see the module docstring) and the
        # chord, inline: this runs for every IMU sample. _pose_from has the same arithmetic.
        t0, x0, y0, th0, ml0, mr0, ml, mr, fl, fr, te, settled = cp
        tau = t_s - t0
        if settled:
            vl, vr = fl * ml, fr * mr
            v, w = (vl + vr) / 2.0, (vr - vl) / te
            dist, dth, a_t = v * tau, w * tau, 0.0
        else:
            lag = self._lag_s
            e = math.exp(-tau / lag)
            g = lag * (1.0 - e)
            ul, ur = fl * ml, fr * mr
            vl0, vr0 = fl * ml0, fr * mr0
            u, v0 = (ul + ur) / 2.0, (vl0 + vr0) / 2.0
            w_inf, w0 = (ur - ul) / te, (vr0 - vl0) / te
            dist, dth = u * tau + (v0 - u) * g, w_inf * tau + (w0 - w_inf) * g
            v, w, a_t = u + (v0 - u) * e, w_inf + (w0 - w_inf) * e, -(v0 - u) * e / lag
        half = 0.5 * dth
        k = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
        c = th0 + half
        x, y, th = x0 + dist * k * math.cos(c), y0 + dist * k * math.sin(c), th0 + dth
        c, s = math.cos(th), math.sin(th)
        a_n = v * w
        h = th if -math.pi < th <= math.pi else wrap_angle(th)
        return _new_tuple(TruthState, (t_s, x, y, h, v, w, v * c, v * s, a_t * c - a_n * s,
                                       a_t * s + a_n * c))

    def position_at(self, t_s: float) -> tuple[float, float]:
        """The true (x, y) at ``t_s``: ``truth_at`` without the rest, for ranging."""
        if t_s > self._t:
            self.advance_to(t_s)
        times = self._times
        if t_s >= times[-1]:
            cp = self._cps[-1]
        else:
            i = bisect.bisect_right(times, t_s) - 1
            if i < 0:
                self.truth_at(t_s)  # raises with the full message
            cp = self._cps[i]
        x, y, _ = self._pose_from(cp, t_s)
        return x, y

    def state_at_now(self) -> TruthState:
        return self.truth_at(max(self._clock.now_s, self._t))

    def pose_at_now(self) -> Pose2D:
        """The true pose at the clock's now."""
        return self.state_at_now().pose

    @property
    def heading_rad(self) -> float:
        return self.state_at_now().heading_rad

    @property
    def velocity_m_s(self) -> tuple[float, float]:
        s = self.state_at_now()
        return (s.vx_m_s, s.vy_m_s)

    @property
    def acceleration_m_s2(self) -> tuple[float, float]:
        s = self.state_at_now()
        return (s.ax_m_s2, s.ay_m_s2)

    # ------------------------------------------------------------------ internals
    def _draw_slip(self) -> tuple[float, float]:
        if self._slip_sigma == 0.0:
            return 1.0, 1.0
        s = self._slip_sigma
        return 1.0 + s * self._slip.normal(), 1.0 + s * self._slip.normal()

    def _end_of(self, cp: _Checkpoint) -> float:
        end = self._next_slip_s
        if not cp.settled and cp.t + self._max_step_s < end:
            end = cp.t + self._max_step_s
        return end

    def _roll(self, t: float) -> None:
        """Start the next checkpoint at ``t`` (a slip boundary or a transient step)."""
        cp = self._cps[-1]
        slip: tuple[float, float] | None = None
        if t >= self._next_slip_s:
            slip = self._draw_slip()
            self._slip_index += 1
            self._next_slip_s = self._t0 + (self._slip_index + 1) * SLIP_INTERVAL_S
        self._push(self._state_of(cp, t, cp.ml, cp.mr, slip, cp.te))

    def _state_of(self, cp: _Checkpoint, t: float, ml: float, mr: float,
                  slip: tuple[float, float] | None, te: float) -> _Checkpoint:
        """A checkpoint at ``t`` continuing ``cp``, with new targets / slip / track."""
        x, y, th = self._pose_from(cp, t)
        if cp.settled:
            sl, sr = cp.ml, cp.mr
        else:
            e = math.exp(-(t - cp.t) / self._lag_s)
            sl = cp.ml + (cp.ml0 - cp.ml) * e
            sr = cp.mr + (cp.mr0 - cp.mr) * e
        settled = abs(sl - ml) < _SETTLED_M_S and abs(sr - mr) < _SETTLED_M_S
        if settled:
            sl, sr = ml, mr
        fl, fr = slip if slip is not None else (cp.fl, cp.fr)
        return _new_tuple(_Checkpoint, (t, x, y, th, sl, sr, ml, mr, fl, fr, te, settled))

    def _push(self, cp: _Checkpoint) -> None:
        self._cps.append(cp)
        self._times.append(cp.t)
        self._cp_end = self._end_of(cp)
        self._stop_s = min(self._grid_next, self._cp_end)
        if len(self._cps) > self._prune_at:
            cut = bisect.bisect_left(self._times, self._t - self._history_s) - 1
            if cut > 0:
                del self._cps[:cut]
                del self._times[:cut]
            self._prune_at = len(self._cps) + 4096

    def _pose_from(self, cp: _Checkpoint, t: float) -> tuple[float, float, float]:
        """(x, y, unwrapped heading) at ``t`` from checkpoint ``cp``: the distance and the
        turned angle in closed form, then the chord. truth_at repeats this arithmetic."""
        t0, x0, y0, th0, ml0, mr0, ml, mr, fl, fr, te, settled = cp
        tau = t - t0
        if settled:
            vl, vr = fl * ml, fr * mr
            dist, dth = (vl + vr) / 2.0 * tau, (vr - vl) / te * tau
        else:
            lag = self._lag_s
            e = math.exp(-tau / lag)
            g = lag * (1.0 - e)
            ul, ur = fl * ml, fr * mr
            vl0, vr0 = fl * ml0, fr * mr0
            u, v0 = (ul + ur) / 2.0, (vl0 + vr0) / 2.0
            w_inf, w0 = (ur - ul) / te, (vr0 - vl0) / te
            dist, dth = u * tau + (v0 - u) * g, w_inf * tau + (w0 - w_inf) * g
        half = 0.5 * dth
        k = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
        c = th0 + half
        return x0 + dist * k * math.cos(c), y0 + dist * k * math.sin(c), th0 + dth

    def _sample(self, t: float) -> TruthSample:
        i = bisect.bisect_right(self._times, t) - 1
        x, y, th = self._pose_from(self._cps[i], t)
        left, right = self._sides
        return TruthSample(t, x, y, wrap_angle(th), left, right)
