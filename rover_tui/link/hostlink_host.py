"""The operator side of the host link: a sans-I/O endpoint for the TUI's session layer.

The host feeds received bytes with ``receive``/``receive_packet``, calls ``poll`` often
(it drives heartbeats, retries and timeouts), starts work with ``command``, ``set_param``,
``get_param`` and ``upload``, and writes whatever ``outgoing`` returns. Every request ends
in exactly one event: an answer (``CommandAcked``, ``ParamAcked``, ``ParamValueReceived``,
``UploadSucceeded``, ``UploadFailed`` from the rover's verdict) or a local failure
(``CommandFailed``/``UploadFailed`` with TIMEOUT, ROVER_REBOOTED, SUPERSEDED,
UNSUPPORTED or COUNTER_EXHAUSTED).

The host cannot send anything until it has verified one rover heartbeat: the heartbeat
gives the boot id every host frame is tagged for and the counter high-water mark it must
start above (docs/link-protocol.md §6). ``ready`` says when that has happened; requests
before it raise ``LinkNotReady``.

The requests and the upload in flight, with their retries, timeouts and RTT estimate, are
a collaborator, ``hostlink_host_requests.HostRequests``; this module owns the session:
receiving, authentication, boot changes, heartbeats and link liveness.
"""
from __future__ import annotations

import secrets

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import (
    DEFAULT_CHUNK_BYTES,
    CommandAck,
    Fragment,
    FragmentReassembler,
    HostHeartbeat,
    LinkFrame,
    LogEvent,
    Message,
    ParamValue,
    RangeBatch,
    Reason,
    RoverHeartbeat,
    Telemetry,
    Unsupported,
    UploadAck,
    UploadResult,
    is_rover_to_host,
    parse_header,
)
from rover_tui.link.hostlink_auth import Direction, ReplayGuard, TagKey
from rover_tui.link.hostlink_events import (
    AuthRejected,
    AuthRejectReason,
    EventReceived,
    HeartbeatReceived,
    HostEvent,
    HostLinkConfig,
    HostLinkStats,
    Inbound,
    LinkLost,
    LinkNotReady,
    LinkRestored,
    Outbox,
    PeerUnsupported,
    RangesReceived,
    RoverRebooted,
    TelemetryReceived,
)
from rover_tui.link.hostlink_host_requests import HostRequests
from rover_tui.link.hostlink_wire import SEQ_MAX
from rover_tui.nav.types import OperatorCommand, RunState

__all__ = ["COUNTER_RESTART_MARGIN", "HostEndpoint"]

COUNTER_RESTART_MARGIN = 1024  # §6.3: at least this far above the rover's high-water mark
_COUNTER_JITTER = 1 << 20


class HostEndpoint:
    """The operator's end of the link to one rover."""

    def __init__(
        self,
        key: bytes,
        *,
        host_id: int = 1,
        rover_id: int | None = None,
        start_s: float = 0.0,
        software_version: str = "",
        config: HostLinkConfig | None = None,
        counter_offset: int | None = None,
    ) -> None:
        """``rover_id`` None follows whichever rover heartbeats with a valid tag; set it
        when several rovers share the key and the channel.

        ``counter_offset`` is how far above the rover's announced high-water mark this
        host starts its frame counter (and so its request ids). By default it is random in
        [1024, 1024 + 2^20), so that a restarted TUI does not reuse request ids that its
        dead predecessor reserved for frames still in flight (§6.3); tests pass a number."""
        if not 0 <= host_id <= 0xFFFF:
            raise LinkProtocolError(f"host_id {host_id} outside u16")
        if counter_offset is None:
            counter_offset = COUNTER_RESTART_MARGIN + secrets.randbelow(_COUNTER_JITTER)
        if counter_offset < 1:
            raise LinkProtocolError(f"counter_offset {counter_offset} must be >= 1")
        self._counter_offset = counter_offset
        self.config = config or HostLinkConfig()
        self._tag = TagKey(key)
        self._host_id = host_id
        self._expected_rover = rover_id
        self._start_s = start_s
        self._software_version = software_version
        self._in = Inbound()
        self._out = Outbox(self._tag, Direction.HOST_TO_ROVER, next_seq=None)
        self._boot_id: int | None = None
        self._old_boots: set[int] = set()
        self._guard = ReplayGuard()
        self._reassembler = FragmentReassembler(timeout_s=self.config.fragment_timeout_s)
        self._heartbeat: RoverHeartbeat | None = None
        self._rover_state = RunState.IDLE
        self._rover_plan_id = 0
        self._work = HostRequests(self._out, self.config)
        self._deferred: list[HostEvent] = []
        self._last_rover_s: float | None = None
        self._last_heartbeat_s: float | None = None
        self._last_sent_heartbeat_s: float | None = None
        self._link_up = False
        self._frames_received = 0
        self._frames_lost = 0
        self._duplicates = 0
        self._auth_failures = 0
        self._reassembly_errors = 0
        self._nacked: set[tuple[int, int]] = set()

    # --- Read-only state -------------------------------------------------------------

    @property
    def ready(self) -> bool:
        """A rover heartbeat verified (and the frame counter not exhausted): requests can be
        sent."""
        return (self._boot_id is not None and self._out.next_seq is not None
                and not self._out.exhausted)

    @property
    def boot_id(self) -> int | None:
        return self._boot_id

    @property
    def last_heartbeat(self) -> RoverHeartbeat | None:
        return self._heartbeat

    @property
    def rover_state(self) -> RunState:
        """The rover's RunState from its latest heartbeat or telemetry."""
        return self._rover_state

    @property
    def rover_plan_id(self) -> int:
        """The rover's active plan id from its latest heartbeat or telemetry."""
        return self._rover_plan_id

    @property
    def pending_requests(self) -> int:
        return len(self._work.requests)

    @property
    def uploading(self) -> bool:
        return self._work.upload is not None

    def link_ok(self, now_s: float) -> bool:
        return (self._last_rover_s is not None
                and now_s - self._last_rover_s <= self.config.link_timeout_s)

    def stats(self, now_s: float) -> HostLinkStats:
        hb = self._last_heartbeat_s
        return HostLinkStats(
            frames_received=self._frames_received,
            frames_lost=self._frames_lost,
            frames_sent=self._out.frames_sent,
            duplicates=self._duplicates,
            crc_errors=self._in.crc_errors,
            bad_frames=self._in.bad_frames + self._reassembly_errors,
            auth_failures=self._auth_failures,
            retries=self._work.retries,
            rtt_last_s=self._work.rtt_last_s,
            rtt_smoothed_s=self._work.rtt_smoothed_s,
            last_heartbeat_s=hb,
            heartbeat_age_s=None if hb is None else now_s - hb,
            rover_auth_failures=0 if self._heartbeat is None else self._heartbeat.auth_failures,
        )

    # --- Bytes in / out ----------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> list[HostEvent]:
        """Bytes from a transparent-mode stream."""
        return self._handle(self._in.stream(data), now_s)

    def receive_packet(self, data: bytes, now_s: float) -> list[HostEvent]:
        """The data of one XBee API RX packet (exactly one frame)."""
        return self._handle(self._in.packet(data), now_s)

    def outgoing(self) -> list[bytes]:
        """Complete frames to write, one per radio packet, in order."""
        return self._out.drain(self._boot_id)

    def poll(self, now_s: float) -> list[HostEvent]:
        """Heartbeats, retries, timeouts; call it at least every ~100 ms."""
        events = self._take_deferred()
        if self._out.exhausted:
            self._work.fail_all(Reason.COUNTER_EXHAUSTED, now_s, events)
        if self.ready and (self._last_sent_heartbeat_s is None or now_s
                           - self._last_sent_heartbeat_s >= self.config.heartbeat_interval_s):
            self.send_heartbeat(now_s)
        self._work.poll(now_s, events)
        self._reassembler.expire(now_s)
        if self._link_up and not self.link_ok(now_s):
            self._link_up = False
            events.append(LinkLost(now_s, self._last_rover_s))
        return events

    # --- Requests ----------------------------------------------------------------------

    def send_heartbeat(self, now_s: float) -> None:
        if not self.ready:
            raise LinkNotReady("no rover heartbeat yet")
        self._last_sent_heartbeat_s = now_s
        self._out.put(HostHeartbeat(
            host_id=self._host_id,
            state=self._rover_state,
            plan_id=self._rover_plan_id,
            uptime_ms=round((now_s - self._start_s) * 1000.0) & 0xFFFF_FFFF,
            software_version=self._software_version,
        ), coalesce=True)

    def command(self, cmd: OperatorCommand, now_s: float, *, plan_id: int | None = None,
                ) -> int:
        """Send an operator command; returns its request id. START needs ``plan_id``, the
        plan the operator expects to run (the rover refuses any other)."""
        cmd = OperatorCommand(cmd)
        if cmd is OperatorCommand.START:
            if plan_id is None:
                raise LinkProtocolError("START needs the plan id the operator expects")
        elif plan_id not in (None, 0):
            raise LinkProtocolError(f"{cmd.name} takes no plan id")
        return self._work.new_request("command", cmd, plan_id or 0, "", None, now_s)

    def set_param(self, name: str, value: float, now_s: float) -> int:
        """Set a rover parameter (``link.telemetry_hz`` and ``link.ranges_hz`` set the
        stream rates); answered by ``ParamAcked``."""
        return self._work.new_request("set_param", None, 0, name, value, now_s)

    def get_param(self, name: str, now_s: float) -> int:
        """Read a parameter; answered by ``ParamValueReceived`` (or ``ParamAcked`` refused)."""
        return self._work.new_request("get_param", None, 0, name, None, now_s)

    def upload(self, plan_bytes: bytes, now_s: float, *,
               chunk_bytes: int = DEFAULT_CHUNK_BYTES) -> int:
        """Start uploading a plan (replacing any upload in progress, which fails with
        SUPERSEDED); returns the transfer id. Its plan id is ``plan_id_of(plan_bytes)``."""
        return self._work.start_upload(plan_bytes, now_s, chunk_bytes, self._deferred)

    # --- Internals: receiving ------------------------------------------------------------

    def _take_deferred(self) -> list[HostEvent]:
        events, self._deferred = self._deferred, []
        return events

    def _handle(self, items: list[LinkFrame | BadFrame], now_s: float) -> list[HostEvent]:
        events = self._take_deferred()
        for item in items:
            if isinstance(item, LinkFrame):
                self._on_frame(item, now_s, events)
            else:
                self._on_bad_frame(item)
        return events

    def _on_bad_frame(self, bad: BadFrame) -> None:
        """A CRC-valid frame we cannot decode (a newer rover's type or value): if the rover
        really sent it, say ``Unsupported`` once per type and version, so a newer rover can
        fall back without us answering every frame of a 10 Hz stream."""
        header = parse_header(bad.raw)
        if header is None or self._boot_id is None or not self.ready:
            return
        if not self._tag.verify(Direction.ROVER_TO_HOST, self._boot_id, header.mac_input,
                                header.tag):
            return
        if self._guard.check(header.seq, header.tag) != "fresh":
            return
        self._guard.accept(header.seq, header.tag)
        key = (header.msg_type, header.version)
        if key not in self._nacked:
            self._nacked.add(key)
            self._out.put(Unsupported(header.msg_type, header.version, header.seq))

    def _reject(self, reason: AuthRejectReason, f: LinkFrame, now_s: float,
                events: list[HostEvent]) -> None:
        self._auth_failures += 1
        events.append(AuthRejected(reason, f.seq, f.msg_type, now_s))

    def _on_frame(self, f: LinkFrame, now_s: float, events: list[HostEvent]) -> None:
        msg = f.msg
        if isinstance(msg, RoverHeartbeat):
            if self._expected_rover is not None and msg.rover_id != self._expected_rover:
                self._reject("wrong_rover", f, now_s, events)
                return
            boot: int | None = msg.boot_id  # a heartbeat is verified under its own boot id
        else:
            boot = self._boot_id
        if boot is None:
            self._reject("unknown_boot", f, now_s, events)
            return
        if not self._tag.verify(Direction.ROVER_TO_HOST, boot, f.mac_input, f.tag):
            self._reject("bad_tag", f, now_s, events)
            return
        if boot != self._boot_id:
            if boot in self._old_boots:  # a recorded heartbeat of an earlier boot
                self._reject("stale_boot", f, now_s, events)
                return
            self._adopt_boot(boot, now_s, events)
        verdict = self._guard.check(f.seq, f.tag)
        if verdict == "duplicate":
            self._duplicates += 1
            return
        if verdict == "replay":
            self._reject("replay", f, now_s, events)
            return
        if self._guard.hwm and f.seq > self._guard.hwm + 1:
            self._frames_lost += f.seq - self._guard.hwm - 1
        self._guard.accept(f.seq, f.tag)
        self._frames_received += 1
        self._last_rover_s = now_s
        if not self._link_up:
            self._link_up = True
            events.append(LinkRestored(now_s))
        if not is_rover_to_host(f.msg_type):
            if self.ready:
                self._out.put(Unsupported(f.msg_type, f.version, f.seq))
            return
        self._dispatch(msg, now_s, events)

    def _adopt_boot(self, boot: int, now_s: float, events: list[HostEvent]) -> None:
        old = self._boot_id
        self._boot_id = boot
        self._guard = ReplayGuard()
        self._reassembler = FragmentReassembler(timeout_s=self.config.fragment_timeout_s)
        if old is not None:
            self._old_boots.add(old)
            self._work.fail_all(Reason.ROVER_REBOOTED, now_s, events)
            self._out.clear()
            events.append(RoverRebooted(old, boot, now_s))

    def _dispatch(self, msg: Message, now_s: float, events: list[HostEvent]) -> None:
        if isinstance(msg, RoverHeartbeat):
            self._on_heartbeat(msg, now_s, events)
        elif isinstance(msg, Telemetry):
            self._rover_state, self._rover_plan_id = msg.state, msg.plan_id
            events.append(TelemetryReceived(msg, now_s))
        elif isinstance(msg, RangeBatch):
            events.append(RangesReceived(msg, now_s))
        elif isinstance(msg, LogEvent):
            events.append(EventReceived(msg, now_s))
        elif isinstance(msg, CommandAck):
            self._work.on_ack(msg, now_s, events)
        elif isinstance(msg, ParamValue):
            self._work.on_param_value(msg, now_s, events)
        elif isinstance(msg, UploadAck):
            self._work.on_upload_ack(msg, now_s, events)
        elif isinstance(msg, UploadResult):
            plan_id = self._work.on_upload_result(msg, now_s, events)
            if plan_id is not None:
                self._rover_plan_id = plan_id
        elif isinstance(msg, Fragment):
            whole = self._reassembler.add(msg, now_s)
            if isinstance(whole, (BadFrame, RoverHeartbeat)):
                self._reassembly_errors += 1  # heartbeats are never fragmented
            elif whole is not None:
                self._dispatch(whole, now_s, events)
        elif isinstance(msg, Unsupported):
            events.append(PeerUnsupported(msg.msg_type, msg.version, msg.seq, now_s))
            self._work.on_unsupported(msg.seq, now_s, events)

    def _on_heartbeat(self, hb: RoverHeartbeat, now_s: float, events: list[HostEvent]) -> None:
        self._heartbeat = hb
        self._last_heartbeat_s = now_s
        self._work.time_ref_ms = hb.uptime_ms
        self._rover_state, self._rover_plan_id = hb.state, hb.plan_id
        nxt = self._out.next_seq
        if nxt is None or hb.auth_hwm >= nxt:
            # Start (or jump) above every counter the rover accepted this boot: a restarted
            # host, or another host instance, used them. The offset keeps our request ids
            # clear of ids a dead predecessor reserved whose frames are still in flight.
            self._out.next_seq = min(hb.auth_hwm + self._counter_offset, SEQ_MAX + 1)
        events.append(HeartbeatReceived(hb, now_s))

