"""XBee API codec: protocols.md §3.6 golden vectors, rejections, resync, and properties."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.xbee import (
    FRAME_CLASSES,
    AtCommand,
    AtCommandQueued,
    AtResponse,
    AtStatus,
    DeliveryStatus,
    DiscoveryStatus,
    ModemStatus,
    ModemStatusCode,
    ReceiveOptions,
    ReceivePacket,
    RemoteAtCommand,
    RemoteAtOptions,
    RemoteAtResponse,
    Rx16Packet,
    Rx64Packet,
    RxOptions,
    TransmitOptions,
    TransmitRequest,
    TransmitStatus,
    Tx16Request,
    Tx64Request,
    TxOptions,
    TxStatus,
    TxStatusCode,
    XbeeDecoder,
    XbeeFrame,
    checksum,
    encode,
    escape,
)

ADDR64 = 0x0013A20040A1B2C3


def h(text: str) -> bytes:
    return bytes.fromhex(text)


@dataclass(frozen=True)
class Case:
    name: str
    frame: XbeeFrame
    ap1: bytes
    ap2: bytes  # from §3.6 where it gives one; otherwise escaped by hand from ap1


CASES = [
    Case(
        "v1 0x10 TxData0A",
        TransmitRequest(1, 0x0013A200400A0127, b"TxData0A"),
        h("7E 00 16 10 01 00 13 A2 00 40 0A 01 27 FF FE 00 00 54 78 44 61 74 61 30 41 13"),
        h("7E 00 16 10 01 00 7D 33 A2 00 40 0A 01 27 FF FE 00 00 54 78 44 61 74 61 30 41 7D 33"),
    ),
    Case(
        "v2 0x89 success",
        TxStatus(1, TxStatusCode.SUCCESS),
        h("7E 00 03 89 01 00 75"),
        h("7E 00 03 89 01 00 75"),
    ),
    Case(
        "v3 TX16 GO",
        Tx16Request(1, 0x0002, b"GO 1.50 0.75"),
        h("7E 00 11 01 01 00 02 00 47 4F 20 31 2E 35 30 20 30 2E 37 35 97"),
        h("7E 00 7D 31 01 01 00 02 00 47 4F 20 31 2E 35 30 20 30 2E 37 35 97"),
    ),
    Case(
        "v4 TX64 PING",
        Tx64Request(2, ADDR64, b"PING"),
        h("7E 00 0F 00 02 00 13 A2 00 40 A1 B2 C3 00 50 49 4E 47 C4"),
        h("7E 00 0F 00 02 00 7D 33 A2 00 40 A1 B2 C3 00 50 49 4E 47 C4"),
    ),
    Case(
        "v5 RX16 escaped data",
        Rx16Packet(0x0001, -40, b"\x7e\x11\x41"),
        h("7E 00 08 81 00 01 28 00 7E 11 41 85"),
        h("7E 00 08 81 00 01 28 00 7D 5E 7D 31 41 85"),
    ),
    Case(
        "v6 RX64 OK",
        Rx64Packet(ADDR64, -60, b"OK", RxOptions.ADDRESS_BROADCAST),
        h("7E 00 0D 80 00 13 A2 00 40 A1 B2 C3 3C 02 4F 4B 9C"),
        h("7E 00 0D 80 00 7D 33 A2 00 40 A1 B2 C3 3C 02 4F 4B 9C"),
    ),
    Case(
        "v7 0x90 OK",
        ReceivePacket(ADDR64, b"OK", 0xFFFE, ReceiveOptions.ACKNOWLEDGED),
        h("7E 00 0E 90 00 13 A2 00 40 A1 B2 C3 FF FE 01 4F 4B CC"),
        h("7E 00 0E 90 00 7D 33 A2 00 40 A1 B2 C3 FF FE 01 4F 4B CC"),
    ),
    Case(
        "v7 0x8B success",
        TransmitStatus(1, 0xFFFE, 0, DeliveryStatus.SUCCESS, DiscoveryStatus.NONE),
        h("7E 00 07 8B 01 FF FE 00 00 00 76"),
        h("7E 00 07 8B 01 FF FE 00 00 00 76"),
    ),
    Case(
        "v8 AT ID query",
        AtCommand(1, "ID"),
        h("7E 00 04 08 01 49 44 69"),
        h("7E 00 04 08 01 49 44 69"),
    ),
    Case(
        "v8 AT AP=2",
        AtCommand(1, "AP", b"\x02"),
        h("7E 00 05 08 01 41 50 02 63"),
        h("7E 00 05 08 01 41 50 02 63"),
    ),
    Case(
        "v8 AT ID reply",
        AtResponse(1, "ID", AtStatus.OK, b"\x33\x32"),
        h("7E 00 07 88 01 49 44 00 33 32 84"),
        h("7E 00 07 88 01 49 44 00 33 32 84"),
    ),
]
IDS = [c.name for c in CASES]
JUNK = b"\x00\x11\x13\xff\x7d"  # no delimiter; includes bytes AP=2 escapes


def decode_all(data: bytes, escaped: bool = False) -> list[XbeeFrame | BadFrame]:
    dec = XbeeDecoder(escaped)
    return dec.feed(data) + dec.flush()


def wire(case: Case, escaped: bool) -> bytes:
    return case.ap2 if escaped else case.ap1


# -- golden vectors ----------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("escaped", [False, True], ids=["AP1", "AP2"])
def test_encode_golden(case: Case, escaped: bool) -> None:
    assert encode(case.frame, escaped=escaped) == wire(case, escaped)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("escaped", [False, True], ids=["AP1", "AP2"])
def test_decode_golden_whole(case: Case, escaped: bool) -> None:
    dec = XbeeDecoder(escaped)
    assert dec.feed(wire(case, escaped)) == [case.frame]
    assert dec.flush() == []
    assert dec.stats.as_dict() == {"frames": 1, "rejected": {}, "bytes_skipped": 0}


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("escaped", [False, True], ids=["AP1", "AP2"])
def test_decode_golden_byte_by_byte(case: Case, escaped: bool) -> None:
    dec = XbeeDecoder(escaped)
    data = wire(case, escaped)
    out: list[XbeeFrame | BadFrame] = []
    for i in range(len(data)):
        got = dec.feed(data[i : i + 1])
        # Nothing comes out before the checksum byte arrives.
        assert got == ([] if i < len(data) - 1 else [case.frame])
        out += got
    assert out == [case.frame]
    assert dec.pending == 0


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("escaped", [False, True], ids=["AP1", "AP2"])
def test_decode_golden_inside_junk(case: Case, escaped: bool) -> None:
    data = wire(case, escaped)
    dec = XbeeDecoder(escaped)
    assert dec.feed(JUNK + data + JUNK + data + JUNK) + dec.flush() == [case.frame] * 2
    assert dec.stats.frames == 2
    assert dec.stats.bytes_skipped == 3 * len(JUNK)
    assert dec.stats.rejected == {}


def test_vector_checksums_follow_the_rule() -> None:
    for case in CASES:
        assert (sum(case.ap1[3:-1]) + case.ap1[-1]) & 0xFF == 0xFF
        assert checksum(case.ap1[3:-1]) == case.ap1[-1]


def test_escape_maps_each_special_byte() -> None:
    assert escape(b"\x7e\x7d\x11\x13\x00") == b"\x7d\x5e\x7d\x5d\x7d\x31\x7d\x33\x00"


def test_rssi_is_negative_dbm() -> None:
    frame = decode_all(CASES[4].ap1)[0]
    assert isinstance(frame, Rx16Packet)
    assert frame.rssi_dbm == -40


# -- rejections and resync ---------------------------------------------------------------


def test_bad_checksum_is_rejected_and_the_next_frame_found() -> None:
    bad = bytearray(CASES[1].ap1)
    bad[-1] ^= 0x01
    out = decode_all(b"\x00" + bytes(bad) + CASES[2].ap1)
    assert out[0] == BadFrame("bad_checksum", 1, bytes(bad), "checksum 0x74, expected 0x75")
    assert out[1:] == [CASES[2].frame]


def test_zero_length_and_overlong_length_are_bad_length() -> None:
    dec = XbeeDecoder(max_frame_data=100)
    out = dec.feed(b"\x7e\x00\x00" + b"\x7e\x00\x65" + CASES[1].ap1)
    assert [(o.reason, o.offset, o.raw) for o in out[:2] if isinstance(o, BadFrame)] == [
        ("bad_length", 0, b"\x7e\x00\x00"),
        ("bad_length", 3, b"\x7e\x00\x65"),
    ]
    assert out[2:] == [CASES[1].frame]
    assert dec.stats.rejected == {"bad_length": 2}


def test_max_frame_data_is_configurable_and_checked() -> None:
    frame = Tx16Request(1, 2, bytes(30))
    assert decode_all(encode(frame)) == [frame]
    dec = XbeeDecoder(max_frame_data=20)
    out = dec.feed(encode(frame)) + dec.flush()
    assert isinstance(out[0], BadFrame) and out[0].reason == "bad_length"
    with pytest.raises(LinkProtocolError, match="max_frame_data"):
        XbeeDecoder(max_frame_data=0)


def test_unknown_type_is_rejected_whole_and_not_rescanned() -> None:
    # A checksum-valid frame of type 0x42 whose payload holds a complete TX Status frame:
    # the payload belongs to a real frame, so it must not be decoded as one.
    inner = CASES[1].ap1
    data = bytes([0x42]) + inner
    unknown = b"\x7e" + len(data).to_bytes(2, "big") + data + bytes([checksum(data)])
    dec = XbeeDecoder()
    out = dec.feed(unknown + CASES[2].ap1)
    assert out == [BadFrame("unknown_type", 0, unknown, "frame type 0x42"), CASES[2].frame]
    assert dec.stats.bytes_skipped == len(unknown)


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"\x89\x01", "bad_length"),  # TX Status needs exactly 2 bytes after the type
        (b"\x89\x01\x00\x00", "bad_length"),
        (b"\x8a", "bad_length"),
        (b"\x8b\x01\xff\xfe\x00\x00", "bad_length"),
        (b"\x81\x00\x01\x28", "bad_length"),
        (b"\x90" + bytes(10), "bad_length"),
        (b"\x08\x01\x49", "bad_length"),
        (b"\x88\x01\x49\x44", "bad_length"),
        (b"\x17" + bytes(13), "bad_length"),
        (b"\x97" + bytes(13), "bad_length"),
        (b"\x08\x01\xc9\x44", "bad_payload"),  # AT command not ASCII
    ],
)
def test_checksum_valid_frames_that_do_not_fit_their_type(data: bytes, reason: str) -> None:
    raw = b"\x7e" + len(data).to_bytes(2, "big") + data + bytes([checksum(data)])
    out = decode_all(raw + CASES[1].ap1)
    assert isinstance(out[0], BadFrame)
    assert (out[0].reason, out[0].raw) == (reason, raw)
    assert out[1:] == [CASES[1].frame]


def test_offsets_count_from_creation_across_feeds() -> None:
    dec = XbeeDecoder()
    dec.feed(CASES[1].ap1 + b"\x01\x02")
    bad = b"\x7e\x00\x03\x89\x01\x00\x00"
    out = dec.feed(b"\x03" + bad)
    assert out == [
        BadFrame("bad_checksum", len(CASES[1].ap1) + 3, bad, "checksum 0x00, expected 0x75")
    ]


def test_flush_rejects_a_partial_frame_as_truncated() -> None:
    dec = XbeeDecoder()
    assert dec.feed(b"\x55" + CASES[0].ap1[:10]) == []
    assert dec.pending == 10
    assert dec.flush() == [
        BadFrame("truncated", 1, CASES[0].ap1[:10], "stream ended inside a frame")
    ]
    assert dec.stats.as_dict() == {"frames": 0, "rejected": {"truncated": 1}, "bytes_skipped": 11}
    assert dec.flush() == []


def test_flush_recovers_a_frame_hidden_behind_a_false_delimiter() -> None:
    # AP=1: "7E 00 40" claims 64 bytes, so the real frame behind it waits for them.
    dec = XbeeDecoder()
    assert dec.feed(b"\x7e\x00\x40" + CASES[1].ap1) == []
    out = dec.flush()
    assert isinstance(out[0], BadFrame) and out[0].reason == "truncated"
    assert out[1:] == [CASES[1].frame]


def test_false_delimiter_resyncs_once_enough_bytes_arrive_ap1() -> None:
    false_sync = b"\x7e\x00\x05"
    out = decode_all(false_sync + CASES[1].ap1 + CASES[2].ap1)
    assert isinstance(out[0], BadFrame) and out[0].reason == "bad_checksum"
    assert out[0].offset == 0
    assert out[1:] == [CASES[1].frame, CASES[2].frame]


def test_ap2_new_delimiter_cuts_a_pending_frame_at_once() -> None:
    dec = XbeeDecoder(escaped=True)
    partial = CASES[0].ap2[:12]
    out = dec.feed(partial + CASES[1].ap2)
    assert out == [
        BadFrame("truncated", 0, partial, "cut short by a new delimiter"),
        CASES[1].frame,
    ]
    assert dec.stats.bytes_skipped == len(partial)


def test_ap2_escape_followed_by_delimiter_cuts_the_frame() -> None:
    partial = b"\x7e\x00\x08\x81\x00\x01\x28\x00\x7d"
    out = decode_all(partial + CASES[4].ap2, escaped=True)
    assert out == [
        BadFrame("truncated", 0, partial, "cut short by a new delimiter"),
        CASES[4].frame,
    ]


@pytest.mark.parametrize("cut", [9, 10, 11, 12])
def test_ap2_escape_split_across_chunks_carries_over(cut: int) -> None:
    data = CASES[4].ap2  # escapes at offsets 8-9 and 10-11
    dec = XbeeDecoder(escaped=True)
    assert dec.feed(data[:cut]) == []
    assert dec.feed(data[cut:]) == [CASES[4].frame]


def test_ap2_escaped_length_bytes_split_everywhere() -> None:
    data = CASES[2].ap2  # the length byte 0x11 is escaped
    for cut in range(1, len(data)):
        dec = XbeeDecoder(escaped=True)
        assert dec.feed(data[:cut]) + dec.feed(data[cut:]) == [CASES[2].frame], cut


def test_ap1_decoder_reads_ap2_bytes_as_garbage_not_crash() -> None:
    out = decode_all(CASES[0].ap2)
    assert not [o for o in out if not isinstance(o, BadFrame)]


# -- enums, flags and encode errors ------------------------------------------------------


def test_unknown_status_codes_survive_a_round_trip() -> None:
    frames: list[XbeeFrame] = [
        TxStatus(7, TxStatusCode(0x55)),
        ModemStatus(ModemStatusCode(0x42)),
        AtResponse(3, "NI", AtStatus(0x41), b"x"),
        TransmitStatus(1, 2, 3, DeliveryStatus(0x99), DiscoveryStatus(0x07)),
    ]
    for frame in frames:
        assert decode_all(encode(frame)) == [frame]
    assert TxStatusCode(0x55).name == "UNKNOWN_0x55"
    assert TxStatusCode(0x55) is TxStatusCode(0x55)
    with pytest.raises(ValueError):
        TxStatusCode(0x100)


def test_option_flags_keep_unknown_bits() -> None:
    frame = Rx16Packet(1, -50, b"", RxOptions(0x86))
    out = decode_all(encode(frame))
    assert out == [frame]
    assert isinstance(out[0], Rx16Packet) and out[0].options & RxOptions.ADDRESS_BROADCAST


@pytest.mark.parametrize(
    ("frame", "match"),
    [
        (Tx16Request(256, 1, b""), "frame_id"),
        (Tx16Request(1, 0x10000, b""), "dest_addr16"),
        (Tx64Request(1, 1 << 64, b""), "dest_addr64"),
        (Tx64Request(1, -1, b""), "dest_addr64"),
        (Rx16Packet(1, 5, b""), "rssi_dbm"),
        (Rx16Packet(1, -256, b""), "rssi_dbm"),
        (AtCommand(1, "IDX"), "command"),
        (AtCommand(1, "I\x00"), "command"),
        (AtCommand(1, "é1"), "command"),
        (Tx16Request(1, 2, "text"), "data"),  # type: ignore[arg-type]
        (Tx16Request(1, 2, bytes(0xFFFF)), "length field"),
        (TransmitRequest(1, 2, b"", broadcast_radius=300), "broadcast_radius"),
        (Tx16Request(True, 2, b""), "frame_id"),  # bool is not a frame id
    ],
)
def test_encode_rejects_unencodable_values(frame: XbeeFrame, match: str) -> None:
    with pytest.raises(LinkProtocolError, match=match):
        encode(frame)


def test_encode_rejects_non_frames() -> None:
    with pytest.raises(LinkProtocolError, match="not an XBee frame"):
        encode(BadFrame("truncated", 0, b""))  # type: ignore[arg-type]


def test_remote_at_frames_round_trip_with_their_layout() -> None:
    req = RemoteAtCommand(5, ADDR64, "D0", b"\x04", 0xFFFE, RemoteAtOptions.APPLY_CHANGES)
    raw = encode(req)
    # §3.3 / Digi: type, frameId, dest64, dest16, options, cmd, parameter
    assert raw[3:] == h("17 05 00 13 A2 00 40 A1 B2 C3 FF FE 02 44 30 04") + raw[-1:]
    resp = RemoteAtResponse(5, ADDR64, "D0", AtStatus.OK, b"", 0x1234)
    assert encode(resp)[3:-1] == h("97 05 00 13 A2 00 40 A1 B2 C3 12 34 44 30 00")
    assert decode_all(raw + encode(resp)) == [req, resp]


def test_every_frame_class_has_a_distinct_type_byte() -> None:
    assert len({cls.FRAME_TYPE for cls in FRAME_CLASSES}) == len(FRAME_CLASSES) == 14


# -- properties --------------------------------------------------------------------------

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u64 = st.integers(0, (1 << 64) - 1)
rssi = st.integers(-255, 0)
data = st.binary(max_size=120)
commands = st.text(st.characters(min_codepoint=0x21, max_codepoint=0x7E), min_size=2, max_size=2)

FRAMES: st.SearchStrategy[XbeeFrame] = st.one_of(
    st.builds(Tx64Request, u8, u64, data, u8.map(TxOptions)),
    st.builds(Tx16Request, u8, u16, data, u8.map(TxOptions)),
    st.builds(Rx64Packet, u64, rssi, data, u8.map(RxOptions)),
    st.builds(Rx16Packet, u16, rssi, data, u8.map(RxOptions)),
    st.builds(TxStatus, u8, u8.map(TxStatusCode)),
    st.builds(TransmitRequest, u8, u64, data, u16, u8, u8.map(TransmitOptions)),
    st.builds(ReceivePacket, u64, data, u16, u8.map(ReceiveOptions)),
    st.builds(TransmitStatus, u8, u16, u8, u8.map(DeliveryStatus), u8.map(DiscoveryStatus)),
    st.builds(AtCommand, u8, commands, data),
    st.builds(AtCommandQueued, u8, commands, data),
    st.builds(AtResponse, u8, commands, u8.map(AtStatus), data),
    st.builds(ModemStatus, u8.map(ModemStatusCode)),
    st.builds(RemoteAtCommand, u8, u64, commands, data, u16, u8.map(RemoteAtOptions)),
    st.builds(RemoteAtResponse, u8, u64, commands, u8.map(AtStatus), data, u16),
)
NO_DELIMITER = st.binary(max_size=12).map(lambda b: b.replace(b"\x7e", b"\x55"))
# Byte soup rich in the bytes the decoder cares about.
SOUP = st.lists(
    st.one_of(st.sampled_from([0x7E, 0x7D, 0x11, 0x13, 0x00, 0x01, 0xFF]), u8), max_size=400
).map(bytes)


def feed_in_chunks(dec: XbeeDecoder, stream: bytes, cuts: list[int]) -> list[XbeeFrame | BadFrame]:
    out: list[XbeeFrame | BadFrame] = []
    bounds = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    for a, b in itertools.pairwise(bounds):
        out += dec.feed(stream[a:b])
    return out + dec.flush()


@given(FRAMES, st.booleans())
def test_property_round_trip(frame: XbeeFrame, escaped: bool) -> None:
    assert decode_all(encode(frame, escaped), escaped) == [frame]


@given(
    st.lists(st.tuples(NO_DELIMITER, FRAMES), max_size=8),
    NO_DELIMITER,
    st.lists(st.integers(0, 10_000), max_size=20),
    st.booleans(),
)
def test_property_frames_among_garbage_split_anywhere(
    segments: list[tuple[bytes, XbeeFrame]], tail: bytes, cuts: list[int], escaped: bool
) -> None:
    stream = b"".join(junk + encode(f, escaped) for junk, f in segments) + tail
    dec = XbeeDecoder(escaped)
    out = feed_in_chunks(dec, stream, cuts)
    assert out == [f for _, f in segments]
    junk_len = sum(len(j) for j, _ in segments) + len(tail)
    assert dec.stats.bytes_skipped == junk_len
    assert dec.stats.frames == len(segments)


@given(
    st.lists(st.tuples(NO_DELIMITER, st.integers(0, 200), FRAMES, FRAMES), max_size=6),
    st.lists(st.integers(0, 10_000), max_size=20),
)
def test_property_ap2_truncated_frames_never_hide_the_next_one(
    segments: list[tuple[bytes, int, XbeeFrame, XbeeFrame]], cuts: list[int]
) -> None:
    # Lost bytes: a frame cut short, then the next frame's delimiter (AP=2 only: in AP=1
    # a delimiter may be data, so a cut frame can swallow the next one until its checksum
    # fails, which the example tests above cover).
    stream = b""
    expected: list[XbeeFrame] = []
    good_bytes = 0
    for junk, keep, cut_frame, frame in segments:
        cut_raw = encode(cut_frame, True)
        good = encode(frame, True)
        stream += junk + cut_raw[: 1 + keep % (len(cut_raw) - 1)] + good
        expected.append(frame)
        good_bytes += len(good)
    dec = XbeeDecoder(escaped=True)
    out = feed_in_chunks(dec, stream, cuts)
    assert [o for o in out if not isinstance(o, BadFrame)] == expected
    assert all(o.reason == "truncated" for o in out if isinstance(o, BadFrame))
    assert dec.stats.bytes_skipped == len(stream) - good_bytes


@given(SOUP, st.lists(st.integers(0, 10_000), max_size=30), st.booleans())
def test_property_random_bytes_never_raise_and_chunking_never_matters(
    stream: bytes, cuts: list[int], escaped: bool
) -> None:
    whole = XbeeDecoder(escaped)
    expected = whole.feed(stream) + whole.flush()
    chunked = XbeeDecoder(escaped)
    assert feed_in_chunks(chunked, stream, cuts) == expected
    assert chunked.stats == whole.stats
    assert whole.pending == 0
    bad = [o for o in expected if isinstance(o, BadFrame)]
    assert sum(whole.stats.rejected.values()) == len(bad)
    assert whole.stats.frames == len(expected) - len(bad)
    offsets = [b.offset for b in bad]
    assert offsets == sorted(offsets)
    assert all(b.offset + len(b.raw) <= len(stream) and b.raw[:1] == b"\x7e" for b in bad)
