"""Xsens MTData2 payload codec: XDI items <-> ``MtData2`` fields (protocols.md §2.4).

This module owns the item table (one entry per full XDI: size, number format, frame and
precision bits), the float / fixed-point conversions, and both directions of the MTData2
DATA field. Decoding keeps what is needed to rebuild the exact bytes (``layout``,
``unknown_items``), and memoizes one whole-DATA ``struct`` per layout seen (``_PLANS``),
the fast path of the 100 Hz stream; encoding memoizes the same kind of plan in front of the
checked walk that names a bad field (``_encode_fast``). Framing and the other messages are
``xbus.codec``'s.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from functools import lru_cache
from operator import attrgetter, is_not, itemgetter
from typing import Any, Final, NamedTuple, TypeAlias

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import RejectReason
from rover_tui.link.xbus.messages import CoordinateFrame, MtData2, Precision, UtcTime, Xdi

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


# Rows: a projection of MTData2 onto a few fields, for a stream decoder whose reader needs
# only those (the runner's 100 Hz IMU stream: building the MtData2 costs more than
# everything else of decoding it). A row is the projected values, None when absent.

_RowGetters: TypeAlias = tuple[Callable[[tuple[Any, ...]], Any] | None, ...]


def field_slots(names: tuple[str, ...]) -> tuple[int, ...]:
    """The value slots of MtData2 field names (for ``mtdata2_row``); ValueError names a bad one."""
    slots = []
    for name in names:
        if name not in _VALUE_FIELDS:
            raise ValueError(f"not an MtData2 value field: {name!r} "
                             f"(expected one of {', '.join(_VALUE_FIELDS)})")
        slots.append(_VALUE_FIELDS.index(name))
    return tuple(slots)


def mtdata2_row(buf: _Buffer, start: int, end: int, slots: tuple[int, ...],
                memo: dict[int, tuple[_Plan, _RowGetters]], tail: Any) -> tuple[Any, ...] | None:
    """The values of ``slots`` in DATA = ``buf[start:end]``, then ``tail``, through the
    plan of a layout seen before; None when no plan applies (the caller decodes the frame
    in full, which learns the plan). ``memo``: the caller's, per DATA length."""
    n = end - start
    plan = _PLANS.get(n)
    if plan is None:
        return None
    known = memo.get(n)
    if known is None or known[0] is not plan:
        by_slot = dict(plan.fields)
        known = memo[n] = (plan, tuple(by_slot.get(slot) for slot in slots))
    raw = plan.struct.unpack_from(buf, start)
    if plan.headers(raw) != plan.expected:
        return None
    row = [None if g is None else g(raw) for g in known[1]]
    row.append(tail)
    return tuple(row)


def _encode_item(item: _Item, value: Any, name: str) -> bytes:
    try:
        return item.encode(value)
    except (struct.error, OverflowError, ValueError, TypeError) as exc:
        raise LinkProtocolError(f"MtData2.{name}: cannot encode {value!r} ({exc})") from None


# ---------------------------------------------------------------------------------------
# Encoding. The simulator sends ~100 MTData2 a second, always in one layout, so a layout
# seen once gets a plan: one whole-DATA struct (item headers as constants, direct values)
# that packs a frame with a single call. The plan only covers what the checked walk below
# would accept and encode to the same bytes (known direct items, each slot once, no
# unknown items, every value field not in the layout None); for anything else, and for
# any value struct refuses, it returns None and the walk runs, naming the bad field.


class _EncodePlan(NamedTuple):
    layout: tuple[int, ...]  # the XDIs this plan was built from (the caller's object)
    struct: struct.Struct  # per item: XDI u16, size u8, its values (§2.4)
    template: list[Any]  # pack arguments with the item headers filled in
    get: Callable[[MtData2], tuple[Any, ...]]  # the layout's value fields, wire order
    pick: Callable[[tuple[Any, ...]], tuple[Any, ...]]  # the same from all _VALUE_FIELDS
    absent: Callable[[MtData2], tuple[Any, ...]]  # every other value field
    nones: tuple[None, ...]  # what ``absent`` returns when the layout is complete
    places: tuple[tuple[int, int], ...]  # (index in template, values; 0 for a scalar)


def _attrs(names: list[str]) -> Callable[[Any], tuple[Any, ...]]:
    """``attrgetter(*names)`` that always returns a tuple (of one, or none)."""
    if len(names) > 1:
        return attrgetter(*names)
    if names:
        one = attrgetter(names[0])
        return lambda obj: (one(obj),)
    return lambda obj: ()


def _items(keys: list[Any]) -> Callable[[Any], tuple[Any, ...]]:
    """``itemgetter(*keys)`` that always returns a tuple (of one, or none)."""
    if len(keys) > 1:
        return itemgetter(*keys)
    if keys:
        one = itemgetter(keys[0])
        return lambda obj: (one(obj),)
    return lambda obj: ()


def _make_encode_plan(layout: tuple[int, ...]) -> _EncodePlan | None:
    fmt = [">"]
    template: list[Any] = []
    places: list[tuple[int, int]] = []
    slots: list[int] = []
    for xdi in layout:
        item = _ITEMS.get(xdi) if type(xdi) is int or type(xdi) is Xdi else None
        if item is None or not item.direct or item.slot in slots:
            return None
        slots.append(item.slot)
        fmt.append("HB" + item.direct)
        template += (int(xdi), item.size)
        scalar = item.n_values == 1
        places.append((len(template), 0 if scalar else item.n_values))
        template += [None] * item.n_values
    names = [_VALUE_FIELDS[slot] for slot in slots]
    others = [name for name in _VALUE_FIELDS if name not in names]
    return _EncodePlan(
        layout,
        struct.Struct("".join(fmt)),
        template,
        _attrs(names),
        _items(slots),
        _attrs(others),
        (None,) * len(others),
        tuple(places),
    )


# layout -> plan, and (frame, precision, which fields are set) -> plan for layout None
_LAYOUT_PLANS: Final[dict[tuple[int, ...], _EncodePlan | None]] = {}
_CANONICAL_PLANS: Final[dict[tuple[Any, ...], _EncodePlan | None]] = {}
_XDI_TYPES: Final = frozenset((int, Xdi))
_ALL_VALUES: Final = attrgetter(*_VALUE_FIELDS)
_NO_VALUES: Final = (None,) * len(_VALUE_FIELDS)
_MISSING: Final[Any] = object()


def _encode_plan(
    plans: dict[Any, _EncodePlan | None], key: Any, layout: tuple[int, ...]
) -> _EncodePlan | None:
    if len(plans) >= 64:  # a memo only: odd layouts must not grow it
        plans.clear()
    plan = plans[key] = _make_encode_plan(layout)
    return plan


def _encode_fast(m: MtData2) -> bytes | None:
    """The DATA of ``m`` through a plan, or None when the checked walk must decide."""
    unknown = m.unknown_items
    if type(unknown) is not tuple or unknown:
        return None
    layout = m.layout
    values: tuple[Any, ...] | None = None
    try:
        if layout is None:
            frame, precision = m.frame, m.precision
            if type(frame) is not CoordinateFrame or type(precision) is not Precision:
                return None
            values = _ALL_VALUES(m)
            key = (frame, precision, tuple(map(is_not, values, _NO_VALUES)))
            plan = _CANONICAL_PLANS.get(key, _MISSING)
            if plan is _MISSING:
                canonical = tuple(
                    _canonical_xdi(slot, frame, precision)
                    for slot, present in enumerate(key[2])
                    if present
                )
                plan = _encode_plan(_CANONICAL_PLANS, key, canonical)
        else:
            if type(layout) is not tuple:
                return None
            plan = _LAYOUT_PLANS.get(layout, _MISSING)
            if plan is _MISSING or (plan is not None and plan.layout is not layout):
                # a new layout, or one equal to a planned layout: is it made of int XDIs?
                if not _XDI_TYPES.issuperset(map(type, layout)):
                    return None
                if plan is _MISSING:
                    plan = _encode_plan(_LAYOUT_PLANS, layout, layout)
        if plan is None:
            return None
        if values is None:
            if plan.absent(m) != plan.nones:
                return None
            present = plan.get(m)
        else:
            present = plan.pick(values)
    except (struct.error, OverflowError, ValueError, TypeError):
        return None
    return _pack_present(plan, present)


def _pack_present(plan: _EncodePlan, present: tuple[Any, ...]) -> bytes | None:
    """The DATA of ``plan``'s values in wire order, or None when a value has the wrong
    length or struct refuses it (the checked walk then names it)."""
    args = plan.template.copy()
    try:
        for (at, n), value in zip(plan.places, present):
            if n:
                if len(value) != n:
                    return None
                args[at : at + n] = value
            else:
                args[at] = value
        data: bytes = plan.struct.pack(*args)
    except (struct.error, OverflowError, ValueError, TypeError):
        return None
    return data


def _encode_mtdata2(m: MtData2) -> bytes:
    data = _encode_fast(m)
    if data is not None:
        return data
    return _encode_mtdata2_checked(m)


def _encode_mtdata2_checked(m: MtData2) -> bytes:
    """The checked walk: every item encoded on its own, the first bad field named."""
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
