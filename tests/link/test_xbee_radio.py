"""Radio adapters (host-link payloads over API or transparent mode) and AT command mode."""

from __future__ import annotations

import pytest

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.xbee import (
    AtResponse,
    AtStatus,
    CommandModeStep,
    DeliveryStatus,
    FrameFamily,
    ModemStatus,
    ModemStatusCode,
    RadioPayload,
    ReceiveOptions,
    ReceivePacket,
    Rx16Packet,
    Rx64Packet,
    RxOptions,
    TransmitRequest,
    TransmitStatus,
    TransparentPassthrough,
    Tx16Request,
    Tx64Request,
    TxOptions,
    TxReport,
    TxStatus,
    TxStatusCode,
    XbeeApiPacketizer,
    XbeeDecoder,
    at_command_line,
    command_mode_sequence,
    encode,
    make_radio_adapter,
)

ROVER64 = 0x0013A20040A1B2C3


def sent_frames(raw: bytes, escaped: bool) -> list[object]:
    dec = XbeeDecoder(escaped)
    return list(dec.feed(raw) + dec.flush())


@pytest.mark.parametrize("api_mode", [1, 2])
def test_wrap_builds_tx16_frames_with_incrementing_ids(api_mode: int) -> None:
    radio = XbeeApiPacketizer(api_mode, FrameFamily.IEEE802154_16, 0x0002)
    first = radio.wrap(b"\x7ehello\x11")
    assert radio.last_frame_id == 1
    second = radio.wrap(b"again")
    assert sent_frames(first + second, api_mode == 2) == [
        Tx16Request(1, 0x0002, b"\x7ehello\x11"),
        Tx16Request(2, 0x0002, b"again"),
    ]
    if api_mode == 2:
        assert b"\x7e" not in first[1:]


def test_wrap_uses_the_configured_family_and_options() -> None:
    r64 = XbeeApiPacketizer(1, FrameFamily.IEEE802154_64, ROVER64, options=TxOptions.DISABLE_ACK)
    zb = XbeeApiPacketizer(2, FrameFamily.ZIGBEE, ROVER64, dest_addr16=0x1234)
    assert sent_frames(r64.wrap(b"x"), False) == [
        Tx64Request(1, ROVER64, b"x", TxOptions.DISABLE_ACK)
    ]
    assert sent_frames(zb.wrap(b"y"), True) == [TransmitRequest(1, ROVER64, b"y", 0x1234)]


def test_frame_ids_wrap_from_255_to_1_skipping_0() -> None:
    radio = XbeeApiPacketizer(1, FrameFamily.IEEE802154_16, 1)
    ids = []
    for _ in range(257):
        radio.wrap(b"")
        ids.append(radio.last_frame_id)
    assert ids[:3] == [1, 2, 3]
    assert ids[253:257] == [254, 255, 1, 2]
    assert 0 not in ids


def test_payload_limits_default_per_family_and_are_enforced() -> None:
    r16 = XbeeApiPacketizer(1, FrameFamily.IEEE802154_16, 1)
    zb = XbeeApiPacketizer(1, FrameFamily.ZIGBEE, ROVER64)
    assert (r16.max_payload, zb.max_payload) == (94, 84)
    r16.wrap(bytes(94))
    with pytest.raises(LinkProtocolError, match="95 bytes exceeds the 94-byte limit"):
        r16.wrap(bytes(95))
    assert r16.last_frame_id == 1  # a refused payload does not use up a frame id
    small = XbeeApiPacketizer(1, FrameFamily.IEEE802154_64, 1, max_payload=10)
    with pytest.raises(LinkProtocolError):
        small.wrap(bytes(11))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"api_mode": 0}, "api_mode"),
        ({"api_mode": 3}, "api_mode"),
        ({"max_payload": 0}, "max_payload"),
        ({"max_payload": 101}, "max_payload"),
        ({"dest_addr": 0x10000}, "dest_addr"),
    ],
)
def test_packetizer_rejects_bad_configuration(kwargs: dict[str, int], match: str) -> None:
    args = {"api_mode": 1, "family": FrameFamily.IEEE802154_16, "dest_addr": 1} | kwargs
    with pytest.raises(LinkProtocolError, match=match):
        XbeeApiPacketizer(**args)  # type: ignore[arg-type]


def test_wrap_refuses_non_bytes() -> None:
    with pytest.raises(LinkProtocolError, match="bytes"):
        XbeeApiPacketizer(1, FrameFamily.IEEE802154_16, 1).wrap("text")  # type: ignore[arg-type]


@pytest.mark.parametrize("api_mode", [1, 2])
def test_unwrap_turns_radio_output_into_payloads_reports_and_rejections(api_mode: int) -> None:
    esc = api_mode == 2
    radio = XbeeApiPacketizer(api_mode, FrameFamily.IEEE802154_16, 0x0001)
    at_reply = AtResponse(9, "ID", AtStatus.OK, b"\x33\x32")
    stream = (
        encode(Rx16Packet(0x0002, -40, b"\x7e\x7d frame", RxOptions.ADDRESS_BROADCAST), esc)
        + encode(Rx64Packet(ROVER64, -70, b"long"), esc)
        + encode(ReceivePacket(ROVER64, b"zb", 0x1234, ReceiveOptions.BROADCAST), esc)
        + encode(TxStatus(1, TxStatusCode.NO_ACK), esc)
        + encode(TransmitStatus(2, 0x1234, 3, DeliveryStatus.SUCCESS), esc)
        + encode(at_reply, esc)
        + b"\x7e\x00\x02\x8a\x00\x00"  # bad checksum
    )
    events = []
    for i in range(0, len(stream), 7):  # arrives in arbitrary pieces
        events += radio.unwrap(stream[i : i + 7])
    events += radio.flush()
    assert events[:6] == [
        RadioPayload(b"\x7e\x7d frame", 0x0002, -40, True),
        RadioPayload(b"long", ROVER64, -70, False),
        RadioPayload(b"zb", ROVER64, None, True),
        TxReport(1, False, TxStatusCode.NO_ACK),
        TxReport(2, True, DeliveryStatus.SUCCESS, 3),
        at_reply,
    ]
    assert isinstance(events[6], BadFrame) and events[6].reason == "bad_checksum"
    assert radio.decoder.stats.frames == 6


def test_two_packetizers_talk_through_a_simulated_radio_pair() -> None:
    host = XbeeApiPacketizer(2, FrameFamily.IEEE802154_16, 0x0002)
    rover = XbeeApiPacketizer(2, FrameFamily.IEEE802154_16, 0x0001)

    def air(raw: bytes, src16: int) -> bytes:
        # What the far radio emits for each TX frame it is handed: an RX16, plus a TX
        # Status back to the sender.
        out = b""
        for frame in sent_frames(raw, True):
            assert isinstance(frame, Tx16Request)
            out += encode(Rx16Packet(src16, -45, frame.data), True)
        return out

    got = rover.unwrap(air(host.wrap(b"\x7e\x11 cmd"), 0x0001))
    assert got == [RadioPayload(b"\x7e\x11 cmd", 0x0001, -45)]
    assert host.unwrap(encode(TxStatus(host.last_frame_id), True)) == [
        TxReport(1, True, TxStatusCode.SUCCESS)
    ]


def test_transparent_mode_is_a_pass_through_with_the_same_interface() -> None:
    wire = make_radio_adapter(0)
    assert isinstance(wire, TransparentPassthrough)
    assert wire.wrap(b"\x7e raw") == b"\x7e raw"
    assert wire.unwrap(b"\x7e\x00 anything") == [RadioPayload(b"\x7e\x00 anything")]
    assert wire.unwrap(b"") == []
    assert wire.flush() == []
    assert wire.max_payload == 94
    assert wire.packetized is False  # chunks are cuts of a stream, not packets
    with pytest.raises(LinkProtocolError, match="limit"):
        wire.wrap(bytes(95))
    with pytest.raises(LinkProtocolError):
        TransparentPassthrough(0)


def test_make_radio_adapter_switches_by_api_mode() -> None:
    api = make_radio_adapter(2, FrameFamily.ZIGBEE, ROVER64)
    assert isinstance(api, XbeeApiPacketizer)
    assert (api.api_mode, api.family, api.max_payload) == (2, FrameFamily.ZIGBEE, 84)
    assert api.packetized is True
    assert make_radio_adapter(0, FrameFamily.ZIGBEE).max_payload == 84
    assert make_radio_adapter(1, max_payload=50).max_payload == 50


def test_modem_status_passes_through_unwrap() -> None:
    radio = make_radio_adapter(1)
    assert radio.unwrap(encode(ModemStatus(ModemStatusCode.HARDWARE_RESET))) == [
        ModemStatus(ModemStatusCode.HARDWARE_RESET)
    ]


# -- AT command mode ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "param", "expected"),
    [
        ("DL", 1, b"ATDL 1\r"),
        ("ID", 0x3332, b"ATID 3332\r"),
        ("BD", 7, b"ATBD 7\r"),
        ("DH", 0x0013A200, b"ATDH 13A200\r"),
        ("NI", "ROVER 1", b"ATNI ROVER 1\r"),
        ("WR", None, b"ATWR\r"),
        ("SL", None, b"ATSL\r"),
    ],
)
def test_at_command_line(command: str, param: int | str | None, expected: bytes) -> None:
    assert at_command_line(command, param) == expected


@pytest.mark.parametrize(
    ("command", "param"),
    [("D", None), ("DLX", 1), ("DL", -1), ("NI", "a\rb"), ("DL", True), ("NI", "é")],
)
def test_at_command_line_rejects_bad_input(command: str, param: int | str | None) -> None:
    with pytest.raises(LinkProtocolError):
        at_command_line(command, param)


def test_command_mode_sequence_with_guard_times() -> None:
    steps = command_mode_sequence([("AP", 0), ("DL", 1), ("SL", None)])
    assert steps == [
        CommandModeStep(b"+++", 1.0, 1.0),
        CommandModeStep(b"ATAP 0\r"),
        CommandModeStep(b"ATDL 1\r"),
        CommandModeStep(b"ATSL\r", expect_ok=False),  # a query answers with the value
        CommandModeStep(b"ATWR\r"),
        CommandModeStep(b"ATCN\r"),
    ]


def test_command_mode_sequence_options() -> None:
    steps = command_mode_sequence([], write=False, guard_time_s=0.2, command_char=b"*")
    assert steps == [CommandModeStep(b"***", 0.2, 0.2), CommandModeStep(b"ATCN\r")]
    with pytest.raises(LinkProtocolError):
        command_mode_sequence([], guard_time_s=0)
    with pytest.raises(LinkProtocolError):
        command_mode_sequence([], command_char=b"++")


@pytest.mark.parametrize("api_mode", [0, 1, 2])
def test_host_link_frames_cross_the_radio_in_every_mode(api_mode: int) -> None:
    hostlink = pytest.importorskip("rover_tui.link.hostlink")
    from rover_tui.nav.types import RunState

    host = make_radio_adapter(api_mode, FrameFamily.IEEE802154_16, 0x0002)
    rover = make_radio_adapter(api_mode, FrameFamily.IEEE802154_16, 0x0001)
    msgs = [
        hostlink.HostHeartbeat(host_id=1, state=RunState.IDLE, plan_id=n, uptime_ms=10 * n)
        for n in range(3)
    ]
    frames = [hostlink.encode(m, seq=n + 1) for n, m in enumerate(msgs)]
    assert all(len(f) <= host.max_payload for f in frames)

    # The air: in API mode the far radio turns each TX16 into an RX16; in transparent mode
    # it passes bytes, in cuts of its own choosing.
    sent = b"".join(host.wrap(f) for f in frames)
    if api_mode:
        packets = sent_frames(sent, api_mode == 2)
        air = b"".join(
            encode(Rx16Packet(0x0001, -50, p.data), api_mode == 2)
            for p in packets
            if isinstance(p, Tx16Request)
        )
    else:
        air = sent
    decoder = hostlink.LinkDecoder()
    got = []
    for i in range(0, len(air), 5):
        for event in rover.unwrap(air[i : i + 5]):
            assert isinstance(event, RadioPayload)
            got += decoder.feed(event.data)
            if rover.packetized:
                got += decoder.flush()
    got += decoder.flush()
    assert [frame.msg for frame in got] == msgs
