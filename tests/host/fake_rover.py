"""A small scripted rover for host-layer and UI tests (no tests here).

``FakeRover`` is a real ``RoverEndpoint`` (so every byte is the protocol's) driving a toy
executor on a virtual clock: it accepts valid plans, runs START/PAUSE/RESUME/ABORT/ESTOP/
RESET, answers parameter reads from ``params`` (an unknown name is refused, as the runner
does), drives the planned legs at a fixed speed, and streams telemetry, per-anchor ranges
(one anchor reported NLOS) and log events. ``Wire`` joins it to a ``HostSession`` through
an in-memory link that can drop either direction or tamper with host frames. Everything is
deterministic: fixed boot id, fixed host counter offset, no randomness.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from rover_tui.errors import MissionError
from rover_tui.host.session import HostSession
from rover_tui.link.hostlink import (
    AnchorRange,
    Fix,
    LogLevel,
    RangeVerdict,
    Reason,
    StateCovariance,
    Telemetry,
    TelemetryFlags,
)
from rover_tui.link.hostlink_host import COUNTER_RESTART_MARGIN
from rover_tui.link.hostlink_session import (
    CommandReceived,
    ParamGetRequested,
    ParamSetRequested,
    PlanReceived,
    RoverEndpoint,
)
from rover_tui.link.hostlink_wire import crc16
from rover_tui.link.rcm import LedFlags
from rover_tui.nav.geometry import wrap_deg
from rover_tui.nav.mission import LegKind, Plan, decode_plan, plan_path
from rover_tui.nav.site import DEFAULT_SITE, Site
from rover_tui.nav.types import OperatorCommand, Pose2D, RunState

KEY = bytes(range(32))
WRONG_KEY = bytes(range(100, 132))
BOOT = 0x0123456789ABCDEF
ROVER_ID = 3
TURN_RATE_RAD_S = math.radians(60.0)


def session(key: bytes = KEY, **kw: object) -> HostSession:
    """A host session with a fixed counter offset (deterministic request ids)."""
    return HostSession(key, start_s=0.0, counter_offset=COUNTER_RESTART_MARGIN, **kw)  # type: ignore[arg-type]


@dataclass
class FakeRover:
    key: bytes = KEY
    boot_id: int = BOOT
    site: Site = DEFAULT_SITE
    telemetry_hz: float = 10.0
    ranges_hz: float = 5.0
    speed_m_s: float = 0.5
    nlos_anchor: int = 106
    saturation_range_m: float = 0.0  # LOS anchors closer than this also report SATURATED
    # (the simulated P410 does within 4.9 m, so nearly every anchor of a small site does)
    refuse_plans: str = ""  # non-empty: reject every plan with this text
    refuse_start: str = ""  # non-empty: refuse START with this text
    ep: RoverEndpoint = field(init=False)
    state: RunState = RunState.IDLE
    plan: Plan | None = None
    plan_id: int = 0
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0
    leg: int = 0
    leg_done_m: float = 0.0
    params: dict[str, float] = field(default_factory=dict)  # sets land here, gets read it
    # (a name not in it is refused, as the runner refuses one it does not know)
    answer_gets: bool = True  # False: get requests go unanswered (they time out)
    gets: list[str] = field(default_factory=list)  # every parameter name asked for
    get_requests: list[tuple[int, str]] = field(default_factory=list)  # (request id, name)
    commands: list[OperatorCommand] = field(default_factory=list)
    _next_tel_s: float = 0.0
    _next_rng_s: float = 0.0
    _last_s: float = 0.0

    def __post_init__(self) -> None:
        self.ep = RoverEndpoint(self.key, ROVER_ID, self.boot_id, software_version="fake-1.0")

    # --- link ----------------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> None:
        for ev in self.ep.receive(data, now_s):
            self._on(ev, now_s)

    def _set(self, state: RunState) -> None:
        self.state = state
        self.ep.set_status(state, self.plan_id)

    def _on(self, ev: object, now_s: float) -> None:
        if isinstance(ev, PlanReceived):
            if self.refuse_plans:
                self.ep.reject_plan(ev.plan_id, Reason.INVALID_MISSION, self.refuse_plans,
                                    now_s=now_s)
                return
            try:
                mission = decode_plan(ev.data)
            except MissionError as exc:
                self.ep.reject_plan(ev.plan_id, Reason.INVALID_MISSION, str(exc), now_s=now_s)
                return
            self.plan = plan_path(mission, Pose2D(self.x_m, self.y_m, self.heading_rad)
                                  if mission.start is None else None)
            self.plan_id = ev.plan_id
            self.ep.accept_plan(ev.plan_id, now_s=now_s, text=f"{len(self.plan.legs)} legs")
            self._set(RunState.LOADED)
            self.x_m, self.y_m = self.plan.start.x_m, self.plan.start.y_m
            self.heading_rad = self.plan.start.heading_rad
        elif isinstance(ev, CommandReceived):
            self.commands.append(ev.command)
            if ev.command is OperatorCommand.START and self.refuse_start:
                self.ep.ack_command(ev.request_id, False, Reason.REFUSED, self.refuse_start,
                                    now_s=now_s)
                return
            ok, reason = self._command(ev.command, now_s)
            self.ep.ack_command(ev.request_id, ok, reason, now_s=now_s)
        elif isinstance(ev, ParamSetRequested):
            self.params[ev.name] = ev.value
            self.ep.ack_command(ev.request_id, True, now_s=now_s)
        elif isinstance(ev, ParamGetRequested):
            self.gets.append(ev.name)
            self.get_requests.append((ev.request_id, ev.name))
            if not self.answer_gets:
                return
            if ev.name in self.params:
                self.ep.reply_param(ev.request_id, ev.name, self.params[ev.name], now_s=now_s)
            else:
                self.ep.ack_command(ev.request_id, False, Reason.UNKNOWN_PARAM,
                                    f"no parameter {ev.name!r}", now_s=now_s)

    def _command(self, cmd: OperatorCommand, now_s: float) -> tuple[bool, Reason]:
        s = self.state
        if cmd is OperatorCommand.ESTOP:
            self._set(RunState.ESTOPPED)
            self.ep.send_event(LogLevel.CRITICAL, "ESTOP", "emergency stop latched", now_s=now_s)
            return True, Reason.OK
        if cmd is OperatorCommand.START and s is RunState.LOADED:
            self.leg, self.leg_done_m = 0, 0.0
            self._set(RunState.RUNNING)
            return True, Reason.OK
        if cmd is OperatorCommand.PAUSE and s is RunState.RUNNING:
            self._set(RunState.PAUSED)
            return True, Reason.OK
        if cmd is OperatorCommand.RESUME and s is RunState.PAUSED:
            self._set(RunState.RUNNING)
            return True, Reason.OK
        if cmd is OperatorCommand.ABORT and s in (RunState.RUNNING, RunState.PAUSED):
            self._set(RunState.ABORTED)
            return True, Reason.OK
        if cmd is OperatorCommand.RESET and s in (RunState.ESTOPPED, RunState.FAULT,
                                                  RunState.ABORTED, RunState.COMPLETED):
            self._set(RunState.LOADED if self.plan is not None else RunState.IDLE)
            return True, Reason.OK
        return False, Reason.BAD_STATE

    def fault(self, text: str, now_s: float) -> None:
        self._set(RunState.FAULT)
        self.ep.send_event(LogLevel.ERROR, "FAULT", text, now_s=now_s)

    # --- motion and streams ------------------------------------------------------------

    def _move(self, dt: float, now_s: float) -> None:
        if self.state is not RunState.RUNNING or self.plan is None:
            return
        while dt > 0 and self.leg < len(self.plan.legs):
            leg = self.plan.legs[self.leg]
            if leg.kind is LegKind.FORWARD:
                left = leg.distance_m - self.leg_done_m
                step = min(left, self.speed_m_s * dt)
                dt -= step / self.speed_m_s
                self.leg_done_m += step
                f = self.leg_done_m / leg.distance_m if leg.distance_m else 1.0
                self.x_m = leg.start.x_m + f * (leg.end.x_m - leg.start.x_m)
                self.y_m = leg.start.y_m + f * (leg.end.y_m - leg.start.y_m)
                done = self.leg_done_m >= leg.distance_m - 1e-9
            elif leg.kind is LegKind.TURN:
                total = abs(leg.turn_rad)
                step = min(total - self.leg_done_m, TURN_RATE_RAD_S * dt)
                dt -= step / TURN_RATE_RAD_S
                self.leg_done_m += step
                self.heading_rad = leg.start.heading_rad + math.copysign(self.leg_done_m,
                                                                         leg.turn_rad)
                done = self.leg_done_m >= total - 1e-9
            else:
                step = min(leg.duration_s - self.leg_done_m, dt)
                dt -= step
                self.leg_done_m += step
                done = self.leg_done_m >= leg.duration_s - 1e-9
            if done:
                self.leg, self.leg_done_m = self.leg + 1, 0.0
        if self.leg >= len(self.plan.legs):
            self._set(RunState.COMPLETED)
            self.ep.send_event(LogLevel.INFO, "MISSION.DONE", "mission completed", now_s=now_s)

    def step_index(self) -> tuple[int, int]:
        if self.plan is None:
            return 0, 0
        n = len(self.plan.mission.steps)
        if self.leg >= len(self.plan.legs):
            return n, n
        return self.plan.legs[self.leg].step_index, n

    def telemetry(self, now_s: float) -> Telemetry:
        k, n = self.step_index()
        heading = math.degrees(math.atan2(math.sin(self.heading_rad), math.cos(self.heading_rad)))
        running = self.state is RunState.RUNNING
        v = self.speed_m_s if running else 0.0
        return Telemetry(
            rover_time_ms=self.ep.rover_time_ms(now_s), plan_id=self.plan_id, state=self.state,
            flags=TelemetryFlags.POSITION_VALID | TelemetryFlags.IMU_OK | TelemetryFlags.RCM_OK
            | (TelemetryFlags.MOTORS_ENABLED if running else TelemetryFlags.NONE),
            step_index=k, step_count=n,
            x_mm=round(self.x_m * 1000), y_mm=round(self.y_m * 1000),
            vx_mm_s=round(v * math.cos(self.heading_rad) * 1000),
            vy_mm_s=round(v * math.sin(self.heading_rad) * 1000),
            cov=StateCovariance(21.5, 23.0, 8.0, 8.5, rho_x_y=0.1),
            fix=Fix(round(self.x_m * 1000) + 12, round(self.y_m * 1000) - 9, 40),
            imu_yaw_deg=round(wrap_deg(heading - 10.0), 2),
            heading_deg=round(heading, 2), heading_std_deg=1.5, yaw_offset_deg=10.0,
            left_pwm_pct=42 if running else 0, right_pwm_pct=40 if running else 0,
        )

    def ranges(self, now_s: float) -> list[AnchorRange]:
        out = []
        for i, a in enumerate(self.site.anchors):
            d_mm = round(math.hypot(a.x_m - self.x_m, a.y_m - self.y_m) * 1000)
            nlos = a.id == self.nlos_anchor
            bias = 310 if nlos else 0
            saturated = LedFlags.SATURATED if not nlos and d_mm < self.saturation_range_m * 1000 \
                else LedFlags(0)
            out.append(AnchorRange(
                anchor_id=a.id, age_ms=10 + 5 * i, range_status=0, measurement_type=7,
                prm_mm=d_mm + bias, cre_mm=d_mm + bias + 40, fre_mm=d_mm + bias + 5,
                prm_err_mm=25 if not nlos else 90, cre_err_mm=180, fre_err_mm=30,
                requester_led_flags=int(LedFlags.NLOS if nlos else LedFlags.LOS | saturated),
                responder_led_flags=int(LedFlags.NLOS | LedFlags.SNR_LOW if nlos
                                        else LedFlags.LOS | saturated),
                noise=310, vpeak=9120, predicted_mm=d_mm, innovation_mm=bias,
                verdict=RangeVerdict.REJECTED_GATE if nlos else RangeVerdict.ACCEPTED,
            ))
        return out

    def step(self, now_s: float) -> None:
        """Advance to ``now_s``: poll the endpoint, move, stream on schedule."""
        for ev in self.ep.poll(now_s):
            self._on(ev, now_s)
        self._move(now_s - self._last_s, now_s)
        self._last_s = now_s
        if now_s + 1e-9 >= self._next_tel_s:
            self.ep.send_telemetry(self.telemetry(now_s), now_s)
            self._next_tel_s = now_s + 1.0 / self.telemetry_hz
        if now_s + 1e-9 >= self._next_rng_s:
            self.ep.send_ranges(self.ranges(now_s), rover_time_ms=self.ep.rover_time_ms(now_s),
                                now_s=now_s)
            self._next_rng_s = now_s + 1.0 / self.ranges_hz

    def outgoing(self) -> list[bytes]:
        return self.ep.outgoing()


def tamper_chunks(frame: bytes) -> bytes:
    """Flip a data byte of an UploadChunk frame and fix its CRC (so only the tag fails)."""
    if len(frame) > 20 and frame[3] == 0x06:
        body = bytearray(frame)
        body[16] ^= 0xFF  # inside the chunk data
        crc = crc16(bytes(body[2:-2]))
        body[-2:] = crc.to_bytes(2, "big")
        return bytes(body)
    return frame


@dataclass
class Wire:
    """A host session and a fake rover on an in-memory link with a virtual clock."""

    host: HostSession
    rover: FakeRover
    now_s: float = 0.0
    up: bool = True  # host -> rover delivered
    down: bool = True  # rover -> host delivered
    tamper: Callable[[bytes], bytes] | None = None
    on_rx: Callable[[bytes, float], None] | None = None
    on_tx: Callable[[bytes, float], None] | None = None

    def run(self, seconds: float, dt: float = 0.05) -> None:
        end = self.now_s + seconds
        while self.now_s < end - 1e-9:
            self.now_s = round(self.now_s + dt, 6)
            self.exchange()

    def exchange(self) -> None:
        t = self.now_s
        self.rover.step(t)
        for f in self.rover.outgoing():
            if self.down:
                if self.on_rx is not None:
                    self.on_rx(f, t)
                self.host.receive(f, t)
        self.host.poll(t)
        self.flush()

    def flush(self) -> None:
        t = self.now_s
        for b in self.host.outgoing():
            if self.on_tx is not None:
                self.on_tx(b, t)
            if self.up:
                self.rover.receive(self.tamper(b) if self.tamper else b, t)


def connected(key: bytes = KEY, *, seconds: float = 1.5, **rover_kw: object) -> Wire:
    w = Wire(session(key), FakeRover(**rover_kw))  # type: ignore[arg-type]
    w.run(seconds)
    return w
