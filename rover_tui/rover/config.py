"""The rover config file: devices, link, ranging, filter, control, safety, motors, log.

This module owns the one place where a person's YAML becomes the runner's frozen
``RoverConfig``. Every problem is reported at once as a ``ConfigError`` whose issues carry
file, line and dotted field (``devices.rcm.baud``). Relative paths (site, key file, log,
sysfs root) are resolved against the config file's folder. Parameter overrides for the
nav core (``filter.params``, ``control``, ``executor``) are checked by building the nav
core's own dataclasses, so their limits live in one place.

Example (``configs/beaglebone.yaml`` has every key with a comment)::

    rover_id: 3
    site: ../sites/default.yaml
    devices:
      rcm:  {url: /dev/ttyO1, baud: 115200}                 # UART1 (thesis 5.1.2)
      imu:  {url: /dev/ttyO4, baud: 115200, rate_hz: 100}   # UART4
      xbee: {url: /dev/ttyO5, baud: 115200, mode: transparent}   # UART5
    link: {key_file: dev-link.key, telemetry_hz: 10, ranges_hz: 5}
    ranging: {policy: default, pii: 5, schedule: tick}          # or reply: ~66 ranges/s
    filter: {kind: ekf, engine: float, params: {gate_probability: 0.999}}
    safety: {watchdog_s: 0.2, on_link_lost: continue}
    motors: {driver: sysfs, sysfs_root: /, period_ns: 50000}
    log: {path: /var/lib/rover-runner/run.jsonl}
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rover_tui.errors import ConfigError, Issue
from rover_tui.link.xbee import FrameFamily
from rover_tui.nav.control import ControlParams
from rover_tui.nav.ekf import ENGINES, EkfParams
from rover_tui.nav.executor import ExecutorParams
from rover_tui.nav.ranging import POLICIES
from rover_tui.rover.yaml_walk import Reader, section
from rover_tui.yaml_walk import Walker, read_text

FILTER_KINDS = ("ekf", "thesis")
XBEE_MODES = {"transparent": 0, "api1": 1, "api2": 2}
LINK_LOST_ACTIONS = ("continue", "pause")
RANGING_SCHEDULES = ("tick", "reply")
MOTOR_DRIVERS = ("sysfs", "none")
ANTENNA_MODES = (0, 1, 2, 3, 0x80, 0x81, 0x82, 0x83)
PII_VALUES = tuple(range(4, 11))
BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


@dataclass(frozen=True, slots=True)
class PortConfig:
    """A serial device: a pyserial URL (``/dev/ttyO1``, a pty path, ``socket://h:p``)."""

    url: str
    baud: int = 115200


@dataclass(frozen=True, slots=True)
class ImuConfig:
    url: str
    baud: int = 115200
    rate_hz: int = 100
    """Euler angle output rate (a divisor of 100 Hz on an MTi-3)."""


@dataclass(frozen=True, slots=True)
class XbeeConfig:
    url: str
    baud: int = 115200
    mode: str = "transparent"
    """transparent (AP=0), api1 (AP=1) or api2 (AP=2, escaped)."""
    family: FrameFamily = FrameFamily.IEEE802154_16
    """API frames used for data: 802.15.4-16, 802.15.4-64 or zigbee."""
    dest_addr: int = 0
    """The operator radio's address (API mode)."""

    @property
    def api_mode(self) -> int:
        return XBEE_MODES[self.mode]


@dataclass(frozen=True, slots=True)
class LinkConfig:
    key_file: Path | None = None
    """Hex key file (``openssl rand -hex 32``), readable by the runner only."""
    rover_id: int = 3
    telemetry_hz: float = 10.0
    """Telemetry frames per second (``link.telemetry_hz`` at run time; 0 stops them). Sent
    at control ticks; set faster than ``control_hz`` the loop ticks that often for it
    (CPU: see README, Benchmarks)."""
    ranges_hz: float = 5.0
    """RangeBatch frames per second, two anchors each, round-robin (``link.ranges_hz``)."""
    budget_bytes_s: float | None = None
    """Rover -> host radio budget; None: 60 % of the XBee UART's byte rate (baud / 10)."""


@dataclass(frozen=True, slots=True)
class RangingConfig:
    policy: str | None = None
    """A ``nav.ranging.POLICIES`` name; None: "default" (EKF) or "thesis" (thesis filter)."""
    pii: int = 5
    antenna_mode: int = 0
    request_timeout_s: float = 0.1
    """A RANGE_INFO not seen this long after its request is given up (a lost reply). With
    ``schedule: tick`` the reply is read at the next tick, so the runner uses at least
    1.5 control periods (0.15 s at 10 Hz)."""
    check_node_id: bool = True
    """Bring-up fails when the radio's node id is not the site's rover radio id."""
    schedule: str = "tick"
    """When the next range request goes out (``rover.rcm_session``): ``tick``, once per
    control tick (``control_hz`` ranges/s while cruising, up to 50/s in the executor's fine
    ticks near stops and turns; the loop wakes once per tick), or
    ``reply``, as soon as a RANGE_INFO is in (the radio's full rate, ~66/s at PII 5; one
    more wake-up per range). See configs/beaglebone.yaml for the CPU cost of each."""


@dataclass(frozen=True, slots=True)
class FilterConfig:
    kind: str = "ekf"
    params: tuple[tuple[str, float], ...] = ()
    """``EkfParams`` field overrides (kind ekf only)."""
    engine: str = "float"
    """How the EKF does its algebra (``nav.ekf.ENGINES``; the same filter, runs agree to 1e-9):
    ``float`` (plain Python floats, 8.8 us median per update in bench/tracking.py) or
    ``filterpy`` (filterpy's ``ExtendedKalmanFilter`` on numpy arrays, several times
    slower, and ~1 s more start-up:
    filterpy imports scipy)."""


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    watchdog_s: float = 0.2
    """No motor update for this long: motors off (a thread on hardware)."""
    on_link_lost: str = "continue"
    """continue: carry on; pause: PAUSE a running mission when the host link is lost."""


@dataclass(frozen=True, slots=True)
class MotorChannelConfig:
    """One motor's sysfs PWM channel and direction GPIO (layout: ``rover.motors``)."""

    name: str
    pwm_chip: int
    pwm_index: int
    dir_gpio: int
    invert: bool = False
    """True when this motor is mounted so that GPIO value 1 drives it backwards."""


# motor1 front-right, motor2 front-left, motor3 rear-right, motor4 rear-left (thesis 3.3):
# left side = motors 2 and 4, right side = 1 and 3. Same defaults as sim.sysfs.
DEFAULT_MOTOR_CHANNELS = (
    MotorChannelConfig("motor1", 4, 0, 66),
    MotorChannelConfig("motor2", 4, 1, 67),
    MotorChannelConfig("motor3", 7, 0, 69),
    MotorChannelConfig("motor4", 7, 1, 68),
)


@dataclass(frozen=True, slots=True)
class MotorsConfig:
    driver: str = "sysfs"
    sysfs_root: Path = Path("/")
    period_ns: int = 50_000
    channels: tuple[MotorChannelConfig, ...] = DEFAULT_MOTOR_CHANNELS


@dataclass(frozen=True, slots=True)
class LogConfig:
    path: Path | None = None
    """JSON-lines log; ``{boot}`` is replaced by the boot id (hex). None: no log."""
    truth_hz: float = 10.0
    """Ground-truth samples per second in simulation."""


DEFAULT_CONTROL_HZ = 10.0
"""The control loop's own rate (``control_hz``). Near a stop, a turn's end or a nudge the
executor asks for 50 Hz ticks itself (``ExecutorParams.fine_period_s``), so stops and turns
are decided as at 50 Hz while the loop wakes 10 times a second when it only cruises: the
runner's CPU follows its wake-ups. The price: with ``ranging.schedule: tick`` that is also
10 ranges/s while cruising (README, Benchmarks: the figures at 10 and 50 Hz). The config
takes 5 to 200 Hz; under 7.5 Hz the default 0.2 s watchdog is too short for the loop
(``WATCHDOG_MIN_TICKS``), and a stream faster than the loop (10 Hz telemetry) ticks it at
the stream's rate anyway: the lightest set is ``control_hz: 5``, ``link.telemetry_hz: 5``,
``safety.watchdog_s: 0.4`` and ``executor.fine_horizon_s: 0.6`` (``bench/missions.py
--lean``; docs/runner-cpu.md)."""


@dataclass(frozen=True, slots=True)
class RoverConfig:
    """Everything the runner needs; see the module docstring for the file form."""

    rcm: PortConfig = PortConfig("/dev/ttyO1")
    imu: ImuConfig = ImuConfig("/dev/ttyO4")
    xbee: XbeeConfig = XbeeConfig("/dev/ttyO5")
    site_file: Path | None = None
    link: LinkConfig = field(default_factory=LinkConfig)
    ranging: RangingConfig = field(default_factory=RangingConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    control: tuple[tuple[str, float], ...] = ()
    executor: tuple[tuple[str, float], ...] = ()
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    motors: MotorsConfig = field(default_factory=MotorsConfig)
    log: LogConfig = field(default_factory=LogConfig)
    control_hz: float = DEFAULT_CONTROL_HZ
    source: str | None = None
    lines: tuple[tuple[str, int], ...] = field(default=(), compare=False)
    """(dotted field, line) of the fields read from ``source``: so a problem found later
    with a file the config names (site, key, log) can point at the line that named it."""

    def line_of(self, name: str) -> int | None:
        return next((line for f, line in self.lines if f == name), None)

    def budget_bytes_s(self) -> float:
        if self.link.budget_bytes_s is not None:
            return self.link.budget_bytes_s
        return 0.6 * self.xbee.baud / 10.0


_TOP = ("rover_id", "site", "devices", "link", "ranging", "filter", "control", "executor",
        "safety", "motors", "log", "control_hz")
_CHANNEL_KEYS = ("pwm_chip", "pwm_index", "dir_gpio", "invert")


def _fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _check_overrides(w: Walker, cls: type, items: tuple[tuple[str, float, int], ...],
                     path: str) -> tuple[tuple[str, float], ...]:
    """Build ``cls`` with the overrides so its own checks run; issues keep the lines."""
    pairs = tuple((name, value) for name, value, _ in items)
    try:
        cls(**dict(pairs))
    except ConfigError as exc:
        lines = {name: line for name, _, line in items}
        for issue in exc.issues:
            name = issue.field or next((n for n in lines if n in issue.message), None) \
                or _blamed(cls, pairs, issue.message)
            line = lines.get(name) if name else w.lines.get(path)
            w.issues.append(Issue(issue.message, file=w.filename, line=line,
                                  field=f"{path}.{name}" if name else path))
    except (TypeError, ValueError) as exc:
        w.issues.append(Issue(str(exc), file=w.filename, line=w.lines.get(path), field=path))
    return pairs


def _blamed(cls: type, pairs: tuple[tuple[str, float], ...], message: str) -> str | None:
    """The first override without which ``message`` goes away: for a check of several
    fields at once (``left: expected 0 < min <= base <= max``) that names none of them."""
    for i, (name, _) in enumerate(pairs):
        try:
            cls(**dict(pairs[:i] + pairs[i + 1:]))
        except ConfigError as exc:
            if message in str(exc):
                continue
        except (TypeError, ValueError):
            continue
        return name
    return None


def _devices(r: Reader, node: yaml.Node, kw: dict[str, Any]) -> None:
    w = r.w
    m = w.mapping(node, "devices", ("rcm", "imu", "xbee"))
    if "rcm" in m:
        d = r.port(m["rcm"][1], "devices.rcm")
        d.pop("_m")
        if None not in d.values():
            kw["rcm"] = PortConfig(**d)
    if "imu" in m:
        d = r.port(m["imu"][1], "devices.imu", ("rate_hz",))
        sub = d.pop("_m")
        if "rate_hz" in sub:
            rate = w.integer(sub["rate_hz"][1], "devices.imu.rate_hz", 1, 100)
            if rate is not None and 100 % rate:
                w.issue(f"expected a divisor of 100 Hz; got {rate}", sub["rate_hz"][1],
                        "devices.imu.rate_hz")
            d["rate_hz"] = rate
        if None not in d.values():
            kw["imu"] = ImuConfig(**d)
    if "xbee" in m:
        d = r.port(m["xbee"][1], "devices.xbee", ("mode", "family", "dest_addr"))
        sub = d.pop("_m")
        if "mode" in sub:
            d["mode"] = w.string(sub["mode"][1], "devices.xbee.mode", tuple(XBEE_MODES))
        if "family" in sub:
            fam = w.string(sub["family"][1], "devices.xbee.family",
                           tuple(f.value for f in FrameFamily))
            d["family"] = FrameFamily(fam) if fam is not None else None
        if "dest_addr" in sub:
            d["dest_addr"] = w.integer(sub["dest_addr"][1], "devices.xbee.dest_addr", 0,
                                       2**64 - 1)
        if None not in d.values():
            kw["xbee"] = XbeeConfig(**d)


def parse_config(text: str, filename: str = "<string>") -> RoverConfig:
    """Parse rover config YAML; ``ConfigError`` lists every problem found."""
    w = Walker(filename)
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise ConfigError(Issue(f"not valid YAML: {getattr(exc, 'problem', exc)}",
                                file=filename, line=line)) from None
    if root is None:
        raise ConfigError(Issue("the config file is empty", file=filename))
    base = Path(filename).resolve().parent if filename != "<string>" else Path.cwd()
    r = Reader(w, base, BAUDS)
    m = w.mapping(root, "", _TOP)
    kw: dict[str, Any] = {"source": filename}
    if "site" in m:
        kw["site_file"] = r.path(m["site"][1], "site")
    if "control_hz" in m:
        hz = w.number(m["control_hz"][1], "control_hz", 5.0, 200.0)
        if hz is not None:
            kw["control_hz"] = hz
    if "devices" in m:
        _devices(r, m["devices"][1], kw)
    link = section(r, m, "link", {
        "key_file": ("path", None), "telemetry_hz": ("num", (0.0, 50.0)),
        "ranges_hz": ("num", (0.0, 50.0)), "budget_bytes_s": ("optnum", (10.0, 1e7))})
    if "rover_id" in m:
        rid = w.integer(m["rover_id"][1], "rover_id", 0, 0xFFFF)
        if rid is not None:
            link["rover_id"] = rid
    kw["link"] = LinkConfig(**link)
    ranging = section(r, m, "ranging", {
        "policy": ("choice", tuple(POLICIES)), "pii": ("int", (4, 10)),
        "antenna_mode": ("int", (0, 0x83)), "request_timeout_s": ("num", (0.01, 5.0)),
        "check_node_id": ("bool", None), "schedule": ("choice", RANGING_SCHEDULES)})
    if ranging.get("antenna_mode", 0) not in ANTENNA_MODES:
        w.issue(f"expected one of {', '.join(map(hex, ANTENNA_MODES))}", m["ranging"][1],
                "ranging.antenna_mode")
        ranging.pop("antenna_mode")
    kw["ranging"] = RangingConfig(**ranging)
    if "filter" in m:
        fm = w.mapping(m["filter"][1], "filter", ("kind", "params", "engine"))
        fkw: dict[str, Any] = {}
        if "kind" in fm:
            fkw["kind"] = w.string(fm["kind"][1], "filter.kind", FILTER_KINDS) or "ekf"
        if "engine" in fm:
            fkw["engine"] = w.string(fm["engine"][1], "filter.engine", ENGINES) or "float"
        if "params" in fm:
            items = w.overrides(fm["params"][1], "filter.params", _fields(EkfParams))
            fkw["params"] = _check_overrides(w, EkfParams, items, "filter.params")
        kw["filter"] = FilterConfig(**fkw)
    for key, cls in (("control", ControlParams), ("executor", ExecutorParams)):
        if key in m:
            items = w.overrides(m[key][1], key, _fields(cls))
            kw[key] = _check_overrides(w, cls, items, key)
    kw["safety"] = SafetyConfig(**section(r, m, "safety", {
        "watchdog_s": ("num", (0.02, 5.0)), "on_link_lost": ("choice", LINK_LOST_ACTIONS)}))
    _check_watchdog(w, kw)
    if "motors" in m:
        kw["motors"] = _motors(r, m["motors"][1])
    kw["log"] = LogConfig(**section(r, m, "log", {
        "path": ("path", None), "truth_hz": ("num", (0.0, 1000.0))}))
    if w.issues:
        raise ConfigError(w.issues)
    return RoverConfig(**kw, lines=tuple(w.lines.items()))


WATCHDOG_MIN_TICKS = 1.5
"""The motor watchdog must outlast this many control periods. The loop feeds it once a
tick: a watchdog no longer than a period cuts the motors between every two ticks, and one
only a little longer cuts them whenever a tick is a few milliseconds late (a slow tick on
the BeagleBone, a burst of log writes); half a period is the least margin for that."""


def _check_watchdog(w: Walker, kw: dict[str, Any]) -> None:
    """``safety.watchdog_s`` against ``control_hz`` (either may be the default)."""
    hz = kw.get("control_hz", DEFAULT_CONTROL_HZ)
    watchdog_s = kw["safety"].watchdog_s
    period_s = 1.0 / hz
    least = WATCHDOG_MIN_TICKS / hz
    if watchdog_s >= least - 1e-9:  # 0.15 s at 10 Hz is enough, whatever the rounding
        return
    if watchdog_s <= period_s:
        effect = "would cut the motors between every two control ticks"
    else:
        effect = (f"leaves a tick {(watchdog_s - period_s) * 1000:.0f} ms to be late "
                  "before the motors are cut")
    line = w.lines.get("safety.watchdog_s") or w.lines.get("control_hz")
    w.issues.append(Issue(
        f"{watchdog_s:g} s {effect} (control_hz {hz:g}: a tick every {period_s:g} s); it "
        f"must be at least {WATCHDOG_MIN_TICKS:g} ticks ({least:g} s)",
        file=w.filename, line=line, field="safety.watchdog_s"))


def _motors(r: Reader, node: yaml.Node) -> MotorsConfig:
    w = r.w
    names = tuple(ch.name for ch in DEFAULT_MOTOR_CHANNELS)
    m = w.mapping(node, "motors", ("driver", "sysfs_root", "period_ns", *names))
    kw: dict[str, Any] = {}
    if "driver" in m:
        kw["driver"] = w.string(m["driver"][1], "motors.driver", MOTOR_DRIVERS) or "sysfs"
    if "sysfs_root" in m:
        kw["sysfs_root"] = r.path(m["sysfs_root"][1], "motors.sysfs_root") or Path("/")
    if "period_ns" in m:
        kw["period_ns"] = w.integer(m["period_ns"][1], "motors.period_ns", 1000,
                                    100_000_000) or 50_000
    channels = list(DEFAULT_MOTOR_CHANNELS)
    for i, name in enumerate(names):
        if name not in m:
            continue
        where = f"motors.{name}"
        sub = w.mapping(m[name][1], where, _CHANNEL_KEYS)
        ch = channels[i]
        values: dict[str, Any] = {}
        for key in ("pwm_chip", "pwm_index", "dir_gpio"):
            if key in sub:
                values[key] = w.integer(sub[key][1], f"{where}.{key}", 0, 1023)
        if "invert" in sub:
            values["invert"] = w.boolean(sub["invert"][1], f"{where}.invert")
        clean = {k: v for k, v in values.items() if v is not None}
        channels[i] = dataclasses.replace(ch, **clean)
    kw["channels"] = tuple(channels)
    return MotorsConfig(**kw)


def load_config(path: str | Path) -> RoverConfig:
    """Read and parse a rover config file; an unreadable file is a ``ConfigError`` too."""
    return parse_config(read_text(path, "rover config"), str(path))


def kwargs(pairs: tuple[tuple[str, float], ...]) -> dict[str, Any]:
    """Overrides as keyword arguments (YAML integers stay ints for the int fields)."""
    return dict(pairs)


def ekf_params(config: RoverConfig) -> EkfParams:
    return EkfParams(**kwargs(config.filter.params))


def control_params(config: RoverConfig) -> ControlParams:
    return ControlParams(**kwargs(config.control))


def executor_params(config: RoverConfig) -> ExecutorParams:
    return ExecutorParams(**kwargs(config.executor))
