"""XBee API constants and codes: delimiters, addresses, payload limits, status and option values.

This module owns the numbers of the Digi XBee serial API (protocols.md §3.2-§3.4): the AP=2
escape set, the special 16- and 64-bit addresses, the frame-data and RF-payload limits, and
the status codes and option bits of the frames our radios use. Status codes are ``IntEnum``
subclasses that also accept codes this module does not name (newer firmware adds codes):
an unknown byte becomes a pseudo-member named ``UNKNOWN_0xNN`` instead of rejecting a frame
the radio really sent. Option bytes are ``IntFlag`` and keep unknown bits.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

START = 0x7E  # frame delimiter, never escaped (§3.2)
ESCAPE = 0x7D  # AP=2: next byte is XORed with 0x20 (§3.2)
XON = 0x11
XOFF = 0x13
ESCAPE_XOR = 0x20
ESCAPED_BYTES = frozenset({START, ESCAPE, XON, XOFF})

BROADCAST16 = 0xFFFF  # 802.15.4 16-bit broadcast (§3.3)
BROADCAST64 = 0x000000000000FFFF  # 64-bit broadcast (§3.3)
UNKNOWN16 = 0xFFFE  # ZigBee "16-bit address unknown" / 802.15.4 MY = 64-bit mode
COORDINATOR64 = 0x0000000000000000  # ZigBee coordinator

# Frame data longer than this is taken for a false delimiter. The largest frames of the
# families we use are ZigBee 0x10/0x90 with a 255-byte fragmented payload (§3.4) plus a
# 14-byte header, so 512 leaves room while bounding how long a false delimiter in AP=1 can
# hold back the frames behind it.
DEFAULT_MAX_FRAME_DATA = 512
MAX_LENGTH_FIELD = 0xFFFF

# Safe RF payload per API packet (§3.4 and §4: one Digi KB revision says 94 B for
# 802.15.4, S1 manuals 100 B; ZigBee unfragmented unicast 84 B).
IEEE802154_MAX_PAYLOAD = 100
SAFE_802154_PAYLOAD = 94
ZIGBEE_UNFRAGMENTED_PAYLOAD = 84
ZIGBEE_MAX_PAYLOAD = 255


# ---------------------------------------------------------------------------------------
# Status codes and option bits (§3.3)


class _OpenIntEnum(IntEnum):
    """An IntEnum that keeps byte codes it does not name, as ``UNKNOWN_0xNN``.

    Radios with newer firmware report codes this digest does not list; decoding must not
    turn a real status frame into garbage, and the code must survive a re-encode.
    """

    @classmethod
    def _missing_(cls, value: object) -> _OpenIntEnum | None:
        if not isinstance(value, int) or not 0 <= value <= 0xFF:
            return None
        member = int.__new__(cls, value)
        member._name_ = f"UNKNOWN_0x{value:02X}"
        member._value_ = value
        # Cache it so that equal codes give the identical pseudo-member.
        return cls._value2member_map_.setdefault(value, member)  # type: ignore[return-value]


class TxStatusCode(_OpenIntEnum):
    """0x89 TX Status (802.15.4) delivery status; broadcasts report only 0 or 2."""

    SUCCESS = 0x00
    NO_ACK = 0x01
    CCA_FAILURE = 0x02
    PURGED = 0x03  # coordinator indirect-message timeout
    PAYLOAD_TOO_LARGE = 0x74  # newer firmware


class DeliveryStatus(_OpenIntEnum):
    """0x8B Transmit Status (ZigBee/DigiMesh) delivery status."""

    SUCCESS = 0x00
    MAC_ACK_FAILURE = 0x01
    CCA_FAILURE = 0x02
    INVALID_ENDPOINT = 0x15
    NETWORK_ACK_FAILURE = 0x21
    NOT_JOINED = 0x22
    SELF_ADDRESSED = 0x23
    ADDRESS_NOT_FOUND = 0x24
    ROUTE_NOT_FOUND = 0x25
    PAYLOAD_TOO_LARGE = 0x74


class DiscoveryStatus(_OpenIntEnum):
    """0x8B Transmit Status discovery overhead."""

    NONE = 0x00
    ADDRESS = 0x01
    ROUTE = 0x02
    ADDRESS_AND_ROUTE = 0x03
    EXTENDED_TIMEOUT = 0x40


class AtStatus(_OpenIntEnum):
    """0x88 / 0x97 AT command response status."""

    OK = 0x00
    ERROR = 0x01
    INVALID_COMMAND = 0x02
    INVALID_PARAMETER = 0x03
    TX_FAILURE = 0x04  # remote AT only


class ModemStatusCode(_OpenIntEnum):
    """0x8A Modem Status; 0-3 and 6 from §3.3, the others from digi-xbee ``ModemStatus``."""

    HARDWARE_RESET = 0x00
    WATCHDOG_RESET = 0x01
    ASSOCIATED = 0x02  # "joined network" on ZigBee
    DISASSOCIATED = 0x03
    SYNC_LOST = 0x04
    COORDINATOR_REALIGNMENT = 0x05
    COORDINATOR_STARTED = 0x06
    SECURITY_KEY_UPDATED = 0x07
    NETWORK_WOKE_UP = 0x0B
    NETWORK_WENT_TO_SLEEP = 0x0C
    VOLTAGE_SUPPLY_EXCEEDED = 0x0D


class TxOptions(IntFlag):
    """0x00 / 0x01 TX Request (802.15.4) options."""

    NONE = 0x00
    DISABLE_ACK = 0x01
    BROADCAST_PAN = 0x04


class RxOptions(IntFlag):
    """0x80 / 0x81 RX Packet (802.15.4) options."""

    NONE = 0x00
    ADDRESS_BROADCAST = 0x02
    PAN_BROADCAST = 0x04


class TransmitOptions(IntFlag):
    """0x10 Transmit Request (ZigBee/DigiMesh) options."""

    NONE = 0x00
    DISABLE_RETRIES = 0x01
    APS_ENCRYPTION = 0x20
    EXTENDED_TIMEOUT = 0x40


class ReceiveOptions(IntFlag):
    """0x90 Receive Packet (ZigBee/DigiMesh) options."""

    NONE = 0x00
    ACKNOWLEDGED = 0x01
    BROADCAST = 0x02
    APS_ENCRYPTED = 0x20
    FROM_END_DEVICE = 0x40


class RemoteAtOptions(IntFlag):
    """0x17 Remote AT Command options (digi-xbee ``RemoteATCmdOptions``)."""

    NONE = 0x00
    DISABLE_ACK = 0x01
    APPLY_CHANGES = 0x02
    EXTENDED_TIMEOUT = 0x40
