"""Host-link enumerations on the wire (§4.1) and the codec for ``Reason``.

This module owns the numbers both ends must agree on before any message is laid out: the
type byte, refusal reasons, upload stages, log levels, range verdicts and telemetry flags.
They sit apart from the message dataclasses (``hostlink_messages``, ``hostlink_telemetry``,
``hostlink_ranges``) because every one of those modules, and the endpoints, needs them,
while the enums need nothing but ``hostlink_wire``. Import the public names from
``hostlink``, which re-exports them.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink_wire import Reader, Writer

__all__ = [
    "LogLevel",
    "MsgType",
    "RangeVerdict",
    "Reason",
    "TelemetryFlags",
    "UploadStage",
    "is_host_to_rover",
    "is_rover_to_host",
    "pack_reason",
    "read_reason",
]


class MsgType(IntEnum):
    """Message type byte. 0x01-0x3F host -> rover, 0x40-0x7D rover -> host, 0x7E-0x7F both."""

    HOST_HEARTBEAT = 0x01
    COMMAND = 0x02
    SET_PARAM = 0x03
    GET_PARAM = 0x04
    UPLOAD_BEGIN = 0x05
    UPLOAD_CHUNK = 0x06
    UPLOAD_COMMIT = 0x07
    ROVER_HEARTBEAT = 0x41
    TELEMETRY = 0x42
    RANGES = 0x43
    LOG_EVENT = 0x44
    COMMAND_ACK = 0x45
    PARAM_VALUE = 0x46
    UPLOAD_ACK = 0x47
    UPLOAD_RESULT = 0x48
    FRAGMENT = 0x7E
    UNSUPPORTED = 0x7F


def is_host_to_rover(msg_type: int) -> bool:
    """True for types a host may send (including the two shared types)."""
    return 0x01 <= msg_type <= 0x3F or msg_type in (MsgType.FRAGMENT, MsgType.UNSUPPORTED)


def is_rover_to_host(msg_type: int) -> bool:
    """True for types a rover may send (including the two shared types)."""
    return 0x40 <= msg_type <= 0x7F


class Reason(IntEnum):
    """Why a request was refused or an upload failed (u8). Values >= 200 never go on the
    wire: the host endpoint reports them for outcomes it decided locally."""

    OK = 0
    UNKNOWN = 1  # unspecified; also what a v1 receiver makes of a code it does not know
    BAD_REQUEST = 2  # inconsistent fields (bad chunk size, request id above the frame seq)
    STALE_REQUEST = 3  # the request's rover-time reference is too old (delayed frame)
    BUSY = 4  # the rover is running/paused, or still deciding on the previous plan
    BAD_STATE = 5  # the command makes no sense in the current RunState
    WRONG_PLAN = 6  # START names a plan id that is not the loaded plan
    NO_PLAN = 7  # START with no plan loaded
    UNKNOWN_PARAM = 8
    BAD_VALUE = 9
    CHECKSUM_MISMATCH = 10  # the assembled plan's CRC-32 is not its plan id
    INVALID_MISSION = 11  # the application's mission validation refused the plan
    TOO_LARGE = 12  # the plan exceeds the rover's limit
    OUT_OF_ORDER = 13  # a chunk or commit for no open transfer, or before all chunks
    STALE_TRANSFER = 14  # the rover dropped the transfer after no activity for a while
    UNSUPPORTED = 15  # the peer does not implement the request
    REFUSED = 16  # refused by the application; the text says why
    # Host-local outcomes (never encoded):
    TIMEOUT = 200  # no answer before the deadline; the outcome is unknown
    ROVER_REBOOTED = 201  # the rover announced a new boot id; pending work is void
    SUPERSEDED = 202  # a newer upload replaced this one
    COUNTER_EXHAUSTED = 203  # the 32-bit frame counter is used up for this rover boot

    @property
    def is_local(self) -> bool:
        return self.value >= 200


class UploadStage(IntEnum):
    """What an ``UploadAck`` acknowledges."""

    BEGIN = 0
    CHUNK = 1
    COMMIT = 2  # all chunks present and checksum verified; the application is deciding


class LogLevel(IntEnum):
    """Event severity; the numbers are Python ``logging``'s."""

    DEBUG = 10
    INFO = 20
    WARNING = 30
    ERROR = 40
    CRITICAL = 50


class RangeVerdict(IntEnum):
    """What the rover's filter did with one range."""

    ACCEPTED = 0
    REJECTED_POLICY = 1  # the range quality policy refused it (status, LED flags, error)
    REJECTED_GATE = 2  # innovation outside the gate
    GATE_REOPENED = 3  # accepted after the gate was re-opened (filter re-converging)
    REJECTED_STATUS = 4  # the radio reported a failed measurement
    NOT_USED = 5  # no filter running, or not evaluated


class TelemetryFlags(IntFlag):
    """Health byte in ``Telemetry``. Unknown bits are kept (a newer rover may set more)."""

    NONE = 0
    POSITION_VALID = 0x01
    IMU_OK = 0x02
    RCM_OK = 0x04
    HOST_LINK_OK = 0x08  # set by the rover endpoint from its own link-liveness view
    MOTORS_ENABLED = 0x10
    MISSION_STEP_TIMEOUT = 0x20  # the current step is over its time budget


def pack_reason(w: Writer, msg: str, reason: Reason) -> None:
    """Reasons >= 200 are host-local outcomes and never go on the wire."""
    if not isinstance(reason, Reason) or reason.is_local:
        raise LinkProtocolError(f"{msg}.reason: {reason!r} cannot go on the wire")
    w.u8("reason", int(reason))


def read_reason(r: Reader) -> Reason:
    """A code this version does not know (a newer peer's) decodes as ``UNKNOWN`` so the
    rest of the frame is kept (§9)."""
    b = r.u8("reason")
    if b >= 200 or b not in Reason._value2member_map_:
        return Reason.UNKNOWN
    return Reason(b)
