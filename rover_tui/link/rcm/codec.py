"""P410 RCM codec: value checks, ``encode``, ``decode_frame`` and the stream ``RcmDecoder``.

This module owns the conversion between RCM messages and bytes (protocols.md §1.1): the
UART frame ``A5 A5 | u16 payload length | payload | u16 CRC-16/XMODEM of payload``, the bare
payload of the UDP / USB forms (``encode_payload`` / ``decode_payload``), and the
incremental decoder of the stream contract (docs/architecture.md). The spec-level value
checks live here because encode (LinkProtocolError) and decode (bad_payload) share them,
so that whatever decodes also re-encodes. The decoder's hot path stays in this one module;
``encode`` tries a precompiled struct per layout first (``_FAST``) and falls back to the
checked path, which names the bad field, whenever that cannot vouch for a message.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Callable
from operator import attrgetter
from typing import Any, Final, TypeAlias

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason
from rover_tui.link.rcm.constants import (
    _CONFIG_ANTENNA_MODES,
    _REQUEST_ANTENNA_MODES,
    _U32,
    MAX_DATA_BYTES,
    MAX_PAYLOAD_BYTES,
    MIN_PAYLOAD_BYTES,
    SYNC,
    AntennaMode,
    ConfigFlags,
    ConfirmStatus,
    LedFlags,
    MeasurementType,
    MsgType,
    RangeStatus,
)
from rover_tui.link.rcm.layouts import (
    _BY_CLASS,
    _BY_TYPE,
    _CONFIG_FMT,
    _CONFIG_NAMES,
    _CRC,
    _FRAME_HEAD,
    _LAYOUTS,
    _RANGES,
    _Layout,
)
from rover_tui.link.rcm.messages import (
    ChannelizedRangeRequest,
    GetConfigConfirm,
    RangeRequest,
    RcmConfig,
    RcmMessage,
    SendDataRequest,
    SetConfigRequest,
)

_Reject: TypeAlias = tuple[RejectReason, str]
_Buffer: TypeAlias = bytes | bytearray


# ---------------------------------------------------------------------------------------
# Spec-level value checks, shared by encode (LinkProtocolError) and decode (bad_payload),
# so that whatever decodes also re-encodes.


def _config_problem(config: RcmConfig, owner: str) -> str | None:
    """Values the spec forbids in a configuration record (§1.6, §1.7)."""
    if not 1 <= config.node_id <= _U32 - 1:
        return f"{owner}.node_id: 0 and 0xFFFFFFFF are reserved, got {config.node_id}"
    if not 4 <= config.pii <= 10:
        return f"{owner}.pii: expected 4..10, got {config.pii}"
    if config.antenna_mode not in _CONFIG_ANTENNA_MODES:
        return f"{owner}.antenna_mode: expected 0..3 (+0x80 toggle), got {config.antenna_mode}"
    if config.code_channel > 10:
        return f"{owner}.code_channel: expected 0..10, got {config.code_channel}"
    if config.tx_gain > 63:
        return f"{owner}.tx_gain: expected 0..63, got {config.tx_gain}"
    return None


def _problem(msg: RcmMessage) -> str | None:
    owner = type(msg).__name__
    if isinstance(msg, SetConfigRequest):
        problem = _config_problem(msg.config, "SetConfigRequest.config")
        if problem is None and msg.config.persist > 3:
            problem = f"SetConfigRequest.config.persist: expected 0..3, got {msg.config.persist}"
        return problem
    if isinstance(msg, GetConfigConfirm):
        # byte 19 (persist) is unused in a confirm: any value is kept as sent
        return _config_problem(msg.config, "GetConfigConfirm.config")
    if isinstance(msg, (RangeRequest, ChannelizedRangeRequest, SendDataRequest)):
        if msg.antenna_mode not in _REQUEST_ANTENNA_MODES:
            return f"{owner}.antenna_mode: expected 0, 1, 2, 3 or 255, got {msg.antenna_mode}"
        if isinstance(msg, ChannelizedRangeRequest) and msg.code_channel > 10:
            return f"{owner}.code_channel: expected 0..10, got {msg.code_channel}"
    return None


_CHECKED: Final = (
    SetConfigRequest,
    GetConfigConfirm,
    RangeRequest,
    ChannelizedRangeRequest,
    SendDataRequest,
)


# ---------------------------------------------------------------------------------------
# Encoding.


def _check_width(value: object, code: str, where: str) -> None:
    if code == "*":
        if not isinstance(value, (bytes, bytearray)):
            raise LinkProtocolError(f"{where}: expected bytes, got {type(value).__name__}")
        if len(value) > MAX_DATA_BYTES:
            raise LinkProtocolError(f"{where}: at most {MAX_DATA_BYTES} bytes, got {len(value)}")
    elif code == "32s":
        if not isinstance(value, (bytes, bytearray)) or len(value) > 32:
            raise LinkProtocolError(f"{where}: expected at most 32 bytes, got {value!r}")
    else:
        low, high = _RANGES[code]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise LinkProtocolError(f"{where}: expected an int in {low}..{high}, got {value!r}")


def _encode_payload_checked(msg: RcmMessage) -> bytes:
    """The payload, every field checked in wire order: the reference path, which names the
    first bad field. ``encode`` / ``encode_payload`` take it whenever the fast path cannot
    vouch for a message."""
    layout = _BY_CLASS.get(type(msg))
    if layout is None:
        raise LinkProtocolError(f"not an RCM message: {type(msg).__name__}")
    owner = type(msg).__name__
    values: list[Any] = [layout.msg_type]
    data = b""
    for name, code in layout.wire:
        value = getattr(msg, name)
        if code == "C":
            if not isinstance(value, RcmConfig):
                raise LinkProtocolError(f"{owner}.config: expected RcmConfig, got {value!r}")
            for cname, ccode in zip(_CONFIG_NAMES, _CONFIG_FMT, strict=True):
                _check_width(getattr(value, cname), ccode, f"{owner}.config.{cname}")
                values.append(getattr(value, cname))
        elif code == "*":
            _check_width(value, code, f"{owner}.{name}")
            data = bytes(value)
            values.append(len(data))
        else:
            _check_width(value, code, f"{owner}.{name}")
            values.append(value)
    if isinstance(msg, _CHECKED):
        problem = _problem(msg)
        if problem is not None:
            raise LinkProtocolError(problem)
    return layout.struct.pack(*values) + data


# The fast path. The simulator encodes ~170 frames per simulated second, and the per-field
# checks above cost ~6 us of a RANGE_INFO's ~8. For a message whose integer fields are all
# of plain int types (int or one of this protocol's IntEnums, never bool), one precompiled
# struct.pack both encodes and range-checks them: its ">B/H/I/h/i" codes raise struct.error
# outside exactly the _RANGES limits. Anything else (another type, an out-of-range value, a
# semantic problem, an rcmConfiguration or char[32] field) returns None and the caller
# takes the checked path, which raises the same LinkProtocolError as always.
_INT_TYPES: Final = frozenset(
    (int, MsgType, ConfirmStatus, AntennaMode, ConfigFlags, LedFlags, RangeStatus,
     MeasurementType)
)  # fmt: skip
_Fast: TypeAlias = Callable[[Any], "bytes | None"]


def _make_fast(layout: _Layout) -> tuple[_Fast, _Fast] | None:
    """(frame encoder, payload encoder) for a layout of plain ints (and at most a trailing
    ``data:*``); None for layouts with a config record or a char[32]."""
    names = [name for name, code in layout.wire if code in _RANGES]
    has_data = layout.has_data
    if len(names) + has_data != len(layout.wire):
        return None
    get: Callable[[Any], tuple[Any, ...]]
    if len(names) == 1:
        only = names[0]

        def get(msg: Any) -> tuple[Any, ...]:
            return (getattr(msg, only),)
    else:
        get = attrgetter(*names)
    # Wire codes after msgType (every code here is a _RANGES key), then dataSize if any.
    body = struct.Struct(">" + "".join(code for _, code in layout.wire if code in _RANGES)
                         + ("H" if has_data else ""))
    prefix = int(layout.msg_type).to_bytes(2, "big")
    crc0 = binascii.crc_hqx(prefix, 0)  # CRC-16/XMODEM chains: crc(a + b) = crc(b, crc(a))
    checked = issubclass(layout.cls, _CHECKED)
    int_types = _INT_TYPES
    pack = body.pack
    crc_hqx = binascii.crc_hqx
    frame_head = _FRAME_HEAD

    def packed(msg: Any) -> bytes | None:
        """The payload after msgType, or None when the checked path must decide."""
        values = get(msg)
        if not int_types.issuperset(map(type, values)):
            return None
        try:
            if has_data:
                data = msg.data
                if type(data) is not bytes or len(data) > MAX_DATA_BYTES:
                    return None
                out = pack(*values, len(data)) + data
            else:
                out = pack(*values)
        except struct.error:
            return None
        if checked and _problem(msg) is not None:
            return None
        return out

    def payload(msg: Any) -> bytes | None:
        rest = packed(msg)
        return None if rest is None else prefix + rest

    if has_data:

        def frame(msg: Any) -> bytes | None:
            rest = packed(msg)
            if rest is None:
                return None
            crc = crc_hqx(rest, crc0)
            return frame_head.pack(SYNC, 2 + len(rest)) + prefix + rest + crc.to_bytes(2, "big")

        return frame, payload

    head = frame_head.pack(SYNC, len(prefix) + body.size) + prefix

    def fixed_frame(msg: Any) -> bytes | None:  # packed() inline: the simulator's hot path
        values = get(msg)
        if not int_types.issuperset(map(type, values)):
            return None
        try:
            rest = pack(*values)
        except struct.error:
            return None
        if checked and _problem(msg) is not None:
            return None
        return head + rest + crc_hqx(rest, crc0).to_bytes(2, "big")

    return fixed_frame, payload


_FAST: Final[dict[type, tuple[_Fast, _Fast]]] = {
    layout.cls: fast for layout in _LAYOUTS if (fast := _make_fast(layout)) is not None
}


def encode_payload(msg: RcmMessage) -> bytes:
    """The bare payload (UDP form, §1.1). Raises LinkProtocolError naming a bad field."""
    fast = _FAST.get(type(msg))
    if fast is not None:
        payload = fast[1](msg)
        if payload is not None:
            return payload
    return _encode_payload_checked(msg)


def encode(msg: RcmMessage) -> bytes:
    """The UART frame: ``A5 A5 | length | payload | CRC`` (§1.1)."""
    fast = _FAST.get(type(msg))
    if fast is not None:
        frame = fast[0](msg)
        if frame is not None:
            return frame
    payload = _encode_payload_checked(msg)
    crc = binascii.crc_hqx(payload, 0)
    return _FRAME_HEAD.pack(SYNC, len(payload)) + payload + _CRC.pack(crc)


# ---------------------------------------------------------------------------------------
# Decoding.


def _type_name(msg_type: int) -> str:
    try:
        return f"{MsgType(msg_type).name} (0x{msg_type:04X})"
    except ValueError:
        return f"0x{msg_type:04X}"


def _decode_at(buf: _Buffer, off: int, n: int) -> RcmMessage | _Reject:
    """Decode the n-byte payload at ``buf[off:]`` (n >= MIN_PAYLOAD_BYTES) in place."""
    layout = _BY_TYPE.get((buf[off] << 8) | buf[off + 1])
    if layout is None:
        msg_type = (buf[off] << 8) | buf[off + 1]
        return ("unknown_type", f"msgType {_type_name(msg_type)} is not decoded")
    size = layout.struct.size
    if layout.has_data:
        if n < size:
            return ("bad_length", f"{layout.name} payload is {n} bytes, expected >= {size}")
        values = layout.struct.unpack_from(buf, off)
        data_size = values[-1]
        if data_size > MAX_DATA_BYTES:
            return ("bad_length", f"{layout.name} dataSize {data_size} > {MAX_DATA_BYTES}")
        if size + data_size != n:
            detail = f"{layout.name} dataSize {data_size} but {n - size} data bytes follow"
            return ("bad_length", detail)
        msg: RcmMessage = layout.cls(*layout.build(values + (bytes(buf[off + size : off + n]),)))
    else:
        if n != size:
            return ("bad_length", f"{layout.name} payload is {n} bytes, expected {size}")
        values = layout.struct.unpack_from(buf, off)
        if layout.config_at >= 0:
            at = layout.config_at
            config = RcmConfig(*values[at : at + len(_CONFIG_NAMES)])
            msg = layout.cls(*layout.build(values + (config,)))
        elif layout.text_at >= 0:
            at = layout.text_at
            values = values[:at] + (values[at].rstrip(b"\0"),) + values[at + 1 :]
            msg = layout.cls(*layout.build(values))
        else:
            msg = layout.cls(*layout.build(values))
    if isinstance(msg, _CHECKED):
        problem = _problem(msg)
        if problem is not None:
            return ("bad_payload", problem)
    return msg


def decode_payload(payload: bytes, offset: int = 0) -> RcmMessage | BadFrame:
    """Decode a bare payload (UDP form, or the USB form after its 4-byte prefix)."""
    n = len(payload)
    if n < MIN_PAYLOAD_BYTES:
        return BadFrame("bad_length", offset, bytes(payload), f"payload of {n} bytes < 4")
    result = _decode_at(payload, 0, n)
    if isinstance(result, tuple):
        return BadFrame(result[0], offset, bytes(payload), result[1])
    return result


def decode_frame(frame: bytes, offset: int = 0) -> RcmMessage | BadFrame:
    """Decode exactly one complete UART frame (sync, length, payload, CRC)."""
    raw = bytes(frame)
    if raw[:2] != SYNC[: len(raw)]:
        return BadFrame("bad_payload", offset, raw, "a frame starts with A5 A5")
    if len(raw) < 4:
        return BadFrame("truncated", offset, raw, "stream ended inside the frame header")
    _, length = _FRAME_HEAD.unpack_from(raw)
    if not MIN_PAYLOAD_BYTES <= length <= MAX_PAYLOAD_BYTES:
        detail = f"length field {length} outside {MIN_PAYLOAD_BYTES}..{MAX_PAYLOAD_BYTES}"
        return BadFrame("bad_length", offset, raw, detail)
    end = 4 + length + 2
    if len(raw) < end:
        return BadFrame("truncated", offset, raw, f"frame needs {end} bytes, got {len(raw)}")
    if len(raw) > end:
        return BadFrame("bad_length", offset, raw, f"{len(raw) - end} bytes after the CRC")
    (crc,) = _CRC.unpack_from(raw, end - 2)
    if binascii.crc_hqx(raw[4 : end - 2], 0) != crc:
        return BadFrame("bad_checksum", offset, raw, f"CRC 0x{crc:04X} does not match the payload")
    result = _decode_at(raw, 4, length)
    if isinstance(result, tuple):
        return BadFrame(result[0], offset, raw, result[1])
    return result


def _holds_checked_frame(buf: bytearray, start: int, stop: int) -> bool:
    """Whether a whole frame with a matching CRC lies in ``buf[start:stop]``."""
    k = buf.find(SYNC, start, stop)
    while 0 <= k <= stop - 6:
        length = (buf[k + 2] << 8) | buf[k + 3]
        end = k + length + 6
        if (MIN_PAYLOAD_BYTES <= length <= MAX_PAYLOAD_BYTES and end <= stop
                and binascii.crc_hqx(buf[k + 4 : end - 2], 0)
                == (buf[end - 2] << 8) | buf[end - 1]):
            return True
        k = buf.find(SYNC, k + 1, stop)
    return False


class RcmDecoder:
    """Incremental UART decoder (docs/architecture.md "Stream decoder contract").

    ``feed`` appends bytes, finds ``A5 A5`` with ``bytes.find``, and returns complete
    messages and rejected candidates in stream order. A rejected candidate resumes the hunt
    one byte after its sync, so a real frame hidden behind a false sync is still found.
    """

    __slots__ = ("_base", "_buf", "stats")

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]

    def feed(self, data: bytes) -> list[RcmMessage | BadFrame]:
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[RcmMessage | BadFrame] = []
        stats = self.stats
        pos = 0
        crc_hqx = binascii.crc_hqx
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                # Keep a final A5: it may be the first half of the next sync.
                keep = n - 1 if n > pos and buf[n - 1] == 0xA5 else n
                stats.bytes_skipped += keep - pos
                pos = keep
                break
            if i > pos:
                stats.bytes_skipped += i - pos
                pos = i
            if n - i < 4:
                break
            length = (buf[i + 2] << 8) | buf[i + 3]
            if length < MIN_PAYLOAD_BYTES or length > MAX_PAYLOAD_BYTES:
                detail = f"length field {length} outside {MIN_PAYLOAD_BYTES}..{MAX_PAYLOAD_BYTES}"
                out.append(self._reject("bad_length", i, i + 4, detail))
                pos = i + 1
                continue
            end = i + length + 6
            # A false sync or a corrupted length claims bytes of later frames: a whole frame
            # that checks inside its span says so, and rejecting it then, not when its span
            # is complete, keeps those frames from being held back (seconds of ranges). The
            # same test whether the span is complete or not: chunking changes nothing.
            stop = min(n, end)
            if buf.find(SYNC, i + 2, stop) >= 0 and _holds_checked_frame(buf, i + 2, stop):
                out.append(self._reject("bad_length", i, i + 4, f"length field {length} runs "
                                        "past a whole frame that checks"))
                pos = i + 1
                continue
            if end > n:
                break
            if crc_hqx(buf[i + 4 : end - 2], 0) != (buf[end - 2] << 8) | buf[end - 1]:
                out.append(self._reject("bad_checksum", i, end, "CRC does not match the payload"))
                pos = i + 1
                continue
            result = _decode_at(buf, i + 4, length)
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
        """End of stream: a pending partial frame becomes one ``truncated`` BadFrame."""
        buf = self._buf
        out: list[BadFrame] = []
        if buf[:2] == SYNC:
            self.stats.reject("truncated")
            out.append(
                BadFrame(
                    "truncated",
                    self._base,
                    bytes(buf),
                    f"stream ended {len(buf)} bytes into a frame",
                )
            )
        self.stats.bytes_skipped += len(buf)
        self._base += len(buf)
        buf.clear()
        return out

    def _reject(self, reason: RejectReason, start: int, end: int, detail: str) -> BadFrame:
        # The sync byte is given up; the rest is hunted again (and counted when skipped).
        self.stats.reject(reason)
        self.stats.bytes_skipped += 1
        return BadFrame(reason, self._base + start, bytes(self._buf[start:end]), detail)
