"""``RoverCore``: the whole rover program with no I/O, the same on hardware and in simulation.

This module owns the wiring of the runner: bytes from the RCM, the IMU and the host link
(each with the time it was read) go to their sessions (``rcm_session``, ``imu_session``,
``host_session``); measurements go to the ``Navigator`` (filter and executor; ranges at
the next tick, in measurement order, after that tick's IMU samples); operator
commands, plans and parameters come from the host link; events go back to the operator
and to the run log; ``tick(now_s)`` at the control rate runs the executor and schedules
telemetry. Out come bytes to write per port (``take_writes``) and the wheel command
(``wheels``). It never reads a clock or touches a port, so ``RealtimeLoop`` (wall clock,
select) and ``SimLoop`` (virtual clock, event jumps) drive exactly the same code.

Contract for a loop:

* ``port_opened(name, now_s)`` / ``port_lost(name, now_s, detail)`` when a device port
  opens or fails ("rcm", "imu"; the host port needs neither; ``port_state`` takes a
  ``PolledLink``'s ``on_state`` arguments and calls the one that fits); ``port_note(name, now_s,
  text, error=...)`` for what the sessions cannot see (a port that never opened, one open
  again, the host port's changes), once per change, not per retry;
* ``receive(name, data, t_s)`` for every read, then ``take_writes()`` and write them at once
  (with ``ranging.schedule: reply`` the next range request goes out as soon as a
  RANGE_INFO is in), and apply ``wheels``: an e-stop read from the host takes effect
  before the next tick;
* every control period: read the ports, ``poll_devices(now_s)`` and write at once (with
  ``schedule: tick`` that is when the next range request goes out), then ``tick(now_s)``,
  ``take_writes()`` and apply ``wheels``;
* tick also at ``next_tick_s()`` when that comes before the next control period (the
  executor near a decision asks for ``ExecutorParams.fine_period_s`` ticks);
* wake up no later than ``next_deadline_s()`` (device timeouts);
* ``motor_watchdog_tripped(now_s)`` if the motor driver's watchdog cut the motors;
* ``host_connected(now_s)`` when a served host port accepts a client (a heartbeat at once);
* ``close(now_s, reason)`` at the end (motors STOP, log closed).
"""

from __future__ import annotations

import math

from rover_tui.link.hostlink import LogLevel, Reason
from rover_tui.link.hostlink_session import (
    AuthRejected,
    CommandReceived,
    LinkLost,
    LinkRestored,
    ParamGetRequested,
    ParamSetRequested,
    PeerUnsupported,
    PlanReceived,
    PlanTransferExpired,
    RoverEndpoint,
    RoverEvent,
    RoverLinkConfig,
)
from rover_tui.link.transport import LinkState
from rover_tui.link.xbee import make_radio_adapter
from rover_tui.nav.executor import EventKind, ExecutorEvent
from rover_tui.nav.site import Site
from rover_tui.nav.types import STOP, OperatorCommand, RunState, WheelCommand
from rover_tui.rover.config import RoverConfig
from rover_tui.rover.host_session import HostSession
from rover_tui.rover.imu_session import ImuSession, ImuState
from rover_tui.rover.navigator import Navigator, NavSettings
from rover_tui.rover.rcm_session import DeviceEvent, RangeSample, RcmSession, RcmState
from rover_tui.rover.runlog import LOG_VERSION, LogError, RunLog
from rover_tui.rover.telemetry import (
    RangeReport,
    StreamScheduler,
    anchor_range,
    build_telemetry,
    telemetry_flags,
)

SOFTWARE_VERSION = "runner-0.1.0"
PORTS = ("rcm", "imu", "host")
IMU_OK_AGE_S = 0.25
RCM_OK_AGE_S = 1.0
HISTORY_MAX = 10_000  # executor events kept for a run summary
FIX_INTERVAL_S = 0.5  # telemetry's multilateration fix is recomputed this often

_EVENT_CODES: dict[EventKind, tuple[LogLevel, str]] = {
    EventKind.LOADED: (LogLevel.INFO, "MISSION.LOADED"),
    EventKind.STARTED: (LogLevel.INFO, "MISSION.START"),
    EventKind.STEP_STARTED: (LogLevel.INFO, "STEP.START"),
    EventKind.STEP_COMPLETED: (LogLevel.INFO, "STEP.DONE"),
    EventKind.OVERSHOOT: (LogLevel.WARNING, "STEP.OVERSHOOT"),
    EventKind.PAUSED: (LogLevel.INFO, "MISSION.PAUSE"),
    EventKind.RESUMED: (LogLevel.INFO, "MISSION.RESUME"),
    EventKind.ABORTED: (LogLevel.WARNING, "MISSION.ABORT"),
    EventKind.ESTOPPED: (LogLevel.CRITICAL, "ESTOP"),
    EventKind.RESET: (LogLevel.INFO, "MISSION.RESET"),
    EventKind.COMPLETED: (LogLevel.INFO, "MISSION.DONE"),
    EventKind.FAULT: (LogLevel.ERROR, "MISSION.FAULT"),
}


def nav_settings(config: RoverConfig, site: Site) -> NavSettings:
    """The navigation settings a config gives (``filter: thesis`` defaults to its policy)."""
    kind = config.filter.kind
    policy = config.ranging.policy or ("thesis" if kind == "thesis" else "default")
    return NavSettings(site, kind, policy, config.filter.params, config.control,
                       config.executor, filter_engine=config.filter.engine)


class RoverCore:
    """See the module docstring."""

    def __init__(self, config: RoverConfig, site: Site, key: bytes, *, boot_id: int,
                 start_s: float, log: RunLog | None = None,
                 software_version: str = SOFTWARE_VERSION) -> None:
        self.config = config
        self.site = site
        self.log = log
        self.settings = nav_settings(config, site)
        self.nav = Navigator(self.settings, log)
        r = config.ranging
        self.rcm = RcmSession(site.anchor_ids, site.rover_radio_id, pii=r.pii,
                              antenna_mode=r.antenna_mode, baud=config.rcm.baud,
                              check_node_id=r.check_node_id,
                              request_timeout_s=self._request_timeout_s(config),
                              schedule=r.schedule)
        self.imu = ImuSession(rate_hz=config.imu.rate_hz, baud=config.imu.baud)
        x = config.xbee
        radio = make_radio_adapter(x.api_mode, x.family, x.dest_addr)
        overhead = len(radio.wrap(b"\0")) - 1
        scheduler = StreamScheduler(budget_bytes_s=config.budget_bytes_s(),
                                    telemetry_hz=config.link.telemetry_hz,
                                    ranges_hz=config.link.ranges_hz, frame_overhead=overhead)
        endpoint = RoverEndpoint(key, config.link.rover_id, boot_id, start_s=start_s,
                                 software_version=software_version, config=RoverLinkConfig())
        self.link_lost_pause = config.safety.on_link_lost == "pause"
        values = {"link.telemetry_hz": config.link.telemetry_hz,
                  "link.ranges_hz": config.link.ranges_hz,
                  "link.budget_bytes_s": config.budget_bytes_s(),
                  "safety.link_lost_pause": float(self.link_lost_pause),
                  "control.hz": config.control_hz, "rcm.pii": float(r.pii),
                  "imu.rate_hz": float(config.imu.rate_hz),
                  "safety.watchdog_s": config.safety.watchdog_s}
        self.host = HostSession(endpoint, radio, scheduler, values, self._param_changed)
        self._writes: dict[str, list[bytes]] = {p: [] for p in PORTS}
        self._last_range_t_s: float | None = None
        self.motors_ok = True
        self.auth_rejections = 0
        self.closed = False
        self._log_failure_told = False
        self._host_dirty = False
        self.executor_history: list[tuple[EventKind, str]] = []
        self._fix: tuple[float, float, float] | None = None  # x, y, time of its data
        self._ranges: list[RangeSample] = []  # read, not yet fused
        self._fix_t_s = -1e9
        self.now_s = start_s
        self._last_status: tuple[RunState, int] | None = None
        self._polled_s = -math.inf  # time of the last poll_devices
        self._last_tick_s = -math.inf

    @staticmethod
    def _request_timeout_s(config: RoverConfig) -> float:
        """With ``schedule: tick`` a reply is read at the next tick: never give it up first."""
        r = config.ranging
        if r.schedule == "tick":
            return max(r.request_timeout_s, 1.5 / config.control_hz)
        return r.request_timeout_s

    # -- ports -------------------------------------------------------------------------------
    def port_opened(self, port: str, now_s: float) -> None:
        if port == "rcm":
            self.rcm.start(now_s)
        elif port == "imu":
            self.imu.start(now_s)
        if port in self.nav.devices_lost:
            self.nav.on_device(now_s, port, False)
        self._after_input(now_s)

    def port_lost(self, port: str, now_s: float, detail: str) -> None:
        if port == "rcm":
            self.rcm.port_lost(now_s, detail)
        elif port == "imu":
            self.imu.port_lost(now_s, detail)
        if port in ("rcm", "imu") and port not in self.nav.devices_lost:
            # The navigation core hears it now: a leg that needs the device stops at its
            # next tick, not after the sensor's timeout (1.5 s of dead reckoning for ranges).
            why = detail.rpartition("; retry")[0] or detail
            what = "position" if port == "rcm" else "IMU yaw"
            self.nav.on_device(now_s, port, True, f"no {what}: {port.upper()} port lost ({why})")
        self._after_input(now_s)

    def port_state(self, port: str, state: LinkState, detail: str, now_s: float) -> None:
        """A device port's ``PolledLink`` state change: opened, or lost (else nothing)."""
        if state is LinkState.OPEN:
            self.port_opened(port, now_s)
        elif state is LinkState.LOST:
            self.port_lost(port, now_s, detail)

    def port_note(self, port: str, now_s: float, text: str, *, error: bool) -> None:
        """A loop's word on a port (``realtime.PortWatch``): an event, logged and sent to
        the host (``RCM.PORT``, ``XBEE.PORT``, ...)."""
        self.now_s = max(self.now_s, now_s)
        self._event(now_s, LogLevel.ERROR if error else LogLevel.INFO, f"{port.upper()}.PORT",
                    text)
        self._collect(now_s)

    def receive(self, port: str, data: bytes, t_s: float) -> None:
        """Bytes read from ``port`` at ``t_s`` (the loop's clock, just after the read)."""
        self.now_s = max(self.now_s, t_s)
        if port == "rcm":
            # Only what ranging needs now: the next request goes out at once. The ranges
            # are fused at the next tick (see ``_fuse_ranges``).
            self._ranges.extend(self.rcm.feed(data, t_s))
            out = self.rcm.take_output()
            if out:
                self._writes["rcm"].append(out)
        elif port == "imu":
            on_imu = self.nav.on_imu
            for t, yaw, pc, _ in self.imu.feed(data, t_s):  # ImuSample: 100 a second
                on_imu(t, yaw, pc)
            if self.imu.unused:
                self.nav.on_imu_unused(self.imu.take_unused())
            out = self.imu.take_output()
            if out:
                self._writes["imu"].append(out)
        elif port == "host":
            for ev in self.host.receive(data, t_s):
                self._on_host_event(ev, t_s)
            self._host_dirty = True
        else:
            raise ValueError(f"unknown port {port!r}; expected one of {PORTS}")
        if self.rcm.events or self.imu.events or self.nav.events or self.nav.notes:
            self._flush_events(t_s)
        if self._host_dirty:
            self._collect(t_s)

    def _after_input(self, now_s: float) -> None:
        self.rcm.poll(now_s)
        self.imu.poll(now_s)
        self._flush_events(now_s)
        self._collect(now_s)

    def tick_devices(self, now_s: float) -> None:
        """Device timers only (between ticks, at ``next_deadline_s``)."""
        self._after_input(now_s)

    def poll_devices(self, now_s: float) -> None:
        """The start of a control cycle, after the ports were read: device timers and the
        tick's range request (``schedule: tick``), queued for ``take_writes`` at once."""
        self.now_s = max(self.now_s, now_s)
        rcm = self.rcm
        rcm.poll(now_s)
        rcm.tick(now_s)
        self.imu.poll(now_s)
        self._polled_s = now_s  # tick(now_s) need not poll again
        for port, session in (("rcm", rcm), ("imu", self.imu)):
            data = session.take_output()
            if data:
                self._writes[port].append(data)

    def host_connected(self, now_s: float) -> None:
        """A host just connected (a served port accepted a client): a heartbeat at once, so
        it need not wait up to a heartbeat interval to see the rover."""
        self.now_s = max(self.now_s, now_s)
        self.host.endpoint.send_heartbeat(now_s)
        self._collect(now_s)

    def take_writes(self) -> list[tuple[str, bytes]]:
        w = self._writes
        if not (w["rcm"] or w["imu"] or w["host"]):  # most calls: the loop asks 4x a tick
            return []
        out: list[tuple[str, bytes]] = []
        for p, chunks in w.items():
            if chunks:
                out.append((p, b"".join(chunks)))
                chunks.clear()
        return out

    def _collect(self, now_s: float) -> None:
        for port, session in (("rcm", self.rcm), ("imu", self.imu)):
            data = session.take_output()
            if data:
                self._writes[port].append(data)
        self._sync_status()
        self._host_dirty = False
        data = self.host.take_output(now_s)
        if data:
            self._writes["host"].append(data)

    @property
    def wheels(self) -> WheelCommand:
        return STOP if self.closed else self.nav.wheels

    def next_tick_s(self) -> float:
        """When the next control tick is wanted sooner than the control rate would give it:
        by the executor (a stop, a turn's end, a settle) or by a stream the operator set
        faster than the control rate (``link.telemetry_hz`` / ``ranges_hz``, sent at
        ticks). ``math.inf``: not sooner. A loop ticks at the earlier of this and its own
        next tick."""
        t = self.nav.executor.next_update_s()
        sched = self.host.scheduler
        stream = sched.next_due_s(self.config.control_hz)
        if stream < t:
            # Not before one period of the faster stream after the last tick: a frame
            # held back by the byte budget must not turn the loop into a busy one. Nor
            # after the executor's time: a stream adds ticks, it never delays a stop's.
            fastest = max(sched.telemetry_hz, sched.ranges_hz)
            t = min(t, max(stream, self._last_tick_s + 1.0 / fastest))
        return t

    def next_deadline_s(self) -> float | None:
        times = [t for t in (self.rcm.next_deadline_s(), self.imu.next_deadline_s())
                 if t is not None]
        return min(times) if times else None

    # -- control cycle -----------------------------------------------------------------------
    def tick(self, now_s: float) -> WheelCommand:
        self.now_s = max(self.now_s, now_s)
        self._last_tick_s = now_s
        if self._polled_s != now_s:
            self.rcm.poll(now_s)
            self.rcm.tick(now_s)
            self.imu.poll(now_s)
        for ev in self.host.endpoint.poll(now_s):
            self._on_host_event(ev, now_s)
        self._fuse_ranges()
        self.nav.tick(now_s)
        self._flush_events(now_s)
        self._sync_status()
        self._stream(now_s)
        self._collect(now_s)
        if self.log is not None:
            self.log.flush_due(now_s)  # whole lines, every runlog.FLUSH_INTERVAL_S
            if self.log.failure is not None and not self._log_failure_told:
                self._log_failure_told = True  # once: the log takes nothing more
                self._event(now_s, LogLevel.ERROR, "LOG.FAILED", self.log.failure)
                self._collect(now_s)
        return self.wheels

    def _fuse_ranges(self) -> None:
        """The ranges read since the last tick, into the filter, in measurement order.

        Deferred to the tick on purpose: the executor only looks at the estimate at ticks,
        so the decisions are the same, the IMU samples read at the tick are in the filter
        before the ranges they bracket (better propagation than fusing each range when it
        is read), and a RANGE_INFO wake-up stays short (a cheap one on a BeagleBone)."""
        if not self._ranges:
            return
        pending, self._ranges = self._ranges, []
        for s in pending:
            res = self.nav.on_range(s.t_s, s.t_read_s, s.info)
            inn = res.innovation
            self.host.scheduler.add_range(s.info.responder_id, RangeReport(
                s.t_s, s.info, None if inn is None else inn.predicted_m,
                None if inn is None else inn.innovation_m, res.verdict))
            self._last_range_t_s = s.t_s

    def _stream(self, now_s: float) -> None:
        sched = self.host.scheduler
        sched.refill(now_s)
        ep = self.host.endpoint
        if sched.telemetry_due(now_s):
            if now_s - self._fix_t_s >= FIX_INTERVAL_S:  # a fix costs a solve: 2 Hz is enough
                fixed = self.nav.latest_fix(now_s)
                self._fix = None if fixed is None else (fixed[0], fixed[1], now_s - fixed[2])
                self._fix_t_s = now_s
            fix = None if self._fix is None else (self._fix[0], self._fix[1],
                                                  now_s - self._fix[2])
            ex = self.nav.executor
            flags = telemetry_flags(
                position_valid=self.position_valid(now_s),
                imu_ok=self.imu.fresh(now_s, IMU_OK_AGE_S),
                rcm_ok=self.rcm_ok(now_s),
                motors_enabled=self.motors_ok and ex.state is RunState.RUNNING,
                host_link_ok=ep.link_ok(now_s))
            ep.send_telemetry(build_telemetry(
                rover_time_ms=ep.rover_time_ms(now_s), plan_id=ex.plan_id or 0,
                snapshot=ex.snapshot(), estimate=self.nav.estimate, fix=fix,
                imu_yaw_rad=self.nav.last_yaw_rad, wheels=self.wheels, flags=flags), now_s)
        batch = sched.ranges_due(now_s)
        if batch:
            ep.send_ranges([anchor_range(r, now_s) for r in batch],
                           rover_time_ms=ep.rover_time_ms(now_s), now_s=now_s)

    def position_valid(self, now_s: float) -> bool:
        t = self.nav.last_position_t_s
        return (self.nav.estimate is not None and t is not None
                and now_s - t <= self.nav.executor.params.position_timeout_s)

    def rcm_ok(self, now_s: float) -> bool:
        t = self._last_range_t_s
        return self.rcm.state is RcmState.RANGING and t is not None and now_s - t <= RCM_OK_AGE_S

    def imu_ok(self, now_s: float) -> bool:
        return self.imu.state is ImuState.MEASURING and self.imu.fresh(now_s, IMU_OK_AGE_S)

    def _sync_status(self) -> None:
        ex = self.nav.executor
        status = (ex.state, ex.plan_id or 0)
        if status != self._last_status:
            self._last_status = status
            self.host.endpoint.set_status(*status)

    # -- host link ---------------------------------------------------------------------------
    def _on_host_event(self, ev: RoverEvent, now_s: float) -> None:
        ep = self.host.endpoint
        if isinstance(ev, CommandReceived):
            plan = ev.plan_id if ev.command is OperatorCommand.START else None
            result = self.nav.on_command(now_s, ev.command, plan)
            self._sync_status()
            reason = Reason.OK if result.accepted else Reason.BAD_STATE
            ep.ack_command(ev.request_id, result.accepted, reason, result.reason, now_s=now_s)
        elif isinstance(ev, (ParamSetRequested, ParamGetRequested)):
            self.host.handle_param(ev, now_s)
        elif isinstance(ev, PlanReceived):
            result = self.nav.on_plan(now_s, ev.plan_id, ev.data)
            if result.accepted:
                ep.accept_plan(ev.plan_id, now_s=now_s, text=result.reason)
            else:
                busy = self.nav.state in (RunState.RUNNING, RunState.PAUSED,
                                          RunState.ESTOPPED)
                ep.reject_plan(ev.plan_id, Reason.BUSY if busy else Reason.INVALID_MISSION,
                               result.reason, now_s=now_s)
            self._last_status = None
            self._sync_status()
        elif isinstance(ev, LinkLost):
            self._event(now_s, LogLevel.WARNING, "LINK.LOST", "no frame from the host for "
                        f"{ep.config.link_timeout_s:g} s")
            if self.link_lost_pause and self.nav.state is RunState.RUNNING:
                self.nav.on_command(now_s, OperatorCommand.PAUSE, None, source="link")
        elif isinstance(ev, LinkRestored):
            self._event(now_s, LogLevel.INFO, "LINK.UP", "host link up")
        elif isinstance(ev, AuthRejected):
            self.auth_rejections += 1
            if self.log is not None:  # never answered on the air (no oracle)
                self.log.record("auth", now_s, reason=ev.reason, seq=ev.seq, type=ev.msg_type)
        elif isinstance(ev, PlanTransferExpired):
            self._event(now_s, LogLevel.WARNING, "UPLOAD.STALE",
                        f"upload of plan {ev.plan_id:08X} dropped: no activity")
        elif isinstance(ev, PeerUnsupported):
            self._event(now_s, LogLevel.WARNING, "LINK.UNSUPP",
                        f"the host does not support message type 0x{ev.msg_type:02X}")

    def _param_changed(self, name: str, value: float) -> None:
        if name == "safety.link_lost_pause":
            self.link_lost_pause = value >= 0.5
        if self.log is not None:
            self.log.record("param", self.now_s, name=name, value=value)

    # -- events ------------------------------------------------------------------------------
    def _event(self, now_s: float, level: LogLevel, code: str, text: str) -> None:
        self.host.event(level, code, text, now_s)
        self._host_dirty = True
        if self.log is not None:
            self.log.record("ev", now_s, lvl=level.name, code=code, text=text)

    def _flush_events(self, now_s: float) -> None:
        if self.nav.events:
            events, self.nav.events = self.nav.events, []
            for e in events:
                self._executor_event(e)
        if self.nav.notes:
            notes, self.nav.notes = self.nav.notes, []
            for n in notes:
                self._event(now_s, LogLevel.INFO, "NAV.INFO", n)
        for session in (self.rcm, self.imu):
            if session.events:
                devs, session.events = session.events, []
                for d in devs:
                    self._device_event(d)

    def _executor_event(self, e: ExecutorEvent) -> None:
        if len(self.executor_history) < HISTORY_MAX:
            self.executor_history.append((e.kind, e.message))
        level, code = _EVENT_CODES[e.kind]
        self._event(e.t_s, level, code, e.message)

    def _device_event(self, d: DeviceEvent) -> None:
        level = LogLevel.ERROR if d.error else LogLevel.INFO
        self._event(d.t_s, level, f"{d.device.upper()}.{d.code}", d.text)

    def motor_watchdog_tripped(self, now_s: float) -> None:
        self.motors_ok = False
        self._event(now_s, LogLevel.ERROR, "MOTOR.WDOG",
                    f"no motor update for {self.config.safety.watchdog_s:g} s: motors off")

    def motor_watchdog_cleared(self, now_s: float) -> None:
        self.motors_ok = True
        self._event(now_s, LogLevel.INFO, "MOTOR.OK", "motor updates resumed")

    def write_header(self, now_s: float, **extra: object) -> None:
        """The log's first record: what a replay needs to rebuild the navigation core."""
        if self.log is not None:
            self.log.record("hdr", now_s, v=LOG_VERSION, software=SOFTWARE_VERSION,
                            boot=f"{self.host.endpoint.boot_id:016x}",
                            nav=self.settings.to_json(), control_hz=self.config.control_hz,
                            **extra)
            self.log.flush()
            if self.log.failure is not None:  # at start-up: the runner's error, not a note
                raise LogError(f"{self.log.path}: cannot write the run log: "
                               f"{self.log.os_error}")

    def close(self, now_s: float, reason: str) -> None:
        """Stop: the wheel command is STOP from now on; the log gets an end record."""
        if self.closed:
            return
        self.nav.estop_now(now_s)
        self.closed = True
        # The operator hears it from the rover, not from a link timeout seconds later (the
        # loops write what is queued after closing).
        self._event(now_s, LogLevel.WARNING, "RUNNER.STOP", f"runner stopping: {reason}")
        self._collect(now_s)
        if self.log is not None:
            self.log.record("end", now_s, reason=reason)
            self.log.close()


__all__ = ["PORTS", "SOFTWARE_VERSION", "RoverCore", "nav_settings"]
