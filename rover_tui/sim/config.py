"""Simulation settings: the frozen ``SimConfig``, its validation and its YAML file form.

This module owns every knob of the simulated world and devices, with the unit in each
name and a thesis-realistic default, so a run is described by one small file
(``sim-configs/*.yaml``) plus a seed. Problems are reported all at once as a
``ConfigError`` whose issues carry file, line and field (the site file's convention).

File form: the field names below as top-level keys, e.g.::

    seed: 7
    range_sigma_mm: 23
    range_bias_mm: {101: 40, 106: -15}
    nlos: [{anchor: 106, bias_mm: 300, from_s: 20, to_s: 35}]
    motor_gain: [1.4, 1.0, 1.4, 1.0]
    faults: [{device: imu, unplug_at_s: 30, replug_at_s: 32}]
    start: {x_cm: 0, y_cm: 100, heading_deg: 90}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Literal

from rover_tui.errors import ConfigError, Issue
from rover_tui.link.rcm.constants import PII_CONVERSATION_S
from rover_tui.nav.mission.plan import bounds_text
from rover_tui.nav.site import Site
from rover_tui.nav.types import Pose2D
from rover_tui.yaml_walk import read_text

PII_MAX_RANGE_M: dict[int, float] = {4: 35, 5: 60, 6: 88, 7: 125, 8: 177, 9: 250, 10: 354}
RCM_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)  # §1.1
IMU_BAUDS = (4800, 9600, 14400, 19200, 28800, 38400, 57600, 76800, 115200, 230400, 460800,
             921600)  # §2.2 baud ids  # fmt: skip
IMU_MAX_RATE_HZ = 100  # MTi-3 output rates are divisors of 100 Hz
DEVICES = ("rcm", "imu")


@dataclass(frozen=True, slots=True)
class NlosEpisode:
    """A time window in which one anchor is out of line of sight."""

    anchor: int
    """Anchor id whose ranges are affected."""
    bias_mm: float
    """Extra positive range bias during the episode (mm); the path around is longer."""
    from_s: float
    """Start of the episode on the simulation clock (s), inclusive."""
    to_s: float
    """End of the episode (s), exclusive."""
    sigma_mm: float = 60.0
    """PRM noise and reported PRM error during the episode (mm); LOS uses range_sigma_mm."""


@dataclass(frozen=True, slots=True)
class Fault:
    """Unplug a device's cable at ``unplug_at_s`` and plug it back at ``replug_at_s``."""

    device: Literal["rcm", "imu"]
    unplug_at_s: float
    replug_at_s: float | None = None  # None: stays unplugged


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Everything the simulated world and devices need besides the site and start pose."""

    seed: int = 0
    """Seed of every noise source (one numpy Generator per source). Same seed, same bytes."""
    start: Pose2D | None = None
    """Start pose when the caller gives none (file: {x_cm, y_cm, heading_deg});
    None: (0, 1 m) facing +y (90 deg), inside the default site's triangle."""
    trace_interval_s: float = 0.05
    """Truth trace grid (s); samples are also taken at every wheel command."""
    # --- P410 RCM (protocols §1, thesis 2.6)
    pii: int = 5
    """The simulated RCM's power-on pulse integration index 4..10, which sets the
    conversation time (PII 5: 8.5 ms, thesis fig. 2.6.5; PII 7: 20 ms; PII 9: 67 ms). The
    runner sets its own (``ranging.pii`` of the rover config) when it configures the RCM, as
    on hardware; so this matters only to a client that does not. The thesis settled on 5."""
    rcm_baud: int = 115200
    """RCM UART baud (§1.1 default 115200); a 58-byte RANGE_INFO takes 5 ms at 115200."""
    range_sigma_mm: float = 23.0
    """PRM noise, 1 sigma (mm): the P410's LOS precision, 2.3 cm (thesis 2.6.1 item 1)."""
    range_bias_mm: tuple[tuple[int, float], ...] = ()
    """Per-anchor constant range bias, measured minus true (mm); file: {anchor id: mm}."""
    range_dropout: float = 0.01
    """Probability that a conversation gets no response: RANGE_INFO status 1 (timeout)."""
    nlos: tuple[NlosEpisode, ...] = ()
    """NLOS episodes: positive bias, larger error estimates, LED flag 0x10 instead of 0x08."""
    anchors_in_range: tuple[int, ...] | None = None
    """Anchors that answer; others time out (status 1). None: every anchor of the site."""
    # --- Xsens MTi-3 (protocols §2, thesis 3.2.3)
    imu_rate_hz: int = 100
    """Rate of the simulated MTi's factory output (quaternion + packet counter), a divisor
    of 100 Hz. The runner configures its own output and rate (``devices.imu.rate_hz``), as
    on hardware; so this matters only to a client that does not."""
    imu_baud: int = 115200
    """MTi UART baud (§2.1 default 115200; the thesis ran 19200 at 20 Hz)."""
    yaw_sigma_deg: float = 1.0
    """White noise on each yaw sample (deg), ~ the MTi-3's 1-2 deg yaw accuracy (3.2.3)."""
    yaw_drift_deg_per_min: float = 0.1
    """Slow yaw drift since power-up (deg/min), after Active Heading Stabilization."""
    yaw_offset_deg: float = 0.0
    """IMU yaw = site heading - this + drift + noise: the IMU's yaw reference is not the
    site's +x axis (the VRU profile has no magnetic north)."""
    roll_pitch_sigma_deg: float = 0.2
    """White noise on roll and pitch (deg); the floor is level."""
    imu_filter_settle_s: float = 0.0
    """After power-up the MTi reports its orientation filter not valid (status word bit 1
    clear, self-test bit 0 set) for this long (s); the runner does not use such yaw."""
    gyro_sigma_rad_s: float = 0.003
    """Rate-of-turn noise per axis (rad/s)."""
    acc_sigma_m_s2: float = 0.02
    """Acceleration and free-acceleration noise per axis (m/s^2)."""
    # --- Rover 5 chassis (thesis 3.0-3.3)
    motor_gain: tuple[float, float, float, float] = (1.4, 1.0, 1.4, 1.0)
    """Wheel speed per % PWM (mm/s per %) of motor1 front-right, motor2 front-left,
    motor3 rear-right, motor4 rear-left (thesis 3.3 numbering). The right side is stronger:
    left 70 % and right 50 % both give 70 mm/s, the thesis's straight line at ~7 cm/s."""
    motor_lag_s: float = 0.1
    """First-order time constant of every motor (s)."""
    motor_deadband_pct: float = 10.0
    """|PWM| below this (%) does not overcome stiction: the motor stays still."""
    track_width_mm: float = 190.0
    """Distance between the left and right wheel contact lines (mm)."""
    turn_slip: float = 1.5
    """Skid-steer slip when turning in place: the effective track is track_width * this
    (1 = no slip); it blends linearly to 1 for straight driving."""
    wheel_slip_sigma: float = 0.01
    """Wheel slip: each side's ground speed is scaled by (1 + N(0, this)), redrawn every
    0.1 s (fraction)."""
    # --- Fault injection
    faults: tuple[Fault, ...] = ()
    """Cable pulls: the port raises SerialException and the device loses power."""

    def __post_init__(self) -> None:
        problems = config_problems(self)
        if problems:
            raise ConfigError([Issue(msg, field=name) for name, msg in problems])

    def bias_mm(self, anchor_id: int) -> float:
        """The configured constant bias of one anchor (0 when none)."""
        for aid, bias in self.range_bias_mm:
            if aid == anchor_id:
                return bias
        return 0.0

    @property
    def conversation_s(self) -> float:
        """Conversation time at the configured PII (s)."""
        return PII_CONVERSATION_S[self.pii]

    @property
    def start_pose(self) -> Pose2D:
        """``start`` or the default start pose."""
        return self.start if self.start is not None else Pose2D(0.0, 1.0, math.pi / 2)


FIELD_NAMES = tuple(f.name for f in fields(SimConfig))


def _range(name: str, v: float, lo: float, hi: float, unit: str = "") -> list[tuple[str, str]]:
    if not (math.isfinite(v) and lo <= v <= hi):
        return [(name, f"expected {lo:g}..{hi:g}{unit}; got {v!r}")]
    return []


def config_problems(c: SimConfig) -> list[tuple[str, str]]:
    """Every out-of-range value as (field, message); empty when the config is usable."""
    p: list[tuple[str, str]] = []
    if not 0 <= c.seed < 2**63:
        p.append(("seed", f"expected 0..2^63-1; got {c.seed}"))
    if c.pii not in PII_CONVERSATION_S:
        p.append(("pii", f"expected 4..10 (protocols §1.7); got {c.pii}"))
    if c.rcm_baud not in RCM_BAUDS:
        bauds = ", ".join(map(str, RCM_BAUDS))
        p.append(("rcm_baud", f"expected one of {bauds}; got {c.rcm_baud}"))
    if c.imu_baud not in IMU_BAUDS:
        bauds = ", ".join(map(str, IMU_BAUDS))
        p.append(("imu_baud", f"expected one of {bauds}; got {c.imu_baud}"))
    if not (1 <= c.imu_rate_hz <= IMU_MAX_RATE_HZ and IMU_MAX_RATE_HZ % c.imu_rate_hz == 0):
        p.append(("imu_rate_hz", f"expected a divisor of 100 Hz; got {c.imu_rate_hz}"))
    p += _range("trace_interval_s", c.trace_interval_s, 0.001, 10.0, " s")
    p += _range("range_sigma_mm", c.range_sigma_mm, 0.0, 1000.0, " mm")
    p += _range("range_dropout", c.range_dropout, 0.0, 0.99)
    ids = [a for a, _ in c.range_bias_mm]
    if len(set(ids)) != len(ids):
        p.append(("range_bias_mm", f"an anchor is listed twice: {ids}"))
    for aid, bias in c.range_bias_mm:
        p += _range(f"range_bias_mm.{aid}", bias, -2000.0, 2000.0, " mm")
    heard = list(c.anchors_in_range or ())
    if len(set(heard)) != len(heard):
        p.append(("anchors_in_range", f"an anchor is listed twice: {heard}"))
    for i, e in enumerate(c.nlos):
        p += _range(f"nlos[{i}].bias_mm", e.bias_mm, 0.0, 5000.0, " mm")
        p += _range(f"nlos[{i}].sigma_mm", e.sigma_mm, 0.0, 2000.0, " mm")
        if not (math.isfinite(e.from_s) and math.isfinite(e.to_s) and 0 <= e.from_s < e.to_s):
            p.append((f"nlos[{i}]", f"expected 0 <= from_s < to_s; got {e.from_s}, {e.to_s}"))
    for name in ("yaw_sigma_deg", "roll_pitch_sigma_deg"):
        p += _range(name, getattr(c, name), 0.0, 30.0, " deg")
    p += _range("yaw_drift_deg_per_min", c.yaw_drift_deg_per_min, -60.0, 60.0, " deg/min")
    p += _range("yaw_offset_deg", c.yaw_offset_deg, -360.0, 360.0, " deg")
    p += _range("imu_filter_settle_s", c.imu_filter_settle_s, 0.0, 3600.0, " s")
    p += _range("gyro_sigma_rad_s", c.gyro_sigma_rad_s, 0.0, 1.0, " rad/s")
    p += _range("acc_sigma_m_s2", c.acc_sigma_m_s2, 0.0, 10.0, " m/s^2")
    if len(c.motor_gain) != 4:
        p.append(("motor_gain", f"expected 4 gains (motor1..motor4); got {len(c.motor_gain)}"))
    for i, g in enumerate(c.motor_gain):
        p += _range(f"motor_gain[{i}]", g, 0.01, 20.0, " mm/s per %")
    p += _range("motor_lag_s", c.motor_lag_s, 0.001, 5.0, " s")
    p += _range("motor_deadband_pct", c.motor_deadband_pct, 0.0, 100.0, " %")
    p += _range("track_width_mm", c.track_width_mm, 50.0, 1000.0, " mm")
    p += _range("turn_slip", c.turn_slip, 1.0, 5.0)
    p += _range("wheel_slip_sigma", c.wheel_slip_sigma, 0.0, 0.5)
    p += _fault_problems(c.faults)
    return p


def _fault_problems(faults: tuple[Fault, ...]) -> list[tuple[str, str]]:
    p: list[tuple[str, str]] = []
    last_end: dict[str, float] = {}
    for i, f in enumerate(faults):
        name = f"faults[{i}]"
        if f.device not in DEVICES:
            p.append((f"{name}.device", f"expected rcm or imu; got {f.device!r}"))
            continue
        end = math.inf if f.replug_at_s is None else f.replug_at_s
        if not (math.isfinite(f.unplug_at_s) and f.unplug_at_s >= 0 and end > f.unplug_at_s):
            p.append((name, (f"expected 0 <= unplug_at_s < replug_at_s; got {f.unplug_at_s}, "
                            f"{f.replug_at_s}")))
            continue
        if f.unplug_at_s < last_end.get(f.device, -math.inf):
            p.append((name, f"overlaps an earlier {f.device} fault: list faults in time order"))
        last_end[f.device] = end
    return p


def site_problems(c: SimConfig, site: Site) -> list[tuple[str, str]]:
    """Anchor ids the config names that the site does not have, and a start off the site."""
    known = set(site.anchor_ids)
    p: list[tuple[str, str]] = []
    if c.start is not None and not site.contains(c.start.x_m, c.start.y_m):
        p.append(("start", start_outside_message(c.start.x_m, c.start.y_m, site)))
    for aid, _ in c.range_bias_mm:
        if aid not in known:
            p.append((f"range_bias_mm.{aid}", f"anchor {aid} is not on site '{site.name}'"))
    for i, e in enumerate(c.nlos):
        if e.anchor not in known:
            p.append((f"nlos[{i}].anchor", f"anchor {e.anchor} is not on site '{site.name}'"))
    for aid in c.anchors_in_range or ():
        if aid not in known:
            p.append(("anchors_in_range", f"anchor {aid} is not on site '{site.name}'"))
    return p


def start_outside_message(x_m: float, y_m: float, site: Site) -> str:
    """Why a simulated rover cannot start at (x, y): off the site's floor."""
    return (f"({x_m * 100:.1f}, {y_m * 100:.1f}) cm is outside site '{site.name}'; "
            f"{bounds_text(site.boundary_m)}")


def check_against_site(c: SimConfig, site: Site) -> None:
    """Raise ConfigError when the config names anchors the site does not have."""
    problems = site_problems(c, site)
    if problems:
        raise ConfigError([Issue(msg, field=name) for name, msg in problems])


def parse_sim_config(text: str, filename: str = "<string>", site: Site | None = None) -> SimConfig:
    """Parse a sim config file's text; with ``site``, anchor ids are checked against it."""
    from rover_tui.sim.config_yaml import parse  # the YAML walker; kept out of this module

    return parse(text, filename, site)


def load_sim_config(path: str | Path, site: Site | None = None) -> SimConfig:
    """Read and parse a sim config file; an unreadable or non-UTF-8 file is a ConfigError
    too (the decode error names the byte offset), as for rover configs and missions."""
    return parse_sim_config(read_text(path, "sim config"), str(path), site)
