"""P410 RCM messages: one frozen dataclass per message the rover sends or receives.

This module owns the decoded form of every RCM message (protocols.md §1.3-§1.6) and the
``RcmMessage`` union. Field order follows the wire; ``reserved`` fields come last with a
default so that every decoded message re-encodes to the same bytes. It knows nothing of
bytes: the layouts (``rcm.layouts``) and the codec (``rcm.codec``) map these to the wire.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

from rover_tui.link.rcm.constants import AntennaMode, ConfirmStatus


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
