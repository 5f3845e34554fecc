"""The rover side of the host link: a sans-I/O endpoint for the headless runner.

The runner feeds received bytes with ``receive`` (transparent stream) or ``receive_packet``
(one XBee API packet), calls ``poll`` from its loop, handles the events, answers requests
(``ack_command``, ``reply_param``, ``accept_plan``/``reject_plan``) and writes whatever
``outgoing`` returns, one frame per radio packet. It never touches a port, thread or clock:
``now_s`` is the runner's clock, and rover time on the wire is ``now_s - start_s`` in ms.

What the endpoint guarantees, so the runner does not have to (docs/link-protocol.md §6-§7):

* only frames tagged with the shared key for this boot, with a counter above every counter
  accepted this boot, reach the application; everything else is counted and reported as
  ``AuthRejected`` and never answered;
* each request id is delivered to the application at most once; retries are re-answered
  from a cache without re-executing;
* requests that change the rover (START, RESUME, RESET, SetParam, upload) are refused as
  STALE_REQUEST when their rover-time reference is older than ``max_request_age_s``, so a
  frame held back by an attacker and released later cannot act; ESTOP, ABORT and PAUSE are
  exempt;
* START is refused unless it names the active plan id;
* a plan reaches the application only whole and with CRC-32 equal to its plan id; the
  application's previous plan stays active until ``accept_plan``.

The request admission and response cache, and the plan transfer receiver, are
collaborators in ``hostlink_rover_requests``; this module owns authentication,
routing, the rover's status and its outgoing streams.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import (
    MAX_EVENT_TEXT_BYTES,
    MAX_RANGES_PER_FRAME,
    MAX_REASON_TEXT_BYTES,
    AnchorRange,
    Command,
    Fragment,
    GetParam,
    HostHeartbeat,
    LinkFrame,
    LogEvent,
    LogLevel,
    ParamValue,
    RangeBatch,
    Reason,
    RoverHeartbeat,
    SetParam,
    Telemetry,
    TelemetryFlags,
    Unsupported,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    is_host_to_rover,
    parse_header,
)
from rover_tui.link.hostlink_auth import Direction, ReplayGuard, TagKey
from rover_tui.link.hostlink_events import (
    AuthRejected,
    AuthRejectReason,
    CommandReceived,
    HostHeartbeatReceived,
    Inbound,
    LinkLost,
    LinkRestored,
    Outbox,
    ParamGetRequested,
    ParamSetRequested,
    PeerUnsupported,
    RoverEvent,
    RoverLinkConfig,
    RoverLinkStats,
)
from rover_tui.link.hostlink_rover_requests import (
    Pending,
    PlanReceiver,
    RequestAdmission,
    ack,
    ack_refusal,
    clip_utf8,
)
from rover_tui.nav.types import OperatorCommand, RunState

__all__ = ["RoverEndpoint", "clip_utf8"]

# Executing these late is safe, so they skip the freshness check (§6.4).
_SAFE_COMMANDS = frozenset({OperatorCommand.ESTOP, OperatorCommand.ABORT,
                            OperatorCommand.PAUSE})
_HOST_LINK_OK = int(TelemetryFlags.HOST_LINK_OK)


class RoverEndpoint:
    """The rover's end of the link for one boot (construct a new one after a reboot)."""

    def __init__(
        self,
        key: bytes,
        rover_id: int,
        boot_id: int,
        *,
        start_s: float = 0.0,
        software_version: str = "",
        config: RoverLinkConfig | None = None,
    ) -> None:
        if not 0 <= rover_id <= 0xFFFF:
            raise LinkProtocolError(f"rover_id {rover_id} outside u16")
        if not 0 <= boot_id <= 0xFFFF_FFFF_FFFF_FFFF:
            raise LinkProtocolError("boot_id must be a u64 (use hostlink_auth.new_boot_id)")
        self.config = config or RoverLinkConfig()
        self._tag = TagKey(key)
        self._rover_id = rover_id
        self._boot_id = boot_id
        self._start_s = start_s
        self._software_version = software_version
        self._in = Inbound()
        self._out = Outbox(self._tag, Direction.ROVER_TO_HOST, next_seq=1)
        self._guard = ReplayGuard()
        self._state = RunState.IDLE
        self._plan_id = 0
        self._requests = RequestAdmission(self._out, self.config, self.rover_time_ms)
        self._plans = PlanReceiver(self._out, self.config, self._requests)
        self._last_host_s: float | None = None
        self._link_up = False
        self._last_heartbeat_s: float | None = None
        self._frames_received = 0
        self._duplicates = 0
        self._auth_failures = 0

    # --- Read-only state -------------------------------------------------------------

    @property
    def boot_id(self) -> int:
        return self._boot_id

    @property
    def rover_id(self) -> int:
        return self._rover_id

    @property
    def state(self) -> RunState:
        return self._state

    @property
    def plan_id(self) -> int:
        """The active plan id the endpoint checks START against (0 with no plan)."""
        return self._plan_id

    @property
    def auth_hwm(self) -> int:
        return self._guard.hwm

    def rover_time_ms(self, t_s: float) -> int:
        """Rover time on the wire (u32 ms since ``start_s``, wrapping); use it to stamp
        ``Telemetry.rover_time_ms`` and ``RangeBatch.rover_time_ms``."""
        return round((t_s - self._start_s) * 1000.0) & 0xFFFF_FFFF

    def link_ok(self, now_s: float) -> bool:
        """An authenticated host frame arrived within ``link_timeout_s``."""
        return (self._last_host_s is not None
                and now_s - self._last_host_s <= self.config.link_timeout_s)

    def stats(self, now_s: float) -> RoverLinkStats:
        return RoverLinkStats(
            frames_received=self._frames_received,
            frames_sent=self._out.frames_sent,
            duplicates=self._duplicates,
            crc_errors=self._in.crc_errors,
            bad_frames=self._in.bad_frames,
            auth_failures=self._auth_failures,
            stale_requests=self._requests.stale_requests,
            duplicate_requests=self._requests.duplicate_requests,
            last_host_frame_s=self._last_host_s,
            host_frame_age_s=None if self._last_host_s is None else now_s - self._last_host_s,
        )

    # --- Bytes in / out ----------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> list[RoverEvent]:
        """Bytes from a transparent-mode stream (frames may be split or concatenated)."""
        return self._handle(self._in.stream(data), now_s)

    def receive_packet(self, data: bytes, now_s: float) -> list[RoverEvent]:
        """The data of one XBee API RX packet (exactly one frame)."""
        return self._handle(self._in.packet(data), now_s)

    def outgoing(self) -> list[bytes]:
        """Complete frames to write, one per radio packet, in order."""
        return self._out.drain(self._boot_id)

    def poll(self, now_s: float) -> list[RoverEvent]:
        """Timers: heartbeat, stale upload, host-link liveness. Call it every loop."""
        events: list[RoverEvent] = []
        if (self._last_heartbeat_s is None
                or now_s - self._last_heartbeat_s >= self.config.heartbeat_interval_s):
            self.send_heartbeat(now_s)
        self._plans.poll(now_s, events)
        if self._link_up and not self.link_ok(now_s):
            self._link_up = False
            events.append(LinkLost(now_s, self._last_host_s))
        return events

    # --- What the runner sends -----------------------------------------------------------

    def set_status(self, state: RunState, plan_id: int) -> None:
        """The executor's state and active plan (heartbeats, BUSY and START checks)."""
        self._state = RunState(state)
        self._plan_id = plan_id

    def send_heartbeat(self, now_s: float) -> None:
        self._last_heartbeat_s = now_s
        self._out.put(RoverHeartbeat(
            rover_id=self._rover_id,
            state=self._state,
            plan_id=self._plan_id,
            uptime_ms=self.rover_time_ms(now_s),
            boot_id=self._boot_id,
            auth_hwm=self._guard.hwm,
            auth_failures=min(self._auth_failures, 0xFFFF),
            software_version=self._software_version,
        ), coalesce=True)

    def send_telemetry(self, telemetry: Telemetry, now_s: float) -> None:
        """Queue telemetry (an unsent older one is replaced). Its state and plan id become
        the endpoint's status; HOST_LINK_OK is set from the endpoint's own view."""
        link_ok = self.link_ok(now_s)
        flags = telemetry.flags
        if type(flags) is TelemetryFlags:  # ints: IntFlag operations are slow
            want = (int(flags) & ~_HOST_LINK_OK) | (_HOST_LINK_OK if link_ok else 0)
            msg = telemetry if want == flags else \
                replace(telemetry, flags=TelemetryFlags(want))
        else:
            f = flags & ~TelemetryFlags.HOST_LINK_OK
            if link_ok:
                f |= TelemetryFlags.HOST_LINK_OK
            msg = replace(telemetry, flags=TelemetryFlags(f))
        self._out.put(msg, coalesce=True)
        self.set_status(telemetry.state, telemetry.plan_id)

    def send_ranges(self, ranges: Sequence[AnchorRange], *, rover_time_ms: int,
                    now_s: float) -> None:
        """Queue per-anchor ranges, ``MAX_RANGES_PER_FRAME`` per frame."""
        for i in range(0, len(ranges), MAX_RANGES_PER_FRAME):
            self._out.put(RangeBatch(rover_time_ms, tuple(ranges[i : i + MAX_RANGES_PER_FRAME])))

    def send_event(self, level: LogLevel, code: str, text: str, *, now_s: float,
                   rover_time_ms: int | None = None) -> None:
        """Queue a log line; text beyond 1000 UTF-8 bytes is clipped, long text fragments."""
        t_ms = self.rover_time_ms(now_s) if rover_time_ms is None else rover_time_ms
        self._out.put(LogEvent(t_ms, level, code, clip_utf8(text, MAX_EVENT_TEXT_BYTES)))

    def send_param_value(self, name: str, value: float, *, now_s: float) -> None:
        """An unsolicited parameter value (request id 0), e.g. after a local change."""
        self._out.put(ParamValue(0, name, value))

    # --- Answers to requests ---------------------------------------------------------------

    def ack_command(self, request_id: int, accepted: bool, reason: Reason = Reason.OK,
                    text: str = "", *, now_s: float) -> None:
        """Answer a ``CommandReceived`` or ``ParamSetRequested`` (or refuse a
        ``ParamGetRequested``). A refusal without a reason is sent as REFUSED."""
        pending = self._requests.awaiting.get(request_id)
        if pending is None:
            raise LinkProtocolError(f"request {request_id} is not waiting for an answer")
        if pending.kind == "get_param" and accepted:
            raise LinkProtocolError("answer a ParamGetRequested with reply_param")
        if not accepted and reason is Reason.OK:
            reason = Reason.REFUSED
        del self._requests.awaiting[request_id]
        self._requests.answer(request_id, pending.asked, ack(
            pending.asked, accepted, reason, clip_utf8(text, MAX_REASON_TEXT_BYTES)))

    def reply_param(self, request_id: int, name: str, value: float, *, now_s: float) -> None:
        """Answer a ``ParamGetRequested``."""
        pending = self._requests.awaiting.get(request_id)
        if pending is None or pending.kind != "get_param":
            raise LinkProtocolError(f"request {request_id} is not a pending GetParam")
        del self._requests.awaiting[request_id]
        self._requests.answer(request_id, pending.asked, ParamValue(request_id, name, value))

    def accept_plan(self, plan_id: int, *, now_s: float, text: str = "") -> None:
        """The application validated the ``PlanReceived`` plan: it is now the active plan."""
        t = self._plans.deciding(plan_id)
        self._plan_id = plan_id
        if self._state is RunState.IDLE:
            self._state = RunState.LOADED
        self._plans.finish(t, True, Reason.OK, text)

    def reject_plan(self, plan_id: int, reason: Reason = Reason.INVALID_MISSION,
                    text: str = "", *, now_s: float) -> None:
        """The application refused the plan; the previous plan stays active."""
        if reason is Reason.OK or reason.is_local:
            raise LinkProtocolError(f"reject_plan needs a wire refusal reason, got {reason!r}")
        self._plans.finish(self._plans.deciding(plan_id), False, reason, text)

    # --- Internals -----------------------------------------------------------------------

    def _handle(self, items: list[LinkFrame | BadFrame], now_s: float) -> list[RoverEvent]:
        events: list[RoverEvent] = []
        for item in items:
            if isinstance(item, BadFrame):
                self._on_bad_frame(item, now_s, events)
            else:
                self._on_frame(item, now_s, events)
        return events

    def _reject(self, reason: AuthRejectReason, seq: int, msg_type: int, now_s: float,
                events: list[RoverEvent]) -> None:
        self._auth_failures += 1
        events.append(AuthRejected(reason, seq, msg_type, now_s))

    def _heard(self, now_s: float, events: list[RoverEvent]) -> None:
        self._last_host_s = now_s
        self._frames_received += 1
        if not self._link_up:
            self._link_up = True
            events.append(LinkRestored(now_s))

    def _on_bad_frame(self, bad: BadFrame, now_s: float, events: list[RoverEvent]) -> None:
        """A CRC-valid frame we cannot decode: if the host really sent it (tag, counter),
        tell it with ``Unsupported`` so it fails fast instead of retrying."""
        header = parse_header(bad.raw)
        if header is None:
            return
        if not self._tag.verify(Direction.HOST_TO_ROVER, self._boot_id, header.mac_input,
                                header.tag):
            return
        if self._guard.check(header.seq, header.tag) != "fresh":
            return
        self._guard.accept(header.seq, header.tag)
        self._heard(now_s, events)
        self._out.put(Unsupported(header.msg_type, header.version, header.seq))

    def _on_frame(self, f: LinkFrame, now_s: float, events: list[RoverEvent]) -> None:
        if not self._tag.verify(Direction.HOST_TO_ROVER, self._boot_id, f.mac_input, f.tag):
            self._reject("bad_tag", f.seq, f.msg_type, now_s, events)
            return
        verdict = self._guard.check(f.seq, f.tag)
        if verdict == "duplicate":
            self._duplicates += 1
            return
        if verdict == "replay":
            self._reject("replay", f.seq, f.msg_type, now_s, events)
            return
        self._guard.accept(f.seq, f.tag)
        self._heard(now_s, events)
        msg = f.msg
        if not is_host_to_rover(f.msg_type) or isinstance(msg, Fragment):
            # v1 hosts never fragment; a rover-only type from the host is a confused peer
            self._out.put(Unsupported(f.msg_type, f.version, f.seq))
            return
        if isinstance(msg, HostHeartbeat):
            events.append(HostHeartbeatReceived(msg, now_s))
        elif isinstance(msg, Command):
            self._on_command(msg, f.seq, now_s, events)
        elif isinstance(msg, SetParam):
            asked = self._requests.admit(msg, f.seq, now_s, True, ack_refusal(msg))
            if asked is not None:
                self._requests.awaiting[msg.request_id] = Pending("set_param", asked)
                events.append(ParamSetRequested(msg.request_id, msg.name, msg.value, now_s))
        elif isinstance(msg, GetParam):
            asked = self._requests.admit(msg, f.seq, now_s, False, ack_refusal(msg))
            if asked is not None:
                self._requests.awaiting[msg.request_id] = Pending("get_param", asked)
                events.append(ParamGetRequested(msg.request_id, msg.name, now_s))
        elif isinstance(msg, UploadBegin):
            self._plans.on_begin(msg, f.seq, now_s, self._state)
        elif isinstance(msg, UploadChunk):
            self._plans.on_chunk(msg, now_s)
        elif isinstance(msg, UploadCommit):
            self._plans.on_commit(msg, now_s, events)
        elif isinstance(msg, Unsupported):
            events.append(PeerUnsupported(msg.msg_type, msg.version, msg.seq, now_s))

    def _on_command(self, msg: Command, frame_seq: int, now_s: float,
                    events: list[RoverEvent]) -> None:
        rid = msg.request_id
        asked = self._requests.admit(msg, frame_seq, now_s, msg.command not in _SAFE_COMMANDS,
                                     ack_refusal(msg))
        if asked is None:
            return
        if msg.command is OperatorCommand.START:
            if self._state is RunState.IDLE:
                self._requests.answer(rid, asked, ack(msg, False, Reason.NO_PLAN, "no plan loaded"))
                return
            if msg.plan_id != self._plan_id:
                self._requests.answer(rid, asked, ack(
                    msg, False, Reason.WRONG_PLAN,
                    f"loaded plan {self._plan_id:08X}, START names {msg.plan_id:08X}"))
                return
        self._requests.awaiting[rid] = Pending("command", asked)
        events.append(CommandReceived(rid, msg.command, msg.plan_id, now_s))
