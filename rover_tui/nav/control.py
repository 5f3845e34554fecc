"""Wheel control for a skid-steer Rover 5: follow a straight leg, turn in place, ramp PWM.

Why it looks the way it does (thesis section 3.3 and 5.3):

- The left and right motors differ: the thesis drove straight with left PWM ~70 and right
  ~50 and kept each side in a band (left 65-75, right 40-60). ``ControlParams`` keeps a base
  and a band per side; steering is a relative change of both bases, so one unit of
  differential changes both wheel *speeds* by the same amount.
- Changing PWM too fast made the rover spin out, so every non-stop command goes through a
  per-side rate limit (``ramp``). Stopping is never rate limited: it is the safe action.
- Driving by yaw alone drifted off the line (5.3). ``LineFollower`` steers towards the leg's
  segment: desired heading = segment heading - atan(k * cross_track), and a slow trim
  integrator learns the left/right motor imbalance so the heading loop has no steady error.
- Stops were 0-4 cm late because a fix was ~0.8 s old. The follower extrapolates the
  estimate to ``t_s`` and stops when the remaining distance is within what the rover still
  rolls (``speed * stop_lag_s``), never drives backwards, and reports an overshoot.
- The IMU yaw is noisy (~1 deg per sample): ``YawFilter`` is an alpha-beta filter on the
  unwrapped yaw, lag-free at constant turn rate, so turns across +-180 deg are continuous.

Everything is a pure function of its inputs and explicit state: time comes in as ``t_s``,
there are no globals, the same inputs give the same outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from rover_tui.errors import ConfigError
from rover_tui.nav.geometry import angle_diff, wrap_angle
from rover_tui.nav.mission import Leg
from rover_tui.nav.types import STOP, Estimate, WheelCommand

YAW_REF_PERIOD_S = 0.02
"""The sample period at which ``yaw_alpha`` / ``yaw_beta`` are given (50 Hz)."""


@dataclass(frozen=True, slots=True)
class ControlParams:
    """Controller tuning. PWM values are signed duty in percent of full scale."""

    left_base_pct: float = 70.0
    """Left PWM that, with ``right_base_pct``, drives straight at ``nominal_speed_m_s``.
    Thesis 3.3: ~70 (motor2/motor4)."""
    right_base_pct: float = 50.0
    """Right PWM for straight driving. Thesis 3.3: ~50 (motor1/motor3)."""
    left_min_pct: float = 65.0
    """Lowest left PWM while driving straight at nominal speed. Thesis 3.3: 65."""
    left_max_pct: float = 75.0
    """Highest left PWM while driving straight at nominal speed. Thesis 3.3: 75."""
    right_min_pct: float = 40.0
    """Lowest right PWM while driving straight at nominal speed. Thesis 3.3: 40."""
    right_max_pct: float = 60.0
    """Highest right PWM while driving straight at nominal speed. Thesis 3.3: 60."""
    nominal_speed_m_s: float = 0.07
    """Ground speed at the base PWM (m/s). Thesis 3.3: 7 cm/s. Other leg speeds scale the
    bases and bands linearly (first-order motor model; calibrate on the rover)."""
    max_pwm_pct: float = 100.0
    """Absolute PWM ceiling after speed scaling."""
    left_rate_pct_s: float = 70.0
    """Largest left PWM change per second (%/s). 70 reaches the base in 1 s; the thesis
    spun out when PWM changed too fast (3.3)."""
    right_rate_pct_s: float = 50.0
    """Largest right PWM change per second (%/s); 50 ramps in step with the left side so
    the rover does not swerve while accelerating."""
    heading_gain_per_rad: float = 2.0
    """Differential (fraction of each side's base) per rad of heading error."""
    trim_gain_per_rad_s: float = 0.5
    """Integral gain: trim (fraction of base) per rad of heading error per second. Learns
    the motor imbalance; kept across legs by the same ``LineFollower``."""
    trim_limit: float = 0.3
    """Largest trim magnitude (fraction of base)."""
    cross_track_gain_per_m: float = 8.0
    """k in desired heading = segment heading - atan(k * cross_track): 1 cm off the line
    asks for ~4.6 deg towards it."""
    max_intercept_rad: float = math.radians(25.0)
    """Largest heading correction towards the line (rad)."""
    stop_lag_s: float = 0.1
    """Motor run-down plus command latency (s): the rover still rolls about
    ``speed * stop_lag_s`` after STOP, so it stops that far before the target. About the
    motor time constant plus half a control cycle; calibrate on the rover."""
    max_extrapolation_s: float = 0.5
    """Longest extrapolation of an old estimate to ``t_s`` (s)."""
    turn_left_pct: float = 70.0
    """Left PWM magnitude when turning in place, far from the target (skid steer: CCW is
    left backwards, right forwards). Default: the straight-driving pair, whose wheel speeds
    match, so the rover turns about its centre."""
    turn_right_pct: float = 50.0
    """Right PWM magnitude when turning in place, far from the target."""
    turn_min_left_pct: float = 50.0
    """Left PWM magnitude at the target (the slowest turn that still moves the rover)."""
    turn_min_right_pct: float = 36.0
    """Right PWM magnitude at the target."""
    turn_slow_rad: float = math.radians(30.0)
    """Within this angle of the target the turn PWM falls linearly to the minimum (rad)..."""
    turn_creep_rad: float = math.radians(12.0)
    """...which it reaches at this angle and holds to the stop (rad). A constant final turn
    rate keeps the yaw filter's rate unbiased, so the predicted run-down is right (while
    decelerating, an alpha-beta filter overestimates the rate and stops short)."""
    turn_aim_rad: float = math.radians(0.5)
    """A turn aims to end within this of the target: it stops on entering it and, judged
    at standstill, nudges again while outside it (rad). Tighter than the tolerance
    because the judged heading itself has ~0.25 deg noise."""
    turn_tolerance_rad: float = math.radians(1.0)
    """The accepted final turn error (rad): after ``turn_max_nudges`` nudges a standstill
    heading within this is done, so a motor that will not creep cannot hunt forever."""
    turn_max_nudges: int = 3
    """Nudges towards the aim before the tolerance is accepted instead."""
    turn_settle_s: float = 0.6
    """Time stopped before a turn is judged (s): the run-down (``standstill_after_s``) plus
    ~0.35 s of standstill yaw averaging (~17 samples at 50 Hz: 0.25 deg noise for 1 deg
    samples). On target then: done; off target: nudge at the minimum PWM."""
    turn_stop_lag_s: float = 0.1
    """Turn run-down (s): stop when the remaining angle is within rate * this (motor time
    constant plus half a control cycle)."""
    nominal_turn_rate_rad_s: float = math.radians(30.0)
    """Typical turn rate, for expected durations and timeouts only (rad/s)."""
    yaw_alpha: float = 0.3
    """Alpha-beta yaw filter position gain per sample at the reference period
    ``YAW_REF_PERIOD_S`` (50 Hz); at another sample period ``dt`` the filter uses
    ``alpha * dt / YAW_REF_PERIOD_S`` (at most 1), the same continuous-time filter, so
    its bandwidth does not depend on the sample rate. With 1 deg noise at 50 Hz the
    filtered yaw has ~0.45 deg noise. The executor feeds it at most 50 Hz
    (``executor._YAW_MIN_SPACING_S``: why)."""
    yaw_beta: float = 0.03
    """Alpha-beta yaw filter rate gain per sample at ``YAW_REF_PERIOD_S``; scaled by
    ``(dt / YAW_REF_PERIOD_S) ** 2`` at another period."""
    yaw_still_samples: int = 50
    """Memory of the standstill yaw average (samples). While the rover stands still the
    rate is known to be zero (a zero-velocity update): the yaw becomes the mean of the
    samples since it stopped (up to this many), unbiased by a lingering rate estimate and
    ~1/sqrt(n) as noisy as one sample."""
    standstill_after_s: float = 0.25
    """The rover counts as standing still this long after its last non-STOP command (s);
    about three motor time constants."""
    yaw_reset_gap_s: float = 0.5
    """A gap longer than this between IMU samples restarts the yaw filter (s)."""

    def __post_init__(self) -> None:
        problems: list[str] = []
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value < 0:
                problems.append(f"{f.name}: expected a finite value >= 0, got {value!r}")
        if problems:
            raise ConfigError(problems[0] if len(problems) == 1 else "; ".join(problems))
        for side in ("left", "right"):
            lo, base, hi = (getattr(self, f"{side}_{k}_pct") for k in ("min", "base", "max"))
            if not 0 < lo <= base <= hi <= self.max_pwm_pct:
                problems.append(
                    f"{side}: expected 0 < min <= base <= max <= max_pwm_pct, "
                    f"got {lo}, {base}, {hi}"
                )
            turn_min, turn = (
                getattr(self, f"turn_min_{side}_pct"),
                getattr(self, f"turn_{side}_pct"),
            )
            if not 0 < turn_min <= turn <= self.max_pwm_pct:
                problems.append(
                    f"turn {side}: expected 0 < min <= turn <= max_pwm_pct, got {turn_min}, {turn}"
                )
        for name in (
            "nominal_speed_m_s",
            "left_rate_pct_s",
            "right_rate_pct_s",
            "nominal_turn_rate_rad_s",
        ):
            if getattr(self, name) <= 0:
                problems.append(f"{name}: must be positive")
        if self.turn_aim_rad > self.turn_tolerance_rad:
            problems.append("turn_aim_rad: must not exceed turn_tolerance_rad")
        if self.turn_creep_rad > self.turn_slow_rad:
            problems.append("turn_creep_rad: must not exceed turn_slow_rad")
        if not 0 < self.yaw_alpha <= 1 or not 0 <= self.yaw_beta < 2 or self.yaw_still_samples < 1:
            problems.append(
                "yaw filter: expected 0 < yaw_alpha <= 1, 0 <= yaw_beta < 2, yaw_still_samples >= 1"
            )
        if problems:
            raise ConfigError("; ".join(problems))


def ramp(
    previous: WheelCommand, desired: WheelCommand, dt_s: float, params: ControlParams
) -> WheelCommand:
    """``desired``, limited to a per-side change of ``rate * dt_s`` from ``previous``.

    STOP passes at once: stopping is the safe action and does not spin the rover out.
    """
    if desired.is_stop:
        return STOP
    dt = max(0.0, dt_s)

    def step(prev: float, want: float, rate: float) -> float:
        limit = rate * dt
        if abs(want - prev) <= limit:
            return want  # exactly, so a ramp ends on the asked value
        return prev + math.copysign(limit, want - prev)

    return WheelCommand(
        step(previous.left_pct, desired.left_pct, params.left_rate_pct_s),
        step(previous.right_pct, desired.right_pct, params.right_rate_pct_s),
    )


# --- Yaw filter -----------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class YawState:
    yaw_rad: float
    """Filtered yaw, unwrapped (continuous across +-180 deg)."""
    rate_rad_s: float
    t_s: float
    raw_unwrapped_rad: float
    """Last measurement, unwrapped: the reference for unwrapping the next one."""
    raw_rad: float
    still_samples: int = 0
    """Samples averaged since the rover came to a standstill (0: moving)."""

    @property
    def yaw_wrapped_rad(self) -> float:
        return wrap_angle(self.yaw_rad)


def yaw_filter_step(
    state: YawState | None, yaw_rad: float, t_s: float, params: ControlParams, still: bool = False
) -> YawState:
    """One alpha-beta step on an IMU yaw sample (pure form of ``YawFilter.update``).

    ``still``: the caller knows the rover stands still (its wheels have been stopped for
    ``standstill_after_s``), so the rate is zero and the yaw is the running mean of the
    samples since the standstill began (at most ``yaw_still_samples`` of them).
    """
    if state is None:
        return YawState(yaw_rad, 0.0, t_s, yaw_rad, yaw_rad)
    if t_s - state.t_s > params.yaw_reset_gap_s or t_s < state.t_s:
        # Restart at the measurement after a gap, on the unwrapped branch nearest the old
        # yaw, so a target held in unwrapped yaw stays meaningful.
        unwrapped = state.yaw_rad + angle_diff(yaw_rad, wrap_angle(state.yaw_rad))
        return YawState(unwrapped, 0.0, t_s, unwrapped, yaw_rad)
    meas = state.raw_unwrapped_rad + angle_diff(yaw_rad, state.raw_rad)
    dt = t_s - state.t_s
    if dt <= 0.0:
        return state
    if still:
        n = min(state.still_samples + 1, params.yaw_still_samples)
        yaw = state.yaw_rad + (meas - state.yaw_rad) / n  # running mean; v = 0
        return YawState(yaw, 0.0, t_s, meas, yaw_rad, n)
    predicted = state.yaw_rad + state.rate_rad_s * dt  # x- = x + v dt
    residual = meas - predicted  # r = z - x-
    k = dt / YAW_REF_PERIOD_S  # gains for this period: the same continuous-time filter
    yaw = predicted + min(1.0, params.yaw_alpha * k) * residual  # x = x- + alpha r
    rate = state.rate_rad_s + params.yaw_beta * k * k / dt * residual  # v += (beta / dt) r
    return YawState(yaw, rate, t_s, meas, yaw_rad)


class YawFilter:
    """Alpha-beta filter on the unwrapped IMU yaw (thesis MTi-3, ~1 deg noise per sample)."""

    def __init__(self, params: ControlParams) -> None:
        self.params = params
        self.state: YawState | None = None

    def update(self, yaw_rad: float, t_s: float, still: bool = False) -> YawState:
        self.state = yaw_filter_step(self.state, yaw_rad, t_s, self.params, still)
        return self.state


# --- Line following -------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class LineDiagnostics:
    cross_track_m: float
    """Signed distance from the leg's line; positive = left of the direction of travel."""
    along_remaining_m: float
    """Distance still to go along the segment; negative = past the target."""
    heading_error_rad: float
    """Desired minus measured heading."""
    desired_heading_rad: float
    along_speed_m_s: float
    trim: float
    """Learned differential (fraction of base); negative = right side stronger."""


@dataclass(frozen=True, slots=True)
class LineOutput:
    command: WheelCommand
    diagnostics: LineDiagnostics
    arrived: bool
    """Stop now: the rover will roll the remaining distance."""
    overshoot_m: float
    """How far past the target the rover already was when it stopped (0 if not)."""


def line_errors(
    leg: Leg,
    estimate: Estimate,
    heading_rad: float,
    t_s: float,
    params: ControlParams,
    trim: float = 0.0,
) -> LineDiagnostics:
    """Where the rover is relative to ``leg``'s segment, with the estimate brought to ``t_s``.

    The estimate is extrapolated by its velocity over its age (at most
    ``max_extrapolation_s``): stopping on an old position was the thesis's 0-4 cm error.
    """
    age = min(max(0.0, t_s - estimate.t_s), params.max_extrapolation_s)
    x = estimate.x_m + estimate.vx_m_s * age
    y = estimate.y_m + estimate.vy_m_s * age
    ux, uy = math.cos(leg.heading_rad), math.sin(leg.heading_rad)
    cross = -(x - leg.start.x_m) * uy + (y - leg.start.y_m) * ux
    remaining = (leg.end.x_m - x) * ux + (leg.end.y_m - y) * uy
    along_speed = estimate.vx_m_s * ux + estimate.vy_m_s * uy
    correction = max(
        -params.max_intercept_rad,
        min(params.max_intercept_rad, math.atan(params.cross_track_gain_per_m * cross)),
    )
    desired = wrap_angle(leg.heading_rad - correction)
    return LineDiagnostics(
        cross, remaining, angle_diff(desired, heading_rad), desired, along_speed, trim
    )


def _band(
    params: ControlParams, speed_m_s: float
) -> tuple[float, float, float, float, float, float]:
    """(left lo, base, hi, right lo, base, hi) at ``speed_m_s``: the thesis bands scaled."""
    s = speed_m_s / params.nominal_speed_m_s
    cap = params.max_pwm_pct

    def side(lo: float, base: float, hi: float) -> tuple[float, float, float]:
        return min(cap, lo * s), min(cap, base * s), min(cap, hi * s)

    return (
        *side(params.left_min_pct, params.left_base_pct, params.left_max_pct),
        *side(params.right_min_pct, params.right_base_pct, params.right_max_pct),
    )


class LineFollower:
    """Follows forward legs; keeps the learned trim from leg to leg."""

    def __init__(self, params: ControlParams, trim: float = 0.0) -> None:
        self.params = params
        self.trim = trim
        self._bands: dict[float, tuple[float, float, float, float, float, float]] = {}

    def update(
        self,
        leg: Leg,
        estimate: Estimate,
        heading_rad: float,
        t_s: float,
        previous: WheelCommand,
        dt_s: float,
    ) -> LineOutput:
        """The command for this cycle. ``previous`` is the command sent last cycle and
        ``dt_s`` the time since: the output is rate limited from it."""
        p = self.params
        diag = line_errors(leg, estimate, heading_rad, t_s, p, self.trim)
        lag_distance = max(0.0, diag.along_speed_m_s) * p.stop_lag_s
        if diag.along_remaining_m <= lag_distance:
            return LineOutput(STOP, diag, True, max(0.0, -diag.along_remaining_m))
        band = self._bands.get(leg.speed_m_s)  # a pure function of (params, speed): memoised
        if band is None:
            band = self._bands[leg.speed_m_s] = _band(p, leg.speed_m_s)
        l_lo, l_base, l_hi, r_lo, r_base, r_hi = band
        differential = p.heading_gain_per_rad * diag.heading_error_rad + self.trim
        # Positive differential turns CCW: slow the left, speed up the right, each by the
        # same fraction of its base so both wheel speeds change alike.
        left_raw = l_base * (1.0 - differential)
        right_raw = r_base * (1.0 + differential)
        left = min(l_hi, max(l_lo, left_raw))
        right = min(r_hi, max(r_lo, right_raw))
        # Integrate unless both sides are already pinned in the direction it would push.
        pinned = (diag.heading_error_rad > 0 and left <= l_lo and right >= r_hi) or (
            diag.heading_error_rad < 0 and left >= l_hi and right <= r_lo
        )
        if not pinned:
            self.trim += p.trim_gain_per_rad_s * diag.heading_error_rad * max(0.0, dt_s)
            self.trim = max(-p.trim_limit, min(p.trim_limit, self.trim))
        command = ramp(previous, WheelCommand(left, right), dt_s, p)
        return LineOutput(command, diag, False, 0.0)


# --- Turning in place -----------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class TurnDiagnostics:
    remaining_rad: float
    """Target minus current heading (signed, not wrapped: 270 deg to go stays 270)."""
    rate_rad_s: float
    settled_s: float
    """Time on target so far."""


@dataclass(frozen=True, slots=True)
class TurnOutput:
    command: WheelCommand
    diagnostics: TurnDiagnostics
    done: bool


class TurnController:
    """Turns in place to ``target_rad`` in the caller's continuous heading frame.

    The caller feeds a heading that does not jump at +-180 deg (the ``YawFilter``'s
    unwrapped yaw, plus a site offset). The turn slows within ``turn_slow_rad``, creeps at
    the minimum PWM within ``turn_creep_rad``, and stops
    early by the predicted run-down (or on entering ``turn_aim_rad``). Once it has been
    stopped for ``turn_settle_s`` it is judged on the standstill heading: within the aim,
    done; otherwise it nudges towards the target at the minimum PWM and stops again. After
    ``turn_max_nudges`` nudges anything within ``turn_tolerance_rad`` is accepted.
    """

    def __init__(self, params: ControlParams, target_rad: float) -> None:
        self.params = params
        self.target_rad = target_rad
        self.nudges = 0
        self._stopped_since: float | None = None
        self._done = False

    @classmethod
    def relative(
        cls, params: ControlParams, heading_now_rad: float, angle_rad: float
    ) -> TurnController:
        """Turn by ``angle_rad`` (CCW positive; 360 deg is a full spin) from now."""
        return cls(params, heading_now_rad + angle_rad)

    @classmethod
    def to_heading(
        cls, params: ControlParams, heading_now_rad: float, target_heading_rad: float
    ) -> TurnController:
        """Turn the short way to an absolute heading."""
        return cls(params, heading_now_rad + angle_diff(target_heading_rad, heading_now_rad))

    @property
    def done(self) -> bool:
        return self._done

    @property
    def stopped_since_s(self) -> float | None:
        """When the turn last stopped to be judged (None while turning or nudging)."""
        return self._stopped_since

    def update(
        self, heading_rad: float, rate_rad_s: float, t_s: float, previous: WheelCommand, dt_s: float
    ) -> TurnOutput:
        p = self.params
        remaining = self.target_rad - heading_rad

        def stopped(settled_s: float) -> TurnOutput:
            return TurnOutput(STOP, TurnDiagnostics(remaining, rate_rad_s, settled_s), self._done)

        if self._done:
            return stopped(0.0)
        if self._stopped_since is not None:
            settled = t_s - self._stopped_since
            if settled < p.turn_settle_s:
                return stopped(settled)
            accept = p.turn_aim_rad if self.nudges < p.turn_max_nudges else p.turn_tolerance_rad
            if abs(remaining) <= accept:
                self._done = True
                return stopped(settled)
            self._stopped_since = None  # at rest but off target: nudge
            self.nudges += 1
        towards = rate_rad_s * remaining > 0
        if abs(remaining) <= p.turn_aim_rad or (
            towards and abs(remaining) <= abs(rate_rad_s) * p.turn_stop_lag_s
        ):
            self._stopped_since = t_s
            return stopped(0.0)
        span = p.turn_slow_rad - p.turn_creep_rad
        frac = min(1.0, max(0.0, (abs(remaining) - p.turn_creep_rad) / span)) if span > 0 else 1.0
        left = p.turn_min_left_pct + (p.turn_left_pct - p.turn_min_left_pct) * frac
        right = p.turn_min_right_pct + (p.turn_right_pct - p.turn_min_right_pct) * frac
        sign = 1.0 if remaining > 0 else -1.0  # CCW: left backwards, right forwards
        desired = WheelCommand(-sign * left, sign * right)
        diag = TurnDiagnostics(remaining, rate_rad_s, 0.0)
        return TurnOutput(ramp(previous, desired, dt_s, p), diag, False)
