"""XBee command frames: local and remote AT commands, their responses, and modem status.

This module owns the frames that configure and report on a radio rather than carry RF data
(protocols.md §3.3; remote AT per the Digi manuals and digi-xbee): 0x08 / 0x09 AT Command,
0x88 AT Response, 0x8A Modem Status, 0x17 Remote AT Command and 0x97 Remote AT Response.
They share the field helpers of ``xbee.frames``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import ClassVar, Self

from rover_tui.link.xbee.constants import UNKNOWN16, AtStatus, ModemStatusCode, RemoteAtOptions
from rover_tui.link.xbee.frames import (
    _check_bytes,
    _check_command,
    _check_uint,
    _parse_command,
    _PayloadError,
    _unpack,
)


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
        return cls(frame_id, s64, _parse_command(cmd), AtStatus(status), body[cls._FMT.size :], s16)
