"""P410 RCM protocol constants and enums: frame limits, msgType codes, status words, flags.

This module owns the numbers of the Time Domain host interface (protocols.md §1, the
vendor's ``hostInterfaceRCM.h`` / ``hostInterfaceCommon.h``) and the helpers that put them
in words (``describe_confirm_status``, ``describe_range_status``, ``led_flag_names``). It
has no message classes and no byte layout, so the messages, the layouts and the codec can
all import it without a cycle.
"""

from __future__ import annotations

import binascii
from enum import IntEnum, IntFlag
from typing import Final

SYNC: Final = b"\xa5\xa5"  # §1.1
MIN_PAYLOAD_BYTES: Final = 4  # msgType u16 + msgId u16 (§1.2)
# User data: <= 1000 bytes in the current header and the RangeNet spec (older header: 1024;
# §4 says use <= 1000).
MAX_DATA_BYTES: Final = 1000
# The largest message of the family is FULL_SCAN_INFO: 52-byte header + 350 x i32 (§1.5).
# Longer length fields can only be a false sync, rejected as bad_length at once instead of
# waiting for (and swallowing) up to 64 KiB of stream.
MAX_PAYLOAD_BYTES: Final = 52 + 350 * 4
RANGE_INFO_FRAME_BYTES: Final = 58  # A5 A5, u16 length, 52-byte payload, CRC (§1.4)
READY_INFO_FRAME_BYTES: Final = 10  # A5 A5, u16 length, msgType + msgId, CRC

# Precision range (conversation) time by PII, s (§1.7; thesis fig. 2.6.5): the runner's
# request timing and the simulated radio's answer time both use it.
PII_CONVERSATION_S: Final[dict[int, float]] = {
    4: 0.0065, 5: 0.0085, 6: 0.0125, 7: 0.020, 8: 0.036, 9: 0.067, 10: 0.132,
}  # fmt: skip

_U8: Final = 0xFF
_U16: Final = 0xFFFF
_U32: Final = 0xFFFF_FFFF


def crc16(payload: bytes | bytearray) -> int:
    """CRC-16/XMODEM (poly 0x1021, init 0, no reflection, no xor-out) over the payload (§1.1)."""
    return binascii.crc_hqx(payload, 0)


class MsgType(IntEnum):
    """msgType codes (§1.2). CONFIRM = REQUEST + 0x100; INFOs are unsolicited."""

    SET_CONFIG_REQUEST = 0x0001
    SET_CONFIG_CONFIRM = 0x0101
    GET_CONFIG_REQUEST = 0x0002
    GET_CONFIG_CONFIRM = 0x0102
    SEND_RANGE_REQUEST = 0x0003
    SEND_RANGE_CONFIRM = 0x0103
    SEND_DATA_REQUEST = 0x0004
    SEND_DATA_CONFIRM = 0x0104
    SET_RESPONSE_DATA_REQUEST = 0x0005
    SET_RESPONSE_DATA_CONFIRM = 0x0105
    SEND_CHANNELIZED_RANGE_REQUEST = 0x0006
    SEND_CHANNELIZED_RANGE_CONFIRM = 0x0106
    RANGE_INFO = 0x0201  # FULL_RANGE_INFO in newer headers, same 52 bytes (§4)
    DATA_INFO = 0x0202
    SCAN_INFO = 0x0203  # not decoded: returned as unknown_type with its bytes
    ECHOED_RANGE_INFO = 0x0204  # not decoded
    SMALL_RANGE_INFO = 0x0205  # not decoded (RangeNet spec says 0x3201, §4)
    GET_STATUS_INFO_REQUEST = 0xF001
    GET_STATUS_INFO_CONFIRM = 0xF101
    REBOOT_REQUEST = 0xF002  # not decoded
    REBOOT_CONFIRM = 0xF102  # not decoded
    INVALID_MESSAGE_CONFIRM = 0xF10C
    FULL_SCAN_INFO = 0xF201  # not decoded
    READY_INFO = 0xF202


class ConfirmStatus(IntEnum):
    """CONFIRM status u32 (§1.2); ``0x80000000 | code`` is an internal error."""

    SUCCESS = 0
    GENERIC_FAILURE = 1
    WRONG_OPMODE = 2
    UNSUPPORTED_VALUE = 3
    INVALID_DURING_SLEEP = 4
    WRONG_MESSAGE_SIZE = 5
    NOT_ENABLED = 6
    WRONG_BUFFER_SIZE = 7
    UNRECOGNIZED_MESSAGE_TYPE = 8


INTERNAL_ERROR_FLAG: Final = 0x8000_0000


def describe_confirm_status(status: int) -> str:
    """A CONFIRM status in words: ``"success"``, ``"wrong message size"``,
    ``"internal error 0x12"``."""
    if status & INTERNAL_ERROR_FLAG:
        return f"internal error 0x{status & ~INTERNAL_ERROR_FLAG:X}"
    try:
        return ConfirmStatus(status).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown status {status}"


class AntennaMode(IntEnum):
    """antennaMode of requests and of the configuration record (§1.3, §1.6)."""

    A = 0  # TX A / RX A
    B = 1  # TX B / RX B
    TX_A_RX_B = 2
    TX_B_RX_A = 3
    DEFAULT = 0xFF  # requests only: use the configured antenna


ANTENNA_TOGGLE_FLAG: Final = 0x80  # config record only: toggle antenna after each response
_REQUEST_ANTENNA_MODES: Final = frozenset((0, 1, 2, 3, 0xFF))
_CONFIG_ANTENNA_MODES: Final = frozenset((0, 1, 2, 3, 0x80, 0x81, 0x82, 0x83))


class ConfigFlags(IntFlag):
    """rcmConfiguration.flags bits (§1.6)."""

    SEND_SCAN_INFO = 1 << 0
    SEND_FULL_SCAN_INFO = 1 << 1
    DISABLE_FAN = 1 << 2
    SCAN_WITH_DATA = 1 << 3
    DISABLE_CRE_RANGES = 1 << 4  # stops the promiscuous CRE-only RANGE_INFOs (§1.4)
    SINGLE_SIDED_CCI_CHECK = 1 << 5
    LOS_NLOS_MISMATCH_AS_CCI = 1 << 6
    ECHO_LAST_RANGE = 1 << 7
    SEND_SMALL_RANGE_INFO = 1 << 8
    ENABLE_OTA = 1 << 9


class LedFlags(IntFlag):
    """Leading-edge-detection flags of one side of a conversation (§1.4, RangeNet spec)."""

    SATURATED = 0x01
    SCAN_WINDOW_SHORT = 0x02
    SNR_LOW = 0x04
    LOS = 0x08
    NLOS = 0x10


_LED_FLAG_WORDS: Final = (
    (LedFlags.SATURATED, "saturated"),
    (LedFlags.SCAN_WINDOW_SHORT, "scan window too short"),
    (LedFlags.SNR_LOW, "SNR too low"),
    (LedFlags.LOS, "LOS"),
    (LedFlags.NLOS, "NLOS"),
)


def led_flag_names(flags: int) -> tuple[str, ...]:
    """The set LED flags as words, in bit order; unknown bits as ``"bit 0x20"``."""
    words = [word for bit, word in _LED_FLAG_WORDS if flags & bit]
    rest = flags & ~0x1F
    bit = 0x20
    while rest:
        if rest & bit:
            words.append(f"bit 0x{bit:X}")
            rest &= ~bit
        bit <<= 1
    return tuple(words)


class RangeStatus(IntEnum):
    """rangeStatus values (§1.4). Codes 0, 1, 3, 5, 7, 9, 11 stand alone; the others are bits."""

    SUCCESS = 0
    TIMEOUT = 1
    REQUESTER_LED_FAILURE = 2  # bit, combinable
    VIRTUAL_CARRIER_SENSE = 3
    RESPONDER_LED_FAILURE = 4  # bit, combinable
    REQUESTER_RX_WEAK = 5
    RESPONDER_RX_WEAK = 7
    COCHANNEL_INTERFERENCE = 9  # newer header only
    LOS_NLOS_MISMATCH = 11
    RANGE_OUT_OF_BOUNDS = 32  # bit, combinable
    CRE_ONLY_UPDATE = 64  # bit, combinable: coarse update, no PRM


_RANGE_STATUS_CODES: Final = {
    1: "timeout",
    3: "virtual carrier sense: radio or channel busy",
    5: "requester RX weak signal (>10 dB SNR mismatch)",
    7: "responder RX weak signal (>10 dB SNR mismatch)",
    9: "co-channel interference",
    11: "LOS/NLOS mismatch between the two legs",
}
_RANGE_STATUS_LOW_BITS: Final = ((2, "requester LED failure"), (4, "responder LED failure"))
_RANGE_STATUS_HIGH_BITS: Final = ((32, "range out of bounds"), (64, "CRE-only update (no PRM)"))


def describe_range_status(status: int) -> str:
    """A rangeStatus in words, e.g. ``"requester LED failure, responder LED failure"`` for 6.

    The low five bits are either one exclusive code (odd values 1..11) or a combination of
    the LED-failure bits 2 and 4; bits 32 and 64 combine with anything (§1.4).
    """
    low = status & 0x1F
    parts: list[str] = []
    if low in _RANGE_STATUS_CODES:
        parts.append(_RANGE_STATUS_CODES[low])
    elif low & ~0x06 == 0:
        parts.extend(word for bit, word in _RANGE_STATUS_LOW_BITS if low & bit)
    else:
        parts.append(f"unknown code {low}")
    parts.extend(word for bit, word in _RANGE_STATUS_HIGH_BITS if status & bit)
    rest = status & ~0x7F
    if rest:
        parts.append(f"unknown bits 0x{rest:X}")
    return ", ".join(parts) if parts else "success"


class MeasurementType(IntFlag):
    """rangeMeasurementType bits: which ranges of a RANGE_INFO are valid (§1.4)."""

    PRM = 1  # precision range (two-way time of flight)
    CRE = 2  # coarse range estimate (signal strength)
    FRE = 4  # filtered range estimate
