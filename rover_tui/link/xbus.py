"""Xsens MTi Xbus low-level protocol: frames <-> frozen dataclasses (protocols.md §2).

This module owns the bytes of the MTi-3 conversation: the config handshake (WakeUp,
GoToConfig, SetOutputConfiguration, GoToMeasurement, ...) and the MTData2 stream. It never
opens a port or reads a clock, so the runner, the simulator and replay tools share one
codec (docs/architecture.md).

Frame (§2.1): ``FA | BID | MID | LEN | [u16 extended length if LEN = FF] | DATA | CS`` with
``(BID + MID + LEN [+ EXT] + DATA + CS) mod 256 == 0``. A frame with a valid checksum and
an unknown MID is returned as a ``BadFrame("unknown_type")`` carrying its raw bytes.

MTData2 (§2.4) is decoded into named, unit-carrying fields. What is needed to rebuild the
exact bytes is kept too: ``layout`` (the XDIs in wire order, with their frame and precision
bits) when the frame is not in the order and precision the encoder would choose by itself,
and ``unknown_items`` (XDIs this module does not name, raw). So ``encode(decode(b)) == b``
for device frames, and ``decode(encode(m)) == m`` for messages built by hand, whose
``layout`` is ``None``. One exception: a float32 signalling-NaN bit pattern comes back as a
quiet NaN (CPython converts float32 through a C double).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from functools import lru_cache
from operator import itemgetter
from typing import Any, Final, NamedTuple, TypeAlias

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason

PREAMBLE: Final = 0xFA  # §2.1
BID_MASTER: Final = 0xFF  # the bus identifier of a lone MTi; replies echo the request's BID
MAX_STANDARD_LEN: Final = 254  # LEN = 0xFF announces the extended u16 length (§2.1)
MAX_EXTENDED_LEN: Final = 2048
MAX_OUTPUT_ENTRIES: Final = 32  # SetOutputConfiguration (§2.3)
RATE_MAX: Final = 0xFFFF  # output "rate" meaning as fast as possible; also for time/status


class Mid(IntEnum):
    """Message identifiers (§2.2). Ack = request + 1."""

    REQ_DID = 0x00
    DEVICE_ID = 0x01
    GO_TO_MEASUREMENT = 0x10
    GO_TO_MEASUREMENT_ACK = 0x11
    REQ_FW_REV = 0x12
    FIRMWARE_REV = 0x13
    REQ_PRODUCT_CODE = 0x1C
    PRODUCT_CODE = 0x1D
    GO_TO_CONFIG = 0x30
    GO_TO_CONFIG_ACK = 0x31
    MT_DATA2 = 0x36
    WAKE_UP = 0x3E
    WAKE_UP_ACK = 0x3F
    RESET = 0x40
    RESET_ACK = 0x41
    ERROR = 0x42
    SET_OUTPUT_CONFIGURATION = 0xC0
    SET_OUTPUT_CONFIGURATION_ACK = 0xC1


class XbusErrorCode(IntEnum):
    """The Error message's code byte as a lone MTi-3 sends it (§2.2)."""

    INVALID_PERIOD = 0x03
    INVALID_MESSAGE = 0x04  # invalid or unimplemented message
    TIMER_OVERFLOW = 0x1E
    BAUD_OUT_OF_RANGE = 0x20
    INVALID_PARAMETER = 0x21
    DEVICE_ERROR = 0x28
    DATA_OVERFLOW = 0x29  # baud rate too low for the configured output
    BUFFER_OVERFLOW = 0x2A


class CoordinateFrame(IntEnum):
    """XDI bits 3-2: the frame of orientation outputs (§2.4)."""

    ENU = 0x0  # default
    NED = 0x4
    NWU = 0x8


class Precision(IntEnum):
    """XDI bits 1-0: the number format of float outputs (§2.4)."""

    FLOAT32 = 0x0  # 4 B
    FIXED12_20 = 0x1  # i32 = round(x * 2^20), 4 B
    FIXED16_32 = 0x2  # 6 B: u32 fraction then i16 integer part
    FLOAT64 = 0x3  # 8 B


class Xdi(IntEnum):
    """MTData2 data identifiers with frame and precision bits clear (§2.4)."""

    TEMPERATURE = 0x0810
    UTC_TIME = 0x1010
    PACKET_COUNTER = 0x1020
    SAMPLE_TIME_FINE = 0x1060
    QUATERNION = 0x2010
    ROTATION_MATRIX = 0x2020
    EULER_ANGLES = 0x2030
    DELTA_V = 0x4010
    ACCELERATION = 0x4020
    FREE_ACCELERATION = 0x4030
    RATE_OF_TURN = 0x8020
    DELTA_Q = 0x8030
    MAGNETIC_FIELD = 0xC020
    STATUS_BYTE = 0xE010
    STATUS_WORD = 0xE020


class OutputConfigEntry(NamedTuple):
    """One SetOutputConfiguration entry (§2.3); a plain ``(xdi, rate_hz)`` tuple compares equal."""

    xdi: int  # full XDI, frame and precision bits included
    rate_hz: int  # 0 or RATE_MAX = max rate; time and status items ignore it


# ---------------------------------------------------------------------------------------
# Messages. Every message keeps the BID it was sent with (default 0xFF).


@dataclass(frozen=True, slots=True)
class WakeUp:
    """Sent by the device at power-up; answer with WakeUpAck within 500 ms to stay in Config."""

    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class WakeUpAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToConfig:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToConfigAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToMeasurement:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToMeasurementAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class Reset:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ResetAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ReqDID:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class DeviceID:
    device_id: int  # u32
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ReqFWRev:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class FirmwareRev:
    """3 bytes per the Xbus digest; some devices append build number and SCM revision (u32
    each, 11 bytes in all; xsens_driver notes "some devices send 11 bytes")."""

    major: int
    minor: int
    revision: int
    build_number: int | None = None
    scm_revision: int | None = None
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ReqProductCode:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ProductCode:
    product_code: str  # ASCII as sent, padding included; see ``name``
    bid: int = BID_MASTER

    @property
    def name(self) -> str:
        return self.product_code.rstrip("\0 ")


@dataclass(frozen=True, slots=True)
class Error:
    code: XbusErrorCode | int  # unknown codes stay plain ints
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class SetOutputConfiguration:
    """Config state only. No entries = a query: the Ack returns the current configuration."""

    entries: tuple[OutputConfigEntry, ...] = ()
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class SetOutputConfigurationAck:
    """Echoes the configuration the device applied."""

    entries: tuple[OutputConfigEntry, ...] = ()
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class UtcTime:
    """MTData2 UtcTime (XDI 0x1010, 12 B, §2.4)."""

    nanosecond: int  # u32, within the second
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    valid_flags: int  # u8


Vec3: TypeAlias = tuple[float, float, float]
Vec4: TypeAlias = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class MtData2:
    """One MTData2 message (§2.4). Absent outputs are None.

    Build one by name, e.g. ``MtData2(packet_counter=7, euler_deg=(0.0, 1.5, 90.0))``: with
    ``layout=None`` the items are encoded in XDI order (the value fields' order below), in
    ``precision``, orientation outputs tagged with ``frame``, then ``unknown_items``.
    A decoded frame that differs from that keeps its wire XDIs in ``layout``; ``frame`` and
    ``precision`` then describe its (first) orientation and float items. They are on the
    wire only through such items: without any, they decode as ENU and FLOAT32.
    """

    temperature_c: float | None = None
    utc_time: UtcTime | None = None
    packet_counter: int | None = None  # u16, wraps
    sample_time_fine: int | None = None  # u32, 10 kHz ticks
    quaternion: Vec4 | None = None  # q0 (real), q1, q2, q3
    rotation_matrix: tuple[float, ...] | None = None  # 9 values, wire order (§4: unconfirmed)
    euler_deg: Vec3 | None = None  # roll, pitch, yaw (§2.5)
    delta_v_m_s: Vec3 | None = None
    acc_m_s2: Vec3 | None = None  # with gravity
    free_acc_m_s2: Vec3 | None = None  # gravity removed
    rate_of_turn_rad_s: Vec3 | None = None
    delta_q: Vec4 | None = None
    mag_au: Vec3 | None = None  # earth field = 1
    status_byte: int | None = None
    status_word: int | None = None  # b0 self-test ok, b1 filter valid, b2 GNSS fix
    frame: CoordinateFrame = CoordinateFrame.ENU
    precision: Precision = Precision.FLOAT32
    layout: tuple[int, ...] | None = None  # wire XDIs when not the encoder's own order
    unknown_items: tuple[tuple[int, bytes], ...] = ()  # (xdi, raw value), wire order
    bid: int = BID_MASTER


XbusMessage: TypeAlias = (
    WakeUp
    | WakeUpAck
    | GoToConfig
    | GoToConfigAck
    | GoToMeasurement
    | GoToMeasurementAck
    | Reset
    | ResetAck
    | ReqDID
    | DeviceID
    | ReqFWRev
    | FirmwareRev
    | ReqProductCode
    | ProductCode
    | Error
    | SetOutputConfiguration
    | SetOutputConfigurationAck
    | MtData2
)

_Reject: TypeAlias = tuple[RejectReason, str]
_Buffer: TypeAlias = bytes | bytearray

# ---------------------------------------------------------------------------------------
# MTData2 items (§2.4): XDI u16, size u8, value. One table entry per full XDI.

_ITEM_HEAD = struct.Struct(">HB")  # XDI, size (§2.4)
_VALUE_FIELDS: Final = (
    "temperature_c",
    "utc_time",
    "packet_counter",
    "sample_time_fine",
    "quaternion",
    "rotation_matrix",
    "euler_deg",
    "delta_v_m_s",
    "acc_m_s2",
    "free_acc_m_s2",
    "rate_of_turn_rad_s",
    "delta_q",
    "mag_au",
    "status_byte",
    "status_word",
)
# (slot in _VALUE_FIELDS, XDI, number of floats) of the float outputs
_FLOAT_ITEMS: Final = (
    (0, Xdi.TEMPERATURE, 1),
    (4, Xdi.QUATERNION, 4),
    (5, Xdi.ROTATION_MATRIX, 9),
    (6, Xdi.EULER_ANGLES, 3),
    (7, Xdi.DELTA_V, 3),
    (8, Xdi.ACCELERATION, 3),
    (9, Xdi.FREE_ACCELERATION, 3),
    (10, Xdi.RATE_OF_TURN, 3),
    (11, Xdi.DELTA_Q, 4),
    (12, Xdi.MAGNETIC_FIELD, 3),
)
_ORIENTATION_SLOTS: Final = frozenset((4, 5, 6))  # quaternion, rotation matrix, Euler
_SLOT_XDI: Final = {slot: int(xdi) for slot, xdi, _ in _FLOAT_ITEMS} | {
    1: int(Xdi.UTC_TIME),
    2: int(Xdi.PACKET_COUNTER),
    3: int(Xdi.SAMPLE_TIME_FINE),
    13: int(Xdi.STATUS_BYTE),
    14: int(Xdi.STATUS_WORD),
}
_FLOAT_SLOTS: Final = frozenset(slot for slot, _, _ in _FLOAT_ITEMS)
_UTC = struct.Struct(">IHBBBBBB")  # ns u32, year u16, month, day, hour, min, sec, flags (§2.4)

_TWO_M20: Final = 2.0**-20
_TWO_M32: Final = 2.0**-32

_Decode: TypeAlias = Callable[[_Buffer, int], Any]
_Encode: TypeAlias = Callable[[Any], bytes]


def _float_codec(count: int, precision: Precision) -> tuple[int, _Decode, _Encode, str]:
    """(size, decode, encode, direct format) of ``count`` floats in ``precision`` (§2.4).

    Encoders raise ValueError/OverflowError/TypeError/struct.error on bad values; the
    caller turns those into a LinkProtocolError naming the field.
    """
    scalar = count == 1
    if precision in (Precision.FLOAT32, Precision.FLOAT64):
        s = struct.Struct(f">{count}{'f' if precision == Precision.FLOAT32 else 'd'}")
        direct = s.format[1:]
        if scalar:
            return s.size, lambda b, o: s.unpack_from(b, o)[0], lambda v: s.pack(v), direct
        return s.size, s.unpack_from, lambda v: s.pack(*v), direct
    if precision == Precision.FIXED12_20:
        s = struct.Struct(f">{count}i")  # i32 = round(x * 2^20)

        def dec_1220(b: _Buffer, o: int) -> Any:
            values = tuple(raw * _TWO_M20 for raw in s.unpack_from(b, o))
            return values[0] if scalar else values

        def enc_1220(v: Any) -> bytes:
            return s.pack(*(round(x * 1048576.0) for x in ((v,) if scalar else v)))

        return s.size, dec_1220, enc_1220, ""
    s = struct.Struct(">" + "Ih" * count)  # per value: u32 fraction, then i16 integer part

    def dec_1632(b: _Buffer, o: int) -> Any:
        raw = s.unpack_from(b, o)
        values = tuple(raw[k + 1] + raw[k] * _TWO_M32 for k in range(0, 2 * count, 2))
        return values[0] if scalar else values

    def enc_1632(v: Any) -> bytes:
        words: list[int] = []
        for x in (v,) if scalar else v:
            fixed = round(x * 4294967296.0)
            words += (fixed & 0xFFFF_FFFF, fixed >> 32)
        return s.pack(*words)

    return s.size, dec_1632, enc_1632, ""


def _int_codec(fmt: str) -> tuple[int, _Decode, _Encode, str]:
    s = struct.Struct(fmt)
    return s.size, lambda b, o: s.unpack_from(b, o)[0], lambda v: s.pack(v), fmt[1:]


def _utc_decode(b: _Buffer, o: int) -> UtcTime:
    return UtcTime(*_UTC.unpack_from(b, o))


def _utc_encode(v: Any) -> bytes:
    if not isinstance(v, UtcTime):
        raise TypeError(f"expected UtcTime, got {type(v).__name__}")
    return _UTC.pack(
        v.nanosecond, v.year, v.month, v.day, v.hour, v.minute, v.second, v.valid_flags
    )


class _Item(NamedTuple):
    slot: int
    size: int
    decode: _Decode
    encode: _Encode
    direct: str  # struct code when the value needs no conversion ("3f", "H"), else ""
    n_values: int  # number of struct values of a direct item
    frame: int  # frame bits, -1 for non-float items
    precision: int  # precision bits, -1 for non-float items


def _build_items() -> dict[int, _Item]:
    items: dict[int, _Item] = {}
    for slot, xdi, count in _FLOAT_ITEMS:
        for precision in Precision:
            size, dec, enc, direct = _float_codec(count, precision)
            for frame in CoordinateFrame:
                item = _Item(slot, size, dec, enc, direct, count, frame, precision)
                items[xdi | frame | precision] = item
    for slot, int_xdi, fmt in (
        (2, 0x1020, ">H"),
        (3, 0x1060, ">I"),
        (13, 0xE010, ">B"),
        (14, 0xE020, ">I"),
    ):
        size, dec, enc, direct = _int_codec(fmt)
        items[int_xdi] = _Item(slot, size, dec, enc, direct, 1, -1, -1)
    items[Xdi.UTC_TIME] = _Item(1, _UTC.size, _utc_decode, _utc_encode, "", 0, -1, -1)
    return items


# Every known full XDI. Anything else (another group, frame bits 0xC, precision bits on an
# integer item) is an unknown item, kept raw.
_ITEMS: Final = _build_items()
_N_VALUES: Final = len(_VALUE_FIELDS)
# The decoder builds MtData2 positionally from a list of the value fields (fast); mypy
# cannot count list items, so it sees the constructor through this alias.
_new_mtdata2: Callable[..., MtData2] = MtData2


def _canonical_xdi(slot: int, frame: int, precision: int) -> int:
    base = _SLOT_XDI[slot]
    if slot not in _FLOAT_SLOTS:
        return base
    return base | precision | (frame if slot in _ORIENTATION_SLOTS else 0)


@lru_cache(maxsize=64)
def _layout_info(
    xdis: tuple[int, ...],
) -> tuple[CoordinateFrame, Precision, tuple[int, ...] | None]:
    """(frame, precision, layout) of a decoded item sequence: layout is None when encoding
    the decoded fields without a layout reproduces ``xdis`` exactly. Devices repeat one
    layout, so this is computed once per configuration (hence the cache)."""
    slots: set[int] = set()
    unknown: list[int] = []
    frame = CoordinateFrame.ENU
    precision = Precision.FLOAT32
    seen_orientation = seen_float = False
    for xdi in xdis:
        item = _ITEMS.get(xdi)
        if item is None or item.slot in slots:
            unknown.append(xdi)
            continue
        slots.add(item.slot)
        if item.precision >= 0 and not seen_float:
            precision, seen_float = Precision(item.precision), True
        if item.slot in _ORIENTATION_SLOTS and not seen_orientation:
            frame, seen_orientation = CoordinateFrame(item.frame), True
    canonical = tuple(_canonical_xdi(s, frame, precision) for s in sorted(slots)) + tuple(unknown)
    return frame, precision, None if canonical == xdis else xdis


class _Plan(NamedTuple):
    """One whole-DATA struct for a layout seen before: the fast path of MTData2 decoding."""

    struct: struct.Struct  # item headers and direct values, in wire order
    headers: Callable[[tuple[Any, ...]], Any]  # picks the header values out of an unpack
    expected: tuple[int, ...]  # the header values that make this plan apply
    fields: tuple[tuple[int, Callable[[tuple[Any, ...]], Any]], ...]  # (slot, getter)
    unknown: tuple[tuple[int, int], ...]  # (xdi, index of its raw bytes in the unpack)
    info: tuple[CoordinateFrame, Precision, tuple[int, ...] | None]


# DATA length -> plan of the layout last seen with that length. A device repeats one
# layout, so one struct.unpack then replaces the item-by-item walk (about twice as fast).
# A memo only: a header mismatch falls back to the walk, which makes a new plan.
_PLANS: Final[dict[int, _Plan]] = {}


def _make_plan(items: list[tuple[int, int]]) -> _Plan | None:
    """A plan for (xdi, size) items, or None when a value needs converting (fixed point,
    UtcTime) and the walk is as fast."""
    fmt = [">"]
    expected: list[int] = []
    getters: list[tuple[int, Callable[[tuple[Any, ...]], Any]]] = []
    unknown: list[tuple[int, int]] = []
    slots: set[int] = set()
    header_index: list[int] = []
    k = 0  # index of the next value in the unpacked tuple
    for xdi, size in items:
        fmt.append("HB")
        expected += (xdi, size)
        header_index += (k, k + 1)
        k += 2
        item = _ITEMS.get(xdi)
        if item is not None and item.slot not in slots:
            if not item.direct:
                return None
            slots.add(item.slot)
            fmt.append(item.direct)
            getters.append((item.slot, itemgetter(*range(k, k + item.n_values))))
            k += item.n_values
        else:
            fmt.append(f"{size}s")
            unknown.append((xdi, k))
            k += 1
    return _Plan(
        struct.Struct("".join(fmt)),
        itemgetter(*header_index),
        tuple(expected),
        tuple(getters),
        tuple(unknown),
        _layout_info(tuple(xdi for xdi, _ in items)),
    )


def _decode_mtdata2(buf: _Buffer, start: int, end: int, bid: int) -> MtData2 | _Reject:
    n = end - start
    plan = _PLANS.get(n)
    if plan is not None:
        raw = plan.struct.unpack_from(buf, start)
        if plan.headers(raw) == plan.expected:
            values: list[Any] = [None] * _N_VALUES
            for slot, getter in plan.fields:
                values[slot] = getter(raw)
            unknown_items = tuple((xdi, raw[k]) for xdi, k in plan.unknown)
            return _new_mtdata2(*values, *plan.info, unknown_items, bid)
    values = [None] * _N_VALUES
    seen: list[tuple[int, int]] = []  # (xdi, size) in wire order
    unknown: list[tuple[int, bytes]] = []
    items = _ITEMS
    p = start
    while p < end:
        if end - p < 3:
            return ("bad_payload", f"MTData2 item header cut short at data byte {p - start}")
        xdi = (buf[p] << 8) | buf[p + 1]
        size = buf[p + 2]
        p += 3
        q = p + size
        if q > end:
            return ("bad_payload", f"MTData2 item 0x{xdi:04X} of {size} bytes overruns the data")
        item = items.get(xdi)
        if item is not None and values[item.slot] is None:
            if size != item.size:
                detail = f"MTData2 item 0x{xdi:04X} has {size} bytes, expected {item.size}"
                return ("bad_payload", detail)
            values[item.slot] = item.decode(buf, p)
        else:  # unknown, or a repeat of an item already decoded
            unknown.append((xdi, bytes(buf[p:q])))
        seen.append((xdi, size))
        p = q
    if seen:
        new_plan = _make_plan(seen)
        if new_plan is not None:
            if len(_PLANS) >= 64:  # garbage that passed the checksum must not grow this
                _PLANS.clear()
            _PLANS[n] = new_plan
    frame, precision, layout = _layout_info(tuple(xdi for xdi, _ in seen))
    return _new_mtdata2(*values, frame, precision, layout, tuple(unknown), bid)


def _encode_item(item: _Item, value: Any, name: str) -> bytes:
    try:
        return item.encode(value)
    except (struct.error, OverflowError, ValueError, TypeError) as exc:
        raise LinkProtocolError(f"MtData2.{name}: cannot encode {value!r} ({exc})") from None


def _encode_mtdata2(m: MtData2) -> bytes:
    values = [getattr(m, name) for name in _VALUE_FIELDS]
    for k, entry in enumerate(m.unknown_items):
        xdi, raw = entry if isinstance(entry, tuple) and len(entry) == 2 else (None, None)
        if (
            not isinstance(xdi, int)
            or not 0 <= xdi <= 0xFFFF
            or not isinstance(raw, (bytes, bytearray))
            or len(raw) > 255
        ):
            detail = f"expected (u16 xdi, <= 255 bytes), got {entry!r:.60}"
            raise LinkProtocolError(f"MtData2.unknown_items[{k}]: {detail}")
    parts: list[bytes] = []
    if m.layout is None:
        if m.frame not in tuple(CoordinateFrame):
            raise LinkProtocolError(f"MtData2.frame: expected a CoordinateFrame, got {m.frame!r}")
        if m.precision not in tuple(Precision):
            raise LinkProtocolError(f"MtData2.precision: expected a Precision, got {m.precision!r}")
        for slot, value in enumerate(values):
            if value is not None:
                xdi = _canonical_xdi(slot, m.frame, m.precision)
                parts.append(_ITEM_HEAD.pack(xdi, _ITEMS[xdi].size))
                parts.append(_encode_item(_ITEMS[xdi], value, _VALUE_FIELDS[slot]))
        for xdi, raw in m.unknown_items:
            parts.append(_ITEM_HEAD.pack(xdi, len(raw)) + bytes(raw))
        return b"".join(parts)
    used = [False] * _N_VALUES
    unknown = iter(m.unknown_items)
    for k, xdi in enumerate(m.layout):
        item = _ITEMS.get(xdi) if isinstance(xdi, int) else None
        if item is not None and not used[item.slot]:
            used[item.slot] = True
            name = _VALUE_FIELDS[item.slot]
            if values[item.slot] is None:
                raise LinkProtocolError(
                    f"MtData2.layout[{k}]: 0x{xdi:04X} listed but {name} is None"
                )
            parts.append(_ITEM_HEAD.pack(xdi, item.size))
            parts.append(_encode_item(item, values[item.slot], name))
            continue
        extra = next(unknown, None)
        if extra is None or extra[0] != xdi:
            raise LinkProtocolError(
                f"MtData2.layout[{k}]: {xdi!r} has no matching unknown_items entry"
            )
        parts.append(_ITEM_HEAD.pack(xdi, len(extra[1])) + bytes(extra[1]))
    missing = [_VALUE_FIELDS[s] for s in range(_N_VALUES) if values[s] is not None and not used[s]]
    if missing:
        raise LinkProtocolError(f"MtData2.layout: does not list {', '.join(missing)}")
    if next(unknown, None) is not None:
        raise LinkProtocolError("MtData2.layout: lists fewer unknown XDIs than unknown_items")
    return b"".join(parts)


# ---------------------------------------------------------------------------------------
# Other messages.

_EMPTY: Final[dict[type, int]] = {
    WakeUp: Mid.WAKE_UP,
    WakeUpAck: Mid.WAKE_UP_ACK,
    GoToConfig: Mid.GO_TO_CONFIG,
    GoToConfigAck: Mid.GO_TO_CONFIG_ACK,
    GoToMeasurement: Mid.GO_TO_MEASUREMENT,
    GoToMeasurementAck: Mid.GO_TO_MEASUREMENT_ACK,
    Reset: Mid.RESET,
    ResetAck: Mid.RESET_ACK,
    ReqDID: Mid.REQ_DID,
    ReqFWRev: Mid.REQ_FW_REV,
    ReqProductCode: Mid.REQ_PRODUCT_CODE,
}
_EMPTY_BY_MID: Final[dict[int, Callable[[int], XbusMessage]]] = {
    mid: cls for cls, mid in _EMPTY.items()
}
_U32 = struct.Struct(">I")  # DeviceID (§2.2)
_FW_SHORT = struct.Struct(">BBB")  # FirmwareRev major, minor, revision (§2.2)
_FW_LONG = struct.Struct(">BBBII")  # + build number u32, SCM revision u32 (11 B)
_ENTRY = struct.Struct(">HH")  # SetOutputConfiguration entry: XDI, rate Hz (§2.3)
_ERROR_CODES: Final[dict[int, XbusErrorCode]] = {int(c): c for c in XbusErrorCode}


def _check_uint(value: object, bits: int, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << bits:
        raise LinkProtocolError(f"{where}: expected an int in 0..{(1 << bits) - 1}, got {value!r}")
    return value


def _encode_entries(entries: tuple[OutputConfigEntry, ...], owner: str) -> bytes:
    if len(entries) > MAX_OUTPUT_ENTRIES:
        raise LinkProtocolError(
            f"{owner}.entries: at most {MAX_OUTPUT_ENTRIES}, got {len(entries)}"
        )
    out = bytearray()
    for k, entry in enumerate(entries):
        try:
            xdi, rate_hz = entry
        except (TypeError, ValueError):
            raise LinkProtocolError(
                f"{owner}.entries[{k}]: expected (xdi, rate_hz), got {entry!r}"
            ) from None
        out += _ENTRY.pack(
            _check_uint(xdi, 16, f"{owner}.entries[{k}].xdi"),
            _check_uint(rate_hz, 16, f"{owner}.entries[{k}].rate_hz"),
        )
    return bytes(out)


def _message_data(msg: XbusMessage) -> tuple[int, bytes]:
    """(MID, DATA) of a message; raises LinkProtocolError naming a bad field."""
    owner = type(msg).__name__
    if isinstance(msg, MtData2):
        return Mid.MT_DATA2, _encode_mtdata2(msg)
    mid = _EMPTY.get(type(msg))
    if mid is not None:
        return mid, b""
    if isinstance(msg, DeviceID):
        return Mid.DEVICE_ID, _U32.pack(_check_uint(msg.device_id, 32, "DeviceID.device_id"))
    if isinstance(msg, Error):
        return Mid.ERROR, bytes((_check_uint(msg.code, 8, "Error.code"),))
    if isinstance(msg, (SetOutputConfiguration, SetOutputConfigurationAck)):
        ack = isinstance(msg, SetOutputConfigurationAck)
        mid = Mid.SET_OUTPUT_CONFIGURATION_ACK if ack else Mid.SET_OUTPUT_CONFIGURATION
        return mid, _encode_entries(msg.entries, owner)
    if isinstance(msg, FirmwareRev):
        head = [
            _check_uint(getattr(msg, n), 8, f"FirmwareRev.{n}")
            for n in ("major", "minor", "revision")
        ]
        if msg.build_number is None and msg.scm_revision is None:
            return Mid.FIRMWARE_REV, _FW_SHORT.pack(*head)
        if msg.build_number is None or msg.scm_revision is None:
            raise LinkProtocolError("FirmwareRev: build_number and scm_revision go together")
        build = _check_uint(msg.build_number, 32, "FirmwareRev.build_number")
        scm = _check_uint(msg.scm_revision, 32, "FirmwareRev.scm_revision")
        return Mid.FIRMWARE_REV, _FW_LONG.pack(*head, build, scm)
    if isinstance(msg, ProductCode):
        try:
            return Mid.PRODUCT_CODE, msg.product_code.encode("ascii")
        except (UnicodeEncodeError, AttributeError):
            raise LinkProtocolError(
                f"ProductCode.product_code: expected ASCII, got {msg.product_code!r}"
            ) from None
    raise LinkProtocolError(f"not an Xbus message: {owner}")


def encode(msg: XbusMessage) -> bytes:
    """The complete frame, preamble to checksum (§2.1)."""
    mid, data = _message_data(msg)
    bid = _check_uint(msg.bid, 8, f"{type(msg).__name__}.bid")
    n = len(data)
    if n <= MAX_STANDARD_LEN:
        head = bytes((bid, mid, n))
    elif n <= MAX_EXTENDED_LEN:
        head = bytes((bid, mid, 0xFF, n >> 8, n & 0xFF))
    else:
        raise LinkProtocolError(f"{type(msg).__name__}: {n} data bytes > {MAX_EXTENDED_LEN}")
    checksum = -(sum(head) + sum(data)) & 0xFF
    return b"\xfa" + head + data + bytes((checksum,))


def _decode_message(
    buf: _Buffer, bid: int, mid: int, start: int, end: int
) -> XbusMessage | _Reject:
    """Decode DATA = ``buf[start:end]`` of a checksummed frame."""
    if mid == Mid.MT_DATA2:
        return _decode_mtdata2(buf, start, end, bid)
    n = end - start
    empty = _EMPTY_BY_MID.get(mid)
    if empty is not None:
        return (
            empty(bid)
            if n == 0
            else ("bad_length", f"{Mid(mid).name} carries {n} data bytes, expected 0")
        )
    if mid == Mid.DEVICE_ID:
        if n != 4:
            return ("bad_length", f"DeviceID has {n} data bytes, expected 4")
        return DeviceID(_U32.unpack_from(buf, start)[0], bid)
    if mid == Mid.ERROR:
        if n != 1:
            return ("bad_length", f"Error has {n} data bytes, expected 1")
        return Error(_ERROR_CODES.get(buf[start], buf[start]), bid)
    if mid in (Mid.SET_OUTPUT_CONFIGURATION, Mid.SET_OUTPUT_CONFIGURATION_ACK):
        if n % 4 or n > 4 * MAX_OUTPUT_ENTRIES:
            return ("bad_length", f"{Mid(mid).name} has {n} data bytes: not <= 32 entries of 4")
        entries = tuple(
            OutputConfigEntry(*_ENTRY.unpack_from(buf, start + k)) for k in range(0, n, 4)
        )
        if mid == Mid.SET_OUTPUT_CONFIGURATION:
            return SetOutputConfiguration(entries, bid)
        return SetOutputConfigurationAck(entries, bid)
    if mid == Mid.FIRMWARE_REV:
        if n == 3:
            major, minor, revision = _FW_SHORT.unpack_from(buf, start)
            return FirmwareRev(major, minor, revision, bid=bid)
        if n == 11:
            major, minor, revision, build, scm = _FW_LONG.unpack_from(buf, start)
            return FirmwareRev(major, minor, revision, build, scm, bid)
        return ("bad_length", f"FirmwareRev has {n} data bytes, expected 3 or 11")
    if mid == Mid.PRODUCT_CODE:
        try:
            return ProductCode(bytes(buf[start:end]).decode("ascii"), bid)
        except UnicodeDecodeError:
            return ("bad_payload", "ProductCode is not ASCII")
    return ("unknown_type", f"MID 0x{mid:02X} is not decoded")


def decode_frame(frame: bytes, offset: int = 0) -> XbusMessage | BadFrame:
    """Decode exactly one complete frame, preamble to checksum."""
    raw = bytes(frame)
    n = len(raw)
    if n and raw[0] != PREAMBLE:
        return BadFrame("bad_payload", offset, raw, "a frame starts with FA")
    if n < 4 or (raw[3] == 0xFF and n < 6):
        return BadFrame("truncated", offset, raw, "stream ended inside the frame header")
    length, head = raw[3], 4
    if length == 0xFF:
        length, head = (raw[4] << 8) | raw[5], 6
        if not MAX_STANDARD_LEN < length <= MAX_EXTENDED_LEN:
            return BadFrame(
                "bad_length", offset, raw, f"extended length {length} outside 255..2048"
            )
    end = head + length + 1
    if n < end:
        return BadFrame("truncated", offset, raw, f"frame needs {end} bytes, got {n}")
    if n > end:
        return BadFrame("bad_length", offset, raw, f"{n - end} bytes after the checksum")
    if sum(raw[1:]) & 0xFF:
        return BadFrame("bad_checksum", offset, raw, "checksum does not sum to 0 mod 256")
    result = _decode_message(raw, raw[1], raw[2], head, end - 1)
    if isinstance(result, tuple):
        return BadFrame(result[0], offset, raw, result[1])
    return result


class XbusDecoder:
    """Incremental decoder (docs/architecture.md "Stream decoder contract").

    ``only_bid`` makes a preamble count only when followed by that BID: a lone MTi-3 always
    uses 0xFF, and the filter stops a stray FA from making the decoder wait for up to 255
    bytes of false frame. Default: any BID.
    """

    __slots__ = ("_base", "_buf", "_only_bid", "stats")

    def __init__(self, only_bid: int | None = None) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._only_bid = only_bid

    def feed(self, data: bytes) -> list[XbusMessage | BadFrame]:
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[XbusMessage | BadFrame] = []
        stats = self.stats
        only_bid = self._only_bid
        pos = 0
        while True:
            i = buf.find(PREAMBLE, pos)
            if i < 0:
                stats.bytes_skipped += n - pos
                pos = n
                break
            if i > pos:
                stats.bytes_skipped += i - pos
                pos = i
            if n - i < 4:
                break
            if only_bid is not None and buf[i + 1] != only_bid:
                stats.bytes_skipped += 1
                pos = i + 1
                continue
            length = buf[i + 3]
            head = 4
            if length == 0xFF:
                if n - i < 6:
                    break
                length = (buf[i + 4] << 8) | buf[i + 5]
                head = 6
                if length <= MAX_STANDARD_LEN or length > MAX_EXTENDED_LEN:
                    detail = f"extended length {length} outside 255..{MAX_EXTENDED_LEN}"
                    out.append(self._reject("bad_length", i, i + 6, detail))
                    pos = i + 1
                    continue
            end = i + head + length + 1
            if end > n:
                break
            if sum(buf[i + 1 : end]) & 0xFF:
                out.append(
                    self._reject("bad_checksum", i, end, "checksum does not sum to 0 mod 256")
                )
                pos = i + 1
                continue
            result = _decode_message(buf, buf[i + 1], buf[i + 2], i + head, end - 1)
            if isinstance(result, tuple):
                out.append(self._reject(result[0], i, end, result[1]))
                pos = i + 1
                continue
            out.append(result)
            stats.frames += 1
            pos = end
        if pos:
            del buf[:pos]
            self._base += pos
        return out

    def flush(self) -> list[BadFrame]:
        """End of stream: pending bytes (they start with FA) become one ``truncated`` BadFrame."""
        buf = self._buf
        out: list[BadFrame] = []
        if buf:
            self.stats.reject("truncated")
            detail = f"stream ended {len(buf)} bytes into a frame"
            out.append(BadFrame("truncated", self._base, bytes(buf), detail))
            self.stats.bytes_skipped += len(buf)
            self._base += len(buf)
            buf.clear()
        return out

    def _reject(self, reason: RejectReason, start: int, end: int, detail: str) -> BadFrame:
        # The preamble byte is given up; the rest is hunted again (and counted when skipped).
        self.stats.reject(reason)
        self.stats.bytes_skipped += 1
        return BadFrame(reason, self._base + start, bytes(self._buf[start:end]), detail)
