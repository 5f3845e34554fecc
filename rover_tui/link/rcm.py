"""Time Domain PulsON 410 RCM host interface: UART frames <-> frozen dataclasses.

This module owns the byte layout of every RCM message the rover uses (protocols.md §1, the
vendor's ``hostInterfaceRCM.h`` / ``hostInterfaceCommon.h``): ``encode`` for both
directions (the runner sends requests, the simulator sends confirms and INFOs) and the
incremental ``RcmDecoder``. It never opens a port or reads a clock, so the runner, the
simulator, replay tools and the tests all use exactly the same bytes (docs/architecture.md).

UART frame (§1.1): ``A5 A5 | u16 payload length | payload | u16 CRC-16/XMODEM of payload``,
everything big-endian. USB carries the same prefix without the CRC and UDP carries the bare
payload: ``encode_payload`` / ``decode_payload`` serve those.

Decoding rules, so that every decoded message re-encodes to the same bytes:
* reserved bytes are kept in a ``reserved`` field (default 0) instead of being dropped;
* a payload whose size is wrong for its type, or whose ``dataSize`` disagrees with the
  payload length, is ``bad_length``; a value the encoder would refuse (an antenna mode,
  PII or TX gain outside the spec) is ``bad_payload``; a type this module does not decode is
  ``unknown_type`` with the raw frame kept in the ``BadFrame``.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from enum import IntEnum, IntFlag
from operator import itemgetter
from typing import Any, Final, TypeAlias

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame, DecoderStats, RejectReason

SYNC: Final = b"\xa5\xa5"  # §1.1
MIN_PAYLOAD_BYTES: Final = 4  # msgType u16 + msgId u16 (§1.2)
# User data: <= 1000 bytes in the current header and the RangeNet spec (older header: 1024;
# §4 says use <= 1000).
MAX_DATA_BYTES: Final = 1000
# The largest message of the family is FULL_SCAN_INFO: 52-byte header + 350 x i32 (§1.5).
# Longer length fields can only be a false sync, rejected as bad_length at once instead of
# waiting for (and swallowing) up to 64 KiB of stream.
MAX_PAYLOAD_BYTES: Final = 52 + 350 * 4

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
    """A CONFIRM status in words: ``"success"``, ``"wrong message size"``, ``"internal error 0x12"``."""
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


# ---------------------------------------------------------------------------------------
# Messages. Field order follows the wire; `reserved` fields come last with a default.


@dataclass(frozen=True, slots=True)
class RcmConfig:
    """rcmConfiguration, 20 bytes (§1.6).

    ``persist`` is the persistFlag of SET_CONFIG (0 RAM only, 1 write all to flash, 2 write
    this message, 3 stage); in GET_CONFIG_CONFIRM that byte is unused and kept as sent.
    """

    node_id: int  # 1 .. 2^32-2 (0 and 0xFFFFFFFF are reserved); a P410 ships as 100
    pii: int = 7  # integration index: 2^pii pulses per symbol, 4..10 (§1.7)
    antenna_mode: int = AntennaMode.A  # 0..3, + ANTENNA_TOGGLE_FLAG
    code_channel: int = 0  # 0..6 per the appendix, 0..10 per the field text: 0..10 accepted
    antenna_delay_a_ps: int = 0  # i32 electrical delay of antenna A
    antenna_delay_b_ps: int = 0
    flags: int = 0  # ConfigFlags
    tx_gain: int = 63  # 0 lowest .. 63 highest power
    persist: int = 0


@dataclass(frozen=True, slots=True)
class SetConfigRequest:
    msg_id: int
    config: RcmConfig


@dataclass(frozen=True, slots=True)
class SetConfigConfirm:
    msg_id: int
    status: int = ConfirmStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class GetConfigRequest:
    msg_id: int


@dataclass(frozen=True, slots=True)
class GetConfigConfirm:
    msg_id: int
    config: RcmConfig
    timestamp_ms: int  # ms since radio boot
    status: int = ConfirmStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class RangeRequest:
    """SEND_RANGE_REQUEST (§1.3): one ranging conversation with ``responder_id``."""

    msg_id: int  # echoed by the CONFIRM and every INFO of this conversation
    responder_id: int  # 0xFFFFFFFF = broadcast
    antenna_mode: int = AntennaMode.A  # 0..3 or 0xFF (configured default)
    data: bytes = b""  # <= 1000 bytes sent with the request
    reserved: int = 0


@dataclass(frozen=True, slots=True)
class RangeConfirm:
    msg_id: int
    status: int = ConfirmStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class ChannelizedRangeRequest:
    """SEND_CHANNELIZED_RANGE_REQUEST (§1.3): a range request on another code channel."""

    msg_id: int
    responder_id: int
    code_channel: int
    antenna_mode: int = AntennaMode.A
    data: bytes = b""


@dataclass(frozen=True, slots=True)
class ChannelizedRangeConfirm:
    msg_id: int
    status: int = ConfirmStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class SendDataRequest:
    msg_id: int
    antenna_mode: int = AntennaMode.A
    data: bytes = b""
    reserved: int = 0


@dataclass(frozen=True, slots=True)
class SendDataConfirm:
    msg_id: int
    status: int = ConfirmStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class SetResponseDataRequest:
    """SET_RESPONSE_DATA: data a responder sends back with each range response."""

    msg_id: int
    data: bytes = b""
    reserved: int = 0  # u16


@dataclass(frozen=True, slots=True)
class SetResponseDataConfirm:
    msg_id: int
    status: int = ConfirmStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class RangeInfo:
    """RANGE_INFO / FULL_RANGE_INFO, 52-byte payload (§1.4); sent even on timeout (status 1).

    ``noise`` is called channelRiseTime in older headers (same offset 40); with ``vpeak`` it
    gives SNR ~ 20 log10(vpeak / noise). Promiscuous CRE-only INFOs for overheard packets
    carry a foreign msg_id and measurement_type 2: filter by msg_id.
    """

    msg_id: int
    responder_id: int
    range_status: int  # see describe_range_status / RangeStatus
    antenna_mode: int  # low nibble requester, high nibble responder
    stopwatch_ms: int  # duration of the conversation
    prm_mm: int  # precision range, two-way time of flight
    cre_mm: int  # coarse range (signal strength, recalibrated by PRM)
    fre_mm: int  # filtered range (on-board Kalman filter)
    prm_err_mm: int  # 1-sigma error estimates
    cre_err_mm: int
    fre_err_mm: int
    frv_mm_s: int  # filtered range velocity, signed
    frv_err_mm_s: int
    measurement_type: int  # MeasurementType bits: which ranges are valid
    req_led_flags: int  # LedFlags of the requester's receive scan
    resp_led_flags: int  # LedFlags of the responder's receive scan
    noise: int  # a.k.a. channelRiseTime (older firmware)
    vpeak: int  # max in the leading-edge window
    coarse_tof_bins: int  # signed, before leading-edge offsets
    timestamp_ms: int  # ms since radio boot
    reserved: int = 0  # the byte after measurement_type


@dataclass(frozen=True, slots=True)
class DataInfo:
    """DATA_INFO (§1.5): user data received over the air."""

    msg_id: int
    source_id: int
    noise: int
    vpeak: int
    timestamp_ms: int  # ms since boot, at reception
    antenna_id: int  # 0 A, 1 B
    data: bytes = b""
    reserved: int = 0


@dataclass(frozen=True, slots=True)
class GetStatusInfoRequest:
    msg_id: int


@dataclass(frozen=True, slots=True)
class GetStatusInfoConfirm:
    """GET_STATUS_INFO_CONFIRM, 64 bytes (hostInterfaceCommon.h; §1.6 calls the firmware
    word "FPGA version", the header calls it firmware version/year/month/day)."""

    msg_id: int
    app_version_major: int
    app_version_minor: int
    app_version_build: int
    uwb_kernel_version_major: int
    uwb_kernel_version_minor: int
    uwb_kernel_version_build: int
    firmware_version: int
    firmware_year: int
    firmware_month: int
    firmware_day: int
    serial_number: int
    board_rev: int
    bit_results: int  # built-in test, 0 = ok
    model: int  # 2 = P410
    pulser_config: int
    temperature_quarter_c: int  # i32, 0.25 degC per count
    package_version: bytes = b""  # char[32]; NUL padding stripped, padded again on encode
    status: int = ConfirmStatus.SUCCESS

    @property
    def temperature_c(self) -> float:
        return self.temperature_quarter_c / 4.0

    @property
    def package_version_text(self) -> str:
        return self.package_version.split(b"\0", 1)[0].decode("ascii", "replace")


@dataclass(frozen=True, slots=True)
class InvalidMessageConfirm:
    """Sent for an unrecognized type (status 8) or a wrong-size request (status 5)."""

    msg_id: int
    invalid_msg_type: int
    invalid_msg_id: int
    status: int = ConfirmStatus.UNRECOGNIZED_MESSAGE_TYPE


@dataclass(frozen=True, slots=True)
class ReadyInfo:
    """READY_INFO: sent after power-up, reboot or wake-up."""

    msg_id: int


RcmMessage: TypeAlias = (
    SetConfigRequest
    | SetConfigConfirm
    | GetConfigRequest
    | GetConfigConfirm
    | RangeRequest
    | RangeConfirm
    | ChannelizedRangeRequest
    | ChannelizedRangeConfirm
    | SendDataRequest
    | SendDataConfirm
    | SetResponseDataRequest
    | SetResponseDataConfirm
    | RangeInfo
    | DataInfo
    | GetStatusInfoRequest
    | GetStatusInfoConfirm
    | InvalidMessageConfirm
    | ReadyInfo
)

# ---------------------------------------------------------------------------------------
# Wire layouts. One spec string per message gives the struct, the encoder, the decoder and
# the width checks, so they cannot disagree. Tokens are ``name:code`` in wire order after
# msgType u16 (which every payload starts with, §1.2); ``config:C`` is the 20-byte
# rcmConfiguration and ``data:*`` is ``dataSize u16`` followed by that many bytes.

# rcmConfiguration (§1.6): nodeId u32, PII u16, antennaMode u8, codeChannel u8,
# antenna delay A i32 ps, delay B i32 ps, flags u16, txGain u8, persistFlag u8 = 20 B.
_CONFIG_FMT: Final = "IHBBiiHBB"
_CONFIG_NAMES: Final = tuple(f.name for f in fields(RcmConfig))

_RANGES: Final = {
    "B": (0, _U8),
    "H": (0, _U16),
    "I": (0, _U32),
    "h": (-0x8000, 0x7FFF),
    "i": (-0x8000_0000, 0x7FFF_FFFF),
}

_Reject: TypeAlias = tuple[RejectReason, str]
_Buffer: TypeAlias = bytes | bytearray


@dataclass(frozen=True, slots=True)
class _Layout:
    cls: type[RcmMessage]
    msg_type: int
    spec: str

    # Derived in __post_init__ (object.__setattr__ because the dataclass is frozen).
    struct: struct.Struct = field(init=False)
    wire: tuple[tuple[str, str], ...] = field(init=False)  # (name, code) after msgType
    config_at: int = field(init=False)  # index in the unpacked tuple, -1 if none
    has_data: bool = field(init=False)
    text_at: int = field(init=False)  # index of a char[32] field, -1 if none
    build: Callable[[tuple[Any, ...]], tuple[Any, ...]] = field(init=False)

    def __post_init__(self) -> None:
        wire = tuple((tok.split(":")[0], tok.split(":")[1]) for tok in self.spec.split())
        fmt = ">H" + "".join(
            _CONFIG_FMT if code == "C" else "H" if code == "*" else code for _, code in wire
        )
        # Index of each wire name in the unpacked tuple (msgType is index 0); the config
        # record and the data are appended as one extra element at the end.
        index: dict[str, int] = {}
        at = 1
        config_at = -1
        for name, code in wire:
            if code == "C":
                config_at = at
                at += len(_CONFIG_NAMES)
            elif code == "*":
                at += 1  # dataSize
            else:
                index[name] = at
                at += 1
        extra = at
        order = [extra if f.name in ("config", "data") else index[f.name] for f in fields(self.cls)]
        set_ = object.__setattr__
        set_(self, "struct", struct.Struct(fmt))
        set_(self, "wire", wire)
        set_(self, "config_at", config_at)
        set_(self, "has_data", wire[-1][1] == "*")
        set_(self, "text_at", next((index[n] for n, c in wire if c == "32s"), -1))
        if len(order) == 1:  # itemgetter of one index returns the item, not a 1-tuple
            only = order[0]
            set_(self, "build", lambda values: (values[only],))
        else:
            set_(self, "build", itemgetter(*order))

    @property
    def name(self) -> str:
        return MsgType(self.msg_type).name


_STATUS_SPEC: Final = "msg_id:H status:I"  # every plain CONFIRM: type, msgId, status u32 (§1.2)
_LAYOUTS: Final = (
    _Layout(SetConfigRequest, MsgType.SET_CONFIG_REQUEST, "msg_id:H config:C"),  # 24 B (§1.6)
    _Layout(SetConfigConfirm, MsgType.SET_CONFIG_CONFIRM, _STATUS_SPEC),
    _Layout(GetConfigRequest, MsgType.GET_CONFIG_REQUEST, "msg_id:H"),  # 4 B (§1.6)
    # config (byte 19 unused), timestamp u32 ms, status u32: 32 B (§1.6)
    _Layout(
        GetConfigConfirm, MsgType.GET_CONFIG_CONFIRM, "msg_id:H config:C timestamp_ms:I status:I"
    ),
    # responderId u32, antennaMode u8, reserved u8, dataSize u16, data: 12 B + n (§1.3)
    _Layout(
        RangeRequest,
        MsgType.SEND_RANGE_REQUEST,
        "msg_id:H responder_id:I antenna_mode:B reserved:B data:*",
    ),
    _Layout(RangeConfirm, MsgType.SEND_RANGE_CONFIRM, _STATUS_SPEC),  # 8 B (§1.3)
    # as SEND_RANGE_REQUEST with codeChannel in the reserved byte (§1.3)
    _Layout(
        ChannelizedRangeRequest,
        MsgType.SEND_CHANNELIZED_RANGE_REQUEST,
        "msg_id:H responder_id:I antenna_mode:B code_channel:B data:*",
    ),
    _Layout(ChannelizedRangeConfirm, MsgType.SEND_CHANNELIZED_RANGE_CONFIRM, _STATUS_SPEC),
    # antennaMode u8, reserved u8, dataSize u16, data: 8 B + n (§1.3)
    _Layout(
        SendDataRequest, MsgType.SEND_DATA_REQUEST, "msg_id:H antenna_mode:B reserved:B data:*"
    ),
    _Layout(SendDataConfirm, MsgType.SEND_DATA_CONFIRM, _STATUS_SPEC),
    # reserved u16, dataSize u16, data: 8 B + n (§1.3)
    _Layout(
        SetResponseDataRequest, MsgType.SET_RESPONSE_DATA_REQUEST, "msg_id:H reserved:H data:*"
    ),
    _Layout(SetResponseDataConfirm, MsgType.SET_RESPONSE_DATA_CONFIRM, _STATUS_SPEC),
    # 52 B (§1.4): responderId u32, status u8, antenna u8, stopwatch u16 ms, PRM/CRE/FRE
    # u32 mm, their errors u16 mm, FRV i16 mm/s, FRV err u16, measurementType u8,
    # reserved u8, LED flags 2 x u16, noise u16, vPeak u16, coarseTOFInBins i32, timestamp u32
    _Layout(
        RangeInfo,
        MsgType.RANGE_INFO,
        "msg_id:H responder_id:I range_status:B antenna_mode:B stopwatch_ms:H"
        " prm_mm:I cre_mm:I fre_mm:I prm_err_mm:H cre_err_mm:H fre_err_mm:H"
        " frv_mm_s:h frv_err_mm_s:H measurement_type:B reserved:B"
        " req_led_flags:H resp_led_flags:H noise:H vpeak:H coarse_tof_bins:i timestamp_ms:I",
    ),
    # 20 B + n (§1.5): sourceId u32, noise u16, vPeak u16, timestamp u32 ms, antennaId u8,
    # reserved u8, dataSize u16, data
    _Layout(
        DataInfo,
        MsgType.DATA_INFO,
        "msg_id:H source_id:I noise:H vpeak:H timestamp_ms:I antenna_id:B reserved:B data:*",
    ),
    _Layout(GetStatusInfoRequest, MsgType.GET_STATUS_INFO_REQUEST, "msg_id:H"),
    # 64 B (§1.6 / hostInterfaceCommon.h): app major, minor u8, build u16; kernel the same;
    # firmware version, year, month, day u8; serial u32; board rev, BIT, model, pulser u8;
    # temperature i32 (0.25 degC); char[32] package version; status u32
    _Layout(
        GetStatusInfoConfirm,
        MsgType.GET_STATUS_INFO_CONFIRM,
        "msg_id:H app_version_major:B app_version_minor:B app_version_build:H"
        " uwb_kernel_version_major:B uwb_kernel_version_minor:B uwb_kernel_version_build:H"
        " firmware_version:B firmware_year:B firmware_month:B firmware_day:B serial_number:I"
        " board_rev:B bit_results:B model:B pulser_config:B temperature_quarter_c:i"
        " package_version:32s status:I",
    ),
    # bad msgType u16, bad msgId u16, status u32: 12 B (§1.6)
    _Layout(
        InvalidMessageConfirm,
        MsgType.INVALID_MESSAGE_CONFIRM,
        "msg_id:H invalid_msg_type:H invalid_msg_id:H status:I",
    ),
    _Layout(ReadyInfo, MsgType.READY_INFO, "msg_id:H"),  # 4 B (§1.2)
)
_BY_CLASS: Final[dict[type, _Layout]] = {lay.cls: lay for lay in _LAYOUTS}
_BY_TYPE: Final[dict[int, _Layout]] = {lay.msg_type: lay for lay in _LAYOUTS}
_FRAME_HEAD = struct.Struct(">2sH")  # sync, payload length (§1.1)
_CRC = struct.Struct(">H")  # CRC-16/XMODEM, big-endian, after the payload (§1.1)


# ---------------------------------------------------------------------------------------
# Spec-level value checks, shared by encode (LinkProtocolError) and decode (bad_payload),
# so that whatever decodes also re-encodes.


def _config_problem(config: RcmConfig, owner: str) -> str | None:
    """Values the spec forbids in a configuration record (§1.6, §1.7)."""
    if not 1 <= config.node_id <= _U32 - 1:
        return f"{owner}.node_id: 0 and 0xFFFFFFFF are reserved, got {config.node_id}"
    if not 4 <= config.pii <= 10:
        return f"{owner}.pii: expected 4..10, got {config.pii}"
    if config.antenna_mode not in _CONFIG_ANTENNA_MODES:
        return f"{owner}.antenna_mode: expected 0..3 (+0x80 toggle), got {config.antenna_mode}"
    if config.code_channel > 10:
        return f"{owner}.code_channel: expected 0..10, got {config.code_channel}"
    if config.tx_gain > 63:
        return f"{owner}.tx_gain: expected 0..63, got {config.tx_gain}"
    return None


def _problem(msg: RcmMessage) -> str | None:
    owner = type(msg).__name__
    if isinstance(msg, SetConfigRequest):
        problem = _config_problem(msg.config, "SetConfigRequest.config")
        if problem is None and msg.config.persist > 3:
            problem = f"SetConfigRequest.config.persist: expected 0..3, got {msg.config.persist}"
        return problem
    if isinstance(msg, GetConfigConfirm):
        # byte 19 (persist) is unused in a confirm: any value is kept as sent
        return _config_problem(msg.config, "GetConfigConfirm.config")
    if isinstance(msg, (RangeRequest, ChannelizedRangeRequest, SendDataRequest)):
        if msg.antenna_mode not in _REQUEST_ANTENNA_MODES:
            return f"{owner}.antenna_mode: expected 0, 1, 2, 3 or 255, got {msg.antenna_mode}"
        if isinstance(msg, ChannelizedRangeRequest) and msg.code_channel > 10:
            return f"{owner}.code_channel: expected 0..10, got {msg.code_channel}"
    return None


_CHECKED: Final = (
    SetConfigRequest,
    GetConfigConfirm,
    RangeRequest,
    ChannelizedRangeRequest,
    SendDataRequest,
)


# ---------------------------------------------------------------------------------------
# Encoding.


def _check_width(value: object, code: str, where: str) -> None:
    if code == "*":
        if not isinstance(value, (bytes, bytearray)):
            raise LinkProtocolError(f"{where}: expected bytes, got {type(value).__name__}")
        if len(value) > MAX_DATA_BYTES:
            raise LinkProtocolError(f"{where}: at most {MAX_DATA_BYTES} bytes, got {len(value)}")
    elif code == "32s":
        if not isinstance(value, (bytes, bytearray)) or len(value) > 32:
            raise LinkProtocolError(f"{where}: expected at most 32 bytes, got {value!r}")
    else:
        low, high = _RANGES[code]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise LinkProtocolError(f"{where}: expected an int in {low}..{high}, got {value!r}")


def encode_payload(msg: RcmMessage) -> bytes:
    """The bare payload (UDP form, §1.1). Raises LinkProtocolError naming a bad field."""
    layout = _BY_CLASS.get(type(msg))
    if layout is None:
        raise LinkProtocolError(f"not an RCM message: {type(msg).__name__}")
    owner = type(msg).__name__
    values: list[Any] = [layout.msg_type]
    data = b""
    for name, code in layout.wire:
        value = getattr(msg, name)
        if code == "C":
            if not isinstance(value, RcmConfig):
                raise LinkProtocolError(f"{owner}.config: expected RcmConfig, got {value!r}")
            for cname, ccode in zip(_CONFIG_NAMES, _CONFIG_FMT, strict=True):
                _check_width(getattr(value, cname), ccode, f"{owner}.config.{cname}")
                values.append(getattr(value, cname))
        elif code == "*":
            _check_width(value, code, f"{owner}.{name}")
            data = bytes(value)
            values.append(len(data))
        else:
            _check_width(value, code, f"{owner}.{name}")
            values.append(value)
    if isinstance(msg, _CHECKED):
        problem = _problem(msg)
        if problem is not None:
            raise LinkProtocolError(problem)
    return layout.struct.pack(*values) + data


def encode(msg: RcmMessage) -> bytes:
    """The UART frame: ``A5 A5 | length | payload | CRC`` (§1.1)."""
    payload = encode_payload(msg)
    crc = binascii.crc_hqx(payload, 0)
    return _FRAME_HEAD.pack(SYNC, len(payload)) + payload + _CRC.pack(crc)


# ---------------------------------------------------------------------------------------
# Decoding.


def _type_name(msg_type: int) -> str:
    try:
        return f"{MsgType(msg_type).name} (0x{msg_type:04X})"
    except ValueError:
        return f"0x{msg_type:04X}"


def _decode_at(buf: _Buffer, off: int, n: int) -> RcmMessage | _Reject:
    """Decode the n-byte payload at ``buf[off:]`` (n >= MIN_PAYLOAD_BYTES) in place."""
    layout = _BY_TYPE.get((buf[off] << 8) | buf[off + 1])
    if layout is None:
        msg_type = (buf[off] << 8) | buf[off + 1]
        return ("unknown_type", f"msgType {_type_name(msg_type)} is not decoded")
    size = layout.struct.size
    if layout.has_data:
        if n < size:
            return ("bad_length", f"{layout.name} payload is {n} bytes, expected >= {size}")
        values = layout.struct.unpack_from(buf, off)
        data_size = values[-1]
        if data_size > MAX_DATA_BYTES:
            return ("bad_length", f"{layout.name} dataSize {data_size} > {MAX_DATA_BYTES}")
        if size + data_size != n:
            detail = f"{layout.name} dataSize {data_size} but {n - size} data bytes follow"
            return ("bad_length", detail)
        msg: RcmMessage = layout.cls(*layout.build(values + (bytes(buf[off + size : off + n]),)))
    else:
        if n != size:
            return ("bad_length", f"{layout.name} payload is {n} bytes, expected {size}")
        values = layout.struct.unpack_from(buf, off)
        if layout.config_at >= 0:
            at = layout.config_at
            config = RcmConfig(*values[at : at + len(_CONFIG_NAMES)])
            msg = layout.cls(*layout.build(values + (config,)))
        elif layout.text_at >= 0:
            at = layout.text_at
            values = values[:at] + (values[at].rstrip(b"\0"),) + values[at + 1 :]
            msg = layout.cls(*layout.build(values))
        else:
            msg = layout.cls(*layout.build(values))
    if isinstance(msg, _CHECKED):
        problem = _problem(msg)
        if problem is not None:
            return ("bad_payload", problem)
    return msg


def decode_payload(payload: bytes, offset: int = 0) -> RcmMessage | BadFrame:
    """Decode a bare payload (UDP form, or the USB form after its 4-byte prefix)."""
    n = len(payload)
    if n < MIN_PAYLOAD_BYTES:
        return BadFrame("bad_length", offset, bytes(payload), f"payload of {n} bytes < 4")
    result = _decode_at(payload, 0, n)
    if isinstance(result, tuple):
        return BadFrame(result[0], offset, bytes(payload), result[1])
    return result


def decode_frame(frame: bytes, offset: int = 0) -> RcmMessage | BadFrame:
    """Decode exactly one complete UART frame (sync, length, payload, CRC)."""
    raw = bytes(frame)
    if raw[:2] != SYNC[: len(raw)]:
        return BadFrame("bad_payload", offset, raw, "a frame starts with A5 A5")
    if len(raw) < 4:
        return BadFrame("truncated", offset, raw, "stream ended inside the frame header")
    _, length = _FRAME_HEAD.unpack_from(raw)
    if not MIN_PAYLOAD_BYTES <= length <= MAX_PAYLOAD_BYTES:
        detail = f"length field {length} outside {MIN_PAYLOAD_BYTES}..{MAX_PAYLOAD_BYTES}"
        return BadFrame("bad_length", offset, raw, detail)
    end = 4 + length + 2
    if len(raw) < end:
        return BadFrame("truncated", offset, raw, f"frame needs {end} bytes, got {len(raw)}")
    if len(raw) > end:
        return BadFrame("bad_length", offset, raw, f"{len(raw) - end} bytes after the CRC")
    (crc,) = _CRC.unpack_from(raw, end - 2)
    if binascii.crc_hqx(raw[4 : end - 2], 0) != crc:
        return BadFrame("bad_checksum", offset, raw, f"CRC 0x{crc:04X} does not match the payload")
    result = _decode_at(raw, 4, length)
    if isinstance(result, tuple):
        return BadFrame(result[0], offset, raw, result[1])
    return result


class RcmDecoder:
    """Incremental UART decoder (docs/architecture.md "Stream decoder contract").

    ``feed`` appends bytes, finds ``A5 A5`` with ``bytes.find``, and returns complete
    messages and rejected candidates in stream order. A rejected candidate resumes the hunt
    one byte after its sync, so a real frame hidden behind a false sync is still found.
    """

    __slots__ = ("_base", "_buf", "stats")

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]

    def feed(self, data: bytes) -> list[RcmMessage | BadFrame]:
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[RcmMessage | BadFrame] = []
        stats = self.stats
        pos = 0
        crc_hqx = binascii.crc_hqx
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                # Keep a final A5: it may be the first half of the next sync.
                keep = n - 1 if n > pos and buf[n - 1] == 0xA5 else n
                stats.bytes_skipped += keep - pos
                pos = keep
                break
            if i > pos:
                stats.bytes_skipped += i - pos
                pos = i
            if n - i < 4:
                break
            length = (buf[i + 2] << 8) | buf[i + 3]
            if length < MIN_PAYLOAD_BYTES or length > MAX_PAYLOAD_BYTES:
                detail = f"length field {length} outside {MIN_PAYLOAD_BYTES}..{MAX_PAYLOAD_BYTES}"
                out.append(self._reject("bad_length", i, i + 4, detail))
                pos = i + 1
                continue
            end = i + length + 6
            if end > n:
                break
            if crc_hqx(buf[i + 4 : end - 2], 0) != (buf[end - 2] << 8) | buf[end - 1]:
                out.append(self._reject("bad_checksum", i, end, "CRC does not match the payload"))
                pos = i + 1
                continue
            result = _decode_at(buf, i + 4, length)
            if isinstance(result, tuple):
                out.append(self._reject(result[0], i, end, result[1]))
                pos = i + 1
                continue
            out.append(result)
            stats.frames += 1
            pos = end
        if pos:
            del buf[:pos]
            self._base += pos
        return out

    def flush(self) -> list[BadFrame]:
        """End of stream: a pending partial frame becomes one ``truncated`` BadFrame."""
        buf = self._buf
        out: list[BadFrame] = []
        if buf[:2] == SYNC:
            self.stats.reject("truncated")
            out.append(
                BadFrame(
                    "truncated",
                    self._base,
                    bytes(buf),
                    f"stream ended {len(buf)} bytes into a frame",
                )
            )
        self.stats.bytes_skipped += len(buf)
        self._base += len(buf)
        buf.clear()
        return out

    def _reject(self, reason: RejectReason, start: int, end: int, detail: str) -> BadFrame:
        # The sync byte is given up; the rest is hunted again (and counted when skipped).
        self.stats.reject(reason)
        self.stats.bytes_skipped += 1
        return BadFrame(reason, self._base + start, bytes(self._buf[start:end]), detail)
