"""Xsens Xbus codec: golden vectors, MTData2 in every precision, device frames byte-exact,
and the stream decoder contract."""

from __future__ import annotations

import struct
import typing

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import LinkProtocolError
from rover_tui.link import xbus
from rover_tui.link.framing import BadFrame
from rover_tui.link.xbus import CoordinateFrame, MtData2, Precision


def h(text: str) -> bytes:
    return bytes.fromhex(text.replace(" ", ""))


def raw_frame(mid: int, data: bytes, bid: int = 0xFF) -> bytes:
    """A well-formed frame (length and checksum right) around any data."""
    n = len(data)
    head = bytes((bid, mid, n)) if n < 255 else bytes((bid, mid, 0xFF, n >> 8, n & 0xFF))
    return b"\xfa" + head + data + bytes((-(sum(head) + sum(data)) & 0xFF,))


SPEC_MTDATA2 = MtData2(
    packet_counter=0x1234, sample_time_fine=100000, euler_deg=(1.5, -2.25, 90.0), status_word=3
)

# protocols.md §2.6 (verified vectors)
CASES: list[tuple[xbus.XbusMessage, bytes]] = [
    (xbus.WakeUp(), h("FA FF 3E 00 C3")),
    (xbus.WakeUpAck(), h("FA FF 3F 00 C2")),
    (xbus.GoToConfig(), h("FA FF 30 00 D1")),
    (xbus.GoToConfigAck(), h("FA FF 31 00 D0")),
    (xbus.GoToMeasurement(), h("FA FF 10 00 F1")),
    (xbus.GoToMeasurementAck(), h("FA FF 11 00 F0")),
    (xbus.ReqDID(), h("FA FF 00 00 01")),
    (xbus.Reset(), h("FA FF 40 00 C1")),
    (xbus.ResetAck(), h("FA FF 41 00 C0")),
    (xbus.DeviceID(0x03880001), h("FA FF 01 04 03 88 00 01 70")),
    (xbus.Error(xbus.XbusErrorCode.INVALID_MESSAGE), h("FA FF 42 01 04 BA")),
    (
        xbus.SetOutputConfiguration(
            (
                xbus.OutputConfigEntry(xbus.Xdi.PACKET_COUNTER, xbus.RATE_MAX),
                xbus.OutputConfigEntry(xbus.Xdi.SAMPLE_TIME_FINE, xbus.RATE_MAX),
                xbus.OutputConfigEntry(xbus.Xdi.EULER_ANGLES, 100),
                xbus.OutputConfigEntry(xbus.Xdi.ACCELERATION, 100),
                xbus.OutputConfigEntry(xbus.Xdi.RATE_OF_TURN, 100),
                xbus.OutputConfigEntry(xbus.Xdi.STATUS_WORD, xbus.RATE_MAX),
            )
        ),
        h("FA FF C0 18 10 20 FF FF 10 60 FF FF 20 30 00 64 40 20 00 64 80 20 00 64 E0 20 FF FF 13"),
    ),
    (
        SPEC_MTDATA2,
        h(
            "FA FF 36 22 10 20 02 12 34 10 60 04 00 01 86 A0 20 30 0C 3F C0 00 00"
            " C0 10 00 00 42 B4 00 00 E0 20 04 00 00 00 03 6E"
        ),
    ),
    # 300 zero data bytes = 100 empty items of the unassigned XDI 0x0000: header
    # FA FF 36 FF 01 2C, checksum 0x9F, 307 bytes in all.
    (
        MtData2(unknown_items=((0x0000, b""),) * 100),
        h("FA FF 36 FF 01 2C") + bytes(300) + b"\x9f",
    ),
]
CASE_IDS = [type(m).__name__ for m, _ in CASES]


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_encode(msg: xbus.XbusMessage, frame: bytes) -> None:
    assert xbus.encode(msg) == frame


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_decode_whole_and_pure(msg: xbus.XbusMessage, frame: bytes) -> None:
    decoder = xbus.XbusDecoder()
    assert decoder.feed(frame) == [msg]
    assert decoder.flush() == []
    assert xbus.decode_frame(frame) == msg


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_decode_byte_by_byte(msg: xbus.XbusMessage, frame: bytes) -> None:
    decoder = xbus.XbusDecoder()
    out: list[xbus.XbusMessage | BadFrame] = []
    for k in range(len(frame)):
        out += decoder.feed(frame[k : k + 1])
    assert out == [msg]


@pytest.mark.parametrize(("msg", "frame"), CASES, ids=CASE_IDS)
def test_golden_decode_inside_junk(msg: xbus.XbusMessage, frame: bytes) -> None:
    decoder = xbus.XbusDecoder()
    # Junk before without FA; after, a stray FA that starts a (truncated) false frame.
    out = decoder.feed(b"\x00\x13\x37\xff" + frame + b"\x01\xfa\x02")
    assert out == [msg]
    assert decoder.stats.bytes_skipped == 5
    (pending,) = decoder.flush()
    assert (pending.reason, pending.raw) == ("truncated", b"\xfa\x02")


def test_fixed_point_spec_values() -> None:
    # -2.25 as 12.20 is FF DC 00 00 and as 16.32 is C0 00 00 00 FF FD (§2.6).
    for precision, xdi, item in [
        (Precision.FIXED12_20, 0x2031, h("FF DC 00 00")),
        (Precision.FIXED16_32, 0x2032, h("C0 00 00 00 FF FD")),
    ]:
        msg = MtData2(euler_deg=(1.5, -2.25, 90.0), precision=precision)
        frame = xbus.encode(msg)
        size = len(item) * 3
        assert frame[4:7] == struct.pack(">HB", xdi, size)
        assert frame[7 + len(item) : 7 + 2 * len(item)] == item
        assert xbus.decode_frame(frame) == msg


@pytest.mark.parametrize("precision", list(Precision))
@pytest.mark.parametrize("frame_bits", list(CoordinateFrame))
def test_every_precision_and_frame_of_orientation(
    precision: Precision, frame_bits: CoordinateFrame
) -> None:
    msg = MtData2(
        temperature_c=21.5,
        quaternion=(0.5, -0.5, 0.5, -0.5),
        euler_deg=(-179.5, 0.25, 90.0),
        free_acc_m_s2=(0.125, -9.75, 0.0),
        frame=frame_bits,
        precision=precision,
    )
    frame = xbus.encode(msg)
    assert xbus.decode_frame(frame) == msg
    # orientation items carry the frame bits, the others only the precision
    assert frame[4:6] == struct.pack(">H", 0x0810 | precision)
    assert struct.pack(">H", 0x2030 | frame_bits | precision) in frame


# --- frames made by real devices ----------------------------------------------------------

# An MTi-G-710 recording, MTData2 lines of einride/xsens-go testdata/1/messages.golden. The
# device orders items by its output configuration (not by XDI), and sends GNSS items
# (0x7010 GnssPvtData, 0x5040 LatLon, 0x5020 altitude, 0xD010 velocity) this codec does
# not name: the frames must come back byte for byte.
DEVICE_FRAMES = [
    h(
        "faff3662102002a9861060040314ed5310100c07440be007e301140d2f1837e020040180000740200cbc8e"
        "5466c0e82f10bf9ad29e40100cb935269fbd949930bc46234680200cbb425c343b1068df3ae1c7e5803010"
        "3f800001b778c7f03738d82737107feef7"
    ),
    h(
        "faff3671102002a9871060040314edb710100c07dca26007e301140d2f1837e020040000000520300cc2c6"
        "ec743e083f53c33330cb40200c3ce7e9cbc11a8e2fbfd04d0c40100c39931323bdc5d49bbc8552c480200c"
        "3ab21f42bb513ab9bb51e94c8030103f80000136e3ff0cb785e822b78657df19"
    ),
    h(
        "faff367c70105e02f5c92a07e301140d2f1837000000050ee32a2403010b00071522e822612f5500013f71"
        "0000a92a000008d300000818ffffffe50000000afffffffe0000001d000000000000015e00e5519a000200"
        "00009a008b0044007000530037003e10100c0ee6b28007e301140d2f18371060040314f254102002a99808"
    ),
    h(
        "faff3692102002a99b1060040314f52310100c132fcde007e301140d2f1837e020040180000520300cc2c6"
        "f96e3da38a06c3332aee40200c3c8dc8f7c11accf0bfd1bbe540100c3934af58bdc6256cbc8631d780200c"
        "bb90c016bb3dac81baa794818030103f800001b7b947ccb772c853b6d680a35040084266b7c1413e1f0250"
        "200442a38dedd0100c3c0ed2bfbcc400743ae3dc4fb3"
    ),
]


@pytest.mark.parametrize("frame", DEVICE_FRAMES)
def test_device_frames_reencode_byte_exactly(frame: bytes) -> None:
    msg = xbus.decode_frame(frame)
    assert isinstance(msg, MtData2)
    assert xbus.encode(msg) == frame
    assert xbus.decode_frame(xbus.encode(msg)) == msg
    assert msg.layout is not None  # device order is not XDI order


def test_device_frame_values() -> None:
    msg = xbus.decode_frame(DEVICE_FRAMES[1])
    assert isinstance(msg, MtData2)
    assert msg.packet_counter == 0xA987
    assert msg.utc_time == xbus.UtcTime(131900000, 2019, 1, 20, 13, 47, 24, 0x37)
    assert msg.status_word == 5
    assert msg.euler_deg is not None and msg.euler_deg[2] == pytest.approx(-179.19, abs=0.01)
    assert msg.acc_m_s2 is not None and msg.acc_m_s2[1] == pytest.approx(-9.66, abs=0.01)
    assert msg.delta_q is not None and msg.delta_q[0] == pytest.approx(1.0)
    assert msg.unknown_items == ()
    gnss = xbus.decode_frame(DEVICE_FRAMES[2])
    assert isinstance(gnss, MtData2)
    assert [(xdi, len(raw)) for xdi, raw in gnss.unknown_items] == [(0x7010, 94)]
    assert gnss.packet_counter == 0xA998


def test_layout_memo_stays_bounded() -> None:
    # Each distinct DATA length makes a fast-path plan; garbage that passes the checksum
    # must not grow the memo without bound.
    for size in range(100):
        frame = raw_frame(0x36, h("1020 02 0001 7010") + bytes((size,)) + bytes(size))
        assert isinstance(xbus.decode_frame(frame), MtData2)
        assert len(xbus._PLANS) <= 64


# --- the thesis's MTi-3 packet ("Analysis of a packet from Mti-3", §3.2.3) ---------------

THESIS_PRINTED = h(
    "fa ff 36 23 1020 02 7bac 2030 0c beee685f bf99d7a0 4102aefc"
    " 4030 0c 3cb75a98 5c3b4a80 3df36b80 07"
)


def test_thesis_packet_as_printed_fails_its_checksum() -> None:
    # The bytes sum to 0x20, not 0: exactly one byte is 0x20 too high. Free acc y
    # "0x5c3b4a80" would be 2.1e17 m/s^2; as 0x3c3b4a80 it is 0.0114 m/s^2 and the printed
    # checksum 07 then holds.
    assert sum(THESIS_PRINTED[1:]) & 0xFF == 0x20
    assert xbus.decode_frame(THESIS_PRINTED).reason == "bad_checksum"  # type: ignore[union-attr]


def test_thesis_packet_with_the_one_byte_fix() -> None:
    frame = THESIS_PRINTED.replace(h("5c3b4a80"), h("3c3b4a80"))
    msg = xbus.decode_frame(frame)
    assert isinstance(msg, MtData2)
    assert msg.packet_counter == 31660
    assert msg.euler_deg == pytest.approx((-0.4656, -1.2019, 8.1677), abs=1e-4)
    assert msg.free_acc_m_s2 == pytest.approx((0.02238, 0.01143, 0.11886), abs=1e-5)
    assert msg.layout is None  # counter, Euler, free acc: the encoder's own order
    assert xbus.encode(msg) == frame


# --- every message type, both directions -------------------------------------------------

EXAMPLES: list[xbus.XbusMessage] = [
    xbus.WakeUp(bid=1),
    xbus.WakeUpAck(),
    xbus.GoToConfig(),
    xbus.GoToConfigAck(),
    xbus.GoToMeasurement(),
    xbus.GoToMeasurementAck(bid=0),
    xbus.Reset(),
    xbus.ResetAck(),
    xbus.ReqDID(),
    xbus.DeviceID(0xFFFF_FFFF),
    xbus.ReqFWRev(),
    xbus.FirmwareRev(1, 2, 3),
    xbus.ReqProductCode(),
    xbus.ProductCode("MTi-3-8A7G6\0\0\0\0\0\0\0\0\0"),
    xbus.Error(0x77),
    xbus.SetOutputConfiguration(),
    xbus.SetOutputConfigurationAck(((0x2034, 20), (0xE020, 0xFFFF))),
    MtData2(
        temperature_c=30.5,
        utc_time=xbus.UtcTime(999_999_999, 2026, 12, 31, 23, 59, 60, 0x07),
        packet_counter=65535,
        sample_time_fine=2**32 - 1,
        quaternion=(1.0, 0.0, -0.0, 0.5),
        rotation_matrix=tuple(float(k) for k in range(9)),
        euler_deg=(180.0, -90.0, -180.0),
        delta_v_m_s=(1e-3, 2e-3, 3e-3),
        acc_m_s2=(0.0, 0.0, 9.8125),
        free_acc_m_s2=(0.0, 0.0, 0.0),
        rate_of_turn_rad_s=(0.5, -0.25, 0.125),
        delta_q=(1.0, 0.0, 0.0, 0.0),
        mag_au=(0.25, 0.5, -0.75),
        status_byte=0xFF,
        status_word=0x0000_0003,
        frame=CoordinateFrame.NWU,
        precision=Precision.FLOAT64,
        unknown_items=((0x7010, bytes(94)), (0x5042, b"\x01\x02")),
        bid=0x01,
    ),
]


def test_examples_cover_every_message_type() -> None:
    assert {type(m) for m in EXAMPLES} == set(typing.get_args(xbus.XbusMessage))


@pytest.mark.parametrize("msg", EXAMPLES, ids=[type(m).__name__ for m in EXAMPLES])
def test_round_trip_every_type(msg: xbus.XbusMessage) -> None:
    frame = xbus.encode(msg)
    assert xbus.decode_frame(frame) == msg
    assert xbus.XbusDecoder().feed(frame) == [msg]


def test_small_messages() -> None:
    assert xbus.decode_frame(raw_frame(0x42, b"\x04")) == xbus.Error(4)
    error = xbus.decode_frame(raw_frame(0x42, b"\x29"))
    assert isinstance(error, xbus.Error) and error.code is xbus.XbusErrorCode.DATA_OVERFLOW
    unknown = xbus.decode_frame(raw_frame(0x42, b"\x77"))
    assert isinstance(unknown, xbus.Error) and type(unknown.code) is int
    long_fw = xbus.FirmwareRev(1, 0, 5, build_number=42, scm_revision=0xDEAD)
    assert len(xbus.encode(long_fw)) == 5 + 11
    assert xbus.decode_frame(xbus.encode(long_fw)) == long_fw
    code = xbus.decode_frame(raw_frame(0x1D, b"MTi-3-8A7G6  "))
    assert isinstance(code, xbus.ProductCode) and code.name == "MTi-3-8A7G6"
    ack = xbus.decode_frame(raw_frame(0xC1, h("2030 0064")))
    assert isinstance(ack, xbus.SetOutputConfigurationAck)
    assert ack.entries == ((0x2030, 100),) and ack.entries[0].rate_hz == 100


# --- hypothesis: hand-built MTData2 round-trips exactly -----------------------------------


def representable(precision: Precision) -> st.SearchStrategy[float]:
    """Floats that survive the precision exactly (NaN excluded: NaN != NaN)."""
    if precision == Precision.FLOAT32:
        return st.floats(width=32, allow_nan=False)
    if precision == Precision.FLOAT64:
        return st.floats(allow_nan=False)
    if precision == Precision.FIXED12_20:
        return st.integers(-(2**31), 2**31 - 1).map(lambda k: k / 2**20)
    return st.integers(-(2**47), 2**47 - 1).map(lambda k: k / 2**32)


VECTOR_FIELDS = {
    "quaternion": 4,
    "rotation_matrix": 9,
    "euler_deg": 3,
    "delta_v_m_s": 3,
    "acc_m_s2": 3,
    "free_acc_m_s2": 3,
    "rate_of_turn_rad_s": 3,
    "delta_q": 4,
    "mag_au": 3,
}
INT_FIELDS = {"packet_counter": 16, "sample_time_fine": 32, "status_byte": 8, "status_word": 32}
unknown_xdis = st.integers(0, 0xFFFF).filter(lambda x: x not in xbus._ITEMS)
utc_times = st.builds(xbus.UtcTime, *(st.integers(0, 2**b - 1) for b in (32, 16, 8, 8, 8, 8, 8, 8)))


@st.composite
def mtdata2_messages(draw: st.DrawFn) -> MtData2:
    precision = draw(st.sampled_from(Precision))
    number = representable(precision)
    kwargs: dict[str, object] = {"precision": precision}
    for name, count in VECTOR_FIELDS.items():
        if draw(st.booleans()):
            kwargs[name] = tuple(draw(number) for _ in range(count))
    for name, bits in INT_FIELDS.items():
        if draw(st.booleans()):
            kwargs[name] = draw(st.integers(0, 2**bits - 1))
    if draw(st.booleans()):
        kwargs["temperature_c"] = draw(number)
    if draw(st.booleans()):
        kwargs["utc_time"] = draw(utc_times)
    # frame and precision are on the wire only through orientation / float items
    if not any(name in kwargs for name in [*VECTOR_FIELDS, "temperature_c"]):
        kwargs["precision"] = Precision.FLOAT32
    if any(name in kwargs for name in ("quaternion", "rotation_matrix", "euler_deg")):
        kwargs["frame"] = draw(st.sampled_from(CoordinateFrame))
    items = draw(st.lists(st.tuples(unknown_xdis, st.binary(max_size=20)), max_size=3))
    kwargs["unknown_items"] = tuple(items)
    kwargs["bid"] = draw(st.integers(0, 255))
    return MtData2(**kwargs)  # type: ignore[arg-type]


@given(mtdata2_messages())
def test_hand_built_mtdata2_round_trips(msg: MtData2) -> None:
    frame = xbus.encode(msg)
    assert xbus.decode_frame(frame) == msg


# --- hypothesis: device-like frames re-encode byte for byte -------------------------------

KNOWN_XDIS = sorted(xbus._ITEMS)


def _quiet_float32_nans(xdi: int, value: bytes) -> bytes:
    """Signalling-NaN float32 patterns come back quieted (module docstring): avoid them."""
    item = xbus._ITEMS[xdi]
    if item.precision != Precision.FLOAT32:
        return value
    words = list(struct.unpack(f">{len(value) // 4}I", value))
    for k, w in enumerate(words):
        if w & 0x7F80_0000 == 0x7F80_0000 and w & 0x007F_FFFF:
            words[k] = w | 0x0040_0000
    return struct.pack(f">{len(words)}I", *words)


known_items = st.sampled_from(KNOWN_XDIS).flatmap(
    lambda xdi: st.binary(min_size=xbus._ITEMS[xdi].size, max_size=xbus._ITEMS[xdi].size).map(
        lambda value: (xdi, _quiet_float32_nans(xdi, value))
    )
)
device_items = st.lists(
    st.one_of(known_items, st.tuples(unknown_xdis, st.binary(max_size=30))), max_size=12
)


@given(device_items, st.integers(0, 255))
def test_device_like_frames_reencode_byte_exactly(items: list[tuple[int, bytes]], bid: int) -> None:
    data = b"".join(struct.pack(">HB", xdi, len(v)) + v for xdi, v in items)
    frame = raw_frame(0x36, data, bid)
    msg = xbus.decode_frame(frame)
    assert isinstance(msg, MtData2)
    assert xbus.encode(msg) == frame


# --- hypothesis: streams ------------------------------------------------------------------

simple_messages: st.SearchStrategy[xbus.XbusMessage] = st.one_of(
    st.sampled_from(EXAMPLES[:17]),
    st.builds(xbus.DeviceID, st.integers(0, 2**32 - 1), st.integers(0, 255)),
    st.builds(
        xbus.SetOutputConfiguration,
        st.lists(
            st.builds(xbus.OutputConfigEntry, st.integers(0, 0xFFFF), st.integers(0, 0xFFFF)),
            max_size=32,
        ).map(tuple),
    ),
)
messages = st.one_of(simple_messages, mtdata2_messages())

# Garbage between frames contains no 0xFA. The Xbus preamble is a single byte and the
# checksum only 8 bits: an FA in garbage starts a false candidate that passes the checksum
# one time in 256 and would then be returned as a frame, swallowing real bytes; and a false
# candidate running past the end of the stream is reported by flush() as truncated, real
# frames inside it included. Mid-stream rejected candidates are harmless (the hunt resumes
# one byte later) but add BadFrames. So the exact-output property needs FA-free garbage;
# arbitrary garbage is covered by chunking invariance, never raising and byte accounting.
clean_garbage = st.binary(max_size=24).map(lambda b: b.replace(b"\xfa", b""))


def _feed_split(decoder: xbus.XbusDecoder | xbus.MtData2RowDecoder, stream: bytes,
                cuts: list[int]) -> list[object]:
    out: list[object] = []
    last = 0
    for cut in sorted(cuts) + [len(stream)]:
        out += decoder.feed(stream[last:cut])
        last = cut
    return out + list(decoder.flush())


@given(
    st.lists(st.tuples(clean_garbage, messages), max_size=6),
    clean_garbage,
    st.lists(st.integers(0, 3000), max_size=8),
)
def test_stream_with_clean_garbage_decodes_to_exactly_the_frames(
    pieces: list[tuple[bytes, xbus.XbusMessage]], tail: bytes, cuts: list[int]
) -> None:
    stream = b"".join(garbage + xbus.encode(msg) for garbage, msg in pieces) + tail
    decoder = xbus.XbusDecoder()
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
    st.sampled_from((b"\xfa", b"\xfa\xff")),
    messages.map(xbus.encode),
    st.builds(_flip, messages.map(xbus.encode), st.integers(0, 10**4)),
    st.builds(lambda f, k: f[: k % len(f)], messages.map(xbus.encode), st.integers(0, 10**4)),
)


@given(st.lists(nasty_parts, max_size=10), st.lists(st.integers(0, 4000), max_size=10))
def test_chunking_never_changes_the_output(parts: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(parts)
    whole = xbus.XbusDecoder()
    expected = whole.feed(stream) + list(whole.flush())
    split = xbus.XbusDecoder()
    assert _feed_split(split, stream, [c % (len(stream) + 1) for c in cuts]) == expected
    assert split.stats == whole.stats


ROW_FIELDS = ("euler_deg", "sample_time_fine", "packet_counter", "status_word", "quaternion")


def _as_row(item: object, fields: tuple[str, ...]) -> object:
    if isinstance(item, MtData2):
        return (*(getattr(item, f) for f in fields), len(xbus.encode(item)))
    return item


@given(
    st.lists(st.one_of(nasty_parts, device_items.map(
        lambda items: raw_frame(0x36, b"".join(struct.pack(">HB", x, len(v)) + v
                                               for x, v in items)))), max_size=12),
    st.lists(st.integers(0, 4000), max_size=6),
    st.integers(1, 3),
)
def test_rows_are_the_full_decode_projected(parts: list[bytes], cuts: list[int],
                                            repeat: int) -> None:
    # repeat: a layout seen before goes through its learned plan, the first time not
    stream = b"".join(parts) * repeat
    full = xbus.XbusDecoder()
    expected = [_as_row(item, ROW_FIELDS) for item in full.feed(stream) + list(full.flush())]
    rows = xbus.MtData2RowDecoder(ROW_FIELDS)
    assert _feed_split(rows, stream, [c % (len(stream) + 1) for c in cuts]) == expected
    assert rows.stats == full.stats


def test_rows_come_from_the_learned_plan_and_keep_their_order() -> None:
    sample = MtData2(packet_counter=7, sample_time_fine=1234, euler_deg=(1.0, -2.0, 90.5),
                     status_word=3, layout=(0x1020, 0x1060, 0x2030, 0xE020))
    frame = xbus.encode(sample)
    decoder = xbus.MtData2RowDecoder(("euler_deg", "packet_counter", "acc_m_s2"))
    out = decoder.feed(frame + xbus.encode(xbus.GoToConfigAck()) + frame)
    row = ((1.0, -2.0, 90.5), 7, None, len(frame))
    assert out == [row, xbus.GoToConfigAck(), row]
    assert decoder.stats.frames == 3


def test_rows_of_another_layout_with_the_same_length_are_not_read_through_the_plan() -> None:
    a = MtData2(packet_counter=7, sample_time_fine=1234, layout=(0x1020, 0x1060))
    b = MtData2(packet_counter=8, sample_time_fine=5678, layout=(0x1060, 0x1020))
    fa, fb = xbus.encode(a), xbus.encode(b)
    assert len(fa) == len(fb)
    decoder = xbus.MtData2RowDecoder(("packet_counter", "sample_time_fine"))
    assert decoder.feed(fa + fa + fb + fa) == [(7, 1234, len(fa))] * 2 + [
        (8, 5678, len(fb)), (7, 1234, len(fa))]


def test_rows_reject_a_field_mtdata2_has_not() -> None:
    with pytest.raises(ValueError, match="'yaw'"):
        xbus.MtData2RowDecoder(("yaw",))


def _check_accounting(stream: bytes, cuts: list[int]) -> None:
    decoder = xbus.XbusDecoder()
    out = _feed_split(decoder, stream, [c % (len(stream) + 1) for c in cuts])
    good = [item for item in out if not isinstance(item, BadFrame)]
    bad = [item for item in out if isinstance(item, BadFrame)]
    assert decoder.stats.frames == len(good)
    assert sum(decoder.stats.rejected.values()) == len(bad)
    good_bytes = sum(len(xbus.encode(m)) for m in good)  # type: ignore[arg-type]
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


def _decode_all(stream: bytes) -> tuple[xbus.XbusDecoder, list[xbus.XbusMessage | BadFrame]]:
    decoder = xbus.XbusDecoder()
    return decoder, decoder.feed(stream) + list(decoder.flush())


def test_bad_checksum_is_reported_at_its_offset_and_the_next_frame_survives() -> None:
    good = xbus.encode(SPEC_MTDATA2)
    corrupt = bytearray(good)
    corrupt[-1] ^= 0x01
    decoder, out = _decode_all(b"\x00\x01\x02" + bytes(corrupt) + good)
    assert isinstance(out[0], BadFrame)
    assert (out[0].reason, out[0].offset, out[0].raw) == ("bad_checksum", 3, bytes(corrupt))
    assert out[1:] == [SPEC_MTDATA2]
    assert decoder.stats.rejected == {"bad_checksum": 1}


@pytest.mark.parametrize(
    "frame",
    [
        b"\xfa\xff\x36\xff\x00\x64" + bytes(101),  # extended length 100 < 255
        b"\xfa\xff\x36\xff\x0b\xb8",  # extended length 3000 > 2048: rejected at once
        raw_frame(0x3E, b"\x00"),  # WakeUp carries no data
        raw_frame(0x01, b"\x03\x88\x00"),  # DeviceID is 4 bytes
        raw_frame(0x42, b""),  # Error is 1 byte
        raw_frame(0xC0, b"\x10\x20\xff\xff\x00"),  # entries are 4 bytes
        raw_frame(0xC1, bytes(4 * 33)),  # at most 32 entries
        raw_frame(0x13, b"\x01\x02"),  # FirmwareRev is 3 or 11 bytes
    ],
    ids=["ext_short", "ext_long", "wakeup", "device_id", "error", "entries", "33", "fwrev"],
)
def test_bad_length(frame: bytes) -> None:
    decoder, out = _decode_all(frame)
    assert next(b.reason for b in out if isinstance(b, BadFrame)) == "bad_length"
    assert decoder.stats.rejected["bad_length"] == 1


def test_unknown_mid_keeps_the_raw_frame() -> None:
    frame = raw_frame(0x0D, b"configuration bytes")  # Configuration: not decoded here
    decoder, out = _decode_all(frame)
    assert out == [BadFrame("unknown_type", 0, frame, "MID 0x0D is not decoded")]
    assert decoder.stats.rejected == {"unknown_type": 1}


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (h("1020 02 00"), "overruns"),  # item longer than the data left
        (h("1020 02 0001 20"), "cut short"),  # 1 byte: no room for an item header
        (h("1020 04 00000001"), "expected 2"),  # a packet counter is 2 bytes
        (h("2030 08") + bytes(8), "expected 12"),
    ],
)
def test_malformed_mtdata2_is_bad_payload(data: bytes, words: str) -> None:
    decoder, out = _decode_all(raw_frame(0x36, data))
    assert len(out) == 1 and isinstance(out[0], BadFrame)
    assert out[0].reason == "bad_payload" and words in out[0].detail
    assert decoder.stats.rejected == {"bad_payload": 1}


def test_non_ascii_product_code_is_bad_payload() -> None:
    _, out = _decode_all(raw_frame(0x1D, b"MTi\xff"))
    assert [b.reason for b in out] == ["bad_payload"]  # type: ignore[union-attr]


def test_flush_reports_a_pending_frame_as_truncated() -> None:
    frame = xbus.encode(SPEC_MTDATA2)
    decoder = xbus.XbusDecoder()
    assert decoder.feed(b"\x01" + frame[:20]) == []
    (bad,) = decoder.flush()
    assert (bad.reason, bad.offset, bad.raw) == ("truncated", 1, frame[:20])
    assert decoder.stats.rejected == {"truncated": 1}
    assert decoder.flush() == []
    assert decoder.feed(frame) == [SPEC_MTDATA2]
    assert xbus.decode_frame(frame[:20]).reason == "truncated"  # type: ignore[union-attr]
    assert xbus.decode_frame(frame[:5]).reason == "truncated"  # type: ignore[union-attr]


def test_false_preamble_does_not_hide_the_next_frame() -> None:
    good = xbus.encode(xbus.GoToConfigAck())
    # FA FF 00 05 ...: a false frame of 5 data bytes whose checksum fails
    _, out = _decode_all(b"\xfa\xff\x00\x05" + good + bytes(4))
    assert [type(item).__name__ for item in out] == ["BadFrame", "GoToConfigAck"]


def test_only_bid_skips_preambles_with_another_bid() -> None:
    good = xbus.encode(xbus.GoToConfigAck())
    stream = b"\xfa\x01\xfe" + good  # FA 01 FE would be a 254-byte false frame
    decoder = xbus.XbusDecoder(only_bid=0xFF)
    assert decoder.feed(stream) == [xbus.GoToConfigAck()]
    assert decoder.stats.bytes_skipped == 3
    assert xbus.XbusDecoder().feed(stream) == []  # without the filter: waiting for 254 bytes


def test_decode_frame_rejects_trailing_bytes_and_missing_preamble() -> None:
    frame = xbus.encode(xbus.WakeUp())
    assert xbus.decode_frame(frame + b"\x00").reason == "bad_length"  # type: ignore[union-attr]
    assert xbus.decode_frame(b"\x00" + frame).reason == "bad_payload"  # type: ignore[union-attr]
    ext = b"\xfa\xff\x36\xff\x00\x10" + bytes(17)
    assert xbus.decode_frame(ext).reason == "bad_length"  # type: ignore[union-attr]


# --- encoding refuses what does not fit, naming the field --------------------------------


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        (xbus.WakeUp(bid=256), "bid"),
        (xbus.DeviceID(-1), "device_id"),
        (xbus.Error(300), "code"),
        (xbus.SetOutputConfiguration(((0x2030, 100),) * 33), "entries"),
        (xbus.SetOutputConfiguration(((0x12345, 100),)), r"entries\[0\].xdi"),
        (xbus.SetOutputConfiguration(((0x2030, -1),)), r"entries\[0\].rate_hz"),
        (xbus.SetOutputConfiguration((5,)), r"entries\[0\]"),  # type: ignore[arg-type]
        (xbus.FirmwareRev(1, 2, 256), "revision"),
        (xbus.FirmwareRev(1, 2, 3, build_number=4), "scm_revision"),
        (xbus.ProductCode("MTi-\u00e9"), "product_code"),
        (MtData2(packet_counter=65536), "packet_counter"),
        (MtData2(status_word=-1), "status_word"),
        (MtData2(euler_deg=(1.0, 2.0)), "euler_deg"),  # type: ignore[arg-type]
        (MtData2(euler_deg=(1e39, 0.0, 0.0)), "euler_deg"),  # float32 overflow
        (MtData2(euler_deg=(4e4, 0.0, 0.0), precision=Precision.FIXED16_32), "euler_deg"),
        (MtData2(acc_m_s2=(3e3, 0.0, 0.0), precision=Precision.FIXED12_20), "acc_m_s2"),
        (MtData2(temperature_c=float("nan"), precision=Precision.FIXED12_20), "temperature_c"),
        (MtData2(utc_time=(1, 2)), "utc_time"),  # type: ignore[arg-type]
        (MtData2(frame=3), "frame"),  # type: ignore[arg-type]
        (MtData2(precision=7), "precision"),  # type: ignore[arg-type]
        (MtData2(unknown_items=((0x7010, bytes(256)),)), "unknown_items"),
        (MtData2(unknown_items=(b"\x70\x10",)), "unknown_items"),  # type: ignore[arg-type]
        (MtData2(unknown_items=((-1, b""),)), "unknown_items"),
        (MtData2(unknown_items=((0x7010, bytes(100)),) * 21), "data bytes"),  # > 2048
        (MtData2(packet_counter=1, layout=(0x1020, 0x2030)), "euler_deg is None"),
        (MtData2(packet_counter=1, euler_deg=(0, 0, 0), layout=(0x1020,)), "euler_deg"),
        (MtData2(layout=(0x7010,)), "unknown_items"),
        (MtData2(unknown_items=((0x7010, b""),), layout=()), "fewer unknown"),
    ],
)
def test_encode_rejects_bad_values_by_name(msg: xbus.XbusMessage, field: str) -> None:
    with pytest.raises(LinkProtocolError, match=field):
        xbus.encode(msg)


def test_encode_rejects_foreign_objects() -> None:
    with pytest.raises(LinkProtocolError, match="not an Xbus message"):
        xbus.encode(object())  # type: ignore[arg-type]


def test_an_extended_length_claiming_later_frames_does_not_hold_them_back() -> None:
    """Found by fault injection: ``FA FF 36 FF 07 F0`` (a 2032-byte MTData2) held back the
    next 69 samples, 0.7 s at 100 Hz, past the runner's IMU timeout."""
    good = xbus.encode(SPEC_MTDATA2)
    decoder = xbus.XbusDecoder()
    assert decoder.feed(h("FA FF 36 FF 07 F0") + good[:10]) == []
    out = decoder.feed(good[10:])
    assert [type(m) for m in out] == [BadFrame, MtData2]
    assert out[0].reason == "bad_length" and out[0].offset == 0  # type: ignore[union-attr]
    assert decoder.feed(good) == [SPEC_MTDATA2]
    # A frame for another bus id is no evidence (an 8-bit checksum matches 1 in 256).
    other = xbus.XbusDecoder()
    assert other.feed(h("FA FF 36 FF 07 F0") + raw_frame(0x36, b"\x00" * 8, bid=0x01)) == []
