"""P410 RCM codec: golden vectors, every message both ways, the stream decoder contract.

Golden vectors come from protocols.md §1.8 (thesis and vendor captures, re-checked with
``binascii.crc_hqx``). Each is encoded, decoded whole, byte by byte and inside junk.
"""

from __future__ import annotations

import binascii
import dataclasses
import typing

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import LinkProtocolError
from rover_tui.link import rcm
from rover_tui.link.framing import BadFrame


def h(text: str) -> bytes:
    return bytes.fromhex(text.replace(" ", ""))


THESIS_RANGE_INFO = rcm.RangeInfo(
    msg_id=1, responder_id=106, range_status=0, antenna_mode=0, stopwatch_ms=20,
    prm_mm=2345, cre_mm=2400, fre_mm=2350, prm_err_mm=25, cre_err_mm=300, fre_err_mm=40,
    frv_mm_s=-120, frv_err_mm_s=50, measurement_type=5, req_led_flags=8, resp_led_flags=8,
    noise=250, vpeak=12000, coarse_tof_bins=5000, timestamp_ms=123456,
)  # fmt: skip

CASES: list[tuple[rcm.RcmMessage, bytes]] = [
    # §1.8.1 thesis RANGE_REQUEST: msgId 1 to node 0x6A, antenna A, no data
    (rcm.RangeRequest(msg_id=1, responder_id=0x6A), h("a5a5000c000300010000006a00000000ccab")),
    # §1.8.2 thesis RANGE_CONFIRM
    (rcm.RangeConfirm(msg_id=1, status=0), h("A5 A5 00 08 01 03 00 01 00 00 00 00 35 00")),
    # §1.8.3 vendor GET_CONFIG_REQUEST / _CONFIRM (node 0x12, PII 7, timestamp 0x893CC, all
    # else 0; the vendor document gives the CRC 35 15)
    (rcm.GetConfigRequest(msg_id=1), h("A5 A5 00 04 00 02 00 01 7E 41")),
    (
        rcm.GetConfigConfirm(1, rcm.RcmConfig(node_id=0x12, pii=7, tx_gain=0), 0x000893CC, 0),
        h(
            "a5a5 0020 0102 0001 00000012 0007 00 00 00000000 00000000 0000 00 00"
            " 000893cc 00000000 3515"
        ),
    ),
    # §1.8.4 RANGE_INFO
    (
        THESIS_RANGE_INFO,
        h(
            "A5 A5 00 34 02 01 00 01 00 00 00 6A 00 00 00 14 00 00 09 29 00 00 09 60 00 00 09 2E"
            " 00 19 01 2C 00 28 FF 88 00 32 05 00 00 08 00 08 00 FA 2E E0 00 00 13 88 00 01 E2 40"
            " C7 CD"
        ),
    ),
    # §1.8.5 DATA_INFO
    (
        rcm.DataInfo(
            msg_id=7,
            source_id=101,
            noise=240,
            vpeak=11000,
            timestamp_ms=98765,
            antenna_id=0,
            data=h("DEADBEEF"),
        ),
        h(
            "A5 A5 00 18 02 02 00 07 00 00 00 65 00 F0 2A F8 00 01 81 CD 00 00 00 04 DE AD BE EF"
            " E8 D8"
        ),
    ),
    # §1.8.6 SET_CONFIG_REQUEST: msgId 2, node 106, PII 7, gain 63, rest 0
    (
        rcm.SetConfigRequest(msg_id=2, config=rcm.RcmConfig(node_id=106, pii=7, tx_gain=63)),
        h(
            "A5 A5 00 18 00 01 00 02 00 00 00 6A 00 07 00 00 00 00 00 00 00 00 00 00 00 00 3F 00"
            " 51 28"
        ),
    ),
]
CASE_IDS = [type(m).__name__ for m, _ in CASES]


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_encode(msg: rcm.RcmMessage, frame: bytes) -> None:
    assert rcm.encode(msg) == frame


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_decode_whole_and_pure(msg: rcm.RcmMessage, frame: bytes) -> None:
    decoder = rcm.RcmDecoder()
    assert decoder.feed(frame) == [msg]
    assert decoder.flush() == []
    assert rcm.decode_frame(frame) == msg
    assert rcm.decode_payload(frame[4:-2]) == msg  # the UDP form: no prefix, no CRC


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_decode_byte_by_byte(msg: rcm.RcmMessage, frame: bytes) -> None:
    decoder = rcm.RcmDecoder()
    out: list[rcm.RcmMessage | BadFrame] = []
    for k in range(len(frame)):
        out += decoder.feed(frame[k : k + 1])
    assert out == [msg]


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_decode_inside_junk(msg: rcm.RcmMessage, frame: bytes) -> None:
    junk_before, junk_after = b"\x00\xa5\x13\x37\xff", b"\xa5\x01\x02"
    decoder = rcm.RcmDecoder()
    out = decoder.feed(junk_before + frame + junk_after)
    messages = [item for item in out if not isinstance(item, BadFrame)]
    assert messages == [msg]
    assert decoder.stats.frames == 1
    # The trailing "A5 01 02" cannot start a frame (A5 A5 is the sync): nothing pending.
    assert decoder.flush() == []


# --- every message type, both directions -------------------------------------------------

EXAMPLES: list[rcm.RcmMessage] = [
    rcm.SetConfigRequest(9, rcm.RcmConfig(0xFFFF_FFFE, 10, 0x83, 10, -2**31, 2**31 - 1, 0x3FF,
                                          0, 3)),
    rcm.SetConfigConfirm(9, 5),
    rcm.GetConfigRequest(0xFFFF),
    rcm.GetConfigConfirm(0, rcm.RcmConfig(100, 4, 1, 6, 16500, -3, 0x10, 63, 0xAA), 2**32 - 1, 1),
    rcm.RangeRequest(0xFFFF, 0xFFFF_FFFF, rcm.AntennaMode.DEFAULT, bytes(range(256)) * 3, 7),
    rcm.RangeConfirm(3, 0x8000_0012),
    rcm.ChannelizedRangeRequest(4, 101, 10, rcm.AntennaMode.TX_B_RX_A, b"\x01"),
    rcm.ChannelizedRangeConfirm(4, 0),
    rcm.SendDataRequest(5, rcm.AntennaMode.B, b"x" * rcm.MAX_DATA_BYTES, 1),
    rcm.SendDataConfirm(5, 8),
    rcm.SetResponseDataRequest(6, b"pong", 0xBEEF),
    rcm.SetResponseDataConfirm(6, 0),
    dataclasses.replace(THESIS_RANGE_INFO, frv_mm_s=-32768, coarse_tof_bins=-5, reserved=0x5A),
    rcm.DataInfo(7, 2**32 - 1, 0, 0xFFFF, 0, 1, b"", 3),
    rcm.GetStatusInfoRequest(8),
    rcm.GetStatusInfoConfirm(5, 3, 1, 42, 2, 0, 7, 1, 15, 6, 30, 100123, 4, 0, 2, 1, -40,
                             b"RCM 3.1 P410", 0),
    rcm.InvalidMessageConfirm(9, 0x0099, 12, rcm.ConfirmStatus.WRONG_MESSAGE_SIZE),
    rcm.ReadyInfo(0),
]  # fmt: skip


def test_examples_cover_every_message_type() -> None:
    assert {type(m) for m in EXAMPLES} == set(typing.get_args(rcm.RcmMessage))


@pytest.mark.parametrize("msg", EXAMPLES, ids=[type(m).__name__ for m in EXAMPLES])
def test_round_trip_every_type(msg: rcm.RcmMessage) -> None:
    frame = rcm.encode(msg)
    assert rcm.decode_frame(frame) == msg
    assert rcm.RcmDecoder().feed(frame) == [msg]
    assert rcm.encode(rcm.decode_frame(frame)) == frame  # type: ignore[arg-type]


def test_status_info_text_helpers() -> None:
    msg = EXAMPLES[15]
    assert isinstance(msg, rcm.GetStatusInfoConfirm)
    assert msg.package_version_text == "RCM 3.1 P410"
    assert msg.temperature_c == -10.0


def test_largest_data_frame_fits_the_length_bound() -> None:
    msg = rcm.DataInfo(1, 2, 3, 4, 5, 0, bytes(rcm.MAX_DATA_BYTES))
    frame = rcm.encode(msg)
    assert len(frame) == 4 + 20 + rcm.MAX_DATA_BYTES + 2
    assert rcm.decode_frame(frame) == msg


# --- hypothesis: any valid message round-trips --------------------------------------------

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFF_FFFF)
i32 = st.integers(-(2**31), 2**31 - 1)
data = st.binary(max_size=40)
request_antenna = st.sampled_from(sorted(rcm._REQUEST_ANTENNA_MODES))
configs = st.builds(
    rcm.RcmConfig,
    node_id=st.integers(1, 2**32 - 2),
    pii=st.integers(4, 10),
    antenna_mode=st.sampled_from(sorted(rcm._CONFIG_ANTENNA_MODES)),
    code_channel=st.integers(0, 10),
    antenna_delay_a_ps=i32,
    antenna_delay_b_ps=i32,
    flags=u16,
    tx_gain=st.integers(0, 63),
    persist=st.integers(0, 3),
)
status_confirms = [
    rcm.SetConfigConfirm,
    rcm.RangeConfirm,
    rcm.ChannelizedRangeConfirm,
    rcm.SendDataConfirm,
    rcm.SetResponseDataConfirm,
]
messages: st.SearchStrategy[rcm.RcmMessage] = st.one_of(
    st.builds(rcm.SetConfigRequest, u16, configs),
    *(st.builds(cls, u16, u32) for cls in status_confirms),
    st.builds(rcm.GetConfigRequest, u16),
    st.builds(rcm.GetConfigConfirm, u16, configs, u32, u32),
    st.builds(rcm.RangeRequest, u16, u32, request_antenna, data, u8),
    st.builds(rcm.ChannelizedRangeRequest, u16, u32, st.integers(0, 10), request_antenna, data),
    st.builds(rcm.SendDataRequest, u16, request_antenna, data, u8),
    st.builds(rcm.SetResponseDataRequest, u16, data, u16),
    st.builds(
        rcm.RangeInfo, u16, u32, u8, u8, u16, u32, u32, u32, u16, u16, u16,
        st.integers(-0x8000, 0x7FFF), u16, u8, u16, u16, u16, u16, i32, u32, u8,
    ),
    st.builds(rcm.DataInfo, u16, u32, u16, u16, u32, u8, data, u8),
    st.builds(rcm.GetStatusInfoRequest, u16),
    st.builds(
        rcm.GetStatusInfoConfirm, u16, u8, u8, u16, u8, u8, u16, u8, u8, u8, u8, u32,
        u8, u8, u8, u8, i32,
        # a NUL-free string: the decoder strips the char[32] padding
        st.binary(max_size=32).map(lambda b: b.replace(b"\0", b"")), u32,
    ),
    st.builds(rcm.InvalidMessageConfirm, u16, u16, u16, u32),
    st.builds(rcm.ReadyInfo, u16),
)  # fmt: skip


@given(messages)
def test_any_message_round_trips(msg: rcm.RcmMessage) -> None:
    frame = rcm.encode(msg)
    assert rcm.decode_frame(frame) == msg


# --- hypothesis: streams ------------------------------------------------------------------

# Garbage between frames contains no 0xA5. A sync in the garbage starts a false candidate:
# mid-stream that is harmless (rejected, and the hunt resumes one byte later, so the real
# frame behind it is still found), but it adds a BadFrame to the output, and a false
# candidate whose length runs past the end of the stream is still pending at flush(), which
# can only report it as truncated, real frames inside it included. So "decodes to exactly
# the valid frames" holds for sync-free garbage; arbitrary garbage is covered below by
# chunking invariance, never raising and the byte accounting.
clean_garbage = st.binary(max_size=24).map(lambda b: b.replace(b"\xa5", b""))


def _feed_split(decoder: rcm.RcmDecoder, stream: bytes, cuts: list[int]) -> list[object]:
    out: list[object] = []
    last = 0
    for cut in sorted(cuts) + [len(stream)]:
        out += decoder.feed(stream[last:cut])
        last = cut
    return out + list(decoder.flush())


@given(
    st.lists(st.tuples(clean_garbage, messages), max_size=6),
    clean_garbage,
    st.lists(st.integers(0, 2000), max_size=8),
)
def test_stream_with_clean_garbage_decodes_to_exactly_the_frames(
    pieces: list[tuple[bytes, rcm.RcmMessage]], tail: bytes, cuts: list[int]
) -> None:
    stream = b"".join(garbage + rcm.encode(msg) for garbage, msg in pieces) + tail
    decoder = rcm.RcmDecoder()
    out = _feed_split(decoder, stream, [c % (len(stream) + 1) for c in cuts])
    assert out == [msg for _, msg in pieces]
    assert decoder.stats.frames == len(pieces)
    assert sum(decoder.stats.rejected.values()) == 0
    assert decoder.stats.bytes_skipped == sum(len(g) for g, _ in pieces) + len(tail)


def _flip(frame: bytes, k: int) -> bytes:
    k %= len(frame)
    return frame[:k] + bytes((frame[k] ^ 0x5A,)) + frame[k + 1 :]


# Streams that hit every path: noise, sync bytes, good frames, frames with a flipped byte
# (checksum, length or type errors) and frames cut short.
nasty_parts = st.one_of(
    st.binary(max_size=30),
    st.sampled_from((b"\xa5\xa5", b"\xa5")),
    messages.map(rcm.encode),
    st.builds(_flip, messages.map(rcm.encode), st.integers(0, 10**4)),
    st.builds(lambda f, k: f[: k % len(f)], messages.map(rcm.encode), st.integers(0, 10**4)),
)


@given(st.lists(nasty_parts, max_size=10), st.lists(st.integers(0, 4000), max_size=10))
def test_chunking_never_changes_the_output(parts: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(parts)
    whole = rcm.RcmDecoder()
    expected = whole.feed(stream) + list(whole.flush())
    split = rcm.RcmDecoder()
    assert _feed_split(split, stream, [c % (len(stream) + 1) for c in cuts]) == expected
    assert split.stats == whole.stats


def _check_accounting(stream: bytes, cuts: list[int]) -> None:
    decoder = rcm.RcmDecoder()
    out = _feed_split(decoder, stream, [c % (len(stream) + 1) for c in cuts])
    good = [item for item in out if not isinstance(item, BadFrame)]
    bad = [item for item in out if isinstance(item, BadFrame)]
    assert decoder.stats.frames == len(good)
    assert sum(decoder.stats.rejected.values()) == len(bad)
    good_bytes = sum(len(rcm.encode(m)) for m in good)  # type: ignore[arg-type]
    assert good_bytes + decoder.stats.bytes_skipped == len(stream)
    for frame in bad:
        assert isinstance(frame, BadFrame)
        assert stream[frame.offset : frame.offset + len(frame.raw)] == frame.raw


@given(st.binary(max_size=600), st.lists(st.integers(0, 600), max_size=6))
def test_random_bytes_never_raise_and_every_byte_is_accounted(
    stream: bytes, cuts: list[int]
) -> None:
    _check_accounting(stream, cuts)


@given(st.lists(nasty_parts, max_size=10), st.lists(st.integers(0, 4000), max_size=6))
def test_damaged_streams_account_for_every_byte(parts: list[bytes], cuts: list[int]) -> None:
    _check_accounting(b"".join(parts), cuts)


# --- rejection reasons --------------------------------------------------------------------


def _one_bad(stream: bytes) -> tuple[rcm.RcmDecoder, list[rcm.RcmMessage | BadFrame]]:
    decoder = rcm.RcmDecoder()
    return decoder, decoder.feed(stream) + list(decoder.flush())


def _frame_of(payload: bytes) -> bytes:
    """A well-formed frame (right length field and CRC) around any payload."""
    crc = binascii.crc_hqx(payload, 0)
    return b"\xa5\xa5" + len(payload).to_bytes(2, "big") + payload + crc.to_bytes(2, "big")


def test_bad_checksum_is_reported_at_its_offset_and_the_next_frame_survives() -> None:
    good = rcm.encode(THESIS_RANGE_INFO)
    corrupt = bytearray(good)
    corrupt[20] ^= 0x40  # a PRM byte
    decoder, out = _one_bad(b"\x00" * 5 + bytes(corrupt) + good)
    assert isinstance(out[0], BadFrame)
    assert (out[0].reason, out[0].offset, out[0].raw) == ("bad_checksum", 5, bytes(corrupt))
    assert out[1:] == [THESIS_RANGE_INFO]
    assert decoder.stats.rejected == {"bad_checksum": 1}
    assert decoder.stats.bytes_skipped == 5 + len(corrupt)
    assert rcm.decode_frame(bytes(corrupt)).reason == "bad_checksum"  # type: ignore[union-attr]


def test_huge_length_field_is_bad_length_at_once() -> None:
    decoder = rcm.RcmDecoder()
    header = b"\xa5\xa5\x7f\xff"  # 32767 bytes: a false sync, not a frame to wait for
    out = decoder.feed(header)
    assert out == [BadFrame("bad_length", 0, header, out[0].detail)]  # type: ignore[union-attr]
    too_long = rcm.MAX_PAYLOAD_BYTES + 1
    out = decoder.feed(b"\xa5\xa5" + too_long.to_bytes(2, "big"))
    assert [b.reason for b in out] == ["bad_length"]  # type: ignore[union-attr]
    assert decoder.feed(b"\xa5\xa5\x00\x03")[0].reason == "bad_length"  # type: ignore[union-attr]


@pytest.mark.parametrize(
    "payload",
    [
        rcm.encode_payload(THESIS_RANGE_INFO)[:-1],  # RANGE_INFO must be 52 bytes
        rcm.encode_payload(THESIS_RANGE_INFO) + b"\x00",
        rcm.encode_payload(rcm.ReadyInfo(1)) + b"\x00\x00",
        h("0003 0001 0000006a 00 00 0005 0102"),  # dataSize 5, but 2 data bytes
        h("0003 0001 0000006a 00 00 0001 0102"),  # dataSize 1, but 2 data bytes
        h("0202 0007 00000065 00f0 2af8 000181cd 00 00 03e9") + bytes(1001),  # dataSize 1001
        h("0003 0001 0000"),  # shorter than the 12-byte header
    ],
    ids=["ri_short", "ri_long", "ready_long", "size_big", "size_small", "data_1001", "short"],
)
def test_known_type_with_wrong_size_is_bad_length(payload: bytes) -> None:
    decoder, out = _one_bad(_frame_of(payload))
    assert [b.reason for b in out] == ["bad_length"]  # type: ignore[union-attr]
    assert decoder.stats.rejected == {"bad_length": 1}


def test_unknown_type_keeps_the_raw_frame() -> None:
    frame = _frame_of(h("0203 0001 00000065") + bytes(24))  # a SCAN_INFO: not decoded
    decoder, out = _one_bad(frame)
    assert len(out) == 1 and isinstance(out[0], BadFrame)
    assert (out[0].reason, out[0].raw) == ("unknown_type", frame)
    assert "SCAN_INFO" in out[0].detail
    assert decoder.stats.rejected == {"unknown_type": 1}


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (h("0003 0001 0000006a 07 00 0000"), "antenna_mode"),  # antenna mode 7
        (rcm.encode_payload(rcm.SetConfigRequest(1, rcm.RcmConfig(5)))[:-2] + b"\x40\x00",
         "tx_gain"),
        (h("0001 0001 00000000 0007 00 00 00000000 00000000 0000 3f 00"), "node_id"),
        (h("0001 0001 00000005 0003 00 00 00000000 00000000 0000 3f 00"), "pii"),
        (h("0001 0001 00000005 0007 00 00 00000000 00000000 0000 3f 04"), "persist"),
        (h("0006 0001 00000005 00 0b 0000"), "code_channel"),
    ],
)  # fmt: skip
def test_invalid_value_with_good_crc_is_bad_payload(payload: bytes, field: str) -> None:
    decoder, out = _one_bad(_frame_of(payload))
    assert len(out) == 1 and isinstance(out[0], BadFrame)
    assert out[0].reason == "bad_payload"
    assert field in out[0].detail
    assert decoder.stats.rejected == {"bad_payload": 1}


def test_flush_reports_a_pending_frame_as_truncated() -> None:
    frame = rcm.encode(THESIS_RANGE_INFO)
    decoder = rcm.RcmDecoder()
    assert decoder.feed(b"\x01\x02" + frame[:30]) == []
    (bad,) = decoder.flush()
    assert (bad.reason, bad.offset, bad.raw) == ("truncated", 2, frame[:30])
    assert decoder.stats.rejected == {"truncated": 1}
    assert decoder.flush() == []  # nothing left; the decoder carries on after a flush
    assert decoder.feed(frame) == [THESIS_RANGE_INFO]
    assert rcm.decode_frame(frame[:30]).reason == "truncated"  # type: ignore[union-attr]


def test_lone_trailing_sync_byte_is_not_a_frame() -> None:
    decoder = rcm.RcmDecoder()
    assert decoder.feed(b"\x00\xa5") == []
    assert decoder.flush() == []
    assert decoder.stats.bytes_skipped == 2


def test_false_sync_with_plausible_length_does_not_hide_the_next_frame() -> None:
    good = rcm.encode(rcm.RangeConfirm(1))
    decoder = rcm.RcmDecoder()
    out = decoder.feed(b"\xa5\xa5\x00\x08" + good + bytes(10))
    assert [type(item).__name__ for item in out] == ["BadFrame", "RangeConfirm"]
    assert out[0].reason == "bad_checksum"  # type: ignore[union-attr]


def test_decode_frame_rejects_trailing_bytes_and_missing_sync() -> None:
    frame = rcm.encode(rcm.ReadyInfo(1))
    assert rcm.decode_frame(frame + b"\x00").reason == "bad_length"  # type: ignore[union-attr]
    assert rcm.decode_frame(b"\x00" + frame).reason == "bad_payload"  # type: ignore[union-attr]
    assert rcm.decode_payload(b"\x02").reason == "bad_length"  # type: ignore[union-attr]


# --- encoding refuses values that do not fit, naming the field ---------------------------


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        (rcm.RangeRequest(70000, 1), "msg_id"),
        (rcm.RangeRequest(1, -1), "responder_id"),
        (rcm.RangeRequest(1, 1, antenna_mode=7), "antenna_mode"),
        (rcm.RangeRequest(1, 1, data=bytes(1001)), "data"),
        (rcm.RangeRequest(1, 1, data="text"), "data"),  # type: ignore[arg-type]
        (rcm.RangeConfirm(1, 1.5), "status"),  # type: ignore[arg-type]
        (rcm.SetConfigRequest(1, rcm.RcmConfig(106, tx_gain=64)), "tx_gain"),
        (rcm.SetConfigRequest(1, rcm.RcmConfig(0)), "node_id"),
        (rcm.SetConfigRequest(1, rcm.RcmConfig(106, pii=3)), "pii"),
        (rcm.SetConfigRequest(1, rcm.RcmConfig(106, persist=4)), "persist"),
        (rcm.SetConfigRequest(1, rcm.RcmConfig(106, antenna_mode=4)), "antenna_mode"),
        (rcm.SetConfigRequest(1, rcm.RcmConfig(106, antenna_delay_a_ps=2**31)),
         "antenna_delay_a_ps"),
        (rcm.SetConfigRequest(1, "config"), "config"),  # type: ignore[arg-type]
        (rcm.ChannelizedRangeRequest(1, 1, code_channel=11), "code_channel"),
        (dataclasses.replace(THESIS_RANGE_INFO, frv_mm_s=40000), "frv_mm_s"),
        (dataclasses.replace(THESIS_RANGE_INFO, coarse_tof_bins=2**31), "coarse_tof_bins"),
        (dataclasses.replace(THESIS_RANGE_INFO, range_status=True), "range_status"),
        (dataclasses.replace(EXAMPLES[15], package_version=bytes(33)), "package_version"),
    ],
)  # fmt: skip
def test_encode_rejects_out_of_range_fields_by_name(msg: rcm.RcmMessage, field: str) -> None:
    with pytest.raises(LinkProtocolError, match=field):
        rcm.encode(msg)


def test_encode_rejects_foreign_objects() -> None:
    with pytest.raises(LinkProtocolError, match="not an RCM message"):
        rcm.encode(object())  # type: ignore[arg-type]


# --- helpers ------------------------------------------------------------------------------


def test_crc_is_xmodem() -> None:
    assert rcm.crc16(b"123456789") == 0x31C3  # the CRC-16/XMODEM check value (§1.1)


@pytest.mark.parametrize(
    ("status", "words"),
    [
        (0, "success"),
        (1, "timeout"),
        (2, "requester LED failure"),
        (4, "responder LED failure"),
        (6, "requester LED failure, responder LED failure"),
        (3, "virtual carrier sense: radio or channel busy"),
        (5, "requester RX weak signal (>10 dB SNR mismatch)"),
        (9, "co-channel interference"),
        (11, "LOS/NLOS mismatch between the two legs"),
        (32, "range out of bounds"),
        (64, "CRE-only update (no PRM)"),
        (2 | 32 | 64, "requester LED failure, range out of bounds, CRE-only update (no PRM)"),
        (13, "unknown code 13"),
        (0x80, "unknown bits 0x80"),
    ],
)
def test_describe_range_status(status: int, words: str) -> None:
    assert rcm.describe_range_status(status) == words


def test_led_flags_and_measurement_type() -> None:
    assert rcm.led_flag_names(0) == ()
    assert rcm.led_flag_names(rcm.LedFlags.LOS | rcm.LedFlags.SNR_LOW) == ("SNR too low", "LOS")
    assert rcm.led_flag_names(0x11 | 0x40) == ("saturated", "NLOS", "bit 0x40")
    assert [int(f) for f in rcm.LedFlags] == [0x01, 0x02, 0x04, 0x08, 0x10]
    assert (rcm.MeasurementType.PRM, rcm.MeasurementType.CRE, rcm.MeasurementType.FRE) == (1, 2, 4)
    assert THESIS_RANGE_INFO.measurement_type == rcm.MeasurementType.PRM | rcm.MeasurementType.FRE


def test_describe_confirm_status() -> None:
    assert rcm.describe_confirm_status(0) == "success"
    assert rcm.describe_confirm_status(5) == "wrong message size"
    assert rcm.describe_confirm_status(0x8000_0012) == "internal error 0x12"
    assert rcm.describe_confirm_status(99) == "unknown status 99"


# --- the thesis's own RANGE_INFO snapshot (doubtful vector) ------------------------------

# "Analysis of packet RCM_SEND_RANGE_INFO": fields as printed, coarse TOF "0x0031D0" read
# as the i32 0x000031D0, suffix 0xAE29. The printed fields give CRC 0xED4E, not 0xAE29, and
# no single corrected 16-bit field (e.g. FRE error 0x0011 = the "17 mm" of the text) gives
# 0xAE29 with a plausible value: the snapshot was edited by hand. It is kept as a rejected
# vector, and its fields with their own CRC as a decodable one.
THESIS_SNAPSHOT_PAYLOAD = h(
    "0201 0001 0000006A 00 00 0043 000007F3 000007F3 000007F3 0081 0081 0081 0005 00FB"
    " 07 00 0010 0010 0004 3825 000031D0 0002D892"
)


def test_thesis_snapshot_crc_does_not_match() -> None:
    frame = b"\xa5\xa5\x00\x34" + THESIS_SNAPSHOT_PAYLOAD + b"\xae\x29"
    assert rcm.crc16(THESIS_SNAPSHOT_PAYLOAD) == 0xED4E
    assert rcm.decode_frame(frame).reason == "bad_checksum"  # type: ignore[union-attr]


def test_thesis_snapshot_fields_decode_with_their_own_crc() -> None:
    msg = rcm.decode_frame(_frame_of(THESIS_SNAPSHOT_PAYLOAD))
    assert isinstance(msg, rcm.RangeInfo)
    assert (msg.responder_id, msg.stopwatch_ms, msg.prm_mm, msg.fre_err_mm) == (106, 67, 2035, 129)
    assert rcm.led_flag_names(msg.req_led_flags) == ("NLOS",)
    assert (msg.noise, msg.vpeak, msg.coarse_tof_bins, msg.timestamp_ms) == (
        4,
        0x3825,
        0x31D0,
        186514,
    )


@pytest.mark.parametrize("damage", ["false sync", "flipped length"])
def test_a_length_claiming_later_frames_does_not_hold_them_back(damage: str) -> None:
    """Found by fault injection: a false ``A5 A5 05 00`` (1280 bytes) held back the next 72
    frames until its span was complete; a flipped length byte of a real frame, 57."""
    good = rcm.encode(THESIS_RANGE_INFO)
    if damage == "false sync":
        bad = b"\xa5\xa5\x05\x00\x00\x01"
    else:
        bad = bytearray(good)
        bad[2] ^= 0x04  # 0x0030 -> 0x0430: 1072 bytes
        bad = bytes(bad)
    decoder = rcm.RcmDecoder()
    out = decoder.feed(bad)  # nothing to tell yet: it may be a frame
    assert out == []
    out = decoder.feed(good)  # the first whole frame that checks gives it away
    assert [type(m) for m in out] == [BadFrame, rcm.RangeInfo]
    assert out[0].reason == "bad_length" and out[0].offset == 0  # type: ignore[union-attr]
    assert decoder.feed(good) == [THESIS_RANGE_INFO]
    assert decoder.stats.frames == 2 and decoder.stats.rejected == {"bad_length": 1}
