"""Synthetic tracking scenarios: ground truth and measurement streams as numbers (pure, seeded).

This module owns a small, deterministic generator of what a rover's sensors would report on
a mission made of forward/turn/wait legs, so that the filters (``kf_thesis``, ``ekf``), their
tests and ``bench/tracking.py`` can all run on the *same* data. It is deliberately independent
of ``rover_tui.sim`` (which speaks device bytes on a virtual clock): here there are no
frames, no ports and no clock, only arrays.

What is modelled
----------------
* Ground truth on a fine grid (``truth_dt_s``, 1 ms): a skid-steer base whose forward speed
  and yaw rate slew towards the commanded value with acceleration limits (the motors do not
  jump), with an optional slow wander of the cruise speed and of the heading while driving
  (the thesis's PWM heading loop oscillates the yaw by a degree or two, section 3.3).
  The UWB antenna is at the turning centre (no lever arm).
* Ranges round-robin over the anchors at ``range_rate_hz`` (113 Hz at PII 5), each the 3-D
  distance ``sqrt(dx**2 + dy**2 + dz**2)`` with ``dz = anchor z - rover antenna height``,
  plus N(0, sigma) noise, an optional constant per-anchor bias and optional NLOS episodes
  (an extra positive bias and extra noise over a time window). Every range carries the time
  it was *taken* (``t_s``) and the time it *arrives* (``arrival_s = t_s + latency``).
* IMU yaw at ``imu_rate_hz`` (100 Hz): the IMU frame's yaw, related to the site heading by
  ``site heading = imu yaw + offset(t)`` with ``offset(t) = imu_yaw_offset_rad +
  imu_drift_rad_s * t`` plus a random-walk drift, measured with N(0, sigma) white noise.
* Wheel commands (signed PWM %) at the leg boundaries: forward, turn-left (CCW, left wheels
  back), turn-right, stop.

Units are SI with the unit in every name; headings are CCW from the site +x axis.
Results are frozen dataclasses whose arrays are read-only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.site import Site
from rover_tui.nav.types import STOP, WheelCommand

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class LegKind(Enum):
    FORWARD = "forward"  # amount: distance in m (negative drives backwards)
    TURN = "turn"  # amount: rotation in rad, positive CCW (turn left), in place
    WAIT = "wait"  # amount: duration in s, wheels stopped


@dataclass(frozen=True, slots=True)
class Leg:
    kind: LegKind
    amount: float  # m for FORWARD, rad for TURN, s for WAIT


def forward(distance_m: float) -> Leg:
    return Leg(LegKind.FORWARD, distance_m)


def turn(angle_rad: float) -> Leg:
    return Leg(LegKind.TURN, angle_rad)


def wait(duration_s: float) -> Leg:
    return Leg(LegKind.WAIT, duration_s)


def square_mission(
    side_m: float = 1.0,
    laps: int = 1,
    turn_rad: float = math.pi / 2.0,
    pause_s: float = 1.0,
    start_wait_s: float = 2.0,
) -> tuple[Leg, ...]:
    """A closed square: wait, then ``4 * laps`` times (forward, wait, turn, wait).

    ``turn_rad`` positive turns left (CCW). The initial wait lets both filters initialise
    on a static rover, as the thesis did (a first fix before moving, section 5.2).
    """
    legs: list[Leg] = [wait(start_wait_s)]
    for _ in range(4 * laps):
        legs += [forward(side_m), wait(pause_s), turn(turn_rad), wait(pause_s)]
    return tuple(legs)


@dataclass(frozen=True, slots=True)
class NlosEpisode:
    """Extra positive bias (and noise) on one anchor's ranges over [start_s, end_s)."""

    anchor_id: int
    start_s: float
    end_s: float
    bias_m: float
    extra_sigma_m: float = 0.0


THESIS_FORWARD = WheelCommand(70.0, 50.0)


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    """Everything the generator can vary; defaults are the project's reference rover."""

    start_x_m: float = -0.5
    """Start position, inside the thesis triangle so the square stays in good geometry."""
    start_y_m: float = 1.0
    start_heading_rad: float = 0.0
    speed_m_s: float = 0.07
    """Cruise speed: the thesis's 7 cm/s (section 3.3)."""
    turn_rate_rad_s: float = math.radians(30.0)
    accel_m_s2: float = 0.5
    """Forward acceleration limit: 0 to 7 cm/s in 0.14 s."""
    yaw_accel_rad_s2: float = math.radians(300.0)
    """Yaw acceleration limit: 0 to 30 deg/s in 0.1 s."""
    forward_cmd: WheelCommand = THESIS_FORWARD
    """PWM while driving forward: thesis section 3.3 (left 65-75, right 40-60)."""
    turn_pct: float = 60.0
    """PWM magnitude per side while turning in place (left back, right forward for CCW)."""
    speed_wander_m_s: float = 0.002
    """Std of a slow (tau 2 s) Gauss-Markov wander of the cruise speed."""
    heading_wander_rad: float = math.radians(0.5)
    """Std of a slow (tau 2 s) Gauss-Markov wander of the heading while driving."""
    wander_tau_s: float = 2.0
    truth_dt_s: float = 0.001
    range_rate_hz: float = 113.0
    """Aggregate round-robin rate over all anchors (P410 at PII 5)."""
    range_sigma_m: float = 0.023
    range_latency_s: float = 0.005
    """Arrival minus measurement time of a range (the RCM's report after the conversation)."""
    range_bias_m: tuple[tuple[int, float], ...] = ()
    """Constant bias per anchor, as (anchor id, bias in m) pairs."""
    nlos: tuple[NlosEpisode, ...] = ()
    imu_rate_hz: float = 100.0
    imu_sigma_rad: float = math.radians(1.0)
    imu_yaw_offset_rad: float = math.radians(4.0)
    """Site heading = IMU yaw + offset (at t = 0)."""
    imu_drift_rad_s: float = math.radians(0.5) / 60.0
    """Constant drift of the offset: 0.5 deg per minute."""
    imu_drift_walk_rad_sqrt_s: float = math.radians(0.02)
    """Random-walk part of the offset drift, per sqrt(s)."""
    imu_latency_s: float = 0.002


@dataclass(frozen=True, slots=True)
class RangeStream:
    t_s: FloatArray  # when each range was taken
    arrival_s: FloatArray  # when it reaches the filter
    anchor_id: IntArray
    range_m: FloatArray  # measured (3-D, with noise, bias, NLOS)
    true_range_m: FloatArray  # exact 3-D distance
    nlos: BoolArray  # inside an NLOS episode


@dataclass(frozen=True, slots=True)
class ImuStream:
    t_s: FloatArray
    arrival_s: FloatArray
    yaw_rad: FloatArray  # measured IMU yaw, wrapped to (-pi, pi]
    true_offset_rad: FloatArray  # site heading - true IMU yaw at that time


@dataclass(frozen=True, slots=True)
class Truth:
    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray  # unwrapped (continuous), site frame
    speed_m_s: FloatArray
    yaw_rate_rad_s: FloatArray

    def pose_at(self, t_s: float | FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Linearly interpolated (x, y, heading) at ``t_s`` (heading unwrapped)."""
        t = np.asarray(t_s, dtype=np.float64)
        return (
            np.interp(t, self.t_s, self.x_m),
            np.interp(t, self.t_s, self.y_m),
            np.interp(t, self.t_s, self.heading_rad),
        )

    def speed_at(self, t_s: float | FloatArray) -> FloatArray:
        return np.interp(np.asarray(t_s, dtype=np.float64), self.t_s, self.speed_m_s)

    def yaw_rate_at(self, t_s: float | FloatArray) -> FloatArray:
        return np.interp(np.asarray(t_s, dtype=np.float64), self.t_s, self.yaw_rate_rad_s)


@dataclass(frozen=True, slots=True)
class Scenario:
    """One seeded run: truth plus every stream a filter consumes."""

    anchors_m: Mapping[int, tuple[float, float, float]]  # id -> (x, y, z) of the anchor
    rover_antenna_height_m: float
    legs: tuple[Leg, ...]
    params: ScenarioParams
    seed: int
    truth: Truth
    ranges: RangeStream
    imu: ImuStream
    wheels: tuple[tuple[float, WheelCommand], ...]  # (t_s of the change, command)
    leg_start_s: tuple[float, ...]
    duration_s: float

    def wheels_at(self, t_s: float) -> WheelCommand:
        """The command in effect at ``t_s``."""
        cmd = STOP
        for t_change, c in self.wheels:
            if t_change <= t_s:
                cmd = c
            else:
                break
        return cmd

    def dz_m(self, anchor_id: int) -> float:
        return self.anchors_m[anchor_id][2] - self.rover_antenna_height_m


_G = TypeVar("_G", bound=np.generic)


def _frozen(a: NDArray[_G]) -> NDArray[_G]:
    out = np.array(a)  # own copy, so freezing never touches a caller's array
    out.flags.writeable = False
    return out


def _check(params: ScenarioParams, legs: Sequence[Leg], site: Site) -> None:
    issues: list[Issue] = []
    positive = (
        "speed_m_s",
        "turn_rate_rad_s",
        "accel_m_s2",
        "yaw_accel_rad_s2",
        "truth_dt_s",
        "range_rate_hz",
        "imu_rate_hz",
        "wander_tau_s",
    )
    for name in positive:
        value = getattr(params, name)
        if not (math.isfinite(value) and value > 0.0):
            issues.append(Issue(f"must be a finite number > 0, got {value!r}", field=name))
    for name in ("range_sigma_m", "imu_sigma_rad", "range_latency_s", "imu_latency_s"):
        value = getattr(params, name)
        if not (math.isfinite(value) and value >= 0.0):
            issues.append(Issue(f"must be a finite number >= 0, got {value!r}", field=name))
    if len(site.anchors) < 1:
        issues.append(Issue("the site has no anchors", field="anchors"))
    ids = {a.id for a in site.anchors}
    for i, leg in enumerate(legs, start=1):
        if not math.isfinite(leg.amount):
            issues.append(Issue(f"amount must be finite, got {leg.amount!r}", step=i))
        if leg.kind is LegKind.WAIT and leg.amount < 0.0:
            issues.append(Issue(f"a wait lasts >= 0 s, got {leg.amount!r}", step=i))
    for ep in params.nlos:
        if ep.anchor_id not in ids:
            issues.append(Issue(f"NLOS episode on unknown anchor {ep.anchor_id}", field="nlos"))
    for anchor_id, _ in params.range_bias_m:
        if anchor_id not in ids:
            issues.append(Issue(f"bias on unknown anchor {anchor_id}", field="range_bias_m"))
    if issues:
        raise ConfigError(issues)


def _leg_duration_s(leg: Leg, params: ScenarioParams) -> float:
    """Commanded duration: amount / rate (the slew makes the start and stop ramps cancel)."""
    if leg.kind is LegKind.FORWARD:
        return abs(leg.amount) / params.speed_m_s
    if leg.kind is LegKind.TURN:
        return abs(leg.amount) / params.turn_rate_rad_s
    return leg.amount


def _leg_command(leg: Leg, params: ScenarioParams) -> WheelCommand:
    if leg.kind is LegKind.FORWARD and leg.amount != 0.0:
        sign = 1.0 if leg.amount > 0.0 else -1.0
        return WheelCommand(sign * params.forward_cmd.left_pct, sign * params.forward_cmd.right_pct)
    if leg.kind is LegKind.TURN and leg.amount != 0.0:
        p = params.turn_pct
        return WheelCommand(-p, p) if leg.amount > 0.0 else WheelCommand(p, -p)
    return STOP


def _gauss_markov(
    rng: np.random.Generator, n: int, dt_s: float, tau_s: float, std: float
) -> FloatArray:
    """A stationary first-order Gauss-Markov sequence with the given std."""
    out = np.zeros(n)
    if std == 0.0 or n == 0:
        return out
    a = math.exp(-dt_s / tau_s)
    w = rng.standard_normal(n) * std * math.sqrt(1.0 - a * a)
    out[0] = rng.standard_normal() * std
    for k in range(1, n):
        out[k] = a * out[k - 1] + w[k]
    return out


def simulate(
    site: Site,
    legs: Iterable[Leg],
    params: ScenarioParams | None = None,
    seed: int = 0,
    tail_s: float = 1.0,
) -> Scenario:
    """Generate truth and measurement streams for ``legs`` on ``site``; pure and seeded.

    ``tail_s`` seconds of standing still are appended after the last leg, so a run always
    ends on a settled rover. Raises ``ConfigError`` listing every bad parameter.
    """
    p = params if params is not None else ScenarioParams()
    legs_t = tuple(legs)
    _check(p, legs_t, site)
    rng = np.random.default_rng(seed)

    # Commands: one per leg, changing at the leg boundaries.
    leg_start: list[float] = []
    t = 0.0
    wheels: list[tuple[float, WheelCommand]] = []
    speed_cmd: list[tuple[float, float, float]] = []  # (t, forward m/s, yaw rate rad/s)
    for leg in legs_t:
        leg_start.append(t)
        cmd = _leg_command(leg, p)
        if not wheels or wheels[-1][1] != cmd:
            wheels.append((t, cmd))
        v = math.copysign(p.speed_m_s, leg.amount) if leg.kind is LegKind.FORWARD else 0.0
        w = math.copysign(p.turn_rate_rad_s, leg.amount) if leg.kind is LegKind.TURN else 0.0
        speed_cmd.append((t, v, w))
        t += _leg_duration_s(leg, p)
    if not wheels or wheels[-1][1] != STOP:
        wheels.append((t, STOP))
    speed_cmd.append((t, 0.0, 0.0))
    duration_s = t + tail_s

    # Truth on the fine grid: slew-limited speed and yaw rate, Euler-integrated at 1 ms.
    dt = p.truth_dt_s
    n = math.floor(duration_s / dt) + 1
    t_grid = np.arange(n, dtype=np.float64) * dt
    cmd_t = np.array([c[0] for c in speed_cmd])
    idx = np.searchsorted(cmd_t, t_grid, side="right") - 1
    v_cmd = np.array([c[1] for c in speed_cmd])[idx]
    w_cmd = np.array([c[2] for c in speed_cmd])[idx]
    speed_wander = _gauss_markov(rng, n, dt, p.wander_tau_s, p.speed_wander_m_s)
    heading_wander = _gauss_markov(rng, n, dt, p.wander_tau_s, p.heading_wander_rad)
    x = np.empty(n)
    y = np.empty(n)
    psi = np.empty(n)
    v_arr = np.empty(n)
    w_arr = np.empty(n)
    xk, yk, pk, vk, wk = p.start_x_m, p.start_y_m, p.start_heading_rad, 0.0, 0.0
    dv_max = p.accel_m_s2 * dt
    dw_max = p.yaw_accel_rad_s2 * dt
    for k in range(n):
        # While driving, the cruise speed wanders a little and a heading loop wobbles the yaw
        # (its rate is the wander's derivative, so the mean heading is the commanded one).
        driving = v_cmd[k] != 0.0
        v_target = v_cmd[k] * (1.0 + speed_wander[k] / p.speed_m_s) if driving else 0.0
        w_target = w_cmd[k]
        if driving and k > 0:
            w_target += (heading_wander[k] - heading_wander[k - 1]) / dt
            wk = w_target  # a heading wobble needs no slew (it is a tiny rate)
        else:
            wk += min(max(w_target - wk, -dw_max), dw_max)
        vk += min(max(v_target - vk, -dv_max), dv_max)
        x[k], y[k], psi[k], v_arr[k], w_arr[k] = xk, yk, pk, vk, wk
        xk += vk * math.cos(pk) * dt
        yk += vk * math.sin(pk) * dt
        pk += wk * dt
    truth = Truth(
        t_s=_frozen(t_grid),
        x_m=_frozen(x),
        y_m=_frozen(y),
        heading_rad=_frozen(psi),
        speed_m_s=_frozen(v_arr),
        yaw_rate_rad_s=_frozen(w_arr),
    )

    # Ranges, round robin.
    anchors = tuple(site.anchors)
    h_rover = site.rover_antenna_height_m
    n_r = math.floor(duration_s * p.range_rate_hz) + 1
    t_r = np.arange(n_r) / p.range_rate_hz
    which = np.arange(n_r) % len(anchors)
    ax = np.array([a.x_m for a in anchors])[which]
    ay = np.array([a.y_m for a in anchors])[which]
    adz = np.array([a.z_m - h_rover for a in anchors])[which]
    ids = np.array([a.id for a in anchors], dtype=np.int64)[which]
    rx, ry, _ = truth.pose_at(t_r)
    true_r = np.sqrt((rx - ax) ** 2 + (ry - ay) ** 2 + adz**2)
    noise = rng.standard_normal(n_r) * p.range_sigma_m
    bias_of = dict(p.range_bias_m)
    bias = np.array([bias_of.get(int(i), 0.0) for i in ids])
    nlos = np.zeros(n_r, dtype=bool)
    for ep in p.nlos:
        hit = (ids == ep.anchor_id) & (t_r >= ep.start_s) & (t_r < ep.end_s)
        nlos |= hit
        bias = bias + np.where(hit, ep.bias_m, 0.0)
        noise = noise + np.where(hit, rng.standard_normal(n_r) * ep.extra_sigma_m, 0.0)
    ranges = RangeStream(
        t_s=_frozen(t_r),
        arrival_s=_frozen(t_r + p.range_latency_s),
        anchor_id=_frozen(ids),
        range_m=_frozen(true_r + bias + noise),
        true_range_m=_frozen(true_r),
        nlos=_frozen(nlos),
    )

    # IMU yaw: site heading = IMU yaw + offset(t).
    n_i = math.floor(duration_s * p.imu_rate_hz) + 1
    t_i = np.arange(n_i) / p.imu_rate_hz
    walk = (
        np.cumsum(rng.standard_normal(n_i))
        * p.imu_drift_walk_rad_sqrt_s
        * math.sqrt(1.0 / p.imu_rate_hz)
    )
    offset = p.imu_yaw_offset_rad + p.imu_drift_rad_s * t_i + walk
    _, _, psi_i = truth.pose_at(t_i)
    yaw = psi_i - offset + rng.standard_normal(n_i) * p.imu_sigma_rad
    imu = ImuStream(
        t_s=_frozen(t_i),
        arrival_s=_frozen(t_i + p.imu_latency_s),
        yaw_rad=_frozen(np.array([wrap_angle(float(a)) for a in yaw])),
        true_offset_rad=_frozen(offset),
    )

    return Scenario(
        anchors_m={a.id: (a.x_m, a.y_m, a.z_m) for a in anchors},
        rover_antenna_height_m=h_rover,
        legs=legs_t,
        params=p,
        seed=seed,
        truth=truth,
        ranges=ranges,
        imu=imu,
        wheels=tuple(wheels),
        leg_start_s=tuple(leg_start),
        duration_s=duration_s,
    )


class EventKind(Enum):
    WHEELS = 0  # first at equal arrival times: a command applies from its time on
    IMU = 1
    RANGE = 2


@dataclass(frozen=True, slots=True)
class SimEvent:
    """One input as a consumer receives it, in arrival order (see ``events``)."""

    arrival_s: float
    kind: EventKind
    t_s: float  # when it was measured (wheels: when commanded)
    anchor_id: int = 0  # RANGE only
    value: float = math.nan  # range_m (RANGE) or yaw_rad (IMU)
    wheels: WheelCommand = STOP  # WHEELS only


def events(scenario: Scenario, until_s: float | None = None) -> tuple[SimEvent, ...]:
    """Every wheel command, IMU sample and range of ``scenario`` merged by arrival time.

    Ties are broken by kind (wheels, then IMU, then ranges) and then by measurement time,
    so a replay is deterministic. ``until_s`` keeps only events arriving up to then.
    """
    out: list[SimEvent] = [SimEvent(t, EventKind.WHEELS, t, wheels=c) for t, c in scenario.wheels]
    imu = scenario.imu
    out += [
        SimEvent(float(a), EventKind.IMU, float(t), value=float(y))
        for a, t, y in zip(imu.arrival_s, imu.t_s, imu.yaw_rad, strict=True)
    ]
    r = scenario.ranges
    out += [
        SimEvent(float(a), EventKind.RANGE, float(t), int(i), float(v))
        for a, t, i, v in zip(r.arrival_s, r.t_s, r.anchor_id, r.range_m, strict=True)
    ]
    out.sort(key=lambda e: (e.arrival_s, e.kind.value, e.t_s))
    if until_s is not None:
        out = [e for e in out if e.arrival_s <= until_s]
    return tuple(out)
