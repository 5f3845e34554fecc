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

The session owns the endpoint, the port's state, the e-stop latch, the event log and the
dispatch of endpoint events; the parts that need none of that sit beside it, each in its
own module: ``session_requests`` (what became of each command, parameter write and the
upload), ``session_history`` (the bounded track, fixes and per-anchor records),
``session_auth`` (refused frames both ways, logged sparingly), ``session_link_lost`` (the
rover's ``safety.on_link_lost``, asked once per rover boot and again after an unanswered
query) and ``session_view`` (the pure translation of all that into the view's link panel,
telemetry and alarms).
``HistoryLimits`` is re-exported here.

Nothing the operator typed lives here (the Mission screen owns its buffer), so a link drop
or a reconnect loses nothing the operator cannot see again in the rover's telemetry.
"""

from __future__ import annotations

import math
from collections import deque
from importlib.metadata import version

from rover_tui.errors import RoverError
from rover_tui.host.session_auth import AuthWatch
from rover_tui.host.session_history import HistoryLimits, TrackHistory
from rover_tui.host.session_link_lost import (
    LINK_LOST_ACTIONS,
    LINK_LOST_PARAM,
    LinkLostSetting,
)
from rover_tui.host.session_requests import RequestBook
from rover_tui.host.session_view import alarms, link_view, telemetry_view
from rover_tui.host.view import (
    CommandResult,
    EstopStatus,
    EventRow,
    EventSource,
    RoverView,
    UploadView,
)
from rover_tui.link.hostlink import (
    DEFAULT_CHUNK_BYTES,
    LogLevel,
    RoverHeartbeat,
    Telemetry,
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
from rover_tui.link.transport import LinkState
from rover_tui.link.xbee import RadioAdapter, RadioPayload, TxReport, make_radio_adapter
from rover_tui.nav.mission import Mission, Plan, encode_plan, plan_path
from rover_tui.nav.types import OperatorCommand, Pose2D, RunState

__all__ = ["SOFTWARE_VERSION", "ActionRefused", "HistoryLimits", "HostSession"]

SOFTWARE_VERSION = f"tui-{version('rover_tui')}"


class ActionRefused(RoverError):
    """An operator action the session will not send now; the message says why and what to
    do instead."""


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
        self._history = TrackHistory(self._limits)
        self._events: deque[EventRow] = deque(maxlen=self._limits.events)
        self._book = RequestBook(self._log)  # commands, parameters and the upload
        self._estop = EstopStatus.NONE
        self._estop_request: int | None = None
        self._radio_tx_failures = 0
        self._auth = AuthWatch(self._log)
        self._link_lost = LinkLostSetting(self._log)  # the rover's safety.on_link_lost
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
        return self._book.uploaded_plan_id

    @property
    def telemetry(self) -> Telemetry | None:
        return self._telemetry

    @property
    def upload_view(self) -> UploadView:
        return self._book.upload

    @property
    def last_command(self) -> CommandResult | None:
        return self._book.last_command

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
        chunks = -(-len(data) // DEFAULT_CHUNK_BYTES)
        self._book.upload_started(pid, mission.name, chunks, self._display_plan(mission))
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
        pid = plan_id if plan_id is not None else self._book.uploaded_plan_id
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
        ``pause``, ``resume``, ``abort``, ``reset``, ``estop``, or ``link_lost_pause`` /
        ``link_lost_continue`` (the rover's ``safety.on_link_lost`` for the rest of its run)."""
        if action == "upload":
            if mission is None:
                raise ActionRefused("upload: no valid mission - open or fix one on the "
                                    "Mission screen (1)")
            self.upload(mission, now_s)
        elif action == "start":
            plan = self._state()[1]
            self.start(now_s, None if self._book.uploaded_plan_id is not None else plan)
        elif action in ("pause", "resume", "abort", "reset", "estop"):
            getattr(self, action)(now_s)
        elif action in LINK_LOST_ACTIONS:
            self.set_param(LINK_LOST_PARAM, LINK_LOST_ACTIONS[action], now_s)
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
        self._book.pending(rid, name, now_s)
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
                    self._history.add_range(entry, now_s)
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
                if not self._link_lost.on_param(ev, now_s):
                    self._book.on_param(ev, now_s)
            elif isinstance(ev, UploadProgress):
                self._book.on_upload_progress(ev)
            elif isinstance(ev, UploadSucceeded):
                self._book.on_upload_succeeded(ev, now_s)
            elif isinstance(ev, UploadFailed):
                self._book.on_upload_failed(ev, now_s)
            elif isinstance(ev, AuthRejected):
                self._auth.on_rejected(ev, now_s)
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
        self._history.add_telemetry(t)
        if self._estop is EstopStatus.REQUESTED and t.state is RunState.ESTOPPED:
            self._estop = EstopStatus.ACKED
        elif self._estop is EstopStatus.ACKED and t.state is not RunState.ESTOPPED:
            self._estop = EstopStatus.NONE  # reset on the rover (by us or another host)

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
        self._auth.on_rover_count(hb.auth_failures, now_s)
        if self._estop is EstopStatus.REQUESTED and hb.state is RunState.ESTOPPED:
            self._estop = EstopStatus.ACKED
        if not self._read_only:  # a replay sends nothing: it would only time out
            self._link_lost.ask(self._ep, now_s)

    def _on_ack(self, ev: CommandAcked, now_s: float) -> None:
        self._book.on_ack(ev, now_s)
        if ev.command is OperatorCommand.ESTOP and ev.request_id == self._estop_request:
            self._estop_request = None
            if ev.accepted:
                self._estop = EstopStatus.ACKED
        elif (ev.command is OperatorCommand.RESET and ev.accepted
              and self._estop is EstopStatus.ACKED):
            self._estop = EstopStatus.NONE

    def _on_failed(self, ev: CommandFailed, now_s: float) -> None:
        if self._link_lost.on_failed(ev):
            return  # the session's own query: the value stays unknown, nothing to tell
        estop = ev.request_id == self._estop_request
        self._book.on_failed(ev, now_s, retried=estop and self._estop is EstopStatus.REQUESTED)
        if estop:
            self._estop_request = None  # poll() sends a fresh ESTOP request

    def _on_rebooted(self, now_s: float) -> None:
        self._log(now_s, EventSource.LINK, LogLevel.WARNING, "ROVER.REBOOT",
                  "the rover restarted: pending requests failed, check its plan before START")
        if self._estop is EstopStatus.ACKED:
            self._estop = EstopStatus.NONE
        self._estop_request = None
        self._auth.rover_rebooted()
        self._link_lost.rover_rebooted()
        self._history.clear_anchors()
        self._book.rover_rebooted()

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
        link = link_view(self._ep, now_s, heartbeat=self._heartbeat, transport=self._transport,
                         transport_detail=self._transport_detail,
                         auth_failures=self._auth.rejected,
                         radio_tx_failures=self._radio_tx_failures, url=self._url)
        return RoverView(
            now_s=now_s,
            revision=self._revision,
            link=link,
            state=state,
            plan_id=plan,
            telemetry=telemetry_view(self._telemetry, now_s - self._telemetry_s),
            anchors=self._history.anchor_rows(now_s),
            track_m=self._history.track_m,
            fixes_m=self._history.fixes_m,
            events=tuple(self._events),
            upload=self._book.upload,
            uploaded_plan_id=self._book.uploaded_plan_id,
            plan=self._book.plan,
            last_command=self._book.last_command,
            estop=self._estop,
            alarms=alarms(link, state, now_s, link_timeout_s=self._ep.config.link_timeout_s,
                          transport_open_s=self._transport_open_s, estop=self._estop,
                          fault_text=self._fault_text,
                          rover_refused=self._auth.rover_refused_recently(now_s)),
            read_only=self._read_only,
            on_link_lost=self._link_lost.value,
        )
