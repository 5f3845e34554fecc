"""Digi XBee API frames (AP=1 and AP=2) as frozen dataclasses, and radio adapters.

This package owns the XBee serial API: the ``7E | length | frame data | checksum`` envelope,
the AP=2 byte escaping, the frame layouts our radios use (802.15.4 TX/RX 16- and 64-bit,
ZigBee/DigiMesh 0x10/0x90/0x8B, local and remote AT commands, modem status), and the
adapters that carry host-link frames over a radio in API or transparent mode. It is
sans-I/O, like every codec in ``rover_tui.link``: it never opens a port, sleeps or reads a
clock, so the runner, the host and the simulator share one implementation and tests feed
it bytes directly. Ports live in ``link/transport.py``; transparent-mode command
sequences are returned as bytes plus guard times, and the caller does the waiting.

Layouts and status codes: protocols.md §3, the shared spec digest (of the Digi XBee 802.15.4,
ZigBee and DigiMesh manuals and of digi-xbee ``digi/xbee/packets``). All integers are
big-endian. Addresses are plain ints; RSSI is ``rssi_dbm`` (negative, the wire byte is
-dBm).

Decisions worth knowing:

* Status codes are ``IntEnum`` subclasses that also accept codes this module does not
  name (newer firmware adds codes): an unknown byte becomes a pseudo-member named
  ``UNKNOWN_0xNN`` instead of rejecting a frame the radio really sent. Option bytes are
  ``IntFlag`` and keep unknown bits.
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

Modules (import from ``rover_tui.link.xbee``; the split is an implementation detail):

* ``constants`` - delimiters, addresses, payload limits, status codes and option bits;
* ``frames``    - the RF data frames (802.15.4 TX/RX, ZigBee 0x10/0x90/0x8B), field helpers;
* ``at_frames`` - local and remote AT command / response frames and modem status;
* ``codec``     - the frame union, envelope, escaping, ``encode`` and ``XbeeDecoder``;
* ``radio``     - radio adapters (API packetizer, transparent passthrough) and AT command mode.
"""

from __future__ import annotations

from rover_tui.link.xbee.at_frames import (
    AtCommand,
    AtCommandQueued,
    AtResponse,
    ModemStatus,
    RemoteAtCommand,
    RemoteAtResponse,
)
from rover_tui.link.xbee.codec import (
    FRAME_CLASSES,
    XbeeDecoder,
    XbeeFrame,
    checksum,
    encode,
    escape,
    frame_data,
    parse_frame_data,
)
from rover_tui.link.xbee.constants import (
    BROADCAST16,
    BROADCAST64,
    COORDINATOR64,
    DEFAULT_MAX_FRAME_DATA,
    ESCAPE,
    ESCAPE_XOR,
    ESCAPED_BYTES,
    IEEE802154_MAX_PAYLOAD,
    MAX_LENGTH_FIELD,
    SAFE_802154_PAYLOAD,
    START,
    UNKNOWN16,
    XOFF,
    XON,
    ZIGBEE_MAX_PAYLOAD,
    ZIGBEE_UNFRAGMENTED_PAYLOAD,
    AtStatus,
    DeliveryStatus,
    DiscoveryStatus,
    ModemStatusCode,
    ReceiveOptions,
    RemoteAtOptions,
    RxOptions,
    TransmitOptions,
    TxOptions,
    TxStatusCode,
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
)
from rover_tui.link.xbee.radio import (
    DEFAULT_COMMAND_TIMEOUT_S,
    DEFAULT_GUARD_TIME_S,
    CommandModeStep,
    FrameFamily,
    RadioAdapter,
    RadioEvent,
    RadioPayload,
    TransparentPassthrough,
    TxReport,
    XbeeApiPacketizer,
    at_command_line,
    command_mode_sequence,
    make_radio_adapter,
)

__all__ = [
    "BROADCAST16",
    "BROADCAST64",
    "COORDINATOR64",
    "DEFAULT_COMMAND_TIMEOUT_S",
    "DEFAULT_GUARD_TIME_S",
    "DEFAULT_MAX_FRAME_DATA",
    "ESCAPE",
    "ESCAPED_BYTES",
    "ESCAPE_XOR",
    "FRAME_CLASSES",
    "IEEE802154_MAX_PAYLOAD",
    "MAX_LENGTH_FIELD",
    "SAFE_802154_PAYLOAD",
    "START",
    "UNKNOWN16",
    "XOFF",
    "XON",
    "ZIGBEE_MAX_PAYLOAD",
    "ZIGBEE_UNFRAGMENTED_PAYLOAD",
    "AtCommand",
    "AtCommandQueued",
    "AtResponse",
    "AtStatus",
    "CommandModeStep",
    "DeliveryStatus",
    "DiscoveryStatus",
    "FrameFamily",
    "ModemStatus",
    "ModemStatusCode",
    "RadioAdapter",
    "RadioEvent",
    "RadioPayload",
    "ReceiveOptions",
    "ReceivePacket",
    "RemoteAtCommand",
    "RemoteAtOptions",
    "RemoteAtResponse",
    "Rx16Packet",
    "Rx64Packet",
    "RxOptions",
    "TransmitOptions",
    "TransmitRequest",
    "TransmitStatus",
    "TransparentPassthrough",
    "Tx16Request",
    "Tx64Request",
    "TxOptions",
    "TxReport",
    "TxStatus",
    "TxStatusCode",
    "XbeeApiPacketizer",
    "XbeeDecoder",
    "XbeeFrame",
    "at_command_line",
    "checksum",
    "command_mode_sequence",
    "encode",
    "escape",
    "frame_data",
    "make_radio_adapter",
    "parse_frame_data",
]
