"""Xsens Xbus identifiers and messages: MIDs, XDIs, enums and one frozen dataclass per message.

This module owns the decoded form of the MTi-3 conversation (protocols.md §2.2-§2.4): the
config handshake (WakeUp, GoToConfig, SetOutputConfiguration, GoToMeasurement, ...), the
MTData2 sample and the ``XbusMessage`` union, plus the identifiers and limits they are
built from. It knows nothing of bytes: ``xbus.mtdata2`` and ``xbus.codec`` map these to
the wire. Every message keeps the BID it was sent with (default 0xFF).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Final, NamedTuple, TypeAlias

PREAMBLE: Final = 0xFA  # §2.1
BID_MASTER: Final = 0xFF  # the bus identifier of a lone MTi; replies echo the request's BID
MAX_STANDARD_LEN: Final = 254  # LEN = 0xFF announces the extended u16 length (§2.1)
MAX_EXTENDED_LEN: Final = 2048
MAX_OUTPUT_ENTRIES: Final = 32  # SetOutputConfiguration (§2.3)
RATE_MAX: Final = 0xFFFF  # output "rate" meaning as fast as possible; also for time/status


class Mid(IntEnum):
    """Message identifiers (§2.2). Ack = request + 1."""

    REQ_DID = 0x00
    DEVICE_ID = 0x01
    GO_TO_MEASUREMENT = 0x10
    GO_TO_MEASUREMENT_ACK = 0x11
    REQ_FW_REV = 0x12
    FIRMWARE_REV = 0x13
    REQ_PRODUCT_CODE = 0x1C
    PRODUCT_CODE = 0x1D
    GO_TO_CONFIG = 0x30
    GO_TO_CONFIG_ACK = 0x31
    MT_DATA2 = 0x36
    WAKE_UP = 0x3E
    WAKE_UP_ACK = 0x3F
    RESET = 0x40
    RESET_ACK = 0x41
    ERROR = 0x42
    SET_OUTPUT_CONFIGURATION = 0xC0
    SET_OUTPUT_CONFIGURATION_ACK = 0xC1


class XbusErrorCode(IntEnum):
    """The Error message's code byte as a lone MTi-3 sends it (§2.2)."""

    INVALID_PERIOD = 0x03
    INVALID_MESSAGE = 0x04  # invalid or unimplemented message
    TIMER_OVERFLOW = 0x1E
    BAUD_OUT_OF_RANGE = 0x20
    INVALID_PARAMETER = 0x21
    DEVICE_ERROR = 0x28
    DATA_OVERFLOW = 0x29  # baud rate too low for the configured output
    BUFFER_OVERFLOW = 0x2A


class CoordinateFrame(IntEnum):
    """XDI bits 3-2: the frame of orientation outputs (§2.4)."""

    ENU = 0x0  # default
    NED = 0x4
    NWU = 0x8


class Precision(IntEnum):
    """XDI bits 1-0: the number format of float outputs (§2.4)."""

    FLOAT32 = 0x0  # 4 B
    FIXED12_20 = 0x1  # i32 = round(x * 2^20), 4 B
    FIXED16_32 = 0x2  # 6 B: u32 fraction then i16 integer part
    FLOAT64 = 0x3  # 8 B


class Xdi(IntEnum):
    """MTData2 data identifiers with frame and precision bits clear (§2.4)."""

    TEMPERATURE = 0x0810
    UTC_TIME = 0x1010
    PACKET_COUNTER = 0x1020
    SAMPLE_TIME_FINE = 0x1060
    QUATERNION = 0x2010
    ROTATION_MATRIX = 0x2020
    EULER_ANGLES = 0x2030
    DELTA_V = 0x4010
    ACCELERATION = 0x4020
    FREE_ACCELERATION = 0x4030
    RATE_OF_TURN = 0x8020
    DELTA_Q = 0x8030
    MAGNETIC_FIELD = 0xC020
    STATUS_BYTE = 0xE010
    STATUS_WORD = 0xE020


class OutputConfigEntry(NamedTuple):
    """One SetOutputConfiguration entry (§2.3); a plain ``(xdi, rate_hz)`` tuple compares equal."""

    xdi: int  # full XDI, frame and precision bits included
    rate_hz: int  # 0 or RATE_MAX = max rate; time and status items ignore it


@dataclass(frozen=True, slots=True)
class WakeUp:
    """Sent by the device at power-up; answer with WakeUpAck within 500 ms to stay in Config."""

    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class WakeUpAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToConfig:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToConfigAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToMeasurement:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class GoToMeasurementAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class Reset:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ResetAck:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ReqDID:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class DeviceID:
    device_id: int  # u32
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ReqFWRev:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class FirmwareRev:
    """3 bytes per the Xbus digest; some devices append build number and SCM revision (u32
    each, 11 bytes in all; xsens_driver notes "some devices send 11 bytes")."""

    major: int
    minor: int
    revision: int
    build_number: int | None = None
    scm_revision: int | None = None
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ReqProductCode:
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class ProductCode:
    product_code: str  # ASCII as sent, padding included; see ``name``
    bid: int = BID_MASTER

    @property
    def name(self) -> str:
        return self.product_code.rstrip("\0 ")


@dataclass(frozen=True, slots=True)
class Error:
    code: XbusErrorCode | int  # unknown codes stay plain ints
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class SetOutputConfiguration:
    """Config state only. No entries = a query: the Ack returns the current configuration."""

    entries: tuple[OutputConfigEntry, ...] = ()
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class SetOutputConfigurationAck:
    """Echoes the configuration the device applied."""

    entries: tuple[OutputConfigEntry, ...] = ()
    bid: int = BID_MASTER


@dataclass(frozen=True, slots=True)
class UtcTime:
    """MTData2 UtcTime (XDI 0x1010, 12 B, §2.4)."""

    nanosecond: int  # u32, within the second
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    valid_flags: int  # u8


Vec3: TypeAlias = tuple[float, float, float]
Vec4: TypeAlias = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class MtData2:
    """One MTData2 message (§2.4). Absent outputs are None.

    Build one by name, e.g. ``MtData2(packet_counter=7, euler_deg=(0.0, 1.5, 90.0))``: with
    ``layout=None`` the items are encoded in XDI order (the value fields' order below), in
    ``precision``, orientation outputs tagged with ``frame``, then ``unknown_items``.
    A decoded frame that differs from that keeps its wire XDIs in ``layout``; ``frame`` and
    ``precision`` then describe its (first) orientation and float items. They are on the
    wire only through such items: without any, they decode as ENU and FLOAT32.
    """

    temperature_c: float | None = None
    utc_time: UtcTime | None = None
    packet_counter: int | None = None  # u16, wraps
    sample_time_fine: int | None = None  # u32, 10 kHz ticks
    quaternion: Vec4 | None = None  # q0 (real), q1, q2, q3
    rotation_matrix: tuple[float, ...] | None = None  # 9 values, wire order (§4: unconfirmed)
    euler_deg: Vec3 | None = None  # roll, pitch, yaw (§2.5)
    delta_v_m_s: Vec3 | None = None
    acc_m_s2: Vec3 | None = None  # with gravity
    free_acc_m_s2: Vec3 | None = None  # gravity removed
    rate_of_turn_rad_s: Vec3 | None = None
    delta_q: Vec4 | None = None
    mag_au: Vec3 | None = None  # earth field = 1
    status_byte: int | None = None
    status_word: int | None = None  # b0 self-test ok, b1 filter valid, b2 GNSS fix
    frame: CoordinateFrame = CoordinateFrame.ENU
    precision: Precision = Precision.FLOAT32
    layout: tuple[int, ...] | None = None  # wire XDIs when not the encoder's own order
    unknown_items: tuple[tuple[int, bytes], ...] = ()  # (xdi, raw value), wire order
    bid: int = BID_MASTER


XbusMessage: TypeAlias = (
    WakeUp
    | WakeUpAck
    | GoToConfig
    | GoToConfigAck
    | GoToMeasurement
    | GoToMeasurementAck
    | Reset
    | ResetAck
    | ReqDID
    | DeviceID
    | ReqFWRev
    | FirmwareRev
    | ReqProductCode
    | ProductCode
    | Error
    | SetOutputConfiguration
    | SetOutputConfigurationAck
    | MtData2
)
