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
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import (
    MAX_CHUNK_BYTES,
    MAX_EVENT_TEXT_BYTES,
    MAX_RANGES_PER_FRAME,
    MAX_REASON_TEXT_BYTES,
    AnchorRange,
    Command,
    CommandAck,
    Fragment,
    GetParam,
    HostHeartbeat,
    LinkFrame,
    LogEvent,
    LogLevel,
    Message,
    MsgType,
    ParamValue,
    RangeBatch,
    Reason,
    RoverHeartbeat,
    SetParam,
    Telemetry,
    TelemetryFlags,
    Unsupported,
    UploadAck,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    UploadResult,
    UploadStage,
    is_host_to_rover,
    parse_header,
    plan_id_of,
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
    PlanReceived,
    PlanTransferExpired,
    RequestKind,
    RoverEvent,
    RoverLinkConfig,
    RoverLinkStats,
)
from rover_tui.nav.types import OperatorCommand, RunState

__all__ = ["RoverEndpoint", "clip_utf8"]

# Executing these late is safe, so they skip the freshness check (§6.4).
_SAFE_COMMANDS = frozenset({OperatorCommand.ESTOP, OperatorCommand.ABORT,
                            OperatorCommand.PAUSE})
_BUSY_STATES = frozenset({RunState.RUNNING, RunState.PAUSED})
_HOST_LINK_OK = int(TelemetryFlags.HOST_LINK_OK)
_RefusalBuilder = Callable[[Reason, str], Message]


def clip_utf8(text: str, max_bytes: int) -> str:
    """``text`` cut to at most ``max_bytes`` UTF-8 bytes on a character boundary."""
    data = text.encode("utf-8", errors="replace")
    if len(data) <= max_bytes:
        return text
    return data[: max(0, max_bytes - 3)].decode("utf-8", errors="ignore") + "..."


@dataclass(slots=True)
class _Transfer:
    transfer_id: int
    plan_id: int
    total_bytes: int
    chunk_count: int
    chunk_bytes: int
    last_activity_s: float
    chunks: dict[int, bytes] = field(default_factory=dict)
    awaiting_app: bool = False

    def expected_len(self, index: int) -> int:
        if index < self.chunk_count - 1:
            return self.chunk_bytes
        return self.total_bytes - self.chunk_bytes * (self.chunk_count - 1)


@dataclass(frozen=True, slots=True)
class _Pending:
    kind: RequestKind
    asked: Message  # the request with its time reference zeroed: what a retry repeats


def _asked(msg: Command | SetParam | GetParam | UploadBegin) -> Message:
    """A request's identity: everything but the time reference, which a retry refreshes."""
    return replace(msg, rover_time_ref_ms=0)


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
        # request id -> (what was asked, the answer); a retry must ask the same thing
        self._responses: OrderedDict[int, tuple[Message, Message]] = OrderedDict()
        self._awaiting: dict[int, _Pending] = {}
        self._floor = 0  # highest request id evicted from the response cache
        self._transfer: _Transfer | None = None
        self._last_verdict: UploadResult | None = None
        self._last_host_s: float | None = None
        self._link_up = False
        self._last_heartbeat_s: float | None = None
        self._frames_received = 0
        self._duplicates = 0
        self._auth_failures = 0
        self._stale_requests = 0
        self._duplicate_requests = 0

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
            stale_requests=self._stale_requests,
            duplicate_requests=self._duplicate_requests,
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
        t = self._transfer
        if (t is not None and not t.awaiting_app
                and now_s - t.last_activity_s > self.config.stale_transfer_s):
            self._finish(t, False, Reason.STALE_TRANSFER,
                         f"no upload activity for {self.config.stale_transfer_s:g} s")
            events.append(PlanTransferExpired(t.transfer_id, t.plan_id, now_s))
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
        pending = self._awaiting.get(request_id)
        if pending is None:
            raise LinkProtocolError(f"request {request_id} is not waiting for an answer")
        if pending.kind == "get_param" and accepted:
            raise LinkProtocolError("answer a ParamGetRequested with reply_param")
        if not accepted and reason is Reason.OK:
            reason = Reason.REFUSED
        del self._awaiting[request_id]
        self._answer(request_id, pending.asked, _ack(
            pending.asked, accepted, reason, clip_utf8(text, MAX_REASON_TEXT_BYTES)))

    def reply_param(self, request_id: int, name: str, value: float, *, now_s: float) -> None:
        """Answer a ``ParamGetRequested``."""
        pending = self._awaiting.get(request_id)
        if pending is None or pending.kind != "get_param":
            raise LinkProtocolError(f"request {request_id} is not a pending GetParam")
        del self._awaiting[request_id]
        self._answer(request_id, pending.asked, ParamValue(request_id, name, value))

    def accept_plan(self, plan_id: int, *, now_s: float, text: str = "") -> None:
        """The application validated the ``PlanReceived`` plan: it is now the active plan."""
        t = self._deciding(plan_id)
        self._plan_id = plan_id
        if self._state is RunState.IDLE:
            self._state = RunState.LOADED
        self._finish(t, True, Reason.OK, text)

    def reject_plan(self, plan_id: int, reason: Reason = Reason.INVALID_MISSION,
                    text: str = "", *, now_s: float) -> None:
        """The application refused the plan; the previous plan stays active."""
        if reason is Reason.OK or reason.is_local:
            raise LinkProtocolError(f"reject_plan needs a wire refusal reason, got {reason!r}")
        self._finish(self._deciding(plan_id), False, reason, text)

    # --- Internals -----------------------------------------------------------------------

    def _deciding(self, plan_id: int) -> _Transfer:
        t = self._transfer
        if t is None or not t.awaiting_app or t.plan_id != plan_id:
            raise LinkProtocolError(f"plan {plan_id:08X} is not waiting for a decision")
        return t

    def _finish(self, t: _Transfer, accepted: bool, reason: Reason, text: str) -> None:
        verdict = UploadResult(t.transfer_id, t.plan_id, accepted, reason,
                               clip_utf8(text, MAX_REASON_TEXT_BYTES))
        self._last_verdict = verdict
        self._transfer = None
        self._out.put(verdict)

    def _answer(self, request_id: int, asked: Message, response: Message) -> None:
        self._responses[request_id] = (asked, response)
        while len(self._responses) > self.config.response_cache:
            old_id, _ = self._responses.popitem(last=False)
            self._floor = max(self._floor, old_id)
        self._out.put(response)

    def _fresh_age_ms(self, ref_ms: int, now_s: float) -> int | None:
        """Age of a rover-time reference in ms, or None if it is in the future."""
        age = (self.rover_time_ms(now_s) - ref_ms) & 0xFFFF_FFFF
        return None if age >= 0x8000_0000 else age

    def _is_fresh(self, ref_ms: int, now_s: float) -> bool:
        age = self._fresh_age_ms(ref_ms, now_s)
        return age is not None and age <= self.config.max_request_age_s * 1000.0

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
            asked = self._admit(msg, f.seq, now_s, True, _ack_refusal(msg))
            if asked is not None:
                self._awaiting[msg.request_id] = _Pending("set_param", asked)
                events.append(ParamSetRequested(msg.request_id, msg.name, msg.value, now_s))
        elif isinstance(msg, GetParam):
            asked = self._admit(msg, f.seq, now_s, False, _ack_refusal(msg))
            if asked is not None:
                self._awaiting[msg.request_id] = _Pending("get_param", asked)
                events.append(ParamGetRequested(msg.request_id, msg.name, now_s))
        elif isinstance(msg, UploadBegin):
            self._on_begin(msg, f.seq, now_s)
        elif isinstance(msg, UploadChunk):
            self._on_chunk(msg, now_s)
        elif isinstance(msg, UploadCommit):
            self._on_commit(msg, now_s, events)
        elif isinstance(msg, Unsupported):
            events.append(PeerUnsupported(msg.msg_type, msg.version, msg.seq, now_s))

    def _admit(self, msg: Command | SetParam | GetParam | UploadBegin, frame_seq: int,
               now_s: float, must_be_fresh: bool, refusal: _Refusal) -> Message | None:
        """The request's identity if it is new and may reach the application. Otherwise
        answers a retry from the cache, or refuses without caching (a later, fresher retry
        may succeed), and returns None."""
        rid = msg.transfer_id if isinstance(msg, UploadBegin) else msg.request_id
        asked = _asked(msg)
        cached = self._responses.get(rid)
        pending = self._awaiting.get(rid)
        if (cached is not None and cached[0] != asked) or (
                pending is not None and pending.asked != asked):
            # Not a retry: another request under a used id (a restarted host whose id
            # range met its predecessor's). Never answer it with someone else's answer.
            self._out.put(refusal.make(Reason.BAD_REQUEST, "request id already used"))
            return None
        if cached is not None:
            self._duplicate_requests += 1
            self._out.put(cached[1])
            return None
        if pending is not None:
            self._duplicate_requests += 1  # the application is still deciding
            return None
        if rid == 0 or rid > frame_seq:
            self._out.put(refusal.make(Reason.BAD_REQUEST, "request id above frame counter"))
            return None
        if rid <= self._floor:
            self._stale_requests += 1
            self._out.put(refusal.make(Reason.STALE_REQUEST, "request too old to deduplicate"))
            return None
        if must_be_fresh and not self._is_fresh(msg.rover_time_ref_ms, now_s):
            self._stale_requests += 1
            age = self._fresh_age_ms(msg.rover_time_ref_ms, now_s)
            self._out.put(refusal.make(
                Reason.STALE_REQUEST,
                "rover time reference in the future" if age is None
                else f"rover time reference {age} ms old"))
            return None
        return asked

    def _on_command(self, msg: Command, frame_seq: int, now_s: float,
                    events: list[RoverEvent]) -> None:
        rid = msg.request_id
        asked = self._admit(msg, frame_seq, now_s, msg.command not in _SAFE_COMMANDS,
                            _ack_refusal(msg))
        if asked is None:
            return
        if msg.command is OperatorCommand.START:
            if self._state is RunState.IDLE:
                self._answer(rid, asked, _ack(msg, False, Reason.NO_PLAN, "no plan loaded"))
                return
            if msg.plan_id != self._plan_id:
                self._answer(rid, asked, _ack(
                    msg, False, Reason.WRONG_PLAN,
                    f"loaded plan {self._plan_id:08X}, START names {msg.plan_id:08X}"))
                return
        self._awaiting[rid] = _Pending("command", asked)
        events.append(CommandReceived(rid, msg.command, msg.plan_id, now_s))

    def _on_begin(self, msg: UploadBegin, frame_seq: int, now_s: float) -> None:
        tid = msg.transfer_id
        refusal = _Refusal(lambda r, t: UploadResult(tid, msg.plan_id, False, r, t))
        asked = self._admit(msg, frame_seq, now_s, True, refusal)
        if asked is None:
            return
        problem = ""
        if msg.total_bytes < 1 or not 1 <= msg.chunk_bytes <= MAX_CHUNK_BYTES:
            problem = f"total {msg.total_bytes} B, chunks of {msg.chunk_bytes} B"
        elif msg.chunk_count != -(-msg.total_bytes // msg.chunk_bytes):
            problem = (f"{msg.chunk_count} chunks cannot hold {msg.total_bytes} B "
                       f"in chunks of {msg.chunk_bytes} B")
        if problem:
            self._answer(tid, asked, refusal.make(Reason.BAD_REQUEST, problem))
        elif msg.total_bytes > self.config.max_plan_bytes:
            self._answer(tid, asked, refusal.make(
                Reason.TOO_LARGE, f"{msg.total_bytes} B > {self.config.max_plan_bytes} B"))
        elif self._state in _BUSY_STATES:
            self._answer(tid, asked, refusal.make(Reason.BUSY, f"rover is {self._state.name}"))
        elif self._transfer is not None and self._transfer.awaiting_app:
            self._answer(tid, asked, refusal.make(Reason.BUSY,
                                                  "still deciding on the previous plan"))
        else:
            # A new transfer replaces an unfinished one (the host moved on).
            self._transfer = _Transfer(tid, msg.plan_id, msg.total_bytes, msg.chunk_count,
                                       msg.chunk_bytes, last_activity_s=now_s)
            self._answer(tid, asked, UploadAck(tid, UploadStage.BEGIN, 0, 0))

    def _on_unknown_transfer(self, transfer_id: int) -> None:
        """A chunk or commit for a transfer that is not open: repeat its verdict if it
        finished, else refuse so the host stops."""
        if self._last_verdict is not None and self._last_verdict.transfer_id == transfer_id:
            self._out.put(self._last_verdict)
            return
        cached = self._responses.get(transfer_id)
        if cached is not None and isinstance(cached[1], UploadResult):
            self._out.put(cached[1])  # the begin was refused
            return
        self._out.put(UploadResult(transfer_id, 0, False, Reason.OUT_OF_ORDER,
                                   "no open transfer with this id"))

    def _on_chunk(self, msg: UploadChunk, now_s: float) -> None:
        t = self._transfer
        if t is None or t.transfer_id != msg.transfer_id:
            self._on_unknown_transfer(msg.transfer_id)
            return
        if not t.awaiting_app:
            if msg.index >= t.chunk_count:
                self._finish(t, False, Reason.BAD_REQUEST,
                             f"chunk {msg.index} of {t.chunk_count}")
                return
            expected = t.expected_len(msg.index)
            if len(msg.data) != expected:
                self._finish(t, False, Reason.BAD_REQUEST,
                             f"chunk {msg.index} has {len(msg.data)} B, expected {expected}")
                return
            t.chunks[msg.index] = msg.data
            t.last_activity_s = now_s
        self._out.put(UploadAck(t.transfer_id, UploadStage.CHUNK, msg.index, len(t.chunks)))

    def _on_commit(self, msg: UploadCommit, now_s: float, events: list[RoverEvent]) -> None:
        t = self._transfer
        if t is None or t.transfer_id != msg.transfer_id:
            self._on_unknown_transfer(msg.transfer_id)
            return
        if t.awaiting_app:
            self._out.put(UploadAck(t.transfer_id, UploadStage.COMMIT, 0, len(t.chunks)))
            return
        if not self._is_fresh(msg.rover_time_ref_ms, now_s):
            self._stale_requests += 1
            self._finish(t, False, Reason.STALE_REQUEST, "commit with a stale time reference")
            return
        if len(t.chunks) != t.chunk_count:
            self._finish(t, False, Reason.OUT_OF_ORDER,
                         f"commit with {len(t.chunks)} of {t.chunk_count} chunks")
            return
        data = b"".join(t.chunks[i] for i in range(t.chunk_count))
        if plan_id_of(data) != t.plan_id:
            self._finish(t, False, Reason.CHECKSUM_MISMATCH,
                         f"CRC-32 {plan_id_of(data):08X} != plan id {t.plan_id:08X}")
            return
        t.awaiting_app = True
        self._out.put(UploadAck(t.transfer_id, UploadStage.COMMIT, 0, t.chunk_count))
        events.append(PlanReceived(t.transfer_id, t.plan_id, data, now_s))


@dataclass(frozen=True, slots=True)
class _Refusal:
    """How to say no to one kind of request (CommandAck or UploadResult)."""

    build: _RefusalBuilder

    def make(self, reason: Reason, text: str) -> Message:
        return self.build(reason, text)


def _ack(request: Message, accepted: bool, reason: Reason, text: str) -> CommandAck:
    """The CommandAck answering ``request`` (a Command, SetParam or GetParam)."""
    if isinstance(request, Command):
        return CommandAck(request.request_id, MsgType.COMMAND, request.command, accepted,
                          reason, text)
    assert isinstance(request, (SetParam, GetParam))
    return CommandAck(request.request_id, request.TYPE, None, accepted, reason, text)


def _ack_refusal(request: Command | SetParam | GetParam) -> _Refusal:
    return _Refusal(lambda r, t: _ack(request, False, r, t))
