"""Xsens Xbus codec: frames, the config-handshake messages, ``encode`` and ``XbusDecoder``.

This module owns the Xbus frame (protocols.md §2.1): ``FA | BID | MID | LEN | [u16
extended length if LEN = FF] | DATA | CS`` with ``(BID + MID + LEN [+ EXT] + DATA + CS) mod
256 == 0``, the DATA of every message except MTData2 (which ``xbus.mtdata2`` owns), and the
incremental decoder of the stream contract (docs/architecture.md). A frame with a valid
checksum and an unknown MID is returned as a ``BadFrame("unknown_type")`` with its bytes.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, Final

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason
from rover_tui.link.xbus.messages import (
    BID_MASTER,
    MAX_EXTENDED_LEN,
    MAX_OUTPUT_ENTRIES,
    MAX_STANDARD_LEN,
    PREAMBLE,
    DeviceID,
    Error,
    FirmwareRev,
    GoToConfig,
    GoToConfigAck,
    GoToMeasurement,
    GoToMeasurementAck,
    Mid,
    MtData2,
    OutputConfigEntry,
    ProductCode,
    ReqDID,
    ReqFWRev,
    ReqProductCode,
    Reset,
    ResetAck,
    SetOutputConfiguration,
    SetOutputConfigurationAck,
    WakeUp,
    WakeUpAck,
    XbusErrorCode,
    XbusMessage,
)
from rover_tui.link.xbus.mtdata2 import (
    _VALUE_FIELDS,
    _Buffer,
    _decode_mtdata2,
    _encode_fast,
    _encode_mtdata2,
    _items,
    _make_encode_plan,
    _pack_present,
    _Reject,
    field_slots,
    mtdata2_row,
)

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
_MT_DATA2: Final = int(Mid.MT_DATA2)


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
    if type(msg) is MtData2:  # the 100 Hz stream: skip the dispatch below
        data = _encode_fast(msg)
        if data is None:
            data = _encode_mtdata2(msg)
        bid = msg.bid
        n = len(data)
        if type(bid) is int and 0 <= bid <= 0xFF and n <= MAX_STANDARD_LEN:
            checksum = -(bid + _MT_DATA2 + n + sum(data)) & 0xFF
            return bytes((PREAMBLE, bid, _MT_DATA2, n)) + data + bytes((checksum,))
        mid = _MT_DATA2
    else:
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


class MtData2Packer:
    """Complete MTData2 frames of one ``layout`` from values by field name, without
    building an ``MtData2`` (a simulated MTi streams one layout at 100 Hz, and the message
    object costs more than the packing). ``frame(values)`` is byte for byte
    ``encode(MtData2(**values, layout=layout, bid=bid))``; what the one-struct plan cannot
    pack (a missing or extra field, a value out of range, a layout it has no plan for)
    goes through exactly that, which names the bad field."""

    __slots__ = ("_get", "_n", "_plan", "layout")

    def __init__(self, layout: tuple[int, ...]) -> None:
        self.layout = layout
        self._plan = plan = _make_encode_plan(layout)
        names = [] if plan is None else [
            _VALUE_FIELDS[slot] for slot in plan.pick(tuple(range(len(_VALUE_FIELDS))))]
        self._n = len(names)
        self._get = _items(names)  # the values in wire order, from the dict by name

    def frame(self, values: dict[str, Any], bid: int = BID_MASTER) -> bytes:
        plan = self._plan
        if plan is not None and len(values) == self._n and type(bid) is int \
                and 0 <= bid <= 0xFF:
            try:
                present = self._get(values)
            except KeyError:
                present = None
            data = None if present is None else _pack_present(plan, present)
            if data is not None and len(data) <= MAX_STANDARD_LEN:
                checksum = -(bid + _MT_DATA2 + len(data) + sum(data)) & 0xFF
                return bytes((PREAMBLE, bid, _MT_DATA2, len(data))) + data + bytes((checksum,))
        return encode(MtData2(**values, layout=self.layout, bid=bid))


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


def _holds_checked_frame(buf: bytearray, start: int, stop: int, bid: int) -> bool:
    """Whether a whole frame for ``bid`` whose checksum sums to 0 lies in ``buf[start:stop]``
    (the bus id too: an 8-bit checksum alone matches 1 time in 256)."""
    k = buf.find(PREAMBLE, start, stop)
    while 0 <= k <= stop - 5:
        if buf[k + 1] == bid:
            length, head = buf[k + 3], 4
            if length == 0xFF and k + 6 <= stop:
                length, head = (buf[k + 4] << 8) | buf[k + 5], 6
            end = k + head + length + 1
            if (length != 0xFF or head == 6) and end <= stop \
                    and not sum(buf[k + 1 : end]) & 0xFF:
                return True
        k = buf.find(PREAMBLE, k + 1, stop)
    return False


class _StreamDecoder:
    """The incremental decoder of both public decoders below (docs/architecture.md "Stream
    decoder contract"); ``_slots`` set: MTData2 frames come out as rows."""

    __slots__ = ("_base", "_buf", "_fields", "_memo", "_only_bid", "_slots", "stats")

    def __init__(self, only_bid: int | None, rows: tuple[str, ...] | None) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._only_bid = only_bid
        self._fields = rows
        self._slots = None if rows is None else field_slots(rows)
        self._memo: dict[int, Any] = {}

    def _feed(self, data: bytes) -> list[Any]:
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[Any] = []
        stats = self.stats
        only_bid = self._only_bid
        slots = self._slots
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
            # A false preamble or a corrupted length claims later frames' bytes (an extended
            # length: up to 2 kB, 0.7 s of samples): a whole frame that checks inside its
            # span rejects it at once; the same test complete or not (chunking invariant).
            stop = min(n, end)
            if buf.find(PREAMBLE, i + 1, stop) >= 0 and \
                    _holds_checked_frame(buf, i + 1, stop, buf[i + 1]):
                out.append(self._reject("bad_length", i, i + head, f"length {length} runs "
                                        "past a whole frame that checks"))
                pos = i + 1
                continue
            if end > n:
                break
            if sum(buf[i + 1 : end]) & 0xFF:
                out.append(
                    self._reject("bad_checksum", i, end, "checksum does not sum to 0 mod 256")
                )
                pos = i + 1
                continue
            mid = buf[i + 2]
            if slots is not None and mid == _MT_DATA2:
                row = mtdata2_row(buf, i + head, end - 1, slots, self._memo, end - i)
                if row is not None:
                    out.append(row)
                    stats.frames += 1
                    pos = end
                    continue
            result = _decode_message(buf, buf[i + 1], mid, i + head, end - 1)
            if isinstance(result, tuple):
                out.append(self._reject(result[0], i, end, result[1]))
                pos = i + 1
                continue
            if slots is not None and type(result) is MtData2:
                out.append((*(getattr(result, f) for f in self._fields or ()), end - i))
            else:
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


class XbusDecoder(_StreamDecoder):
    """Incremental decoder (docs/architecture.md "Stream decoder contract").

    ``only_bid`` makes a preamble count only when followed by that BID: a lone MTi-3 always
    uses 0xFF, and the filter stops a stray FA from making the decoder wait for up to 255
    bytes of false frame. Default: any BID.
    """

    __slots__ = ()

    def __init__(self, only_bid: int | None = None) -> None:
        super().__init__(only_bid, None)

    def feed(self, data: bytes) -> list[XbusMessage | BadFrame]:
        return self._feed(data)


class MtData2RowDecoder(_StreamDecoder):
    """``XbusDecoder`` whose MTData2 frames come out as rows: a plain tuple of the ``rows``
    fields' values (None when absent), then the frame's length in bytes. For a reader that
    needs a few fields of a 100 Hz stream (the runner's IMU session): building the
    ``MtData2`` costs more than the rest of decoding it. Every other frame comes out as
    from ``XbusDecoder``; a bad field name is a ValueError at once."""

    __slots__ = ()

    def __init__(self, rows: tuple[str, ...], only_bid: int | None = None) -> None:
        super().__init__(only_bid, rows)

    def feed(self, data: bytes) -> list[XbusMessage | BadFrame | tuple[Any, ...]]:
        return self._feed(data)
