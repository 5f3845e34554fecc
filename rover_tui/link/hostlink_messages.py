"""Host-link control messages: heartbeats, commands, parameters, the mission upload,
acknowledgements, fragments and the Unsupported NACK.

Each message is a frozen slotted dataclass in the protocol's units with ``TYPE`` (its type
byte), ``_pack(Writer)`` and ``_unpack(Reader)``; the byte layouts are in
docs/link-protocol.md §4 and each ``_pack`` writes its fields in table order. The
enumerations they carry live in ``hostlink_enums`` (re-exported here for older imports);
the rover's streams (telemetry, ranges, log lines) in ``hostlink_telemetry`` and
``hostlink_ranges``. Import the public names from ``hostlink``, which re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink_enums import (
    LogLevel,
    MsgType,
    RangeVerdict,
    Reason,
    TelemetryFlags,
    UploadStage,
    is_host_to_rover,
    is_rover_to_host,
    pack_reason,
    read_reason,
)
from rover_tui.link.hostlink_wire import (
    MAX_CHUNK_BYTES,
    MAX_FRAGMENT_DATA_BYTES,
    MAX_FRAGMENTS,
    MAX_NAME_BYTES,
    MAX_REASON_TEXT_BYTES,
    MAX_VERSION_BYTES,
    PROTOCOL_MAJOR,
    PROTOCOL_MINOR,
    PayloadInvalid,
    Reader,
    Writer,
    check_int,
    saturate,
)
from rover_tui.nav.types import OperatorCommand, RunState

__all__ = [
    "Command",
    "CommandAck",
    "Fragment",
    "GetParam",
    "HostHeartbeat",
    "LogLevel",
    "MsgType",
    "ParamValue",
    "RangeVerdict",
    "Reason",
    "RoverHeartbeat",
    "SetParam",
    "TelemetryFlags",
    "Unsupported",
    "UploadAck",
    "UploadBegin",
    "UploadChunk",
    "UploadCommit",
    "UploadResult",
    "UploadStage",
    "is_host_to_rover",
    "is_rover_to_host",
    "pack_reason",
    "read_reason",
]


_TYPES = frozenset(int(t) for t in MsgType)


# --- Control messages (§4.2, §4.4-§4.6, §5, §9) ------------------------------------------


@dataclass(frozen=True, slots=True)
class HostHeartbeat:
    """Host -> rover, ~1 Hz (§4.2). ``state`` and ``plan_id`` are what the host believes."""

    TYPE: ClassVar[MsgType] = MsgType.HOST_HEARTBEAT
    host_id: int  # u16
    state: RunState  # the rover state the host last saw
    plan_id: int  # u32, the plan the host expects to be loaded (0 = none)
    uptime_ms: int  # u32, host endpoint uptime
    software_version: str = ""  # ASCII <= 16
    protocol_major: int = PROTOCOL_MAJOR
    protocol_minor: int = PROTOCOL_MINOR

    def _pack(self, w: Writer) -> None:
        w.u16("host_id", self.host_id)
        w.u8("protocol_major", self.protocol_major)
        w.u8("protocol_minor", self.protocol_minor)
        w.enum("state", self.state, RunState)
        w.u32("plan_id", self.plan_id)
        w.u32("uptime_ms", self.uptime_ms)
        w.ascii8("software_version", self.software_version, MAX_VERSION_BYTES)

    @classmethod
    def _unpack(cls, r: Reader) -> HostHeartbeat:
        host_id = r.u16("host_id")
        major = r.u8("protocol_major")
        minor = r.u8("protocol_minor")
        state = r.enum("state", RunState)
        return cls(
            host_id=host_id,
            protocol_major=major,
            protocol_minor=minor,
            state=state,
            plan_id=r.u32("plan_id"),
            uptime_ms=r.u32("uptime_ms"),
            software_version=r.ascii8("software_version"),
        )


@dataclass(frozen=True, slots=True)
class RoverHeartbeat:
    """Rover -> host, ~1 Hz (§4.2). Carries what the host needs to authenticate to this boot:
    ``boot_id`` (random per rover boot) and ``auth_hwm`` (the highest host frame counter the
    rover accepted this boot; the host sends counters above it)."""

    TYPE: ClassVar[MsgType] = MsgType.ROVER_HEARTBEAT
    rover_id: int  # u16
    state: RunState
    plan_id: int  # u32, active plan (meaningful unless state is IDLE)
    uptime_ms: int  # u32, rover endpoint uptime; also the host's freshness reference (§6.4)
    boot_id: int  # u64
    auth_hwm: int  # u32
    auth_failures: int = 0  # u16 saturating: host-direction frames the rover refused
    software_version: str = ""
    protocol_major: int = PROTOCOL_MAJOR
    protocol_minor: int = PROTOCOL_MINOR

    def _pack(self, w: Writer) -> None:
        w.u16("rover_id", self.rover_id)
        w.u8("protocol_major", self.protocol_major)
        w.u8("protocol_minor", self.protocol_minor)
        w.enum("state", self.state, RunState)
        w.u32("plan_id", self.plan_id)
        w.u32("uptime_ms", self.uptime_ms)
        w.u64("boot_id", self.boot_id)
        w.u32("auth_hwm", self.auth_hwm)
        w.u16("auth_failures", saturate(check_int("RoverHeartbeat", "auth_failures",
                                                self.auth_failures), 0, 0xFFFF))
        w.ascii8("software_version", self.software_version, MAX_VERSION_BYTES)

    @classmethod
    def _unpack(cls, r: Reader) -> RoverHeartbeat:
        rover_id = r.u16("rover_id")
        major = r.u8("protocol_major")
        minor = r.u8("protocol_minor")
        state = r.enum("state", RunState)
        return cls(
            rover_id=rover_id,
            protocol_major=major,
            protocol_minor=minor,
            state=state,
            plan_id=r.u32("plan_id"),
            uptime_ms=r.u32("uptime_ms"),
            boot_id=r.u64("boot_id"),
            auth_hwm=r.u32("auth_hwm"),
            auth_failures=r.u16("auth_failures"),
            software_version=r.ascii8("software_version"),
        )


@dataclass(frozen=True, slots=True)
class Command:
    """Host -> rover operator command (§4.4). ``plan_id`` matters for START only (0 else).

    ``request_id`` is unique per rover boot (a host counter value, §7.1); retries repeat it
    so the rover executes the command at most once. ``rover_time_ref_ms`` is the rover
    uptime of the newest rover heartbeat the host had seen (freshness, §6.4)."""

    TYPE: ClassVar[MsgType] = MsgType.COMMAND
    request_id: int  # u32
    rover_time_ref_ms: int  # u32
    command: OperatorCommand
    plan_id: int = 0  # u32

    def _pack(self, w: Writer) -> None:
        w.u32("request_id", self.request_id)
        w.u32("rover_time_ref_ms", self.rover_time_ref_ms)
        w.enum("command", self.command, OperatorCommand)
        w.u32("plan_id", self.plan_id)

    @classmethod
    def _unpack(cls, r: Reader) -> Command:
        return cls(
            request_id=r.u32("request_id"),
            rover_time_ref_ms=r.u32("rover_time_ref_ms"),
            command=r.enum("command", OperatorCommand),
            plan_id=r.u32("plan_id"),
        )


@dataclass(frozen=True, slots=True)
class SetParam:
    """Host -> rover: set a named parameter (§4.5). Names are ASCII ``[A-Za-z0-9_.+-]``.

    Reserved names the runner implements: ``link.telemetry_hz``, ``link.ranges_hz``."""

    TYPE: ClassVar[MsgType] = MsgType.SET_PARAM
    request_id: int
    rover_time_ref_ms: int
    name: str
    value: float  # f64, finite

    def _pack(self, w: Writer) -> None:
        w.u32("request_id", self.request_id)
        w.u32("rover_time_ref_ms", self.rover_time_ref_ms)
        w.f64("value", self.value)
        w.ascii8("name", self.name, MAX_NAME_BYTES, allow_empty=False)

    @classmethod
    def _unpack(cls, r: Reader) -> SetParam:
        request_id = r.u32("request_id")
        ref = r.u32("rover_time_ref_ms")
        value = r.f64("value")
        return cls(request_id, ref, r.ascii8("name", allow_empty=False), value)


@dataclass(frozen=True, slots=True)
class GetParam:
    """Host -> rover: read a parameter back; answered by ``ParamValue`` (§4.5)."""

    TYPE: ClassVar[MsgType] = MsgType.GET_PARAM
    request_id: int
    rover_time_ref_ms: int
    name: str

    def _pack(self, w: Writer) -> None:
        w.u32("request_id", self.request_id)
        w.u32("rover_time_ref_ms", self.rover_time_ref_ms)
        w.ascii8("name", self.name, MAX_NAME_BYTES, allow_empty=False)

    @classmethod
    def _unpack(cls, r: Reader) -> GetParam:
        request_id = r.u32("request_id")
        ref = r.u32("rover_time_ref_ms")
        return cls(request_id, ref, r.ascii8("name", allow_empty=False))


@dataclass(frozen=True, slots=True)
class UploadBegin:
    """Host -> rover: open a plan transfer (§4.6). ``transfer_id`` is a request id.

    Every chunk but the last has ``chunk_bytes`` bytes; ``chunk_count`` =
    ceil(total_bytes / chunk_bytes)."""

    TYPE: ClassVar[MsgType] = MsgType.UPLOAD_BEGIN
    transfer_id: int  # u32
    rover_time_ref_ms: int  # u32
    plan_id: int  # u32 = plan_id_of(plan bytes)
    total_bytes: int  # u32
    chunk_count: int  # u16
    chunk_bytes: int  # u8, 1..68

    def _pack(self, w: Writer) -> None:
        w.u32("transfer_id", self.transfer_id)
        w.u32("rover_time_ref_ms", self.rover_time_ref_ms)
        w.u32("plan_id", self.plan_id)
        w.u32("total_bytes", self.total_bytes)
        w.u16("chunk_count", self.chunk_count)
        w.u8("chunk_bytes", self.chunk_bytes)

    @classmethod
    def _unpack(cls, r: Reader) -> UploadBegin:
        return cls(
            transfer_id=r.u32("transfer_id"),
            rover_time_ref_ms=r.u32("rover_time_ref_ms"),
            plan_id=r.u32("plan_id"),
            total_bytes=r.u32("total_bytes"),
            chunk_count=r.u16("chunk_count"),
            chunk_bytes=r.u8("chunk_bytes"),
        )


@dataclass(frozen=True, slots=True)
class UploadChunk:
    """Host -> rover: one chunk of plan bytes, acknowledged by ``UploadAck(CHUNK)``."""

    TYPE: ClassVar[MsgType] = MsgType.UPLOAD_CHUNK
    transfer_id: int  # u32
    index: int  # u16, 0-based
    data: bytes  # <= 68 bytes

    def _pack(self, w: Writer) -> None:
        w.u32("transfer_id", self.transfer_id)
        w.u16("index", self.index)
        w.blob8("data", self.data, MAX_CHUNK_BYTES)

    @classmethod
    def _unpack(cls, r: Reader) -> UploadChunk:
        return cls(r.u32("transfer_id"), r.u16("index"), r.blob8("data"))


@dataclass(frozen=True, slots=True)
class UploadCommit:
    """Host -> rover: all chunks are acked; verify and decide. Retried until a verdict."""

    TYPE: ClassVar[MsgType] = MsgType.UPLOAD_COMMIT
    transfer_id: int
    rover_time_ref_ms: int

    def _pack(self, w: Writer) -> None:
        w.u32("transfer_id", self.transfer_id)
        w.u32("rover_time_ref_ms", self.rover_time_ref_ms)

    @classmethod
    def _unpack(cls, r: Reader) -> UploadCommit:
        return cls(r.u32("transfer_id"), r.u32("rover_time_ref_ms"))


@dataclass(frozen=True, slots=True)
class CommandAck:
    """Rover -> host: the answer to a Command, SetParam or refused GetParam (§4.4).

    ``request_type`` and ``command`` echo what is being answered, so a host never takes an
    answer to another request (e.g. a dead predecessor's with the same id) as its own."""

    TYPE: ClassVar[MsgType] = MsgType.COMMAND_ACK
    request_id: int
    request_type: MsgType  # COMMAND, SET_PARAM or GET_PARAM
    command: OperatorCommand | None  # the command for COMMAND, else None
    accepted: bool
    reason: Reason = Reason.OK
    text: str = ""  # UTF-8 <= 200 bytes

    def _pack(self, w: Writer) -> None:
        w.u32("request_id", self.request_id)
        if self.request_type not in _ACKED_TYPES:
            raise LinkProtocolError(f"CommandAck.request_type: {self.request_type!r}")
        w.u8("request_type", int(self.request_type))
        if (self.command is None) != (self.request_type is not MsgType.COMMAND):
            raise LinkProtocolError("CommandAck.command: set for COMMAND answers only")
        if self.command is None:
            w.u8("command", 0)
        else:
            w.enum("command", self.command, OperatorCommand)
        w.boolean("accepted", self.accepted)
        pack_reason(w, "CommandAck", self.reason)
        w.utf8("text", self.text, MAX_REASON_TEXT_BYTES, wide=False)

    @classmethod
    def _unpack(cls, r: Reader) -> CommandAck:
        rid = r.u32("request_id")
        rtype = r.u8("request_type")
        if rtype not in _ACKED_TYPES:
            raise PayloadInvalid("bad_payload", f"CommandAck.request_type: {rtype}")
        request_type = MsgType(rtype)
        command: OperatorCommand | None = None
        if request_type is MsgType.COMMAND:
            command = r.enum("command", OperatorCommand)
        elif r.u8("command") != 0:
            raise PayloadInvalid("bad_payload", "CommandAck.command: set for a parameter")
        accepted = r.boolean("accepted")
        reason = read_reason(r)
        return cls(rid, request_type, command, accepted, reason,
                   r.utf8("text", False, MAX_REASON_TEXT_BYTES))


_ACKED_TYPES = frozenset({MsgType.COMMAND, MsgType.SET_PARAM, MsgType.GET_PARAM})


@dataclass(frozen=True, slots=True)
class ParamValue:
    """Rover -> host: a parameter's value; ``request_id`` 0 when unsolicited (§4.5)."""

    TYPE: ClassVar[MsgType] = MsgType.PARAM_VALUE
    request_id: int
    name: str
    value: float

    def _pack(self, w: Writer) -> None:
        w.u32("request_id", self.request_id)
        w.f64("value", self.value)
        w.ascii8("name", self.name, MAX_NAME_BYTES, allow_empty=False)

    @classmethod
    def _unpack(cls, r: Reader) -> ParamValue:
        rid = r.u32("request_id")
        value = r.f64("value")
        return cls(rid, r.ascii8("name", allow_empty=False), value)


@dataclass(frozen=True, slots=True)
class UploadAck:
    """Rover -> host: acknowledges a begin, a chunk (``index``) or a commit (§4.6).
    ``received`` counts distinct chunks the rover holds for the transfer."""

    TYPE: ClassVar[MsgType] = MsgType.UPLOAD_ACK
    transfer_id: int
    stage: UploadStage
    index: int = 0  # u16, the chunk for CHUNK, 0 otherwise
    received: int = 0  # u16

    def _pack(self, w: Writer) -> None:
        w.u32("transfer_id", self.transfer_id)
        w.enum("stage", self.stage, UploadStage)
        w.u16("index", self.index)
        w.u16("received", self.received)

    @classmethod
    def _unpack(cls, r: Reader) -> UploadAck:
        return cls(r.u32("transfer_id"), r.enum("stage", UploadStage), r.u16("index"),
                   r.u16("received"))


@dataclass(frozen=True, slots=True)
class UploadResult:
    """Rover -> host: the final verdict on a transfer (§4.6). ``accepted`` means the plan is
    now the rover's active plan; otherwise the previous plan is still active."""

    TYPE: ClassVar[MsgType] = MsgType.UPLOAD_RESULT
    transfer_id: int
    plan_id: int
    accepted: bool
    reason: Reason = Reason.OK
    text: str = ""

    def _pack(self, w: Writer) -> None:
        w.u32("transfer_id", self.transfer_id)
        w.u32("plan_id", self.plan_id)
        w.boolean("accepted", self.accepted)
        pack_reason(w, "UploadResult", self.reason)
        w.utf8("text", self.text, MAX_REASON_TEXT_BYTES, wide=False)

    @classmethod
    def _unpack(cls, r: Reader) -> UploadResult:
        tid, pid = r.u32("transfer_id"), r.u32("plan_id")
        accepted = r.boolean("accepted")
        reason = read_reason(r)
        return cls(tid, pid, accepted, reason, r.utf8("text", False, MAX_REASON_TEXT_BYTES))


@dataclass(frozen=True, slots=True)
class Fragment:
    """Part ``index`` of ``count`` of one long message's payload (§5)."""

    TYPE: ClassVar[MsgType] = MsgType.FRAGMENT
    inner_type: int  # u8, the MsgType of the reassembled message
    message_id: int  # u16, per sender, wraps
    index: int  # u8
    count: int  # u8, 2..16
    data: bytes  # <= 69 bytes

    def _pack(self, w: Writer) -> None:
        if self.inner_type == MsgType.FRAGMENT or self.inner_type not in _TYPES:
            raise LinkProtocolError(f"Fragment.inner_type: {self.inner_type} is not fragmentable")
        if not 2 <= self.count <= MAX_FRAGMENTS or not 0 <= self.index < self.count:
            raise LinkProtocolError(f"Fragment: index {self.index} of count {self.count}")
        w.u8("inner_type", self.inner_type)
        w.u16("message_id", self.message_id)
        w.u8("index", self.index)
        w.u8("count", self.count)
        w.blob8("data", self.data, MAX_FRAGMENT_DATA_BYTES)

    @classmethod
    def _unpack(cls, r: Reader) -> Fragment:
        inner, mid, idx, count = (r.u8("inner_type"), r.u16("message_id"), r.u8("index"),
                                  r.u8("count"))
        data = r.blob8("data")
        if inner == MsgType.FRAGMENT or inner not in _TYPES:
            raise PayloadInvalid("bad_payload", f"Fragment.inner_type: {inner}")
        if not 2 <= count <= MAX_FRAGMENTS or not idx < count or not data:
            raise PayloadInvalid("bad_payload", f"Fragment: index {idx} of {count}")
        return cls(inner, mid, idx, count, data)


@dataclass(frozen=True, slots=True)
class Unsupported:
    """Either direction: the frame ``seq`` of type ``msg_type`` / version was not understood
    (sent only for frames whose tag verified, §9)."""

    TYPE: ClassVar[MsgType] = MsgType.UNSUPPORTED
    msg_type: int  # u8
    version: int  # u8
    seq: int  # u32

    def _pack(self, w: Writer) -> None:
        w.u8("msg_type", self.msg_type)
        w.u8("version", self.version)
        w.u32("seq", self.seq)

    @classmethod
    def _unpack(cls, r: Reader) -> Unsupported:
        return cls(r.u8("msg_type"), r.u8("version"), r.u32("seq"))
