"""XBee API codec: the frame union, the ``7E`` envelope, AP=2 escaping and ``XbeeDecoder``.

This module owns the ``7E | length | frame data | checksum`` envelope (protocols.md §3.2),
the table from frame type byte to frame class, and the incremental decoder of the stream
contract (docs/architecture.md). Decisions worth knowing:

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

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason
from rover_tui.link.xbee.at_frames import (
    AtCommand,
    AtCommandQueued,
    AtResponse,
    ModemStatus,
    RemoteAtCommand,
    RemoteAtResponse,
)
from rover_tui.link.xbee.constants import (
    DEFAULT_MAX_FRAME_DATA,
    ESCAPE,
    ESCAPE_XOR,
    MAX_LENGTH_FIELD,
    START,
)
from rover_tui.link.xbee.frames import (
    ReceivePacket,
    Rx16Packet,
    Rx64Packet,
    TransmitRequest,
    TransmitStatus,
    Tx16Request,
    Tx64Request,
    TxStatus,
    _PayloadError,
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

    def _reject(
        self, out: list[XbeeFrame | BadFrame], reason: RejectReason, raw: bytes, detail: str
    ) -> None:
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
        self._reject(out, "bad_length", raw, f"length {length} not in 1..{self.max_frame_data}")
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
