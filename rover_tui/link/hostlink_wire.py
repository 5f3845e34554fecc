"""Byte-level building blocks of the host link (internal to ``hostlink*``).

Frame-size constants, field limits, the CRC, and the payload ``Writer``/``Reader`` that
every message in ``hostlink_messages``, ``hostlink_telemetry`` and ``hostlink_ranges`` is
written with. The split exists only to keep modules small; import the public names from
``hostlink``.
Section numbers (``§4.3``) refer to docs/link-protocol.md.
"""

from __future__ import annotations

import binascii
import math
import struct
from collections.abc import Callable
from enum import IntEnum
from typing import Any, Final, TypeAlias, TypeVar

from rover_tui.errors import LinkProtocolError, RoverError
from rover_tui.link.framing import RejectReason

# --- Frame constants (§3) -------------------------------------------------------------

SYNC: Final = b"\xa5\x4c"  # none of 7E 7D 11 13, so AP=2 escaping never grows the sync
PROTOCOL_MAJOR: Final = 1  # the header's version byte; another value is another protocol
PROTOCOL_MINOR: Final = 0  # announced in heartbeats; minors only append (§9)
MAX_FRAME_BYTES: Final = 94  # protocols.md §3.4: keep XBee RF payloads <= 94 bytes
HEADER_BYTES: Final = 9  # sync 2, version 1, type 1, seq 4, length 1
TAG_BYTES: Final = 8  # truncated HMAC-SHA256 (§6)
CRC_BYTES: Final = 2
OVERHEAD_BYTES: Final = HEADER_BYTES + TAG_BYTES + CRC_BYTES  # 19
MAX_PAYLOAD_BYTES: Final = MAX_FRAME_BYTES - OVERHEAD_BYTES  # 75
HEADER_STRUCT = struct.Struct(">2sBBIB")  # §3 frame header
CRC_STRUCT = struct.Struct(">H")  # §3 CRC-16/CCITT-FALSE, big-endian
SEQ_MAX: Final = 0xFFFF_FFFF

# --- Field limits (§4) -----------------------------------------------------------------

MAX_NAME_BYTES: Final = 32  # parameter names (ASCII)
MAX_CODE_BYTES: Final = 16  # event codes (ASCII)
MAX_VERSION_BYTES: Final = 16  # software version strings (ASCII)
MAX_REASON_TEXT_BYTES: Final = 200  # UTF-8 text in CommandAck / UploadResult
MAX_EVENT_TEXT_BYTES: Final = 1000  # UTF-8 text in LogEvent
MAX_CHUNK_BYTES: Final = MAX_PAYLOAD_BYTES - 7  # 68: UploadChunk header 6 + length byte 1
DEFAULT_CHUNK_BYTES: Final = 64
MAX_RANGES_PER_FRAME: Final = 2  # 5 + 2 x 33 = 71 <= 75
MAX_FRAGMENT_DATA_BYTES: Final = MAX_PAYLOAD_BYTES - 6  # 69
MAX_FRAGMENTS: Final = 16
MAX_MESSAGE_BYTES: Final = MAX_FRAGMENTS * MAX_FRAGMENT_DATA_BYTES  # 1104

Signer: TypeAlias = Callable[[bytes], bytes]
"""Maps a frame's MAC input (its bytes from ``version`` to the end of the payload) to its
8-byte tag; ``hostlink_auth.make_signer`` builds one from a key, direction and boot id."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout); §3."""
    return binascii.crc_hqx(data, 0xFFFF)


# --- Payload writer / reader (§4) ------------------------------------------------------


class PayloadInvalid(RoverError):
    """Internal: a payload that does not decode. Never escapes this module."""

    def __init__(self, reason: RejectReason, detail: str) -> None:
        super().__init__(detail)
        self.reason: RejectReason = reason
        self.detail = detail


_E = TypeVar("_E", bound=IntEnum)

ASCII_OK = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_.-+")


_STRUCTS: dict[str, struct.Struct] = {f: struct.Struct(">" + f) for f in "BHIQbhi"}


def packer(fmt: str) -> struct.Struct:
    """A big-endian ``struct.Struct`` for ``fmt``, compiled once."""
    st = _STRUCTS.get(fmt)
    if st is None:
        st = _STRUCTS[fmt] = struct.Struct(">" + fmt)
    return st


class Writer:
    """Builds a payload; every check raises ``LinkProtocolError`` naming the field."""

    __slots__ = ("_msg", "_parts")

    def __init__(self, msg_name: str) -> None:
        self._msg = msg_name
        self._parts: list[bytes] = []

    def _fail(self, field_name: str, problem: str) -> LinkProtocolError:
        return LinkProtocolError(f"{self._msg}.{field_name}: {problem}")

    def raw(self, data: bytes) -> None:
        """Bytes a message packed itself (a whole-message ``Struct``, values checked)."""
        self._parts.append(data)

    def int_(self, fmt: str, field_name: str, value: int, lo: int, hi: int) -> None:
        # (``type(value) is not int`` first: the common case, an exact int, is one check)
        if type(value) is not int and (isinstance(value, bool) or not isinstance(value, int)):
            raise self._fail(field_name, f"expected int, got {type(value).__name__}")
        if not lo <= value <= hi:
            raise self._fail(field_name, f"{value} outside [{lo}, {hi}]")
        self._parts.append(packer(fmt).pack(value))

    def u8(self, name: str, v: int) -> None:
        self.int_("B", name, v, 0, 0xFF)

    def u16(self, name: str, v: int) -> None:
        self.int_("H", name, v, 0, 0xFFFF)

    def u32(self, name: str, v: int) -> None:
        self.int_("I", name, v, 0, 0xFFFF_FFFF)

    def u64(self, name: str, v: int) -> None:
        self.int_("Q", name, v, 0, 0xFFFF_FFFF_FFFF_FFFF)

    def i8(self, name: str, v: int) -> None:
        self.int_("b", name, v, -0x80, 0x7F)

    def i16(self, name: str, v: int) -> None:
        self.int_("h", name, v, -0x8000, 0x7FFF)

    def i32(self, name: str, v: int) -> None:
        self.int_("i", name, v, -0x8000_0000, 0x7FFF_FFFF)

    def boolean(self, name: str, v: bool) -> None:
        if not isinstance(v, bool):
            raise self._fail(name, f"expected bool, got {type(v).__name__}")
        self._parts.append(b"\x01" if v else b"\x00")

    def enum(self, name: str, v: IntEnum, cls: type[IntEnum]) -> None:
        if not isinstance(v, cls):
            raise self._fail(name, f"expected {cls.__name__}, got {v!r}")
        self.u8(name, int(v))

    def f64(self, name: str, v: float) -> None:
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise self._fail(name, f"expected a finite float, got {v!r}")
        self._parts.append(struct.pack(">d", float(v)))

    def f16_std(self, name: str, v: float) -> None:
        """A non-negative standard deviation as IEEE half; saturates to +inf (§4.3)."""
        if not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v) or v < 0:
            raise self._fail(name, f"expected a non-negative float, got {v!r}")
        try:
            packed = struct.pack(">e", float(v))
        except OverflowError:
            packed = struct.pack(">e", math.inf)
        self._parts.append(packed)

    def ascii8(self, name: str, v: str, max_bytes: int, allow_empty: bool = True) -> None:
        if not isinstance(v, str):
            raise self._fail(name, f"expected str, got {type(v).__name__}")
        data = v.encode("ascii", errors="replace")
        if len(data) > max_bytes:
            raise self._fail(name, f"{len(data)} bytes > {max_bytes}")
        if not allow_empty and not data:
            raise self._fail(name, "must not be empty")
        if any(b not in ASCII_OK for b in data):
            raise self._fail(name, f"{v!r}: only letters, digits and _ . - + are allowed")
        self._parts.append(bytes([len(data)]) + data)

    def utf8(self, name: str, v: str, max_bytes: int, wide: bool) -> None:
        if not isinstance(v, str):
            raise self._fail(name, f"expected str, got {type(v).__name__}")
        try:
            data = v.encode("utf-8")
        except UnicodeEncodeError as exc:  # lone surrogates
            raise self._fail(name, f"not encodable as UTF-8: {exc}") from exc
        if len(data) > max_bytes:
            raise self._fail(name, f"{len(data)} UTF-8 bytes > {max_bytes}")
        prefix = struct.pack(">H", len(data)) if wide else bytes([len(data)])
        self._parts.append(prefix + data)

    def blob8(self, name: str, v: bytes, max_bytes: int) -> None:
        if not isinstance(v, (bytes, bytearray)):
            raise self._fail(name, f"expected bytes, got {type(v).__name__}")
        if len(v) > max_bytes:
            raise self._fail(name, f"{len(v)} bytes > {max_bytes}")
        self._parts.append(bytes([len(v)]) + bytes(v))

    def payload(self) -> bytes:
        return b"".join(self._parts)


class Reader:
    """Reads a payload; a short payload is ``bad_length``, bad content ``bad_payload``."""

    __slots__ = ("_data", "_msg", "_pos")

    def __init__(self, data: bytes, msg_name: str) -> None:
        self._data = data
        self._pos = 0
        self._msg = msg_name

    def peek_struct(self, st: struct.Struct) -> tuple[Any, ...] | None:
        """``st`` unpacked at the current position without consuming it, or None when the
        payload is too short (a message's fast path; ``skip`` consumes on success)."""
        if self._pos + st.size > len(self._data):
            return None
        return st.unpack_from(self._data, self._pos)

    def skip(self, n: int) -> None:
        self._pos += n

    def take(self, n: int, field_name: str) -> bytes:
        end = self._pos + n
        if end > len(self._data):
            raise PayloadInvalid(
                "bad_length",
                f"{self._msg}: payload of {len(self._data)} bytes ends inside {field_name}",
            )
        out = self._data[self._pos : end]
        self._pos = end
        return out

    def unpack(self, fmt: str, field_name: str) -> tuple[object, ...]:
        s = packer(fmt)
        return s.unpack(self.take(s.size, field_name))

    def u8(self, name: str) -> int:
        return self.take(1, name)[0]

    def u16(self, name: str) -> int:
        v: int = _STRUCTS["H"].unpack(self.take(2, name))[0]
        return v

    def u32(self, name: str) -> int:
        v: int = _STRUCTS["I"].unpack(self.take(4, name))[0]
        return v

    def u64(self, name: str) -> int:
        v: int = _STRUCTS["Q"].unpack(self.take(8, name))[0]
        return v

    def i8(self, name: str) -> int:
        v: int = _STRUCTS["b"].unpack(self.take(1, name))[0]
        return v

    def i16(self, name: str) -> int:
        v: int = _STRUCTS["h"].unpack(self.take(2, name))[0]
        return v

    def i32(self, name: str) -> int:
        v: int = _STRUCTS["i"].unpack(self.take(4, name))[0]
        return v

    def f64(self, name: str) -> float:
        v: float = struct.unpack(">d", self.take(8, name))[0]
        if not math.isfinite(v):
            raise PayloadInvalid("bad_payload", f"{self._msg}.{name}: {v} is not finite")
        return v

    def f16_std(self, name: str) -> float:
        v: float = struct.unpack(">e", self.take(2, name))[0]
        if math.isnan(v) or v < 0:
            raise PayloadInvalid("bad_payload", f"{self._msg}.{name}: {v} is not a std dev")
        return v

    def boolean(self, name: str) -> bool:
        b = self.u8(name)
        if b > 1:
            raise PayloadInvalid("bad_payload", f"{self._msg}.{name}: {b} is not 0 or 1")
        return b == 1

    def enum(self, name: str, cls: type[_E]) -> _E:
        b = self.u8(name)
        try:
            return cls(b)
        except ValueError:
            raise PayloadInvalid(
                "bad_payload", f"{self._msg}.{name}: {b} is not a {cls.__name__}"
            ) from None

    def ascii8(self, name: str, allow_empty: bool = True) -> str:
        n = self.u8(name)
        data = self.take(n, name)
        if (not allow_empty and not data) or any(b not in ASCII_OK for b in data):
            raise PayloadInvalid("bad_payload", f"{self._msg}.{name}: {data!r} not allowed")
        return data.decode("ascii")

    def utf8(self, name: str, wide: bool, max_bytes: int) -> str:
        n = self.u16(name) if wide else self.u8(name)
        if n > max_bytes:
            raise PayloadInvalid("bad_payload", f"{self._msg}.{name}: {n} bytes > {max_bytes}")
        data = self.take(n, name)
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError:
            raise PayloadInvalid("bad_payload", f"{self._msg}.{name}: not UTF-8") from None

    def blob8(self, name: str) -> bytes:
        n = self.u8(name)
        return self.take(n, name)


# --- Fixed-point helpers (§4.3) ----------------------------------------------------------

I16_NONE: Final = -0x8000  # i16 sentinel: no value
U16_NONE: Final = 0xFFFF  # u16 sentinel: no value
RHO_SCALE: Final = 32767


def pack_cdeg(w: Writer, name: str, deg: float | None, lo: float, hi: float) -> None:
    """Degrees to centidegrees (round half even); None becomes the sentinel."""
    if deg is None:
        w.i16(name, I16_NONE)
        return
    if not isinstance(deg, (int, float)) or not math.isfinite(deg) or not lo <= deg <= hi:
        raise LinkProtocolError(f"Telemetry.{name}: {deg!r} outside [{lo}, {hi}] deg")
    w.i16(name, round(deg * 100))


def unpack_cdeg(v: int) -> float | None:
    return None if v == I16_NONE else v / 100


def saturate(v: int, lo: int, hi: int) -> int:
    return lo if v < lo else min(v, hi)


def check_int(msg: str, name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise LinkProtocolError(f"{msg}.{name}: expected int, got {type(v).__name__}")
    return v
