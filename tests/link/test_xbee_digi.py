"""Cross-check against Digi's own library (digi-xbee 1.5.0, ``digi.xbee.packets``).

Both directions, for every frame type both libraries know: frames we encode parse with
digi-xbee to the same fields, and frames digi-xbee builds (``.output()``, AP=1 and AP=2)
decode with ours to the same fields. The translation below uses only digi-xbee's public
constructors and properties, so it does not share code with our codec.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from digi.xbee.models.address import XBee16BitAddress, XBee64BitAddress
from digi.xbee.models.mode import OperatingMode
from digi.xbee.models.status import ATCommandStatus
from digi.xbee.models.status import DiscoveryStatus as DigiDiscoveryStatus
from digi.xbee.models.status import ModemStatus as DigiModemStatus
from digi.xbee.models.status import TransmitStatus as DigiTransmitStatus
from digi.xbee.packets import common, raw
from digi.xbee.packets.base import XBeePacket
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.link.xbee import (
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
    encode,
)


def a64(value: int) -> XBee64BitAddress:
    return XBee64BitAddress(bytearray(value.to_bytes(8, "big")))


def a16(value: int) -> XBee16BitAddress:
    return XBee16BitAddress(bytearray(value.to_bytes(2, "big")))


def i64(addr: XBee64BitAddress) -> int:
    return int.from_bytes(addr.address, "big")


def i16(addr: XBee16BitAddress) -> int:
    return int.from_bytes(addr.address, "big")


def b(value: bytearray | bytes | None) -> bytes:
    return bytes(value) if value is not None else b""


def opt(value: bytes) -> bytearray | None:
    """digi-xbee writes an empty parameter / RF data as None."""
    return bytearray(value) if value else None


def enum_of(enum: Any, code: int) -> Any:
    found = enum.get(code)
    assert found.code == code, f"{enum.__name__} has no code 0x{code:02X}"
    return found


# ours -> digi-xbee packet, and digi-xbee packet -> ours, per frame type.
TO_DIGI: dict[type[Any], Callable[[Any], XBeePacket]] = {
    Tx64Request: lambda f: raw.TX64Packet(
        f.frame_id, a64(f.dest_addr64), int(f.options), opt(f.data)
    ),
    Tx16Request: lambda f: raw.TX16Packet(
        f.frame_id, a16(f.dest_addr16), int(f.options), opt(f.data)
    ),
    Rx64Packet: lambda f: raw.RX64Packet(
        a64(f.src_addr64), -f.rssi_dbm, int(f.options), opt(f.data)
    ),
    Rx16Packet: lambda f: raw.RX16Packet(
        a16(f.src_addr16), -f.rssi_dbm, int(f.options), opt(f.data)
    ),
    TxStatus: lambda f: raw.TXStatusPacket(f.frame_id, enum_of(DigiTransmitStatus, f.status)),
    TransmitRequest: lambda f: common.TransmitPacket(
        f.frame_id,
        a64(f.dest_addr64),
        a16(f.dest_addr16),
        f.broadcast_radius,
        int(f.options),
        opt(f.data),
    ),
    ReceivePacket: lambda f: common.ReceivePacket(
        a64(f.src_addr64), a16(f.src_addr16), int(f.options), opt(f.data)
    ),
    TransmitStatus: lambda f: common.TransmitStatusPacket(
        f.frame_id,
        a16(f.dest_addr16),
        f.retry_count,
        enum_of(DigiTransmitStatus, f.delivery_status),
        enum_of(DigiDiscoveryStatus, f.discovery_status),
    ),
    AtCommand: lambda f: common.ATCommPacket(f.frame_id, f.command, opt(f.parameter)),
    AtCommandQueued: lambda f: common.ATCommQueuePacket(f.frame_id, f.command, opt(f.parameter)),
    AtResponse: lambda f: common.ATCommResponsePacket(
        f.frame_id, f.command, enum_of(ATCommandStatus, f.status), opt(f.value)
    ),
    ModemStatus: lambda f: common.ModemStatusPacket(enum_of(DigiModemStatus, f.status)),
    RemoteAtCommand: lambda f: common.RemoteATCommandPacket(
        f.frame_id,
        a64(f.dest_addr64),
        a16(f.dest_addr16),
        int(f.options),
        f.command,
        opt(f.parameter),
    ),
    RemoteAtResponse: lambda f: common.RemoteATCommandResponsePacket(
        f.frame_id,
        a64(f.src_addr64),
        a16(f.src_addr16),
        f.command,
        enum_of(ATCommandStatus, f.status),
        opt(f.value),
    ),
}


def from_digi(p: Any) -> XbeeFrame:
    if isinstance(p, raw.TX64Packet):
        return Tx64Request(
            p.frame_id, i64(p.x64bit_dest_addr), b(p.rf_data), TxOptions(p.transmit_options)
        )
    if isinstance(p, raw.TX16Packet):
        return Tx16Request(
            p.frame_id, i16(p.x16bit_dest_addr), b(p.rf_data), TxOptions(p.transmit_options)
        )
    if isinstance(p, raw.RX64Packet):
        return Rx64Packet(
            i64(p.x64bit_source_addr), -p.rssi, b(p.rf_data), RxOptions(p.receive_options)
        )
    if isinstance(p, raw.RX16Packet):
        return Rx16Packet(
            i16(p.x16bit_source_addr), -p.rssi, b(p.rf_data), RxOptions(p.receive_options)
        )
    if isinstance(p, raw.TXStatusPacket):
        return TxStatus(p.frame_id, TxStatusCode(p.transmit_status.code))
    if isinstance(p, common.TransmitPacket):
        return TransmitRequest(
            p.frame_id,
            i64(p.x64bit_dest_addr),
            b(p.rf_data),
            i16(p.x16bit_dest_addr),
            p.broadcast_radius,
            TransmitOptions(p.transmit_options),
        )
    if isinstance(p, common.ReceivePacket):
        return ReceivePacket(
            i64(p.x64bit_source_addr),
            b(p.rf_data),
            i16(p.x16bit_source_addr),
            ReceiveOptions(p.receive_options),
        )
    if isinstance(p, common.TransmitStatusPacket):
        return TransmitStatus(
            p.frame_id,
            i16(p.x16bit_dest_addr),
            p.transmit_retry_count,
            DeliveryStatus(p.transmit_status.code),
            DiscoveryStatus(p.discovery_status.code),
        )
    if isinstance(p, common.ATCommQueuePacket):
        return AtCommandQueued(p.frame_id, p.command, b(p.parameter))
    if isinstance(p, common.ATCommPacket):
        return AtCommand(p.frame_id, p.command, b(p.parameter))
    if isinstance(p, common.ATCommResponsePacket):
        return AtResponse(p.frame_id, p.command, AtStatus(p.real_status), b(p.command_value))
    if isinstance(p, common.ModemStatusPacket):
        return ModemStatus(ModemStatusCode(p.modem_status.code))
    if isinstance(p, common.RemoteATCommandPacket):
        return RemoteAtCommand(
            p.frame_id,
            i64(p.x64bit_dest_addr),
            p.command,
            b(p.parameter),
            i16(p.x16bit_dest_addr),
            RemoteAtOptions(p.transmit_options),
        )
    if isinstance(p, common.RemoteATCommandResponsePacket):
        return RemoteAtResponse(
            p.frame_id,
            i64(p.x64bit_source_addr),
            p.command,
            AtStatus(p.real_status),
            b(p.command_value),
            i16(p.x16bit_source_addr),
        )
    raise AssertionError(f"no translation for {type(p).__name__}")


PARSER: dict[type[Any], Any] = {
    Tx64Request: raw.TX64Packet,
    Tx16Request: raw.TX16Packet,
    Rx64Packet: raw.RX64Packet,
    Rx16Packet: raw.RX16Packet,
    TxStatus: raw.TXStatusPacket,
    TransmitRequest: common.TransmitPacket,
    ReceivePacket: common.ReceivePacket,
    TransmitStatus: common.TransmitStatusPacket,
    AtCommand: common.ATCommPacket,
    AtCommandQueued: common.ATCommQueuePacket,
    AtResponse: common.ATCommResponsePacket,
    ModemStatus: common.ModemStatusPacket,
    RemoteAtCommand: common.RemoteATCommandPacket,
    RemoteAtResponse: common.RemoteATCommandResponsePacket,
}

# Codes both libraries name (digi-xbee maps codes it does not know to UNKNOWN = 0xFF).
TX_CODES = [0x00, 0x01, 0x02, 0x03, 0x21, 0x22, 0x24, 0x25, 0x74]
DISCOVERY_CODES = [0x00, 0x01, 0x02, 0x03, 0x40]
AT_CODES = [0, 1, 2, 3, 4]
MODEM_CODES = [0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x0B, 0x0C, 0x0D]

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u64 = st.integers(0, (1 << 64) - 1)
rssi = st.integers(-255, 0)
data = st.binary(max_size=100)
cmd = st.text(st.characters(min_codepoint=0x30, max_codepoint=0x5A), min_size=2, max_size=2)

FRAMES: st.SearchStrategy[XbeeFrame] = st.one_of(
    st.builds(Tx64Request, u8, u64, data, u8.map(TxOptions)),
    st.builds(Tx16Request, u8, u16, data, u8.map(TxOptions)),
    st.builds(Rx64Packet, u64, rssi, data, u8.map(RxOptions)),
    st.builds(Rx16Packet, u16, rssi, data, u8.map(RxOptions)),
    st.builds(TxStatus, u8, st.sampled_from(TX_CODES).map(TxStatusCode)),
    st.builds(TransmitRequest, u8, u64, data, u16, u8, u8.map(TransmitOptions)),
    st.builds(ReceivePacket, u64, data, u16, u8.map(ReceiveOptions)),
    st.builds(
        TransmitStatus,
        u8,
        u16,
        u8,
        st.sampled_from(TX_CODES).map(DeliveryStatus),
        st.sampled_from(DISCOVERY_CODES).map(DiscoveryStatus),
    ),
    st.builds(AtCommand, u8, cmd, data),
    st.builds(AtCommandQueued, u8, cmd, data),
    st.builds(AtResponse, u8, cmd, st.sampled_from(AT_CODES).map(AtStatus), data),
    st.builds(ModemStatus, st.sampled_from(MODEM_CODES).map(ModemStatusCode)),
    st.builds(RemoteAtCommand, u8, u64, cmd, data, u16, u8.map(RemoteAtOptions)),
    st.builds(RemoteAtResponse, u8, u64, cmd, st.sampled_from(AT_CODES).map(AtStatus), data, u16),
)


def digi_parse(wire: bytes, ours: XbeeFrame, escaped: bool) -> XBeePacket:
    # digi-xbee's create_packet takes an unescaped frame; unescape with its own helper.
    unescaped = XBeePacket.unescape_data(bytearray(wire)) if escaped else bytearray(wire)
    mode = OperatingMode.ESCAPED_API_MODE if escaped else OperatingMode.API_MODE
    packet: XBeePacket = PARSER[type(ours)].create_packet(unescaped, mode)
    return packet


def test_every_frame_type_is_cross_checked() -> None:
    from rover_tui.link.xbee import FRAME_CLASSES

    assert set(TO_DIGI) == set(PARSER) == set(FRAME_CLASSES)


@given(FRAMES, st.booleans())
def test_frames_we_encode_parse_with_digi_to_the_same_fields(
    frame: XbeeFrame, escaped: bool
) -> None:
    wire = encode(frame, escaped)
    assert from_digi(digi_parse(wire, frame, escaped)) == frame


@given(FRAMES, st.booleans())
def test_frames_digi_builds_decode_with_ours_to_the_same_fields(
    frame: XbeeFrame, escaped: bool
) -> None:
    packet = TO_DIGI[type(frame)](frame)
    wire = bytes(packet.output(escaped=escaped))
    dec = XbeeDecoder(escaped)
    assert dec.feed(wire) + dec.flush() == [frame]
    assert wire == encode(frame, escaped)  # and byte for byte the same


def test_digi_agrees_on_the_spec_vector_with_escapes() -> None:
    packet = common.TransmitPacket(
        1, a64(0x0013A200400A0127), a16(0xFFFE), 0, 0, bytearray(b"TxData0A")
    )
    assert bytes(packet.output(escaped=True)) == bytes.fromhex(
        "7E 00 16 10 01 00 7D 33 A2 00 40 0A 01 27 FF FE 00 00 54 78 44 61 74 61 30 41 7D 33"
    )
