"""Time Domain PulsON 410 RCM host interface: UART frames <-> frozen dataclasses.

This package owns the byte layout of every RCM message the rover uses (protocols.md §1, the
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

Modules (import from ``rover_tui.link.rcm``; the split is an implementation detail):

* ``constants`` - frame limits, msgType codes, status words, flags and their descriptions;
* ``messages``  - the frozen message dataclasses and the ``RcmMessage`` union;
* ``layouts``   - the per-message wire layout table (struct formats, field order);
* ``codec``     - value checks, encode / decode and the stream ``RcmDecoder``.
"""

from __future__ import annotations

from rover_tui.link.rcm.codec import (
    RcmDecoder,
    decode_frame,
    decode_payload,
    encode,
    encode_payload,
)
from rover_tui.link.rcm.constants import (
    _CONFIG_ANTENNA_MODES as _CONFIG_ANTENNA_MODES,  # private; the tests sample from it
)
from rover_tui.link.rcm.constants import (
    _REQUEST_ANTENNA_MODES as _REQUEST_ANTENNA_MODES,  # private; the tests sample from it
)
from rover_tui.link.rcm.constants import (
    ANTENNA_TOGGLE_FLAG,
    INTERNAL_ERROR_FLAG,
    MAX_DATA_BYTES,
    MAX_PAYLOAD_BYTES,
    MIN_PAYLOAD_BYTES,
    SYNC,
    AntennaMode,
    ConfigFlags,
    ConfirmStatus,
    LedFlags,
    MeasurementType,
    MsgType,
    RangeStatus,
    crc16,
    describe_confirm_status,
    describe_range_status,
    led_flag_names,
)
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

__all__ = [
    "ANTENNA_TOGGLE_FLAG",
    "INTERNAL_ERROR_FLAG",
    "MAX_DATA_BYTES",
    "MAX_PAYLOAD_BYTES",
    "MIN_PAYLOAD_BYTES",
    "SYNC",
    "AntennaMode",
    "ChannelizedRangeConfirm",
    "ChannelizedRangeRequest",
    "ConfigFlags",
    "ConfirmStatus",
    "DataInfo",
    "GetConfigConfirm",
    "GetConfigRequest",
    "GetStatusInfoConfirm",
    "GetStatusInfoRequest",
    "InvalidMessageConfirm",
    "LedFlags",
    "MeasurementType",
    "MsgType",
    "RangeConfirm",
    "RangeInfo",
    "RangeRequest",
    "RangeStatus",
    "RcmConfig",
    "RcmDecoder",
    "RcmMessage",
    "ReadyInfo",
    "SendDataConfirm",
    "SendDataRequest",
    "SetConfigConfirm",
    "SetConfigRequest",
    "SetResponseDataConfirm",
    "SetResponseDataRequest",
    "crc16",
    "decode_frame",
    "decode_payload",
    "describe_confirm_status",
    "describe_range_status",
    "encode",
    "encode_payload",
    "led_flag_names",
]
