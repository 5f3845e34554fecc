"""XBee data frames: 802.15.4 TX/RX (16- and 64-bit) and ZigBee/DigiMesh 0x10/0x90/0x8B.

This module owns the frame dataclasses that carry RF data and report on it (protocols.md
§3.3), and the field helpers every frame class uses to check its values on encode
(``LinkProtocolError`` naming the field) and to parse its body on decode (``_PayloadError``,
which the codec turns into a ``BadFrame``). The AT-command and modem-status frames are in
``xbee.at_frames``; the envelope and the stream decoder are ``xbee.codec``'s.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import ClassVar, Self

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import RejectReason
from rover_tui.link.xbee.constants import (
    UNKNOWN16,
    DeliveryStatus,
    DiscoveryStatus,
    ReceiveOptions,
    RxOptions,
    TransmitOptions,
    TxOptions,
    TxStatusCode,
)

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
        raise LinkProtocolError(f"{owner}.command must be 2 ASCII characters; got {command!r}")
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
