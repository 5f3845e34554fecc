"""The operator's session with one rover, sans-I/O: bytes and ``now_s`` in, a view out.

``HostSession`` wraps the link's ``HostEndpoint`` and the radio adapter (XBee transparent
or API mode) and keeps what the screens render as a frozen :class:`~rover_tui.host.view.
RoverView`: the link's health, the latest telemetry, the estimated track and raw fixes, one
row per anchor, the event log, the upload and the last command's outcome (all histories
bounded). It never opens a port, reads a clock or starts a thread, so the same class
serves the live link (``host.operator``), a replayed log (``host.replay``) and the tests.

Operator actions (``upload``, ``start``, ``pause``, ``resume``, ``abort``, ``reset``,
``set_param``) raise :class:`ActionRefused` with a sentence an operator can act on when
they cannot be sent (no rover heartbeat yet, read-only replay, nothing uploaded). The
emergency stop never raises: ``estop`` latches the wish and the session keeps sending ESTOP
(a new request each time the endpoint gives up) until the rover acknowledges it or its
telemetry shows ESTOPPED, including when the rover is only heard later.

Nothing the operator typed lives here (the Mission screen owns its buffer), so a link drop
or a reconnect loses nothing the operator cannot see again in the rover's telemetry.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from importlib.metadata import version

from rover_tui.errors import RoverError
from rover_tui.host.view import (
    Alarm,
    AlarmKind,
    AnchorRow,
    CommandResult,
    CommandStatus,
    EstopStatus,
    EventRow,
    EventSource,
    LinkView,
    RoverView,
    TelemetryView,
    UploadPhase,
    UploadView,
    reason_text,
)
from rover_tui.link.hostlink import (
    DEFAULT_CHUNK_BYTES,
    AnchorRange,
    LogLevel,
    Reason,
    RoverHeartbeat,
    Telemetry,
    TelemetryFlags,
    plan_id_of,
)
from rover_tui.link.hostlink_session import (
    AuthRejected,
    CommandAcked,
    CommandFailed,
    EventReceived,
    HeartbeatReceived,
    HostEndpoint,
    HostEvent,
    HostLinkConfig,
    LinkLost,
    LinkRestored,
    ParamAcked,
    ParamValueReceived,
    PeerUnsupported,
    RangesReceived,
    RoverRebooted,
    TelemetryReceived,
    UploadFailed,
    UploadProgress,
    UploadSucceeded,
)
from rover_tui.link.hostlink_wire import PROTOCOL_MAJOR
from rover_tui.link.rcm import describe_range_status
from rover_tui.link.transport import LinkState
from rover_tui.link.xbee import RadioAdapter, RadioPayload, TxReport, make_radio_adapter
from rover_tui.nav.mission import Mission, Plan, encode_plan, plan_path
from rover_tui.nav.types import OperatorCommand, Pose2D, RunState

__all__ = ["SOFTWARE_VERSION", "ActionRefused", "HistoryLimits", "HostSession"]

SOFTWARE_VERSION = f"tui-{version('rover_tui')}"
_AUTH_LOG_EVERY_S = 10.0  # refused frames: log the first, then a count this often
_ROVER_AUTH_ALARM_S = 30.0  # show "the rover refused frames" this long after it grew


class ActionRefused(RoverError):
    """An operator action the session will not send now; the message says why and what to
    do instead."""


@dataclass(frozen=True, slots=True)
class HistoryLimits:
    """Bounds on what the session remembers (the view is rebuilt from these at 10 Hz)."""

    track_points: int = 3000
    """Estimated positions kept for the trajectory plot."""
    track_min_step_m: float = 0.005
    """A new track point only when the estimate moved this far (a standing rover does not
    fill the history with noise, and 3000 points cover 15 m of driving)."""
    fixes: int = 3000
    """Raw multilateration fixes kept."""
    events: int = 500
    """Event-log rows kept (rover log lines, operator actions, link changes)."""
    anchor_rate_window_s: float = 5.0
    """An anchor's update rate is measured over its reports in this window."""


@dataclass(slots=True)
class _Anchor:
    entry: AnchorRange
    heard_s: float
    arrivals: deque[float]
    reports: int = 1


class HostSession:
    """One operator session with one rover; see the module docstring."""

    def __init__(
        self,
        key: bytes,
        *,
        start_s: float,
        api_mode: int = 0,
        rover_id: int | None = None,
        config: HostLinkConfig | None = None,
        limits: HistoryLimits | None = None,
        counter_offset: int | None = None,
        read_only: bool = False,
        url: str = "",
        radio: RadioAdapter | None = None,
    ) -> None:
        """``api_mode`` is the XBee AP setting (0 transparent, 1 API, 2 API escaped);
        ``read_only`` makes every action refuse (a replayed log)."""
        self._ep = HostEndpoint(key, rover_id=rover_id, start_s=start_s,
                                software_version=SOFTWARE_VERSION, config=config,
                                counter_offset=counter_offset)
        self._radio = radio if radio is not None else make_radio_adapter(api_mode)
        self._limits = limits or HistoryLimits()
        self._read_only = read_only
        self._start_s = start_s
        self._url = url
        self._revision = 0
        self._transport: LinkState | None = None
        self._transport_detail = ""
        self._transport_open_s: float | None = None
        self._heartbeat: RoverHeartbeat | None = None
        self._telemetry: Telemetry | None = None
        self._telemetry_s = 0.0
        lim = self._limits
        self._track: deque[tuple[float, float]] = deque(maxlen=lim.track_points)
        self._fixes: deque[tuple[float, float]] = deque(maxlen=lim.fixes)
        self._last_fix: tuple[int, int, int] | None = None
        self._anchors: dict[int, _Anchor] = {}
        self._events: deque[EventRow] = deque(maxlen=lim.events)
        self._upload = UploadView()
        self._upload_name = ""
        self._uploaded_plan_id: int | None = None
        self._sent_plan: Plan | None = None  # the plan of the upload in flight
        self._plan: Plan | None = None  # the plan of the accepted upload, for drawing
        self._requests: dict[int, str] = {}
        self._last_command: CommandResult | None = None
        self._estop = EstopStatus.NONE
        self._estop_request: int | None = None
        self._radio_tx_failures = 0
        self._auth_logged: tuple[float, int] | None = None
        self._auth_rejected = 0  # refused rover frames, not counting unknown_boot
        self._rover_auth_base: int | None = None
        self._rover_auth_seen = 0
        self._rover_auth_grew_s: float | None = None
        self._fault_text = ""

    # --- Read-only state -------------------------------------------------------------

    @property
    def endpoint(self) -> HostEndpoint:
        return self._ep

    @property
    def ready(self) -> bool:
        return self._ep.ready

    @property
    def read_only(self) -> bool:
        return self._read_only

    @property
    def revision(self) -> int:
        return self._revision

    @property
    def estop_status(self) -> EstopStatus:
        return self._estop

    @property
    def uploaded_plan_id(self) -> int | None:
        return self._uploaded_plan_id

    @property
    def telemetry(self) -> Telemetry | None:
        return self._telemetry

    @property
    def upload_view(self) -> UploadView:
        return self._upload

    @property
    def last_command(self) -> CommandResult | None:
        return self._last_command

    def set_url(self, url: str) -> None:
        """Where the link goes (known late for a simulated rover), for the link panel."""
        self._url = url
        self._revision += 1

    # --- Bytes in / out ----------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> list[HostEvent]:
        """Bytes read from the port (raw radio output: XBee API frames in API mode)."""
        events: list[HostEvent] = []
        for item in self._radio.unwrap(data):
            if isinstance(item, RadioPayload):
                if self._radio.packetized:
                    events += self._ep.receive_packet(item.data, now_s)
                else:
                    events += self._ep.receive(item.data, now_s)
            elif isinstance(item, TxReport) and not item.delivered:
                self._radio_tx_failures += 1
                self._revision += 1
        self._apply(events, now_s)
        return events

    def poll(self, now_s: float) -> list[HostEvent]:
        """Heartbeats, retries, timeouts and the e-stop resend; call at >= 10 Hz."""
        events = self._ep.poll(now_s)
        self._apply(events, now_s)
        if self._estop is EstopStatus.REQUESTED:
            self._send_estop(now_s)
        return events

    def outgoing(self) -> list[bytes]:
        """Bytes to write to the port, one radio packet per item (API mode) or stream
        pieces (transparent mode). In a read-only session they are dropped."""
        frames = self._ep.outgoing()
        if self._read_only:
            return []
        return [self._radio.wrap(f) for f in frames]

    def transport_changed(self, state: LinkState, detail: str, now_s: float) -> None:
        """The port's state (from ``link.transport``); shown at once, before any timeout."""
        previous = self._transport
        self._transport = state
        self._transport_detail = detail
        self._revision += 1
        if state is previous:
            return
        if state is LinkState.OPEN:
            self._transport_open_s = now_s
            self._log(now_s, EventSource.LINK, LogLevel.INFO, "PORT.OPEN", f"port open: {detail}")
        elif state is LinkState.LOST:
            self._transport_open_s = None
            self._log(now_s, EventSource.LINK, LogLevel.ERROR, "PORT.LOST", f"port lost: {detail}")
        elif state is LinkState.CLOSED:
            self._transport_open_s = None
            self._log(now_s, EventSource.LINK, LogLevel.INFO, "PORT.CLOSED", "port closed")

    # --- Operator actions --------------------------------------------------------------

    def _check_can_send(self, what: str) -> None:
        if self._read_only:
            raise ActionRefused(f"{what}: this is a replayed log, it cannot command a rover")
        if not self._ep.ready:
            raise ActionRefused(
                f"{what}: no rover heard yet (no verified heartbeat) - check the link")

    def upload(self, mission: Mission, now_s: float) -> int:
        """Upload a mission's plan; returns its plan id. The outcome arrives as events."""
        self._check_can_send("upload")
        data = encode_plan(mission)
        self._ep.upload(data, now_s)
        pid = plan_id_of(data)
        self._upload_name = mission.name
        self._sent_plan = self._display_plan(mission)
        chunks = -(-len(data) // DEFAULT_CHUNK_BYTES)
        self._upload = UploadView(UploadPhase.UPLOADING, pid, mission.name, 0, chunks)
        self._log(now_s, EventSource.OPERATOR, LogLevel.INFO, "UPLOAD",
                  f"upload '{mission.name}' plan 0x{pid:08X} ({len(data)} B)")
        return pid

    def _display_plan(self, mission: Mission) -> Plan:
        """Where the plan goes on the floor: from its own start, else from where the rover
        is now (that is where a relative mission starts), else from the site origin."""
        if mission.start is not None:
            return plan_path(mission)
        t = self._telemetry
        if t is not None and t.heading_deg is not None:
            return plan_path(mission, Pose2D(t.x_mm / 1000.0, t.y_mm / 1000.0,
                                             math.radians(t.heading_deg)))
        return plan_path(mission, Pose2D(0.0, 0.0, 0.0))

    def start(self, now_s: float, plan_id: int | None = None) -> int:
        """START the plan this session uploaded (or ``plan_id``, a plan the operator sees
        loaded in telemetry)."""
        self._check_can_send("start")
        pid = plan_id if plan_id is not None else self._uploaded_plan_id
        if pid is None:
            raise ActionRefused("start: upload a mission first (the rover runs only the plan "
                                "you name)")
        return self._command(OperatorCommand.START, now_s, plan_id=pid)

    def pause(self, now_s: float) -> int:
        self._check_can_send("pause")
        return self._command(OperatorCommand.PAUSE, now_s)

    def resume(self, now_s: float) -> int:
        self._check_can_send("resume")
        return self._command(OperatorCommand.RESUME, now_s)

    def abort(self, now_s: float) -> int:
        self._check_can_send("abort")
        return self._command(OperatorCommand.ABORT, now_s)

    def reset(self, now_s: float) -> int:
        """Clear a latched e-stop, fault, abort or completion (the rover decides)."""
        self._check_can_send("reset")
        return self._command(OperatorCommand.RESET, now_s)

    def set_param(self, name: str, value: float, now_s: float) -> int:
        self._check_can_send(f"set {name}")
        rid = self._ep.set_param(name, value, now_s)
        self._pending(rid, name, now_s)
        self._log(now_s, EventSource.OPERATOR, LogLevel.INFO, "PARAM", f"set {name} = {value:g}")
        return rid

    def estop(self, now_s: float) -> None:
        """Emergency stop: latched here and re-sent until the rover acknowledges it."""
        if self._read_only:
            raise ActionRefused("e-stop: this is a replayed log; stop the live rover from a "
                                "live session")
        self._estop = EstopStatus.REQUESTED
        self._revision += 1
        where = "" if self._ep.ready else " (no rover heard yet: sent as soon as it is)"
        self._log(now_s, EventSource.OPERATOR, LogLevel.CRITICAL, "ESTOP",
                  f"E-STOP pressed{where}")
        self._send_estop(now_s)

    def perform(self, action: str, now_s: float, *, mission: Mission | None = None) -> None:
        """An operator action by name (the TUI's keys and palette): ``upload`` (of
        ``mission``), ``start`` (the uploaded plan, else the plan the rover shows loaded),
        ``pause``, ``resume``, ``abort``, ``reset`` or ``estop``."""
        if action == "upload":
            if mission is None:
                raise ActionRefused("upload: no valid mission - open or fix one on the "
                                    "Mission screen (1)")
            self.upload(mission, now_s)
        elif action == "start":
            plan = self._state()[1]
            self.start(now_s, None if self._uploaded_plan_id is not None else plan)
        elif action in ("pause", "resume", "abort", "reset", "estop"):
            getattr(self, action)(now_s)
        else:
            raise ActionRefused(f"unknown action {action!r}")

    def note(self, text: str, now_s: float, *, code: str = "NOTE",
             source: EventSource = EventSource.OPERATOR,
             level: LogLevel = LogLevel.INFO) -> None:
        """Add a row to the event log (a replay marks the operator's recorded actions)."""
        self._log(now_s, source, level, code, text)

    def _command(self, cmd: OperatorCommand, now_s: float, *, plan_id: int | None = None,
                 ) -> int:
        rid = self._ep.command(cmd, now_s, plan_id=plan_id)
        self._pending(rid, cmd.name, now_s)
        extra = f" plan 0x{plan_id:08X}" if plan_id is not None else ""
        self._log(now_s, EventSource.OPERATOR, LogLevel.INFO, cmd.name, f"{cmd.name}{extra} sent")
        return rid

    def _pending(self, rid: int, name: str, now_s: float) -> None:
        self._requests[rid] = name
        self._last_command = CommandResult(rid, name, CommandStatus.PENDING, "waiting for the "
                                           "rover", True, now_s)
        self._revision += 1

    def _send_estop(self, now_s: float) -> None:
        if self._estop_request is not None or not self._ep.ready:
            return
        rid = self._ep.command(OperatorCommand.ESTOP, now_s)
        self._estop_request = rid
        self._pending(rid, OperatorCommand.ESTOP.name, now_s)

    # --- Events -> state -----------------------------------------------------------------

    def _log(self, now_s: float, source: EventSource, level: LogLevel, code: str,
             text: str) -> None:
        self._events.append(EventRow(now_s - self._start_s, source, level, code, text))
        self._revision += 1

    def _apply(self, events: list[HostEvent], now_s: float) -> None:
        for ev in events:
            self._revision += 1
            if isinstance(ev, TelemetryReceived):
                self._on_telemetry(ev.telemetry, now_s)
            elif isinstance(ev, RangesReceived):
                for entry in ev.batch.ranges:
                    self._on_range(entry, now_s)
            elif isinstance(ev, HeartbeatReceived):
                self._on_heartbeat(ev.heartbeat, now_s)
            elif isinstance(ev, EventReceived):
                log = ev.log
                self._log(now_s, EventSource.ROVER, log.level, log.code, log.text)
                if log.level >= LogLevel.ERROR:
                    self._fault_text = f"{log.code}: {log.text}"
            elif isinstance(ev, CommandAcked):
                self._on_ack(ev, now_s)
            elif isinstance(ev, CommandFailed):
                self._on_failed(ev, now_s)
            elif isinstance(ev, (ParamAcked, ParamValueReceived)):
                self._on_param(ev, now_s)
            elif isinstance(ev, UploadProgress):
                self._upload = UploadView(UploadPhase.UPLOADING, ev.plan_id, self._upload_name,
                                          ev.chunks_acked, ev.chunk_count)
            elif isinstance(ev, UploadSucceeded):
                self._uploaded_plan_id = ev.plan_id
                self._plan = self._sent_plan
                self._upload = UploadView(UploadPhase.ACCEPTED, ev.plan_id, self._upload_name,
                                          self._upload.chunk_count, self._upload.chunk_count,
                                          ev.text)
                self._log(now_s, EventSource.LINK, LogLevel.INFO, "UPLOAD.OK",
                          f"rover accepted plan 0x{ev.plan_id:08X}" + (
                              f": {ev.text}" if ev.text else ""))
            elif isinstance(ev, UploadFailed):
                self._on_upload_failed(ev, now_s)
            elif isinstance(ev, AuthRejected):
                self._on_auth_rejected(ev, now_s)
            elif isinstance(ev, LinkLost):
                self._log(now_s, EventSource.LINK, LogLevel.ERROR, "LINK.LOST",
                          f"link lost: no rover frame for {self._ep.config.link_timeout_s:g} s")
            elif isinstance(ev, LinkRestored):
                self._log(now_s, EventSource.LINK, LogLevel.INFO, "LINK.OK", "rover heard")
            elif isinstance(ev, RoverRebooted):
                self._on_rebooted(now_s)
            elif isinstance(ev, PeerUnsupported):
                self._log(now_s, EventSource.LINK, LogLevel.WARNING, "UNSUPPORTED",
                          f"the rover does not support message type 0x{ev.msg_type:02X}")

    def _on_telemetry(self, t: Telemetry, now_s: float) -> None:
        self._telemetry = t
        self._telemetry_s = now_s
        if t.flags & TelemetryFlags.POSITION_VALID:
            p = (t.x_mm / 1000.0, t.y_mm / 1000.0)
            prev = self._track[-1] if self._track else None
            if prev is None or math.hypot(p[0] - prev[0], p[1] - prev[1]) >= (
                    self._limits.track_min_step_m):
                self._track.append(p)
        fix = t.fix
        if fix is not None:
            key = (fix.x_mm, fix.y_mm, fix.age_ms)
            last = self._last_fix
            if last is None or (fix.x_mm, fix.y_mm) != last[:2] or fix.age_ms < last[2]:
                self._fixes.append((fix.x_mm / 1000.0, fix.y_mm / 1000.0))
            self._last_fix = key
        if self._estop is EstopStatus.REQUESTED and t.state is RunState.ESTOPPED:
            self._estop = EstopStatus.ACKED
        elif self._estop is EstopStatus.ACKED and t.state is not RunState.ESTOPPED:
            self._estop = EstopStatus.NONE  # reset on the rover (by us or another host)

    def _on_range(self, entry: AnchorRange, now_s: float) -> None:
        a = self._anchors.get(entry.anchor_id)
        if a is None:
            self._anchors[entry.anchor_id] = _Anchor(entry, now_s, deque([now_s], maxlen=64))
            return
        a.entry, a.heard_s = entry, now_s
        a.reports += 1
        a.arrivals.append(now_s)
        window = self._limits.anchor_rate_window_s
        while len(a.arrivals) > 2 and now_s - a.arrivals[0] > window:
            a.arrivals.popleft()

    def _on_heartbeat(self, hb: RoverHeartbeat, now_s: float) -> None:
        first = self._heartbeat is None
        self._heartbeat = hb
        if first:
            self._log(now_s, EventSource.LINK, LogLevel.INFO, "ROVER",
                      f"rover {hb.rover_id} heard: {hb.software_version or 'unknown software'}, "
                      f"protocol {hb.protocol_major}.{hb.protocol_minor}, {hb.state.name}")
            if hb.protocol_major != PROTOCOL_MAJOR:
                self._log(now_s, EventSource.LINK, LogLevel.ERROR, "PROTOCOL",
                          f"the rover speaks protocol {hb.protocol_major}, this TUI "
                          f"{PROTOCOL_MAJOR}")
        if self._rover_auth_base is None:
            self._rover_auth_base = self._rover_auth_seen = hb.auth_failures
        elif hb.auth_failures > self._rover_auth_seen:
            self._log(now_s, EventSource.LINK, LogLevel.WARNING, "AUTH.ROVER",
                      f"the rover refused {hb.auth_failures - self._rover_auth_seen} "
                      "host-direction frame(s): bad tag or replayed counter")
            self._rover_auth_seen = hb.auth_failures
            self._rover_auth_grew_s = now_s
        if self._estop is EstopStatus.REQUESTED and hb.state is RunState.ESTOPPED:
            self._estop = EstopStatus.ACKED

    def _on_ack(self, ev: CommandAcked, now_s: float) -> None:
        name = self._requests.pop(ev.request_id, ev.command.name)
        if ev.accepted:
            status, text, level = CommandStatus.ACCEPTED, "accepted", LogLevel.INFO
        else:
            status, text = CommandStatus.REFUSED, "refused: " + reason_text(ev.reason, ev.text)
            level = LogLevel.WARNING
        self._last_command = CommandResult(ev.request_id, name, status, text, True, now_s)
        self._log(now_s, EventSource.LINK, level, f"{name}.ACK", f"{name} {text}")
        if ev.command is OperatorCommand.ESTOP and ev.request_id == self._estop_request:
            self._estop_request = None
            if ev.accepted:
                self._estop = EstopStatus.ACKED
        elif (ev.command is OperatorCommand.RESET and ev.accepted
              and self._estop is EstopStatus.ACKED):
            self._estop = EstopStatus.NONE

    def _on_failed(self, ev: CommandFailed, now_s: float) -> None:
        name = self._requests.pop(ev.request_id,
                                  ev.command.name if ev.command is not None else ev.kind)
        known = ev.outcome_known
        text = f"no answer ({ev.reason.name})" + (
            "" if known else ": it may or may not have happened - check the telemetry")
        self._last_command = CommandResult(ev.request_id, name, CommandStatus.FAILED, text,
                                           known, now_s)
        self._log(now_s, EventSource.LINK, LogLevel.WARNING, f"{name}.FAIL", f"{name} {text}")
        if ev.request_id == self._estop_request:
            self._estop_request = None  # poll() sends a fresh ESTOP request

    def _on_param(self, ev: ParamAcked | ParamValueReceived, now_s: float) -> None:
        name = self._requests.pop(ev.request_id, ev.name)
        if isinstance(ev, ParamValueReceived):
            status, text = CommandStatus.ACCEPTED, f"= {ev.value:g}"
        elif ev.accepted:
            status, text = CommandStatus.ACCEPTED, "accepted"
        else:
            status, text = CommandStatus.REFUSED, "refused: " + reason_text(ev.reason, ev.text)
        self._last_command = CommandResult(ev.request_id, name, status, text, True, now_s)
        self._log(now_s, EventSource.LINK, LogLevel.INFO, "PARAM", f"{name} {text}")

    def _on_upload_failed(self, ev: UploadFailed, now_s: float) -> None:
        refused = not ev.reason.is_local and ev.reason is not Reason.UNSUPPORTED
        phase = UploadPhase.REFUSED if refused else UploadPhase.FAILED
        text = reason_text(ev.reason, ev.text)
        if not ev.outcome_known:
            text += " - outcome unknown: check the plan id in telemetry"
        self._upload = UploadView(phase, ev.plan_id, self._upload_name,
                                  self._upload.chunks_acked, self._upload.chunk_count, text,
                                  ev.outcome_known)
        word = "refused" if refused else "failed"
        self._log(now_s, EventSource.LINK, LogLevel.ERROR, "UPLOAD.FAIL",
                  f"upload of plan 0x{ev.plan_id:08X} {word}: {text}")

    def _on_auth_rejected(self, ev: AuthRejected, now_s: float) -> None:
        """Log the first refused frame, then a count every ``_AUTH_LOG_EVERY_S`` (a wrong
        key refuses every frame: one row each would bury the log)."""
        if ev.reason == "unknown_boot":
            return  # rover frames that arrived before its first heartbeat: normal at connect
        self._auth_rejected += 1
        if self._auth_logged is None:
            self._auth_logged = (now_s, 0)
            self._log(now_s, EventSource.LINK, LogLevel.WARNING, "AUTH",
                      f"refused a rover frame ({ev.reason}): wrong key, tampering or replay")
            return
        t0, count = self._auth_logged
        count += 1
        if now_s - t0 >= _AUTH_LOG_EVERY_S:
            self._log(now_s, EventSource.LINK, LogLevel.WARNING, "AUTH",
                      f"refused {count} more rover frame(s) (last: {ev.reason})")
            t0, count = now_s, 0
        self._auth_logged = (t0, count)

    def _on_rebooted(self, now_s: float) -> None:
        self._log(now_s, EventSource.LINK, LogLevel.WARNING, "ROVER.REBOOT",
                  "the rover restarted: pending requests failed, check its plan before START")
        if self._estop is EstopStatus.ACKED:
            self._estop = EstopStatus.NONE
        self._estop_request = None
        self._rover_auth_base = None
        self._anchors.clear()
        if self._upload.phase is UploadPhase.UPLOADING:
            self._upload = UploadView(UploadPhase.FAILED, self._upload.plan_id,
                                      self._upload_name, reason="ROVER_REBOOTED")

    # --- The view --------------------------------------------------------------------------

    def _state(self) -> tuple[RunState | None, int | None]:
        if self._heartbeat is None and self._telemetry is None:
            return None, None
        state = self._ep.rover_state
        plan = self._ep.rover_plan_id
        return state, (plan if state is not RunState.IDLE else None)

    def view(self, now_s: float) -> RoverView:
        """A frozen snapshot of everything the screens show, at ``now_s``."""
        state, plan = self._state()
        link = self._link_view(now_s)
        return RoverView(
            now_s=now_s,
            revision=self._revision,
            link=link,
            state=state,
            plan_id=plan,
            telemetry=self._telemetry_view(now_s),
            anchors=tuple(self._anchor_row(a, now_s)
                          for _, a in sorted(self._anchors.items())),
            track_m=tuple(self._track),
            fixes_m=tuple(self._fixes),
            events=tuple(self._events),
            upload=self._upload,
            uploaded_plan_id=self._uploaded_plan_id,
            plan=self._plan,
            last_command=self._last_command,
            estop=self._estop,
            alarms=self._alarms(link, state, now_s),
            read_only=self._read_only,
        )

    def _link_view(self, now_s: float) -> LinkView:
        st = self._ep.stats(now_s)
        hb = self._heartbeat
        proto = (hb.protocol_major, hb.protocol_minor) if hb is not None else None
        return LinkView(
            transport=self._transport,
            transport_detail=self._transport_detail,
            ready=self._ep.ready,
            link_ok=self._ep.link_ok(now_s),
            heartbeat_age_s=st.heartbeat_age_s,
            loss_ratio=st.loss_ratio,
            frames_received=st.frames_received,
            frames_lost=st.frames_lost,
            frames_sent=st.frames_sent,
            retries=st.retries,
            rtt_s=st.rtt_smoothed_s,
            crc_errors=st.crc_errors,
            bad_frames=st.bad_frames,
            auth_failures=self._auth_rejected,
            rover_auth_failures=st.rover_auth_failures,
            radio_tx_failures=self._radio_tx_failures,
            rover_id=hb.rover_id if hb is not None else None,
            rover_software=hb.software_version if hb is not None else "",
            rover_protocol=proto,
            protocol_mismatch=proto is not None and proto[0] != PROTOCOL_MAJOR,
            boot_id=self._ep.boot_id,
            url=self._url,
        )

    def _telemetry_view(self, now_s: float) -> TelemetryView | None:
        t = self._telemetry
        if t is None:
            return None
        c = t.cov
        fix = t.fix
        return TelemetryView(
            age_s=now_s - self._telemetry_s,
            rover_time_ms=t.rover_time_ms,
            state=t.state,
            plan_id=t.plan_id,
            step_index=t.step_index,
            step_count=t.step_count,
            x_m=t.x_mm / 1000.0,
            y_m=t.y_mm / 1000.0,
            vx_m_s=t.vx_mm_s / 1000.0,
            vy_m_s=t.vy_mm_s / 1000.0,
            std_x_m=c.std_x_mm / 1000.0,
            std_y_m=c.std_y_mm / 1000.0,
            std_vx_m_s=c.std_vx_mm_s / 1000.0,
            std_vy_m_s=c.std_vy_mm_s / 1000.0,
            heading_deg=t.heading_deg,
            heading_std_deg=t.heading_std_deg,
            imu_yaw_deg=t.imu_yaw_deg,
            yaw_offset_deg=t.yaw_offset_deg,
            left_pwm_pct=t.left_pwm_pct,
            right_pwm_pct=t.right_pwm_pct,
            flags=t.flags,
            fix_x_m=fix.x_mm / 1000.0 if fix is not None else None,
            fix_y_m=fix.y_mm / 1000.0 if fix is not None else None,
            fix_age_ms=fix.age_ms if fix is not None else None,
        )

    @staticmethod
    def _anchor_row(a: _Anchor, now_s: float) -> AnchorRow:
        e = a.entry
        arr = a.arrivals
        span = arr[-1] - arr[0] if len(arr) > 1 else 0.0
        rate = (len(arr) - 1) / span if span > 0 else None
        return AnchorRow(
            anchor_id=e.anchor_id,
            prm_mm=e.prm_mm, cre_mm=e.cre_mm, fre_mm=e.fre_mm,
            prm_err_mm=e.prm_err_mm, cre_err_mm=e.cre_err_mm, fre_err_mm=e.fre_err_mm,
            measurement_type=e.measurement_type,
            range_status=e.range_status,
            status_text=describe_range_status(e.range_status),
            requester_led=e.requester_led_flags,
            responder_led=e.responder_led_flags,
            predicted_mm=e.predicted_mm,
            innovation_mm=e.innovation_mm,
            verdict=e.verdict,
            rate_hz=rate,
            age_s=now_s - a.heard_s + e.age_ms / 1000.0,
            reports=a.reports,
        )

    def _alarms(self, link: LinkView, state: RunState | None, now_s: float,
                ) -> tuple[Alarm, ...]:
        alarms: list[Alarm] = []
        timeout = self._ep.config.link_timeout_s
        if link.transport is LinkState.LOST:
            alarms.append(Alarm(AlarmKind.LINK_LOST, "LINK LOST",
                                f"port lost: {link.transport_detail}"))
        elif link.transport is LinkState.CLOSED:
            alarms.append(Alarm(AlarmKind.LINK_LOST, "LINK CLOSED", "the port is closed"))
        elif link.ready and not link.link_ok:
            age = link.heartbeat_age_s
            since = f"{age:.1f} s" if age is not None else "a while"
            alarms.append(Alarm(AlarmKind.LINK_LOST, "LINK LOST",
                                f"no rover frame for {since} (timeout {timeout:g} s)"))
        elif (not link.ready and self._transport_open_s is not None
              and now_s - self._transport_open_s > timeout):
            alarms.append(Alarm(AlarmKind.LINK_LOST, "NO ROVER",
                                f"port open for {now_s - self._transport_open_s:.0f} s, no "
                                "verified rover heartbeat"))
        if self._estop is EstopStatus.REQUESTED:
            where = "retrying" if link.ready else "no rover heard: sent as soon as it is"
            alarms.append(Alarm(AlarmKind.ESTOP, "E-STOP SENT",
                                f"not yet acknowledged by the rover ({where})"))
        elif state is RunState.ESTOPPED:
            alarms.append(Alarm(AlarmKind.ESTOP, "E-STOPPED",
                                "latched on the rover: RESET when it is safe"))
        if state is RunState.FAULT:
            alarms.append(Alarm(AlarmKind.FAULT, "ROVER FAULT",
                                self._fault_text or "safe stop after a fault; see the events"))
        if link.auth_failures and not link.ready:
            alarms.append(Alarm(AlarmKind.AUTH, "AUTHENTICATION FAILING",
                                f"{link.auth_failures} rover frame(s) refused: wrong key file?"))
        elif (self._rover_auth_grew_s is not None
              and now_s - self._rover_auth_grew_s <= _ROVER_AUTH_ALARM_S):
            n = self._rover_auth_seen - (self._rover_auth_base or 0)
            alarms.append(Alarm(AlarmKind.AUTH, "ROVER REFUSED FRAMES",
                                f"{n} host-direction frame(s) failed authentication on the "
                                "rover: tampering, a replay or another host"))
        if link.protocol_mismatch and link.rover_protocol is not None:
            alarms.append(Alarm(AlarmKind.PROTOCOL, "PROTOCOL MISMATCH",
                                f"rover protocol {link.rover_protocol[0]}, TUI {PROTOCOL_MAJOR}"))
        return tuple(alarms)
