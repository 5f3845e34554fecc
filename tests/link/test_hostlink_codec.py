"""Host-link codec: round trips, decoder robustness, field limits, sizes, fragmentation."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import (
    MAX_CHUNK_BYTES,
    MAX_EVENT_TEXT_BYTES,
    MAX_FRAME_BYTES,
    MAX_PAYLOAD_BYTES,
    OVERHEAD_BYTES,
    AnchorRange,
    Command,
    CommandAck,
    Fix,
    Fragment,
    FragmentReassembler,
    GetParam,
    HostHeartbeat,
    LinkDecoder,
    LinkFrame,
    LogEvent,
    LogLevel,
    Message,
    MsgType,
    ParamValue,
    RangeBatch,
    RangeVerdict,
    Reason,
    RoverHeartbeat,
    SetParam,
    StateCovariance,
    Telemetry,
    TelemetryFlags,
    Unsupported,
    UploadAck,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    UploadResult,
    UploadStage,
    build_frame,
    decode_payload,
    encode,
    encode_payload,
    frame_size,
    parse_header,
    plan_id_of,
    split_message,
)
from rover_tui.nav.types import OperatorCommand, RunState
from tests.link.test_hostlink_golden import GOLDEN_HEX, RANGE_A, TELEMETRY

# --- Strategies ---------------------------------------------------------------------------

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFF_FFFF)
i32 = st.integers(-(2**31), 2**31 - 1)
NAME_CHARS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-+"
names = st.text(NAME_CHARS, min_size=1, max_size=32)
codes = st.text(NAME_CHARS, max_size=16)
versions = st.text(NAME_CHARS, max_size=16)
f64 = st.floats(allow_nan=False, allow_infinity=False)


def utf8_text(max_bytes: int) -> st.SearchStrategy[str]:
    chars = st.characters(codec="utf-8")  # no lone surrogates
    return st.text(chars, max_size=max_bytes).filter(
        lambda s: len(s.encode("utf-8")) <= max_bytes)


half_std = st.integers(0, 0x7C00).map(lambda b: struct.unpack(">e", struct.pack(">H", b))[0])
rho = st.integers(-32767, 32767).map(lambda k: k / 32767)
angle = st.integers(-18000, 18000).map(lambda k: k / 100)
reasons = st.sampled_from([r for r in Reason if not r.is_local])

covs = st.builds(StateCovariance, half_std, half_std, half_std, half_std,
                 rho, rho, rho, rho, rho, rho)
fixes = st.none() | st.builds(Fix, i32, i32, st.integers(0, 65534))
telemetries = st.builds(
    Telemetry, u32, u32, st.sampled_from(RunState), u8.map(TelemetryFlags), u16, u16, i32, i32,
    st.integers(-32768, 32767), st.integers(-32768, 32767), covs, fixes, angle,
    st.none() | angle, st.none() | st.integers(0, 65534).map(lambda k: k / 100),
    st.none() | angle, st.integers(-100, 100), st.integers(-100, 100),
)
anchor_ranges = st.builds(
    AnchorRange, u32, u16, u8, u8, u16, u16, u16, u16, u16, u16, u16, u16, u16, u16,
    st.none() | st.integers(0, 65534), st.none() | st.integers(-32767, 32767),
    st.sampled_from(RangeVerdict),
)
messages: st.SearchStrategy[Message] = st.one_of(
    st.builds(HostHeartbeat, u16, st.sampled_from(RunState), u32, u32, versions, u8, u8),
    st.builds(Command, u32, u32, st.sampled_from(OperatorCommand), u32),
    st.builds(SetParam, u32, u32, names, f64),
    st.builds(GetParam, u32, u32, names),
    st.builds(UploadBegin, u32, u32, u32, u32, u16, u8),
    st.builds(UploadChunk, u32, u16, st.binary(max_size=MAX_CHUNK_BYTES)),
    st.builds(UploadCommit, u32, u32),
    st.builds(RoverHeartbeat, u16, st.sampled_from(RunState), u32, u32,
              st.integers(0, 2**64 - 1), u32, u16, versions, u8, u8),
    telemetries,
    st.builds(RangeBatch, u32, st.lists(anchor_ranges, min_size=1, max_size=2).map(tuple)),
    st.builds(LogEvent, u32, st.sampled_from(LogLevel), codes, utf8_text(MAX_EVENT_TEXT_BYTES)),
    st.builds(CommandAck, u32, st.just(MsgType.COMMAND), st.sampled_from(OperatorCommand),
              st.booleans(), reasons, utf8_text(200)),
    st.builds(CommandAck, u32, st.sampled_from([MsgType.SET_PARAM, MsgType.GET_PARAM]),
              st.none(), st.booleans(), reasons, utf8_text(200)),
    st.builds(ParamValue, u32, names, f64),
    st.builds(UploadAck, u32, st.sampled_from(UploadStage), u16, u16),
    st.builds(UploadResult, u32, u32, st.booleans(), reasons, utf8_text(200)),
    st.builds(Unsupported, u8, u8, u32),
)


def frames_of(msg: Message, first_seq: int = 1) -> bytes:
    return b"".join(encode(m, seq=first_seq + i) for i, m in enumerate(split_message(msg, 9)))


def decode_all(data: bytes) -> list[Message]:
    """Decode a stream and reassemble fragments (the host endpoint's path, minus auth)."""
    r = FragmentReassembler()
    out: list[Message] = []
    for item in LinkDecoder().feed(data):
        assert isinstance(item, LinkFrame), item
        if isinstance(item.msg, Fragment):
            whole = r.add(item.msg, 0.0)
            if whole is not None:
                assert not isinstance(whole, BadFrame)
                out.append(whole)
        else:
            out.append(item.msg)
    return out


# --- Round trips --------------------------------------------------------------------------


@given(messages)
def test_round_trip_every_message(msg: Message) -> None:
    data = frames_of(msg)
    assert decode_all(data) == [msg]
    assert all(len(f.raw) <= MAX_FRAME_BYTES for f in LinkDecoder().feed(data)
               if isinstance(f, LinkFrame))


@given(messages)
def test_reencoding_a_decoded_frame_gives_the_same_bytes(msg: Message) -> None:
    for frame in LinkDecoder().feed(frames_of(msg, 77)):
        assert isinstance(frame, LinkFrame)
        assert encode(frame.msg, seq=frame.seq) == frame.raw


@given(st.lists(messages, min_size=1, max_size=4), st.data())
def test_random_splits_never_change_the_result(msgs: list[Message], data: st.DataObject) -> None:
    stream = b"".join(frames_of(m, 10 * i + 1) for i, m in enumerate(msgs))
    whole = LinkDecoder().feed(stream)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=12)))
    dec, pieces = LinkDecoder(), []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        pieces += dec.feed(stream[a:b])
    assert pieces == whole
    assert dec.flush() == []


# --- Decoder robustness ---------------------------------------------------------------------


@given(st.binary(max_size=600), st.lists(st.integers(1, 64), max_size=20))
def test_random_bytes_never_raise_and_every_byte_is_accounted(noise: bytes,
                                                              chunks: list[int]) -> None:
    dec = LinkDecoder()
    pos, good = 0, 0
    for n in [*chunks, len(noise)]:
        for item in dec.feed(noise[pos : pos + n]):
            if isinstance(item, LinkFrame):
                good += len(item.raw)
        pos += n
    dec.flush()
    assert dec.stats.bytes_skipped + good == len(noise)


@given(st.lists(st.tuples(st.binary(max_size=40), messages), min_size=1, max_size=5))
def test_frames_are_found_behind_any_garbage(parts: list[tuple[bytes, Message]]) -> None:
    stream = b"".join(junk + frames_of(m, 10 * i + 1) for i, (junk, m) in enumerate(parts))
    dec = LinkDecoder()
    got = dec.feed(stream) + dec.flush()
    r = FragmentReassembler(max_pending=16)
    msgs: list[Message] = []
    for g in got:
        if isinstance(g, LinkFrame):
            if isinstance(g.msg, Fragment):
                whole = r.add(g.msg, 0.0)
                if isinstance(whole, (HostHeartbeat, Command, SetParam, GetParam, UploadBegin,
                                      UploadChunk, UploadCommit, RoverHeartbeat, Telemetry,
                                      RangeBatch, LogEvent, CommandAck, ParamValue, UploadAck,
                                      UploadResult, Unsupported)):
                    msgs.append(whole)
            else:
                msgs.append(g.msg)
    assert msgs == [m for _, m in parts]


@given(messages.filter(lambda m: frame_size(m) <= MAX_FRAME_BYTES), st.data())
def test_any_single_byte_corruption_yields_no_message(msg: Message, data: st.DataObject) -> None:
    frame = bytearray(encode(msg, seq=5))
    i = data.draw(st.integers(0, len(frame) - 1))
    frame[i] ^= data.draw(st.integers(1, 255))
    dec = LinkDecoder()
    got = dec.feed(bytes(frame)) + dec.flush()
    assert not any(isinstance(g, LinkFrame) for g in got)


def test_length_above_the_limit_is_bad_length_at_once() -> None:
    raw = b"\xa5\x4c\x01\x42\x00\x00\x00\x01" + bytes([MAX_PAYLOAD_BYTES + 1])
    got = LinkDecoder().feed(raw)
    assert [(b.reason, b.offset) for b in got if isinstance(b, BadFrame)] == [("bad_length", 0)]


def test_bad_checksum_then_resync_on_the_next_frame() -> None:
    good = encode(UploadCommit(1, 2), seq=3)
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    dec = LinkDecoder()
    got = dec.feed(bytes(bad) + good)
    assert isinstance(got[0], BadFrame) and got[0].reason == "bad_checksum"
    assert isinstance(got[-1], LinkFrame) and got[-1].offset == len(good)
    assert dec.stats.rejected["bad_checksum"] == 1 and dec.stats.frames == 1


def test_unknown_type_and_unknown_version_are_unknown_type() -> None:
    dec = LinkDecoder()
    got = dec.feed(build_frame(0x30, 1, b"") + build_frame(MsgType.UPLOAD_COMMIT, 2,
                                                         bytes(8), version=2))
    assert [(b.reason, b.detail) for b in got if isinstance(b, BadFrame)] == [
        ("unknown_type", "message type 0x30"), ("unknown_type", "protocol version 2")]
    header = parse_header(got[0].raw)
    assert header is not None and (header.msg_type, header.seq, header.length) == (0x30, 1, 0)


def test_parse_header_refuses_anything_but_one_crc_valid_frame() -> None:
    frame = encode(UploadCommit(1, 2), seq=3)
    assert parse_header(frame) is not None
    assert parse_header(frame[:-1]) is None
    assert parse_header(frame + b"\x00") is None
    assert parse_header(b"\x00" + frame[1:]) is None
    assert parse_header(frame[:-1] + bytes([frame[-1] ^ 1])) is None


@pytest.mark.parametrize(("msg_type", "payload", "reason"), [
    (MsgType.COMMAND, struct.pack(">IIBH", 1, 2, 1, 0), "bad_length"),  # 12 B: one short
    (MsgType.COMMAND, struct.pack(">IIBI", 1, 2, 9, 0), "bad_payload"),  # no OperatorCommand 9
    (MsgType.HOST_HEARTBEAT, struct.pack(">HBBBIIB", 1, 1, 0, 8, 0, 0, 0), "bad_payload"),
    (MsgType.COMMAND_ACK, struct.pack(">IBBBBB", 1, 2, 1, 2, 0, 0), "bad_payload"),  # bool 2
    (MsgType.COMMAND_ACK, struct.pack(">IBBBBB", 1, 2, 1, 1, 0, 2) + b"\xff\xfe",
     "bad_payload"),  # text not UTF-8
    (MsgType.COMMAND_ACK, struct.pack(">IBBBBB", 1, 0x41, 0, 1, 0, 0), "bad_payload"),
    (MsgType.COMMAND_ACK, struct.pack(">IBBBBB", 1, 3, 2, 1, 0, 0), "bad_payload"),
    (MsgType.COMMAND_ACK, struct.pack(">IBBBBB", 1, 2, 9, 1, 0, 0), "bad_payload"),
    (MsgType.GET_PARAM, struct.pack(">IIB", 1, 2, 3) + b"a b", "bad_payload"),  # space
    (MsgType.GET_PARAM, struct.pack(">IIB", 1, 2, 0), "bad_payload"),  # empty name
    (MsgType.PARAM_VALUE, struct.pack(">IdB", 1, math.nan, 1) + b"a", "bad_payload"),
    (MsgType.RANGES, struct.pack(">IB", 1, 0), "bad_payload"),
    (MsgType.RANGES, struct.pack(">IB", 1, 3) + bytes(40), "bad_payload"),
    (MsgType.FRAGMENT, struct.pack(">BHBBB", MsgType.LOG_EVENT, 1, 0, 1, 1) + b"x",
     "bad_payload"),  # count 1
    (MsgType.FRAGMENT, struct.pack(">BHBBB", MsgType.FRAGMENT, 1, 0, 2, 1) + b"x",
     "bad_payload"),  # nested
    (MsgType.FRAGMENT, struct.pack(">BHBBB", 0x30, 1, 0, 2, 1) + b"x", "bad_payload"),
    (MsgType.FRAGMENT, struct.pack(">BHBBB", MsgType.LOG_EVENT, 1, 2, 2, 1) + b"x",
     "bad_payload"),  # index >= count
    (MsgType.LOG_EVENT, struct.pack(">IBB", 1, 20, 0) + struct.pack(">H", 1001),
     "bad_payload"),  # text longer than the limit
    (MsgType.UPLOAD_ACK, struct.pack(">IBHH", 1, 3, 0, 0), "bad_payload"),
])
def test_bad_payloads_are_rejected_not_raised(msg_type: int, payload: bytes,
                                              reason: str) -> None:
    dec = LinkDecoder()
    got = dec.feed(build_frame(msg_type, 1, payload))
    assert [b.reason for b in got if isinstance(b, BadFrame)] == [reason]
    with pytest.raises(LinkProtocolError, match=reason):
        decode_payload(msg_type, payload)


def _telemetry_payload_with(offset: int, value: bytes) -> bytes:
    payload = bytearray(encode_payload(TELEMETRY)[1])
    payload[offset : offset + len(value)] = value
    return bytes(payload)


@pytest.mark.parametrize(("offset", "value"), [
    (8, b"\x09"),  # state
    (38, struct.pack(">h", -32768)),  # a correlation of -32768/32767 < -1
    (56, struct.pack(">h", -32768)),  # imu yaw missing
    (56, struct.pack(">h", 18001)),  # imu yaw > 180 deg
    (64, struct.pack(">b", 101)),  # PWM > 100 %
    (26, struct.pack(">H", 0x7E00)),  # std x NaN
    (26, struct.pack(">H", 0xBC00)),  # std x -1
])
def test_telemetry_content_is_checked(offset: int, value: bytes) -> None:
    got = LinkDecoder().feed(build_frame(MsgType.TELEMETRY, 1,
                                         _telemetry_payload_with(offset, value)))
    assert [b.reason for b in got if isinstance(b, BadFrame)] == ["bad_payload"]


def test_longer_payloads_are_accepted_for_forward_compatibility() -> None:
    _, payload = encode_payload(UploadCommit(7, 8))
    got = LinkDecoder().feed(build_frame(MsgType.UPLOAD_COMMIT, 1, payload + b"new field"))
    assert isinstance(got[0], LinkFrame) and got[0].msg == UploadCommit(7, 8)


def test_unknown_reason_code_keeps_the_frame() -> None:
    payload = struct.pack(">IBBBBB", 4, MsgType.COMMAND, OperatorCommand.PAUSE, 0, 99, 0)
    got = LinkDecoder().feed(build_frame(MsgType.COMMAND_ACK, 1, payload))
    assert isinstance(got[0], LinkFrame)
    assert got[0].msg == CommandAck(4, MsgType.COMMAND, OperatorCommand.PAUSE, False,
                                    Reason.UNKNOWN)


def test_flush_reports_a_partial_frame_as_truncated() -> None:
    frame = encode(UploadCommit(1, 2), seq=3)
    dec = LinkDecoder()
    assert dec.feed(b"xx" + frame[:10]) == []
    bad = dec.flush()
    assert [(b.reason, b.offset, b.raw) for b in bad] == [("truncated", 2, frame[:10])]
    assert dec.flush() == []
    assert isinstance(dec.feed(frame)[0], LinkFrame)  # the decoder is usable afterwards


def test_unknown_telemetry_flag_bits_are_kept() -> None:
    payload = _telemetry_payload_with(9, b"\xc3")
    got = LinkDecoder().feed(build_frame(MsgType.TELEMETRY, 1, payload))
    assert isinstance(got[0], LinkFrame)
    assert isinstance(got[0].msg, Telemetry) and int(got[0].msg.flags) == 0xC3
    assert encode_payload(got[0].msg)[1] == payload


# --- Encoding limits ------------------------------------------------------------------------


@pytest.mark.parametrize("msg", [
    Command(2**32, 0, OperatorCommand.START),
    Command(-1, 0, OperatorCommand.START),
    Command(True, 0, OperatorCommand.START),
    Command(1, 0, 1),  # type: ignore[arg-type]  # an int, not an OperatorCommand
    HostHeartbeat(1, 0, 0, 0),  # type: ignore[arg-type]
    SetParam(1, 0, "", 1.0),
    SetParam(1, 0, "x" * 33, 1.0),
    SetParam(1, 0, "bad name", 1.0),
    SetParam(1, 0, "g\u00e9", 1.0),
    SetParam(1, 0, "gain", math.inf),
    CommandAck(1, MsgType.SET_PARAM, None, True, Reason.TIMEOUT),
    CommandAck(1, MsgType.SET_PARAM, None, 1, Reason.OK),  # type: ignore[arg-type]
    CommandAck(1, MsgType.SET_PARAM, None, True, Reason.OK, "x" * 201),
    CommandAck(1, MsgType.SET_PARAM, None, True, Reason.OK, "\ud800"),
    CommandAck(1, MsgType.TELEMETRY, None, True),
    CommandAck(1, MsgType.SET_PARAM, OperatorCommand.PAUSE, True),
    CommandAck(1, MsgType.COMMAND, None, True),
    UploadChunk(1, 0, bytes(MAX_CHUNK_BYTES + 1)),
    RangeBatch(1, ()),
    RangeBatch(1, (RANGE_A,) * 3),
    LogEvent(1, LogLevel.INFO, "", "x" * (MAX_EVENT_TEXT_BYTES + 1)),
    Fragment(MsgType.LOG_EVENT, 1, 2, 2, b"x"),
    Fragment(MsgType.FRAGMENT, 1, 0, 2, b"x"),
    Fragment(0x30, 1, 0, 2, b"x"),
])
def test_unencodable_values_raise_link_protocol_error(msg: Message) -> None:
    with pytest.raises(LinkProtocolError):
        encode_payload(msg)


def _telemetry(**changes: object) -> Telemetry:
    from dataclasses import replace

    return replace(TELEMETRY, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize("changes", [
    {"heading_deg": 180.01}, {"imu_yaw_deg": math.nan}, {"yaw_offset_deg": -200.0},
    {"heading_std_deg": -1.0}, {"left_pwm_pct": 101}, {"x_mm": 2**31},
    {"flags": 3}, {"fix": Fix(0, 0, -1)},
    {"cov": StateCovariance(-1.0, 1.0, 1.0, 1.0)},
    {"cov": StateCovariance(math.nan, 1.0, 1.0, 1.0)},
    {"cov": StateCovariance(1.0, 1.0, 1.0, 1.0, rho_x_y=math.nan)},
])
def test_bad_telemetry_values_raise(changes: dict[str, object]) -> None:
    with pytest.raises(LinkProtocolError):
        encode_payload(_telemetry(**changes))


def test_a_long_message_must_be_split_before_encode() -> None:
    long = LogEvent(1, LogLevel.INFO, "X", "y" * 200)
    with pytest.raises(LinkProtocolError, match="split_message"):
        encode(long, seq=1)
    assert len(split_message(long, 1)) == 4  # 209 payload bytes / 69
    with pytest.raises(LinkProtocolError):
        split_message(long, 70000)
    with pytest.raises(LinkProtocolError):
        build_frame(MsgType.UPLOAD_COMMIT, 2**32, bytes(8))
    with pytest.raises(LinkProtocolError):
        build_frame(MsgType.UPLOAD_COMMIT, 1, bytes(8), lambda b: b"short")


def test_measurements_saturate_instead_of_raising() -> None:
    from dataclasses import replace

    big = replace(RANGE_A, age_ms=70000, prm_mm=70000, cre_err_mm=-5, predicted_mm=70000,
                  innovation_mm=-40000)
    (got,) = decode_all(frames_of(RangeBatch(1, (big,))))
    assert isinstance(got, RangeBatch)
    r = got.ranges[0]
    assert (r.age_ms, r.prm_mm, r.cre_err_mm, r.predicted_mm, r.innovation_mm) == (
        65535, 65535, 0, 65534, -32767)
    t = _telemetry(heading_std_deg=1e9, fix=Fix(1, 2, 10**6),
                   cov=StateCovariance(1e6, 2.0, 3.0, 4.0, rho_x_y=1.5))
    (tel,) = decode_all(frames_of(t))
    assert isinstance(tel, Telemetry) and tel.fix is not None
    assert (tel.heading_std_deg, tel.fix.age_ms, tel.cov.std_x_mm, tel.cov.rho_x_y) == (
        655.34, 65534, math.inf, 1.0)
    hb = RoverHeartbeat(1, RunState.IDLE, 0, 0, 0, 0, auth_failures=10**6)
    (got_hb,) = decode_all(frames_of(hb))
    assert isinstance(got_hb, RoverHeartbeat) and got_hb.auth_failures == 0xFFFF


# --- Sizes ----------------------------------------------------------------------------------

LONGEST: list[tuple[Message, int]] = [
    (HostHeartbeat(1, RunState.IDLE, 0, 0, "v" * 16), 49),
    (RoverHeartbeat(1, RunState.IDLE, 0, 0, 0, 0, 0, "v" * 16), 63),
    (Command(1, 0, OperatorCommand.START, 1), 32),
    (SetParam(1, 0, "n" * 32, 1.0), 68),
    (GetParam(1, 0, "n" * 32), 60),
    (UploadBegin(1, 0, 0, 0, 0, 0), 38),
    (UploadChunk(1, 0, bytes(MAX_CHUNK_BYTES)), 94),
    (UploadChunk(1, 0, bytes(64)), 90),
    (UploadCommit(1, 0), 27),
    (TELEMETRY, 85),
    (RangeBatch(1, (RANGE_A,)), 57),
    (RangeBatch(1, (RANGE_A, RANGE_A)), 90),
    (LogEvent(1, LogLevel.INFO, "c" * 16, ""), 43),
    (CommandAck(1, MsgType.COMMAND, OperatorCommand.ESTOP, True), 28),
    (ParamValue(1, "n" * 32, 1.0), 64),
    (UploadAck(1, UploadStage.BEGIN), 28),
    (UploadResult(1, 1, True), 30),
    (Unsupported(1, 1, 1), 25),
]


@pytest.mark.parametrize(("msg", "size"), LONGEST, ids=[type(m).__name__ for m, _ in LONGEST])
def test_frame_sizes_match_the_spec_and_fit_one_packet(msg: Message, size: int) -> None:
    assert frame_size(msg) == size <= MAX_FRAME_BYTES  # docs/link-protocol.md §4 table


@given(messages)
def test_every_encoded_frame_fits_one_xbee_packet(msg: Message) -> None:
    for part in split_message(msg, 1):
        assert OVERHEAD_BYTES + len(encode_payload(part)[1]) <= MAX_FRAME_BYTES


def test_the_longest_event_needs_sixteen_fragments_at_most() -> None:
    ev = LogEvent(1, LogLevel.INFO, "c" * 16, "\u20ac" * 333)  # 999 UTF-8 bytes
    parts = split_message(ev, 1)
    assert 2 <= len(parts) <= 16
    assert decode_all(b"".join(encode(p, seq=i + 1) for i, p in enumerate(parts))) == [ev]


# --- Covariance -------------------------------------------------------------------------------


def test_covariance_rebuilds_a_symmetric_matrix_at_wire_precision() -> None:
    sx, sy, svx, svy = 0.0123, 0.0456, 0.2, 0.15  # m, m/s
    rho = [[1, 0.3, -0.5, 0.1], [0.3, 1, 0.2, -0.7], [-0.5, 0.2, 1, 0.05], [0.1, -0.7, 0.05, 1]]
    s = [sx, sy, svx, svy]
    cov = [[rho[i][j] * s[i] * s[j] for j in range(4)] for i in range(4)]
    packed = StateCovariance.from_matrix_m(cov)
    (tel,) = decode_all(frames_of(_telemetry(cov=packed)))
    assert isinstance(tel, Telemetry) and tel.cov == packed
    back = packed.to_matrix_m()
    for i in range(4):
        for j in range(4):
            assert back[i][j] == back[j][i]
            assert back[i][j] == pytest.approx(cov[i][j], rel=2e-3, abs=1e-12)
    assert math.sqrt(back[0][0]) == pytest.approx(sx, abs=sx * 2**-11)  # half: 2^-11 relative


def test_covariance_edge_cases() -> None:
    zero = StateCovariance.from_matrix_m([[0.0] * 4 for _ in range(4)])
    assert zero == StateCovariance(0.0, 0.0, 0.0, 0.0)
    huge = StateCovariance.from_matrix_m([[1e6 if i == j else 0.0 for j in range(4)]
                                          for i in range(4)])
    assert huge.std_x_mm == math.inf
    over = StateCovariance.from_matrix_m([[1.0, 1.0000001, 0, 0], [1.0000001, 1.0, 0, 0],
                                          [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
    assert over.rho_x_y == 1.0
    with pytest.raises(LinkProtocolError):
        StateCovariance.from_matrix_m([[1.0] * 3] * 3)
    with pytest.raises(LinkProtocolError):
        StateCovariance.from_matrix_m([[-1.0 if i == j else 0.0 for j in range(4)]
                                       for i in range(4)])
    with pytest.raises(LinkProtocolError):
        StateCovariance.from_matrix_m([[1.0, math.nan, 0, 0], [0, 1.0, 0, 0],
                                       [0, 0, 1.0, 0], [0, 0, 0, 1.0]])


# --- Fragments --------------------------------------------------------------------------------

LONG = LogEvent(5, LogLevel.INFO, "C", "z" * 300)


def test_short_messages_are_not_fragmented() -> None:
    assert split_message(UploadCommit(1, 2), 1) == [UploadCommit(1, 2)]


def test_reassembly_tolerates_duplicates_and_order() -> None:
    parts = split_message(LONG, 3)
    assert all(isinstance(p, Fragment) for p in parts)
    r = FragmentReassembler()
    results = [r.add(p, 0.0) for p in reversed(parts)]  # type: ignore[arg-type]
    assert results[:-1] == [None] * (len(parts) - 1) and results[-1] == LONG
    assert r.pending == 0
    assert r.add(parts[0], 0.0) is None  # type: ignore[arg-type]  # a late duplicate
    assert r.pending == 1


def test_reassembly_expires_and_evicts() -> None:
    a, b = split_message(LONG, 1), split_message(LONG, 2)
    r = FragmentReassembler(max_pending=1, timeout_s=5.0)
    assert r.add(a[0], 0.0) is None  # type: ignore[arg-type]
    assert r.add(b[0], 1.0) is None  # type: ignore[arg-type]  # evicts message 1
    assert r.dropped == 1 and r.pending == 1
    assert r.expire(6.5) == 1 and r.dropped == 2 and r.pending == 0
    assert r.add(a[0], 10.0) is None  # type: ignore[arg-type]
    assert r.add(b[1], 16.0) is None  # type: ignore[arg-type]  # the first one expired here
    assert r.dropped == 3


def test_a_reused_message_id_with_another_shape_restarts() -> None:
    r = FragmentReassembler()
    assert r.add(Fragment(MsgType.LOG_EVENT, 1, 0, 3, b"a"), 0.0) is None
    assert r.add(Fragment(MsgType.COMMAND_ACK, 1, 0, 2, b"b"), 0.0) is None
    assert r.dropped == 1


def test_a_reassembled_payload_that_does_not_decode_is_a_bad_frame() -> None:
    r = FragmentReassembler()
    assert r.add(Fragment(MsgType.COMMAND_ACK, 1, 0, 2, b"\x00"), 0.0) is None
    bad = r.add(Fragment(MsgType.COMMAND_ACK, 1, 1, 2, b"\x00"), 0.0)
    assert isinstance(bad, BadFrame) and bad.reason == "bad_length" and bad.offset == -1


def test_plan_id_is_the_crc32_of_the_plan() -> None:
    assert plan_id_of(b"123456789") == 0xCBF43926  # the CRC-32 check value
    assert plan_id_of(b"") == 0


def test_golden_table_is_importable_here() -> None:
    assert "telemetry" in GOLDEN_HEX


def _from_matrix_reference(cov: list[list[float]]) -> StateCovariance:
    """The plain definition: every std to an IEEE half in mm (+inf when too large), every
    correlation clipped to [-1, 1] and rounded to 1/32767; 0 for a zero-variance axis."""
    std = [math.sqrt(cov[i][i]) for i in range(4)]

    def half(v: float) -> float:
        try:
            out: float = struct.unpack(">e", struct.pack(">e", v))[0]
        except OverflowError:
            out = math.inf
        return out

    def rho(i: int, j: int) -> float:
        if std[i] == 0.0 or std[j] == 0.0:
            return 0.0
        return round(max(-1.0, min(1.0, cov[i][j] / (std[i] * std[j]))) * 32767) / 32767

    return StateCovariance(*(half(s * 1000.0) for s in std),
                           *(rho(i, j) for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3),
                                                    (2, 3))))


_STD_M = st.one_of(st.floats(0.0, 80.0), st.sampled_from([65.504, 65.51, 65.5199, 65.52, 70.0]))


@given(st.lists(_STD_M, min_size=4, max_size=4),
       st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=6))
def test_covariance_from_a_matrix_is_the_plain_definition(stds: list[float],
                                                          rhos: list[float]) -> None:
    # stds up to 80 m: past the largest half (65504 mm), and around where it rounds to inf
    r = iter(rhos)
    corr = [[1.0] * 4 for _ in range(4)]
    for i in range(4):
        for j in range(i + 1, 4):
            corr[i][j] = corr[j][i] = next(r)
    cov = [[corr[i][j] * stds[i] * stds[j] for j in range(4)] for i in range(4)]
    assert StateCovariance.from_matrix_m(cov) == _from_matrix_reference(cov)
    assert StateCovariance.from_matrix_m(np.array(cov)) == _from_matrix_reference(cov)
