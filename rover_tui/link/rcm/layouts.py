"""P410 RCM wire layouts: the ``struct`` format and field order of every message.

This module owns the table that maps each message class to its msgType and its payload
layout (protocols.md §1.2-§1.6). One spec string per message gives the struct, the
encoder, the decoder and the width checks, so they cannot disagree; ``rcm.codec`` only
walks this table. It is built once at import time, never on the decode path.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from operator import itemgetter
from typing import Any, Final

from rover_tui.link.rcm.constants import _U8, _U16, _U32, MsgType
from rover_tui.link.rcm.messages import (
    ChannelizedRangeConfirm,
    ChannelizedRangeRequest,
    DataInfo,
    GetConfigConfirm,
    GetConfigRequest,
    GetStatusInfoConfirm,
    GetStatusInfoRequest,
    InvalidMessageConfirm,
    RangeConfirm,
    RangeInfo,
    RangeRequest,
    RcmConfig,
    RcmMessage,
    ReadyInfo,
    SendDataConfirm,
    SendDataRequest,
    SetConfigConfirm,
    SetConfigRequest,
    SetResponseDataConfirm,
    SetResponseDataRequest,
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
