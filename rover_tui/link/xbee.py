"""Digi XBee API frames (AP=1 and AP=2) as frozen dataclasses, and radio adapters.

This module owns the XBee serial API: the ``7E | length | frame data | checksum`` envelope,
the AP=2 byte escaping, the frame layouts our radios use (802.15.4 TX/RX 16- and 64-bit,
ZigBee/DigiMesh 0x10/0x90/0x8B, local and remote AT commands, modem status), and the
adapters that carry host-link frames over a radio in API or transparent mode. It is
sans-I/O, like every codec in ``rover_tui.link``: it never opens a port, sleeps or reads a
clock, so the runner, the host and the simulator share one implementation and tests feed
it bytes directly. Ports live in ``link/transport.py``; transparent-mode command
sequences are returned as bytes plus guard times, and the caller does the waiting.

Layouts and status codes: protocols.md §3, the shared spec digest (of the Digi XBee 802.15.4,
ZigBee and DigiMesh manuals and of digi-xbee ``digi/xbee/packets``). All integers are
big-endian. Addresses are plain ints; RSSI is ``rssi_dbm`` (negative, the wire byte is
-dBm).

Decisions worth knowing:

* Status codes are ``IntEnum`` subclasses that also accept codes this module does not
  name (newer firmware adds codes): an unknown byte becomes a pseudo-member named
  ``UNKNOWN_0xNN`` instead of rejecting a frame the radio really sent. Option bytes are
  ``IntFlag`` and keep unknown bits.
* A frame whose checksum holds is a real frame even when this module cannot use it
  (``unknown_type``, ``bad_length`` for its type, ``bad_payload``): it is consumed whole
  rather than re-scanned for false syncs. Checksum and length failures resume the hunt one
  byte after the rejected delimiter, as the stream-decoder contract says.
* In AP=2 a delimiter can never occur inside a frame, so an unescaped ``7E`` (or an
  escape ``7D`` followed by ``7E``) cuts the pending candidate: it is rejected as
  ``truncated`` and a new frame starts at that ``7E``.
* ``flush()`` rejects a pending partial frame as ``truncated`` and re-scans the bytes
  after its delimiter, so a good frame hidden behind a false delimiter at the very end
  of a stream is still returned; hence it may return frames as well as ``BadFrame``s.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, IntEnum, IntFlag
from typing import ClassVar, Protocol, Self

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason

START = 0x7E  # frame delimiter, never escaped (§3.2)
ESCAPE = 0x7D  # AP=2: next byte is XORed with 0x20 (§3.2)
XON = 0x11
XOFF = 0x13
ESCAPE_XOR = 0x20
ESCAPED_BYTES = frozenset({START, ESCAPE, XON, XOFF})

BROADCAST16 = 0xFFFF  # 802.15.4 16-bit broadcast (§3.3)
BROADCAST64 = 0x000000000000FFFF  # 64-bit broadcast (§3.3)
UNKNOWN16 = 0xFFFE  # ZigBee "16-bit address unknown" / 802.15.4 MY = 64-bit mode
COORDINATOR64 = 0x0000000000000000  # ZigBee coordinator

# Frame data longer than this is taken for a false delimiter. The largest frames of the
# families we use are ZigBee 0x10/0x90 with a 255-byte fragmented payload (§3.4) plus a
# 14-byte header, so 512 leaves room while bounding how long a false delimiter in AP=1 can
# hold back the frames behind it.
DEFAULT_MAX_FRAME_DATA = 512
MAX_LENGTH_FIELD = 0xFFFF

# Safe RF payload per API packet (§3.4 and §4: one Digi KB revision says 94 B for
# 802.15.4, S1 manuals 100 B; ZigBee unfragmented unicast 84 B).
IEEE802154_MAX_PAYLOAD = 100
SAFE_802154_PAYLOAD = 94
ZIGBEE_UNFRAGMENTED_PAYLOAD = 84
ZIGBEE_MAX_PAYLOAD = 255


# ---------------------------------------------------------------------------------------
# Status codes and option bits (§3.3)


class _OpenIntEnum(IntEnum):
    """An IntEnum that keeps byte codes it does not name, as ``UNKNOWN_0xNN``.

    Radios with newer firmware report codes this digest does not list; decoding must not
    turn a real status frame into garbage, and the code must survive a re-encode.
    """

    @classmethod
    def _missing_(cls, value: object) -> _OpenIntEnum | None:
        if not isinstance(value, int) or not 0 <= value <= 0xFF:
            return None
        member = int.__new__(cls, value)
        member._name_ = f"UNKNOWN_0x{value:02X}"
        member._value_ = value
        # Cache it so that equal codes give the identical pseudo-member.
        return cls._value2member_map_.setdefault(value, member)  # type: ignore[return-value]


class TxStatusCode(_OpenIntEnum):
    """0x89 TX Status (802.15.4) delivery status; broadcasts report only 0 or 2."""

    SUCCESS = 0x00
    NO_ACK = 0x01
    CCA_FAILURE = 0x02
    PURGED = 0x03  # coordinator indirect-message timeout
    PAYLOAD_TOO_LARGE = 0x74  # newer firmware


class DeliveryStatus(_OpenIntEnum):
    """0x8B Transmit Status (ZigBee/DigiMesh) delivery status."""

    SUCCESS = 0x00
    MAC_ACK_FAILURE = 0x01
    CCA_FAILURE = 0x02
    INVALID_ENDPOINT = 0x15
    NETWORK_ACK_FAILURE = 0x21
    NOT_JOINED = 0x22
    SELF_ADDRESSED = 0x23
    ADDRESS_NOT_FOUND = 0x24
    ROUTE_NOT_FOUND = 0x25
    PAYLOAD_TOO_LARGE = 0x74


class DiscoveryStatus(_OpenIntEnum):
    """0x8B Transmit Status discovery overhead."""

    NONE = 0x00
    ADDRESS = 0x01
    ROUTE = 0x02
    ADDRESS_AND_ROUTE = 0x03
    EXTENDED_TIMEOUT = 0x40


class AtStatus(_OpenIntEnum):
    """0x88 / 0x97 AT command response status."""

    OK = 0x00
    ERROR = 0x01
    INVALID_COMMAND = 0x02
    INVALID_PARAMETER = 0x03
    TX_FAILURE = 0x04  # remote AT only


class ModemStatusCode(_OpenIntEnum):
    """0x8A Modem Status; 0-3 and 6 from §3.3, the others from digi-xbee ``ModemStatus``."""

    HARDWARE_RESET = 0x00
    WATCHDOG_RESET = 0x01
    ASSOCIATED = 0x02  # "joined network" on ZigBee
    DISASSOCIATED = 0x03
    SYNC_LOST = 0x04
    COORDINATOR_REALIGNMENT = 0x05
    COORDINATOR_STARTED = 0x06
    SECURITY_KEY_UPDATED = 0x07
    NETWORK_WOKE_UP = 0x0B
    NETWORK_WENT_TO_SLEEP = 0x0C
    VOLTAGE_SUPPLY_EXCEEDED = 0x0D


class TxOptions(IntFlag):
    """0x00 / 0x01 TX Request (802.15.4) options."""

    NONE = 0x00
    DISABLE_ACK = 0x01
    BROADCAST_PAN = 0x04


class RxOptions(IntFlag):
    """0x80 / 0x81 RX Packet (802.15.4) options."""

    NONE = 0x00
    ADDRESS_BROADCAST = 0x02
    PAN_BROADCAST = 0x04


class TransmitOptions(IntFlag):
    """0x10 Transmit Request (ZigBee/DigiMesh) options."""

    NONE = 0x00
    DISABLE_RETRIES = 0x01
    APS_ENCRYPTION = 0x20
    EXTENDED_TIMEOUT = 0x40


class ReceiveOptions(IntFlag):
    """0x90 Receive Packet (ZigBee/DigiMesh) options."""

    NONE = 0x00
    ACKNOWLEDGED = 0x01
    BROADCAST = 0x02
    APS_ENCRYPTED = 0x20
    FROM_END_DEVICE = 0x40


class RemoteAtOptions(IntFlag):
    """0x17 Remote AT Command options (digi-xbee ``RemoteATCmdOptions``)."""

    NONE = 0x00
    DISABLE_ACK = 0x01
    APPLY_CHANGES = 0x02
    EXTENDED_TIMEOUT = 0x40


# ---------------------------------------------------------------------------------------
# Field helpers


class _PayloadError(Exception):
    """Internal: a checksum-valid frame whose body does not fit its type."""

    def __init__(self, reason: RejectReason, detail: str) -> None:
        super().__init__(detail)
        self.reason: RejectReason = reason
        self.detail = detail


def _check_uint(owner: str, name: str, value: int, bits: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < (1 << bits):
        raise LinkProtocolError(
            f"{owner}.{name} must be an int in 0..0x{(1 << bits) - 1:X}; got {value!r}"
        )
    return value


def _check_bytes(owner: str, name: str, value: bytes) -> bytes:
    if not isinstance(value, bytes | bytearray | memoryview):
        raise LinkProtocolError(f"{owner}.{name} must be bytes; got {type(value).__name__}")
    return bytes(value)


def _check_rssi(owner: str, rssi_dbm: int) -> int:
    """RSSI is sent as -dBm in one byte (§3.3: 0x28 = -40 dBm)."""
    if isinstance(rssi_dbm, bool) or not isinstance(rssi_dbm, int) or not -255 <= rssi_dbm <= 0:
        raise LinkProtocolError(f"{owner}.rssi_dbm must be an int in -255..0; got {rssi_dbm!r}")
    return -rssi_dbm


def _check_command(owner: str, command: str) -> bytes:
    """AT commands are two printable ASCII characters (``ID``, ``D0``, ``%V``)."""
    if not isinstance(command, str) or len(command) != 2 or not command.isascii():
        raise LinkProtocolError(
            f"{owner}.command must be 2 ASCII characters; got {command!r}"
        )
    if not command.isprintable():
        raise LinkProtocolError(f"{owner}.command must be printable; got {command!r}")
    return command.encode("ascii")


def _parse_command(raw: bytes) -> str:
    if not raw.isascii():
        raise _PayloadError("bad_payload", f"AT command {raw.hex()} is not ASCII")
    return raw.decode("ascii")


def _unpack(cls_name: str, fmt: struct.Struct, body: bytes, exact: bool) -> tuple[int, ...]:
    if len(body) < fmt.size or (exact and len(body) != fmt.size):
        want = f"{fmt.size}" if exact else f">= {fmt.size}"
        raise _PayloadError(
            "bad_length", f"{cls_name} needs {want} bytes after the type; got {len(body)}"
        )
    values: tuple[int, ...] = fmt.unpack_from(body)
    return values


# ---------------------------------------------------------------------------------------
# Frames. Each knows its type byte, how to build its body (the frame data after the type
# byte) and how to parse one. ``_parse`` only sees checksum-valid frame data.


@dataclass(frozen=True, slots=True)
class Tx64Request:
    """0x00 TX Request, 64-bit destination (802.15.4)."""

    FRAME_TYPE: ClassVar[int] = 0x00
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BQB")  # §3.3: frameId, dest64, options

    frame_id: int
    dest_addr64: int
    data: bytes = b""
    options: TxOptions = TxOptions.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "dest_addr64", self.dest_addr64, 64),
            _check_uint(n, "options", self.options, 8),
        ) + _check_bytes(n, "data", self.data)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        frame_id, dest, options = _unpack(cls.__name__, cls._FMT, body, exact=False)
        return cls(frame_id, dest, body[cls._FMT.size :], TxOptions(options))


@dataclass(frozen=True, slots=True)
class Tx16Request:
    """0x01 TX Request, 16-bit destination (802.15.4); 0xFFFF broadcasts."""

    FRAME_TYPE: ClassVar[int] = 0x01
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BHB")  # §3.3: frameId, dest16, options

    frame_id: int
    dest_addr16: int
    data: bytes = b""
    options: TxOptions = TxOptions.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "dest_addr16", self.dest_addr16, 16),
            _check_uint(n, "options", self.options, 8),
        ) + _check_bytes(n, "data", self.data)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        frame_id, dest, options = _unpack(cls.__name__, cls._FMT, body, exact=False)
        return cls(frame_id, dest, body[cls._FMT.size :], TxOptions(options))


@dataclass(frozen=True, slots=True)
class Rx64Packet:
    """0x80 RX Packet, 64-bit source (802.15.4)."""

    FRAME_TYPE: ClassVar[int] = 0x80
    _FMT: ClassVar[struct.Struct] = struct.Struct(">QBB")  # §3.3: src64, RSSI (-dBm), options

    src_addr64: int
    rssi_dbm: int
    data: bytes = b""
    options: RxOptions = RxOptions.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "src_addr64", self.src_addr64, 64),
            _check_rssi(n, self.rssi_dbm),
            _check_uint(n, "options", self.options, 8),
        ) + _check_bytes(n, "data", self.data)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        src, rssi, options = _unpack(cls.__name__, cls._FMT, body, exact=False)
        return cls(src, -rssi, body[cls._FMT.size :], RxOptions(options))


@dataclass(frozen=True, slots=True)
class Rx16Packet:
    """0x81 RX Packet, 16-bit source (802.15.4)."""

    FRAME_TYPE: ClassVar[int] = 0x81
    _FMT: ClassVar[struct.Struct] = struct.Struct(">HBB")  # §3.3: src16, RSSI (-dBm), options

    src_addr16: int
    rssi_dbm: int
    data: bytes = b""
    options: RxOptions = RxOptions.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "src_addr16", self.src_addr16, 16),
            _check_rssi(n, self.rssi_dbm),
            _check_uint(n, "options", self.options, 8),
        ) + _check_bytes(n, "data", self.data)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        src, rssi, options = _unpack(cls.__name__, cls._FMT, body, exact=False)
        return cls(src, -rssi, body[cls._FMT.size :], RxOptions(options))


@dataclass(frozen=True, slots=True)
class TxStatus:
    """0x89 TX Status (802.15.4): the radio's verdict on TX request ``frame_id``."""

    FRAME_TYPE: ClassVar[int] = 0x89
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BB")  # §3.3: frameId, status

    frame_id: int
    status: TxStatusCode = TxStatusCode.SUCCESS

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "status", self.status, 8),
        )

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        frame_id, status = _unpack(cls.__name__, cls._FMT, body, exact=True)
        return cls(frame_id, TxStatusCode(status))


@dataclass(frozen=True, slots=True)
class TransmitRequest:
    """0x10 Transmit Request (ZigBee/DigiMesh); ``broadcast_radius`` 0 = maximum hops."""

    FRAME_TYPE: ClassVar[int] = 0x10
    # §3.3: frameId, dest64, dest16, radius, options
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BQHBB")

    frame_id: int
    dest_addr64: int
    data: bytes = b""
    dest_addr16: int = UNKNOWN16
    broadcast_radius: int = 0
    options: TransmitOptions = TransmitOptions.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "dest_addr64", self.dest_addr64, 64),
            _check_uint(n, "dest_addr16", self.dest_addr16, 16),
            _check_uint(n, "broadcast_radius", self.broadcast_radius, 8),
            _check_uint(n, "options", self.options, 8),
        ) + _check_bytes(n, "data", self.data)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        frame_id, d64, d16, radius, options = _unpack(cls.__name__, cls._FMT, body, False)
        return cls(frame_id, d64, body[cls._FMT.size :], d16, radius, TransmitOptions(options))


@dataclass(frozen=True, slots=True)
class ReceivePacket:
    """0x90 Receive Packet (ZigBee/DigiMesh); this frame carries no RSSI."""

    FRAME_TYPE: ClassVar[int] = 0x90
    _FMT: ClassVar[struct.Struct] = struct.Struct(">QHB")  # §3.3: src64, src16, options

    src_addr64: int
    data: bytes = b""
    src_addr16: int = UNKNOWN16
    options: ReceiveOptions = ReceiveOptions.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "src_addr64", self.src_addr64, 64),
            _check_uint(n, "src_addr16", self.src_addr16, 16),
            _check_uint(n, "options", self.options, 8),
        ) + _check_bytes(n, "data", self.data)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        s64, s16, options = _unpack(cls.__name__, cls._FMT, body, exact=False)
        return cls(s64, body[cls._FMT.size :], s16, ReceiveOptions(options))


@dataclass(frozen=True, slots=True)
class TransmitStatus:
    """0x8B Transmit Status (ZigBee/DigiMesh) for Transmit Request ``frame_id``."""

    FRAME_TYPE: ClassVar[int] = 0x8B
    # §3.3: frameId, dest16, retry count, delivery status, discovery status
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BHBBB")

    frame_id: int
    dest_addr16: int = UNKNOWN16
    retry_count: int = 0
    delivery_status: DeliveryStatus = DeliveryStatus.SUCCESS
    discovery_status: DiscoveryStatus = DiscoveryStatus.NONE

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "dest_addr16", self.dest_addr16, 16),
            _check_uint(n, "retry_count", self.retry_count, 8),
            _check_uint(n, "delivery_status", self.delivery_status, 8),
            _check_uint(n, "discovery_status", self.discovery_status, 8),
        )

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        frame_id, d16, retries, delivery, discovery = _unpack(cls.__name__, cls._FMT, body, True)
        return cls(frame_id, d16, retries, DeliveryStatus(delivery), DiscoveryStatus(discovery))


@dataclass(frozen=True, slots=True)
class AtCommand:
    """0x08 AT Command, applied at once; an empty ``parameter`` queries the value."""

    FRAME_TYPE: ClassVar[int] = 0x08
    _FMT: ClassVar[struct.Struct] = struct.Struct(">B2s")  # §3.3: frameId, cmd (2 ASCII)

    frame_id: int
    command: str
    parameter: bytes = b""

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8), _check_command(n, self.command)
        ) + _check_bytes(n, "parameter", self.parameter)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        if len(body) < cls._FMT.size:
            raise _PayloadError("bad_length", f"{cls.__name__} needs >= 3 bytes; got {len(body)}")
        return cls(body[0], _parse_command(body[1:3]), body[3:])


@dataclass(frozen=True, slots=True)
class AtCommandQueued:
    """0x09 AT Command, queued until an ``AC`` (or a non-queued command) applies it."""

    FRAME_TYPE: ClassVar[int] = 0x09
    _FMT: ClassVar[struct.Struct] = struct.Struct(">B2s")  # §3.3: frameId, cmd (2 ASCII)

    frame_id: int
    command: str
    parameter: bytes = b""

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8), _check_command(n, self.command)
        ) + _check_bytes(n, "parameter", self.parameter)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        if len(body) < cls._FMT.size:
            raise _PayloadError("bad_length", f"{cls.__name__} needs >= 3 bytes; got {len(body)}")
        return cls(body[0], _parse_command(body[1:3]), body[3:])


@dataclass(frozen=True, slots=True)
class AtResponse:
    """0x88 AT Command Response; ``value`` is empty for a set, the value for a query."""

    FRAME_TYPE: ClassVar[int] = 0x88
    _FMT: ClassVar[struct.Struct] = struct.Struct(">B2sB")  # §3.3: frameId, cmd, status

    frame_id: int
    command: str
    status: AtStatus = AtStatus.OK
    value: bytes = b""

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_command(n, self.command),
            _check_uint(n, "status", self.status, 8),
        ) + _check_bytes(n, "value", self.value)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        if len(body) < cls._FMT.size:
            raise _PayloadError("bad_length", f"{cls.__name__} needs >= 4 bytes; got {len(body)}")
        return cls(body[0], _parse_command(body[1:3]), AtStatus(body[3]), body[4:])


@dataclass(frozen=True, slots=True)
class ModemStatus:
    """0x8A Modem Status, sent unprompted (reset, association changes)."""

    FRAME_TYPE: ClassVar[int] = 0x8A
    _FMT: ClassVar[struct.Struct] = struct.Struct(">B")  # §3.3: status

    status: ModemStatusCode

    def _body(self) -> bytes:
        return self._FMT.pack(_check_uint(type(self).__name__, "status", self.status, 8))

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        (status,) = _unpack(cls.__name__, cls._FMT, body, exact=True)
        return cls(ModemStatusCode(status))


@dataclass(frozen=True, slots=True)
class RemoteAtCommand:
    """0x17 Remote AT Command Request to another radio over the air."""

    FRAME_TYPE: ClassVar[int] = 0x17
    # Digi manuals / digi-xbee RemoteATCommandPacket: frameId, dest64, dest16, options, cmd
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BQHB2s")

    frame_id: int
    dest_addr64: int
    command: str
    parameter: bytes = b""
    dest_addr16: int = UNKNOWN16
    options: RemoteAtOptions = RemoteAtOptions.APPLY_CHANGES

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "dest_addr64", self.dest_addr64, 64),
            _check_uint(n, "dest_addr16", self.dest_addr16, 16),
            _check_uint(n, "options", self.options, 8),
            _check_command(n, self.command),
        ) + _check_bytes(n, "parameter", self.parameter)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        if len(body) < cls._FMT.size:
            raise _PayloadError(
                "bad_length", f"{cls.__name__} needs >= {cls._FMT.size} bytes; got {len(body)}"
            )
        frame_id, d64, d16, options, cmd = cls._FMT.unpack_from(body)
        return cls(
            frame_id,
            d64,
            _parse_command(cmd),
            body[cls._FMT.size :],
            d16,
            RemoteAtOptions(options),
        )


@dataclass(frozen=True, slots=True)
class RemoteAtResponse:
    """0x97 Remote AT Command Response from radio ``src_addr64``."""

    FRAME_TYPE: ClassVar[int] = 0x97
    # Digi manuals / digi-xbee RemoteATCommandResponsePacket: frameId, src64, src16, cmd, status
    _FMT: ClassVar[struct.Struct] = struct.Struct(">BQH2sB")

    frame_id: int
    src_addr64: int
    command: str
    status: AtStatus = AtStatus.OK
    value: bytes = b""
    src_addr16: int = UNKNOWN16

    def _body(self) -> bytes:
        n = type(self).__name__
        return self._FMT.pack(
            _check_uint(n, "frame_id", self.frame_id, 8),
            _check_uint(n, "src_addr64", self.src_addr64, 64),
            _check_uint(n, "src_addr16", self.src_addr16, 16),
            _check_command(n, self.command),
            _check_uint(n, "status", self.status, 8),
        ) + _check_bytes(n, "value", self.value)

    @classmethod
    def _parse(cls, body: bytes) -> Self:
        if len(body) < cls._FMT.size:
            raise _PayloadError(
                "bad_length", f"{cls.__name__} needs >= {cls._FMT.size} bytes; got {len(body)}"
            )
        frame_id, s64, s16, cmd, status = cls._FMT.unpack_from(body)
        return cls(
            frame_id, s64, _parse_command(cmd), AtStatus(status), body[cls._FMT.size :], s16
        )


XbeeFrame = (
    Tx64Request
    | Tx16Request
    | Rx64Packet
    | Rx16Packet
    | TxStatus
    | TransmitRequest
    | ReceivePacket
    | TransmitStatus
    | AtCommand
    | AtCommandQueued
    | AtResponse
    | ModemStatus
    | RemoteAtCommand
    | RemoteAtResponse
)

FRAME_CLASSES: tuple[type[XbeeFrame], ...] = (
    Tx64Request,
    Tx16Request,
    Rx64Packet,
    Rx16Packet,
    TxStatus,
    TransmitRequest,
    ReceivePacket,
    TransmitStatus,
    AtCommand,
    AtCommandQueued,
    AtResponse,
    ModemStatus,
    RemoteAtCommand,
    RemoteAtResponse,
)
_BY_TYPE: dict[int, type[XbeeFrame]] = {cls.FRAME_TYPE: cls for cls in FRAME_CLASSES}


# ---------------------------------------------------------------------------------------
# Envelope (§3.2)


def checksum(frame_data: bytes) -> int:
    """0xFF minus the low byte of the sum of the (unescaped) frame data."""
    return 0xFF - (sum(frame_data) & 0xFF)


def escape(data: bytes) -> bytes:
    """AP=2 escaping of everything after the delimiter: 7E 7D 11 13 -> 7D, byte ^ 0x20."""
    # 7D first, so the escape bytes inserted for the others are not escaped again.
    return (
        data.replace(b"\x7d", b"\x7d\x5d")
        .replace(b"\x7e", b"\x7d\x5e")
        .replace(b"\x11", b"\x7d\x31")
        .replace(b"\x13", b"\x7d\x33")
    )


def frame_data(frame: XbeeFrame) -> bytes:
    """The unescaped frame data (type byte first) of ``frame``; raises LinkProtocolError."""
    if type(frame) not in _BY_TYPE.values():
        raise LinkProtocolError(f"not an XBee frame: {type(frame).__name__}")
    return bytes((frame.FRAME_TYPE,)) + frame._body()


def encode(frame: XbeeFrame, escaped: bool = False) -> bytes:
    """One complete API frame; ``escaped=True`` for AP=2. Raises LinkProtocolError."""
    data = frame_data(frame)
    if len(data) > MAX_LENGTH_FIELD:
        raise LinkProtocolError(
            f"{type(frame).__name__} frame data is {len(data)} bytes; the length field "
            f"holds at most {MAX_LENGTH_FIELD}"
        )
    body = len(data).to_bytes(2, "big") + data + bytes((checksum(data),))
    return bytes((START,)) + (escape(body) if escaped else body)


def parse_frame_data(data: bytes) -> XbeeFrame | tuple[RejectReason, str]:
    """Build a frame from checksum-valid, unescaped frame data; (reason, detail) if unusable."""
    cls = _BY_TYPE.get(data[0]) if data else None
    if cls is None:
        return ("unknown_type", f"frame type 0x{data[0]:02X}" if data else "no frame type")
    try:
        return cls._parse(bytes(data[1:]))
    except _PayloadError as exc:
        return (exc.reason, exc.detail)


# ---------------------------------------------------------------------------------------
# Stream decoder


class XbeeDecoder:
    """Stream decoder for XBee API frames (AP=1, or AP=2 with ``escaped=True``).

    ``feed`` keeps partial frames (and, in AP=2, an escape byte at the end of a chunk)
    across calls and never raises. ``stats.bytes_skipped`` counts every byte that is not
    part of a good frame, so ``bytes fed = bytes of good frames + bytes_skipped`` once the
    stream is flushed. AP=2 unescaping is as lenient as digi-xbee's: any byte after ``7D``
    is XORed with 0x20 and a bare 11/13 is taken as data; the checksum has the last word.
    Frame data longer than ``max_frame_data`` is rejected as ``bad_length`` at once, which
    bounds how long a false delimiter in AP=1 can hold back the frames behind it.
    """

    def __init__(self, escaped: bool = False, max_frame_data: int = DEFAULT_MAX_FRAME_DATA) -> None:
        if not 1 <= max_frame_data <= MAX_LENGTH_FIELD:
            raise LinkProtocolError(
                f"max_frame_data must be in 1..{MAX_LENGTH_FIELD}; got {max_frame_data}"
            )
        self.escaped = escaped
        self.max_frame_data = max_frame_data
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # stream offset of self._buf[0]
        # AP=2 progress on the candidate at the buffer's start: unescaped bytes after the
        # delimiter so far, and the buffer index of the next raw byte to unescape.
        self._unescaped = bytearray()
        self._raw_pos = 1

    @property
    def pending(self) -> int:
        """Bytes held back as the start of a frame not yet complete."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[XbeeFrame | BadFrame]:
        self._buf += data
        return self._drain(final=False)

    def flush(self) -> list[XbeeFrame | BadFrame]:
        """End of stream: a pending partial frame is rejected as ``truncated``."""
        return self._drain(final=True)

    # -- internals ------------------------------------------------------------------------

    def _drain(self, final: bool) -> list[XbeeFrame | BadFrame]:
        out: list[XbeeFrame | BadFrame] = []
        while self._buf:
            start = self._buf.find(START)
            if start < 0:
                self._skip(len(self._buf))
                break
            if start:
                self._skip(start)
            step = self._step_escaped(out) if self.escaped else self._step_plain(out)
            if step:
                continue
            if not final:
                break
            # End of stream inside a frame: reject it, look for frames after its delimiter.
            self._reject(out, "truncated", bytes(self._buf), "stream ended inside a frame")
        return out

    def _skip(self, n: int) -> None:
        """Drop ``n`` bytes from the buffer's start; they belong to no good frame."""
        self.stats.bytes_skipped += n
        self._consume(n)

    def _consume(self, n: int) -> None:
        del self._buf[:n]
        self._base += n
        self._unescaped.clear()
        self._raw_pos = 1

    def _reject(self, out: list[XbeeFrame | BadFrame], reason: RejectReason, raw: bytes,
                detail: str) -> None:
        """Reject the candidate at the buffer's start; resume one byte after its delimiter."""
        out.append(BadFrame(reason, self._base, raw, detail))
        self.stats.reject(reason)
        self._skip(1)

    def _finish(self, out: list[XbeeFrame | BadFrame], data: bytes, raw_len: int) -> None:
        """A checksum-valid frame of ``raw_len`` buffer bytes: a frame or a whole rejection."""
        result = parse_frame_data(data)
        if isinstance(result, tuple):
            reason, detail = result
            out.append(BadFrame(reason, self._base, bytes(self._buf[:raw_len]), detail))
            self.stats.reject(reason)
            self._skip(raw_len)
        else:
            out.append(result)
            self.stats.frames += 1
            self._consume(raw_len)

    def _length_ok(self, out: list[XbeeFrame | BadFrame], length: int, raw: bytes) -> bool:
        if 1 <= length <= self.max_frame_data:
            return True
        self._reject(
            out, "bad_length", raw, f"length {length} not in 1..{self.max_frame_data}"
        )
        return False

    def _step_plain(self, out: list[XbeeFrame | BadFrame]) -> bool:
        """AP=1, buffer starts at a delimiter. True if progress was made."""
        buf = self._buf
        if len(buf) < 3:
            return False
        length = (buf[1] << 8) | buf[2]
        if not self._length_ok(out, length, bytes(buf[:3])):
            return True
        end = 3 + length + 1
        if len(buf) < end:
            return False
        data = bytes(buf[3 : end - 1])
        if (sum(data) + buf[end - 1]) & 0xFF != 0xFF:
            detail = self._checksum_detail(data, buf[end - 1])
            self._reject(out, "bad_checksum", bytes(buf[:end]), detail)
            return True
        self._finish(out, data, end)
        return True

    def _step_escaped(self, out: list[XbeeFrame | BadFrame]) -> bool:
        """AP=2, buffer starts at a delimiter. True if progress was made.

        Unescapes incrementally: ``self._unescaped`` and ``self._raw_pos`` keep the work done
        on this candidate, so a frame fed one byte at a time is not re-scanned each time.
        """
        buf = self._buf
        got = self._unescaped
        i = self._raw_pos
        length: int | None = None
        while True:
            if length is None and len(got) >= 2:
                length = (got[0] << 8) | got[1]
                if not self._length_ok(out, length, bytes(buf[:i])):
                    return True
            need = 2 if length is None else 2 + length + 1  # length field, data, checksum
            if len(got) >= need:
                break
            # Copy the run of plain bytes up to the next delimiter or escape.
            stop = min(len(buf), i + need - len(got))
            j = stop
            for special in (START, ESCAPE):
                k = buf.find(special, i, j)
                if k >= 0:
                    j = k
            got += buf[i:j]
            i = j
            if len(got) >= need:
                continue
            if i >= len(buf):
                self._raw_pos = i
                return False
            if buf[i] == START:
                self._cut(out, i)
                return True
            # An escape needs the byte after it, which may come in the next chunk.
            if i + 1 >= len(buf):
                self._raw_pos = i
                return False
            if buf[i + 1] == START:
                self._cut(out, i + 1)
                return True
            got.append(buf[i + 1] ^ ESCAPE_XOR)
            i += 2
        assert length is not None
        data = bytes(got[2 : 2 + length])
        ck = got[2 + length]
        if (sum(data) + ck) & 0xFF != 0xFF:
            self._reject(out, "bad_checksum", bytes(buf[:i]), self._checksum_detail(data, ck))
            return True
        self._finish(out, data, i)
        return True

    def _cut(self, out: list[XbeeFrame | BadFrame], next_start: int) -> None:
        """AP=2: a delimiter inside the candidate; the candidate ends before it."""
        raw = bytes(self._buf[:next_start])
        out.append(BadFrame("truncated", self._base, raw, "cut short by a new delimiter"))
        self.stats.reject("truncated")
        self._skip(next_start)

    @staticmethod
    def _checksum_detail(data: bytes, got: int) -> str:
        return f"checksum 0x{got:02X}, expected 0x{checksum(data):02X}"


# ---------------------------------------------------------------------------------------
# Radio adapters: host-link frames over an XBee, API or transparent mode


class FrameFamily(Enum):
    """Which TX/RX frames the radio uses for data."""

    IEEE802154_16 = "802.15.4-16"  # 0x01 TX16 / 0x81 RX16 / 0x89 TX Status
    IEEE802154_64 = "802.15.4-64"  # 0x00 TX64 / 0x80 RX64 / 0x89 TX Status
    ZIGBEE = "zigbee"  # 0x10 Transmit Request / 0x90 Receive Packet / 0x8B Transmit Status


@dataclass(frozen=True, slots=True)
class RadioPayload:
    """RF data received from another radio (or a chunk of the stream in transparent mode).

    ``src_addr`` is the 16- or 64-bit source as the RX frame gave it (None in transparent
    mode); ``rssi_dbm`` is None where the frame carries none (0x90, transparent mode).
    When the adapter is ``packetized`` (API mode) ``data`` is exactly one RF packet, i.e. one
    host-link frame: feed it to the host-link decoder and flush, so a damaged packet cannot
    swallow the next one. In transparent mode ``data`` is an arbitrary cut of the stream.
    """

    data: bytes
    src_addr: int | None = None
    rssi_dbm: int | None = None
    broadcast: bool = False


@dataclass(frozen=True, slots=True)
class TxReport:
    """The radio's verdict on one of our transmissions, for either frame family.

    ``retry_count`` is only reported by 0x8B (ZigBee/DigiMesh); None for 0x89.
    """

    frame_id: int
    delivered: bool
    status: TxStatusCode | DeliveryStatus
    retry_count: int | None = None


RadioEvent = RadioPayload | TxReport | XbeeFrame | BadFrame


class RadioAdapter(Protocol):
    """What a link endpoint needs from a radio: wrap outgoing payloads, unwrap the stream."""

    max_payload: int
    packetized: bool  # True: each RadioPayload is one whole RF packet (API mode)

    def wrap(self, payload: bytes) -> bytes: ...

    def unwrap(self, data: bytes) -> list[RadioEvent]: ...

    def flush(self) -> list[RadioEvent]: ...


def _default_max_payload(family: FrameFamily) -> int:
    return ZIGBEE_UNFRAGMENTED_PAYLOAD if family is FrameFamily.ZIGBEE else SAFE_802154_PAYLOAD


def _hard_max_payload(family: FrameFamily) -> int:
    return ZIGBEE_MAX_PAYLOAD if family is FrameFamily.ZIGBEE else IEEE802154_MAX_PAYLOAD


class XbeeApiPacketizer:
    """Carries one payload per TX frame in API mode (AP=1 or AP=2), sans-I/O.

    ``wrap`` builds a TX frame for the configured family with frame ids 1..255 (0 would ask
    the radio for no status frame, so it is skipped on wrap-around); ``last_frame_id`` is the
    id just used, to match the ``TxReport`` that comes back. ``unwrap`` decodes the radio's
    output: any RX packet (0x80, 0x81, 0x90, whatever the family) becomes a ``RadioPayload``,
    0x89/0x8B become ``TxReport``, other frames (AT responses, modem status) are returned
    as they are, and rejected bytes as ``BadFrame``.
    """

    def __init__(
        self,
        api_mode: int,
        family: FrameFamily,
        dest_addr: int,
        max_payload: int | None = None,
        *,
        dest_addr16: int = UNKNOWN16,
        options: int = 0,
    ) -> None:
        if api_mode not in (1, 2):
            raise LinkProtocolError(f"api_mode must be 1 or 2 for API frames; got {api_mode!r}")
        bits = 16 if family is FrameFamily.IEEE802154_16 else 64
        _check_uint("XbeeApiPacketizer", "dest_addr", dest_addr, bits)
        _check_uint("XbeeApiPacketizer", "dest_addr16", dest_addr16, 16)
        _check_uint("XbeeApiPacketizer", "options", options, 8)
        hard = _hard_max_payload(family)
        limit = _default_max_payload(family) if max_payload is None else max_payload
        if not 1 <= limit <= hard:
            raise LinkProtocolError(
                f"max_payload for {family.value} must be in 1..{hard}; got {max_payload}"
            )
        self.api_mode = api_mode
        self.family = family
        self.dest_addr = dest_addr
        self.dest_addr16 = dest_addr16
        self.options = options
        self.max_payload = limit
        self.packetized = True
        self.last_frame_id = 0
        self.decoder = XbeeDecoder(escaped=api_mode == 2)

    def _next_frame_id(self) -> int:
        self.last_frame_id = self.last_frame_id % 255 + 1
        return self.last_frame_id

    def wrap(self, payload: bytes) -> bytes:
        """One TX frame carrying ``payload``; LinkProtocolError if it is over the limit."""
        payload = _check_bytes("XbeeApiPacketizer", "payload", payload)
        if len(payload) > self.max_payload:
            raise LinkProtocolError(
                f"payload of {len(payload)} bytes exceeds the {self.max_payload}-byte "
                f"limit for {self.family.value}"
            )
        frame_id = self._next_frame_id()
        frame: XbeeFrame
        if self.family is FrameFamily.IEEE802154_16:
            frame = Tx16Request(frame_id, self.dest_addr, payload, TxOptions(self.options))
        elif self.family is FrameFamily.IEEE802154_64:
            frame = Tx64Request(frame_id, self.dest_addr, payload, TxOptions(self.options))
        else:
            frame = TransmitRequest(
                frame_id, self.dest_addr, payload, self.dest_addr16, 0,
                TransmitOptions(self.options),
            )
        return encode(frame, escaped=self.api_mode == 2)

    def unwrap(self, data: bytes) -> list[RadioEvent]:
        return [self._event(item) for item in self.decoder.feed(data)]

    def flush(self) -> list[RadioEvent]:
        return [self._event(item) for item in self.decoder.flush()]

    @staticmethod
    def _event(item: XbeeFrame | BadFrame) -> RadioEvent:
        if isinstance(item, Rx16Packet):
            return RadioPayload(item.data, item.src_addr16, item.rssi_dbm,
                                bool(item.options & RxOptions.ADDRESS_BROADCAST))
        if isinstance(item, Rx64Packet):
            return RadioPayload(item.data, item.src_addr64, item.rssi_dbm,
                                bool(item.options & RxOptions.ADDRESS_BROADCAST))
        if isinstance(item, ReceivePacket):
            return RadioPayload(item.data, item.src_addr64, None,
                                bool(item.options & ReceiveOptions.BROADCAST))
        if isinstance(item, TxStatus):
            return TxReport(item.frame_id, item.status == TxStatusCode.SUCCESS, item.status)
        if isinstance(item, TransmitStatus):
            return TxReport(item.frame_id, item.delivery_status == DeliveryStatus.SUCCESS,
                            item.delivery_status, item.retry_count)
        return item


class TransparentPassthrough:
    """Transparent mode (AP=0): the radio is a wire, the bytes are the stream.

    Offers the ``RadioAdapter`` interface so that a link endpoint can switch modes by
    configuration. Received chunks are arbitrary cuts of the stream (no source address,
    no RSSI), which the host-link stream decoder reassembles. ``wrap`` applies the same
    payload limit as API mode, so switching modes does not change what can be sent.
    """

    def __init__(self, max_payload: int = SAFE_802154_PAYLOAD) -> None:
        if max_payload < 1:
            raise LinkProtocolError(f"max_payload must be >= 1; got {max_payload}")
        self.max_payload = max_payload
        self.packetized = False

    def wrap(self, payload: bytes) -> bytes:
        payload = _check_bytes("TransparentPassthrough", "payload", payload)
        if len(payload) > self.max_payload:
            raise LinkProtocolError(
                f"payload of {len(payload)} bytes exceeds the {self.max_payload}-byte limit"
            )
        return payload

    def unwrap(self, data: bytes) -> list[RadioEvent]:
        return [RadioPayload(bytes(data))] if data else []

    def flush(self) -> list[RadioEvent]:
        return []


def make_radio_adapter(
    api_mode: int,
    family: FrameFamily = FrameFamily.IEEE802154_16,
    dest_addr: int = 0,
    max_payload: int | None = None,
) -> RadioAdapter:
    """The adapter for the radio's AP setting: 0 transparent, 1 API, 2 API escaped."""
    if api_mode == 0:
        limit = _default_max_payload(family) if max_payload is None else max_payload
        return TransparentPassthrough(limit)
    return XbeeApiPacketizer(api_mode, family, dest_addr, max_payload)


# ---------------------------------------------------------------------------------------
# Transparent-mode configuration: AT command mode (§3.1, §3.5)

DEFAULT_GUARD_TIME_S = 1.0  # GT default 0x3E8 ms
DEFAULT_COMMAND_TIMEOUT_S = 10.0  # CT default 0x64 x 100 ms
# Commands that act rather than read a value, so answer OK without a parameter (§3.5).
_ACTION_COMMANDS = frozenset({"WR", "AC", "CN", "RE", "FR"})


@dataclass(frozen=True, slots=True)
class CommandModeStep:
    """Send ``data`` after ``silence_before_s`` of silence, keep ``silence_after_s`` after it,
    then read one reply line ending in CR: ``OK\\r`` when ``expect_ok``, else the value of a
    query (``ATSL\\r`` answers with the serial number)."""

    data: bytes
    silence_before_s: float = 0.0
    silence_after_s: float = 0.0
    expect_ok: bool = True


def at_command_line(command: str, parameter: int | str | None = None) -> bytes:
    """``AT<cmd>[ param]\\r``: ints as upper-case hex (command mode reads hex), str as text."""
    cmd = _check_command("at_command_line", command).decode("ascii")
    if parameter is None:
        return f"AT{cmd}\r".encode("ascii")
    if isinstance(parameter, bool) or not isinstance(parameter, int | str):
        raise LinkProtocolError(f"AT{cmd} parameter must be int or str; got {parameter!r}")
    if isinstance(parameter, int):
        if parameter < 0:
            raise LinkProtocolError(f"AT{cmd} parameter must be >= 0; got {parameter}")
        text = f"{parameter:X}"
    else:
        text = parameter
    if not text.isascii() or not text.isprintable() or "\r" in text:
        raise LinkProtocolError(f"AT{cmd} parameter must be printable ASCII; got {text!r}")
    return f"AT{cmd} {text}\r".encode("ascii")


def command_mode_sequence(
    settings: Sequence[tuple[str, int | str | None]],
    *,
    write: bool = True,
    guard_time_s: float = DEFAULT_GUARD_TIME_S,
    command_char: bytes = b"+",
) -> list[CommandModeStep]:
    """Steps to configure a transparent-mode radio: ``+++``, each ``AT..``, ``ATWR``, ``ATCN``.

    ``+++`` must be surrounded by at least the radio's guard time (GT) of silence; the
    caller waits, sends, and reads ``OK\\r`` after each step. The radio leaves command mode by
    itself after CT of inactivity (``DEFAULT_COMMAND_TIMEOUT_S`` by default), so the caller
    should not pause between steps for that long.
    """
    if guard_time_s <= 0:
        raise LinkProtocolError(f"guard_time_s must be > 0; got {guard_time_s}")
    if len(command_char) != 1:
        raise LinkProtocolError(f"command_char must be one byte; got {command_char!r}")
    steps = [CommandModeStep(command_char * 3, guard_time_s, guard_time_s)]
    steps += [
        CommandModeStep(
            at_command_line(cmd, param),
            expect_ok=param is not None or cmd in _ACTION_COMMANDS,
        )
        for cmd, param in settings
    ]
    if write:
        steps.append(CommandModeStep(at_command_line("WR")))
    steps.append(CommandModeStep(at_command_line("CN")))
    return steps
