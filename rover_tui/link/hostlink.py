"""Host-rover link protocol v1: the frame format, every message, and the stream decoder.

This module owns the bytes on the XBee link between the operator PC and the rover: what a
frame looks like, what each message carries and in which units, and how a noisy byte stream
is cut back into frames. It knows nothing about keys, timers or sessions: the tag inside a
frame is verified by the endpoints (``hostlink_session``) with ``hostlink_auth``, because a
decoder in ``rover-decode`` must be able to show a frame without knowing the key.

The wire enumerations live in ``hostlink_enums``, the message dataclasses in
``hostlink_messages`` (control), ``hostlink_telemetry`` (estimate, log lines) and
``hostlink_ranges`` (range reports), and the byte-level helpers in ``hostlink_wire`` (only
to keep modules small); this module re-exports every public name, so import from here:
``from rover_tui.link.hostlink import Telemetry, LinkDecoder, encode``.

The normative description, with offsets, units and worked hex examples, is
``docs/link-protocol.md``; section numbers below (``§4.3``) refer to it.

Frame (§3), big-endian, at most 94 bytes so one frame fits one XBee 802.15.4 packet::

    A5 4C | version u8 | type u8 | seq u32 | length u8 | payload (length) | tag 8 | crc u16

``seq`` is the sender's frame counter. It increases by one or more with every frame the
sender emits and is also the anti-replay counter that the tag authenticates (§6). The CRC
(CRC-16/CCITT-FALSE over version..tag) catches line noise so that corruption is reported as
``bad_checksum`` and not as an authentication failure.

Payloads longer than one frame (long event or refusal text) are split into ``Fragment``
messages by ``split_message`` and joined by ``FragmentReassembler`` (§5). The mission upload
has its own acknowledged, transactional chunking (``UploadBegin``/``UploadChunk``/
``UploadCommit``, §4.6) because it must be reliable, authenticated per chunk and atomic.
"""

from __future__ import annotations

import zlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import TypeAlias

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason
from rover_tui.link.hostlink_enums import (
    LogLevel,
    MsgType,
    RangeVerdict,
    Reason,
    TelemetryFlags,
    UploadStage,
    is_host_to_rover,
    is_rover_to_host,
)
from rover_tui.link.hostlink_messages import (
    Command,
    CommandAck,
    Fragment,
    GetParam,
    HostHeartbeat,
    ParamValue,
    RoverHeartbeat,
    SetParam,
    Unsupported,
    UploadAck,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    UploadResult,
)
from rover_tui.link.hostlink_ranges import AnchorRange, RangeBatch
from rover_tui.link.hostlink_telemetry import (
    Fix,
    LogEvent,
    StateCovariance,
    Telemetry,
)
from rover_tui.link.hostlink_wire import (
    CRC_BYTES,
    CRC_STRUCT,
    DEFAULT_CHUNK_BYTES,
    HEADER_BYTES,
    HEADER_STRUCT,
    MAX_CHUNK_BYTES,
    MAX_CODE_BYTES,
    MAX_EVENT_TEXT_BYTES,
    MAX_FRAGMENT_DATA_BYTES,
    MAX_FRAGMENTS,
    MAX_FRAME_BYTES,
    MAX_MESSAGE_BYTES,
    MAX_NAME_BYTES,
    MAX_PAYLOAD_BYTES,
    MAX_RANGES_PER_FRAME,
    MAX_REASON_TEXT_BYTES,
    MAX_VERSION_BYTES,
    OVERHEAD_BYTES,
    PROTOCOL_MAJOR,
    PROTOCOL_MINOR,
    SEQ_MAX,
    SYNC,
    TAG_BYTES,
    PayloadInvalid,
    Reader,
    Signer,
    Writer,
    crc16,
)

__all__ = [
    "CRC_BYTES",
    "DEFAULT_CHUNK_BYTES",
    "HEADER_BYTES",
    "MAX_CHUNK_BYTES",
    "MAX_CODE_BYTES",
    "MAX_EVENT_TEXT_BYTES",
    "MAX_FRAGMENTS",
    "MAX_FRAGMENT_DATA_BYTES",
    "MAX_FRAME_BYTES",
    "MAX_MESSAGE_BYTES",
    "MAX_NAME_BYTES",
    "MAX_PAYLOAD_BYTES",
    "MAX_RANGES_PER_FRAME",
    "MAX_REASON_TEXT_BYTES",
    "MAX_VERSION_BYTES",
    "OVERHEAD_BYTES",
    "PROTOCOL_MAJOR",
    "PROTOCOL_MINOR",
    "SYNC",
    "TAG_BYTES",
    "AnchorRange",
    "Command",
    "CommandAck",
    "Fix",
    "Fragment",
    "FragmentReassembler",
    "FrameHeader",
    "GetParam",
    "HostHeartbeat",
    "LinkDecoder",
    "LinkFrame",
    "LogEvent",
    "LogLevel",
    "Message",
    "MsgType",
    "ParamValue",
    "RangeBatch",
    "RangeVerdict",
    "Reason",
    "RoverHeartbeat",
    "SetParam",
    "Signer",
    "StateCovariance",
    "Telemetry",
    "TelemetryFlags",
    "Unsupported",
    "UploadAck",
    "UploadBegin",
    "UploadChunk",
    "UploadCommit",
    "UploadResult",
    "UploadStage",
    "build_frame",
    "decode_payload",
    "encode",
    "encode_parts",
    "encode_payload",
    "frame_size",
    "is_host_to_rover",
    "is_rover_to_host",
    "parse_header",
    "plan_id_of",
    "split_message",
]


def plan_id_of(data: bytes) -> int:
    """A plan's id: the CRC-32 (zlib, IEEE 802.3) of its canonical bytes, as u32."""
    return zlib.crc32(data) & 0xFFFF_FFFF


Message: TypeAlias = (
    HostHeartbeat | Command | SetParam | GetParam | UploadBegin | UploadChunk | UploadCommit
    | RoverHeartbeat | Telemetry | RangeBatch | LogEvent | CommandAck | ParamValue
    | UploadAck | UploadResult | Fragment | Unsupported
)

_MessageClass: TypeAlias = (
    type[HostHeartbeat] | type[Command] | type[SetParam] | type[GetParam] | type[UploadBegin]
    | type[UploadChunk] | type[UploadCommit] | type[RoverHeartbeat] | type[Telemetry]
    | type[RangeBatch] | type[LogEvent] | type[CommandAck] | type[ParamValue]
    | type[UploadAck] | type[UploadResult] | type[Fragment] | type[Unsupported]
)

_CLASSES: dict[int, _MessageClass] = {
    cls.TYPE: cls
    for cls in (
        HostHeartbeat, Command, SetParam, GetParam, UploadBegin, UploadChunk, UploadCommit,
        RoverHeartbeat, Telemetry, RangeBatch, LogEvent, CommandAck, ParamValue,
        UploadAck, UploadResult, Fragment, Unsupported,
    )
}


# --- Payload and frame encoding ----------------------------------------------------------


def encode_payload(msg: Message) -> tuple[MsgType, bytes]:
    """The message's type and payload bytes, any length (``split_message`` cuts them)."""
    cls = type(msg)
    if _CLASSES.get(getattr(cls, "TYPE", -1)) is not cls:
        raise LinkProtocolError(f"not a host-link message: {msg!r}")
    w = Writer(cls.__name__)
    msg._pack(w)
    return msg.TYPE, w.payload()


def decode_payload(msg_type: int, payload: bytes) -> Message:
    """Decode one payload; raises ``LinkProtocolError`` (used on whole, trusted payloads,
    e.g. by tools; the decoder and reassembler never raise)."""
    try:
        return _decode_payload(msg_type, payload)
    except PayloadInvalid as exc:
        raise LinkProtocolError(f"{exc.reason}: {exc.detail}") from None


def _decode_payload(msg_type: int, payload: bytes) -> Message:
    cls = _CLASSES.get(msg_type)
    if cls is None:
        raise PayloadInvalid("unknown_type", f"message type 0x{msg_type:02X}")
    # Payloads may be longer than v1 defines: minor revisions append fields (§9).
    return cls._unpack(Reader(payload, cls.__name__))


def build_frame(
    msg_type: int, seq: int, payload: bytes, signer: Signer | None = None,
    *, version: int = PROTOCOL_MAJOR,
) -> bytes:
    """Assemble one frame from raw parts (§3). ``signer`` None leaves an all-zero tag, which
    no endpoint accepts: useful for tools and tests only."""
    if not 0 <= seq <= SEQ_MAX:
        raise LinkProtocolError(f"frame seq {seq} outside u32")
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise LinkProtocolError(
            f"payload of {len(payload)} bytes > {MAX_PAYLOAD_BYTES}: use split_message"
        )
    if not (0 <= msg_type <= 0xFF and 0 <= version <= 0xFF):
        raise LinkProtocolError(f"type {msg_type} / version {version} outside u8")
    head = HEADER_STRUCT.pack(SYNC, version, msg_type, seq, len(payload)) + payload
    tag = signer(head[2:]) if signer is not None else bytes(TAG_BYTES)
    if len(tag) != TAG_BYTES:
        raise LinkProtocolError(f"signer returned {len(tag)} bytes, expected {TAG_BYTES}")
    body = head + tag
    return body + CRC_STRUCT.pack(crc16(body[2:]))


def encode(msg: Message, *, seq: int, signer: Signer | None = None) -> bytes:
    """One frame for ``msg`` with frame counter ``seq``; raises ``LinkProtocolError`` for an
    unencodable value or a payload that needs fragmenting (see ``split_message``)."""
    msg_type, payload = encode_payload(msg)
    return build_frame(msg_type, seq, payload, signer)


def frame_size(msg: Message) -> int:
    """Bytes on the wire for ``msg`` if it fits one frame, else for all its fragments."""
    return sum(OVERHEAD_BYTES + len(encode_payload(m)[1]) for m in split_message(msg, 0))


def split_message(msg: Message, message_id: int) -> list[Message]:
    """``[msg]`` when it fits one frame, else its ``Fragment`` s (§5)."""
    msg_type, payload = encode_payload(msg)
    if len(payload) <= MAX_PAYLOAD_BYTES:
        return [msg]
    return _fragments(msg, msg_type, payload, message_id)


def encode_parts(msg: Message, message_id: int) -> list[tuple[MsgType, bytes]]:
    """``encode_payload`` of each message of ``split_message(msg, message_id)``, encoding
    ``msg`` once (the same bytes and errors)."""
    msg_type, payload = encode_payload(msg)
    if len(payload) <= MAX_PAYLOAD_BYTES:
        return [(msg_type, payload)]
    return [encode_payload(f) for f in _fragments(msg, msg_type, payload, message_id)]


def _fragments(msg: Message, msg_type: MsgType, payload: bytes,
               message_id: int) -> list[Message]:
    if isinstance(msg, Fragment):
        raise LinkProtocolError("a Fragment cannot be fragmented")
    if not 0 <= message_id <= 0xFFFF:
        raise LinkProtocolError(f"message_id {message_id} outside u16")
    parts = [payload[i : i + MAX_FRAGMENT_DATA_BYTES]
             for i in range(0, len(payload), MAX_FRAGMENT_DATA_BYTES)]
    if len(parts) > MAX_FRAGMENTS:
        raise LinkProtocolError(
            f"{type(msg).__name__}: {len(payload)} bytes > {MAX_MESSAGE_BYTES} even fragmented"
        )
    return [Fragment(int(msg_type), message_id, i, len(parts), part)
            for i, part in enumerate(parts)]


# --- Decoding -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class FrameHeader:
    """The envelope fields of a frame whose CRC is valid (even if its type is unknown)."""

    version: int
    msg_type: int
    seq: int
    length: int
    tag: bytes
    mac_input: bytes  # version .. end of payload: what the tag authenticates


def parse_header(raw: bytes) -> FrameHeader | None:
    """The envelope of one complete frame with a valid CRC, or None. Endpoints use it on a
    CRC-valid ``BadFrame`` (unknown type or value) to authenticate it before answering
    ``Unsupported``."""
    if len(raw) < OVERHEAD_BYTES or raw[:2] != SYNC:
        return None
    _sync, version, msg_type, seq, n = HEADER_STRUCT.unpack_from(raw)
    if len(raw) != OVERHEAD_BYTES + n:
        return None
    if CRC_STRUCT.unpack_from(raw, len(raw) - CRC_BYTES)[0] != crc16(raw[2:-CRC_BYTES]):
        return None
    end = HEADER_BYTES + n
    return FrameHeader(version, msg_type, seq, n, raw[end : end + TAG_BYTES], raw[2:end])


@dataclass(frozen=True, slots=True)
class LinkFrame:
    """A frame whose CRC is valid and whose payload decoded. The tag is NOT verified here.

    ``seq`` is also the authentication counter; ``tag`` the truncated HMAC (§6)."""

    msg: Message
    seq: int
    tag: bytes
    version: int
    offset: int  # byte offset of the sync since the decoder was created
    raw: bytes

    @property
    def msg_type(self) -> int:
        return self.raw[3]

    @property
    def counter(self) -> int:
        """The authentication counter (the same number as ``seq``)."""
        return self.seq

    @property
    def mac_input(self) -> bytes:
        """The bytes the tag authenticates: version .. end of payload."""
        return self.raw[2 : len(self.raw) - TAG_BYTES - CRC_BYTES]


class LinkDecoder:
    """Cuts a byte stream into ``LinkFrame`` s, per the stream decoder contract
    (docs/architecture.md). In API mode, where one radio packet holds exactly one frame,
    call ``feed(packet)`` then ``flush()`` so a damaged packet cannot swallow the next."""

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._offset = 0  # stream offset of _buf[0]

    def _skip(self, n: int) -> None:
        del self._buf[:n]
        self._offset += n
        self.stats.bytes_skipped += n

    def _reject(self, reason: RejectReason, raw: bytes, detail: str) -> BadFrame:
        self.stats.reject(reason)
        bad = BadFrame(reason, self._offset, raw, detail)
        self._skip(1)  # resume the hunt one byte after the rejected sync
        return bad

    def feed(self, data: bytes) -> list[LinkFrame | BadFrame]:
        self._buf += data
        out: list[LinkFrame | BadFrame] = []
        buf = self._buf
        while True:
            i = buf.find(SYNC)
            if i < 0:
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                if len(buf) > keep:
                    self._skip(len(buf) - keep)
                return out
            if i:
                self._skip(i)
            if len(buf) < HEADER_BYTES:
                return out
            n = buf[8]
            if n > MAX_PAYLOAD_BYTES:
                out.append(self._reject("bad_length", bytes(buf[:HEADER_BYTES]),
                                        f"length {n} > {MAX_PAYLOAD_BYTES}"))
                continue
            total = OVERHEAD_BYTES + n
            if len(buf) < total:
                return out
            raw = bytes(buf[:total])
            crc = CRC_STRUCT.unpack_from(raw, total - CRC_BYTES)[0]
            if crc != crc16(raw[2:-CRC_BYTES]):
                out.append(self._reject("bad_checksum", raw, f"crc 0x{crc:04X}"))
                continue
            version, msg_type, seq = raw[2], raw[3], int.from_bytes(raw[4:8], "big")
            if version != PROTOCOL_MAJOR:
                out.append(self._reject("unknown_type", raw, f"protocol version {version}"))
                continue
            try:
                msg = _decode_payload(msg_type, raw[HEADER_BYTES : HEADER_BYTES + n])
            except PayloadInvalid as exc:
                out.append(self._reject(exc.reason, raw, exc.detail))
                continue
            tag = raw[HEADER_BYTES + n : HEADER_BYTES + n + TAG_BYTES]
            out.append(LinkFrame(msg, seq, tag, version, self._offset, raw))
            self.stats.frames += 1
            del buf[:total]
            self._offset += total

    def flush(self) -> list[BadFrame]:
        """End of stream (or of one API packet): a pending partial frame is ``truncated``."""
        out: list[BadFrame] = []
        if self._buf[:2] == SYNC:
            self.stats.reject("truncated")
            out.append(BadFrame("truncated", self._offset, bytes(self._buf),
                                f"{len(self._buf)} bytes of a frame"))
        if self._buf:
            self._skip(len(self._buf))
        return out


class FragmentReassembler:
    """Joins ``Fragment`` s back into messages (§5). Feed only authenticated fragments.

    Keeps at most ``max_pending`` partial messages (the oldest is dropped) and drops those
    whose first fragment is older than ``timeout_s``; ``dropped`` counts both."""

    def __init__(self, max_pending: int = 4, timeout_s: float = 5.0) -> None:
        self.max_pending = max_pending
        self.timeout_s = timeout_s
        self.dropped = 0
        self._pending: OrderedDict[int, tuple[float, int, int, dict[int, bytes]]] = OrderedDict()

    def add(self, frag: Fragment, now_s: float) -> Message | BadFrame | None:
        """The reassembled message when ``frag`` completes one, a ``BadFrame`` (offset -1)
        when the joined payload does not decode, else None."""
        self.expire(now_s)
        entry = self._pending.get(frag.message_id)
        if entry is not None and (entry[1], entry[2]) != (frag.inner_type, frag.count):
            del self._pending[frag.message_id]  # the id wrapped onto a new message
            self.dropped += 1
            entry = None
        if entry is None:
            entry = (now_s, frag.inner_type, frag.count, {})
            self._pending[frag.message_id] = entry
            while len(self._pending) > self.max_pending:
                self._pending.popitem(last=False)
                self.dropped += 1
        parts = entry[3]
        parts[frag.index] = frag.data
        if len(parts) < frag.count:
            return None
        del self._pending[frag.message_id]
        payload = b"".join(parts[i] for i in range(frag.count))
        try:
            return _decode_payload(frag.inner_type, payload)
        except PayloadInvalid as exc:
            return BadFrame(exc.reason, -1, payload, f"reassembled: {exc.detail}")

    def expire(self, now_s: float) -> int:
        """Drop partial messages older than ``timeout_s``; returns how many."""
        old = [k for k, (t0, *_rest) in self._pending.items() if now_s - t0 > self.timeout_s]
        for k in old:
            del self._pending[k]
        self.dropped += len(old)
        return len(old)

    @property
    def pending(self) -> int:
        return len(self._pending)
