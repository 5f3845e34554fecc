"""Xsens MTi Xbus low-level protocol: frames <-> frozen dataclasses (protocols.md §2).

This package owns the bytes of the MTi-3 conversation: the config handshake (WakeUp,
GoToConfig, SetOutputConfiguration, GoToMeasurement, ...) and the MTData2 stream. It never
opens a port or reads a clock, so the runner, the simulator and replay tools share one
codec (docs/architecture.md).

Frame (§2.1): ``FA | BID | MID | LEN | [u16 extended length if LEN = FF] | DATA | CS`` with
``(BID + MID + LEN [+ EXT] + DATA + CS) mod 256 == 0``. A frame with a valid checksum and
an unknown MID is returned as a ``BadFrame("unknown_type")`` carrying its raw bytes.

MTData2 (§2.4) is decoded into named, unit-carrying fields. What is needed to rebuild the
exact bytes is kept too: ``layout`` (the XDIs in wire order, with their frame and precision
bits) when the frame is not in the order and precision the encoder would choose by itself,
and ``unknown_items`` (XDIs this module does not name, raw). So ``encode(decode(b)) == b``
for device frames, and ``decode(encode(m)) == m`` for messages built by hand, whose
``layout`` is ``None``. One exception: a float32 signalling-NaN bit pattern comes back as a
quiet NaN (CPython converts float32 through a C double).

Modules (import from ``rover_tui.link.xbus``; the split is an implementation detail):

* ``messages`` - MIDs, XDIs, enums, limits and the frozen message dataclasses;
* ``mtdata2``  - the MTData2 item table and its decoder / encoder (with the fast path);
* ``codec``    - framing, the other messages, ``encode`` / ``decode_frame``, ``XbusDecoder``
  (and its fast lanes for one stream: ``MtData2RowDecoder``, ``MtData2Packer``).
"""

from __future__ import annotations

from rover_tui.link.xbus.codec import (
    MtData2Packer,
    MtData2RowDecoder,
    XbusDecoder,
    decode_frame,
    encode,
)
from rover_tui.link.xbus.messages import (
    BID_MASTER,
    MAX_EXTENDED_LEN,
    MAX_OUTPUT_ENTRIES,
    MAX_STANDARD_LEN,
    PREAMBLE,
    RATE_MAX,
    CoordinateFrame,
    DeviceID,
    Error,
    FirmwareRev,
    GoToConfig,
    GoToConfigAck,
    GoToMeasurement,
    GoToMeasurementAck,
    Mid,
    MtData2,
    OutputConfigEntry,
    Precision,
    ProductCode,
    ReqDID,
    ReqFWRev,
    ReqProductCode,
    Reset,
    ResetAck,
    SetOutputConfiguration,
    SetOutputConfigurationAck,
    UtcTime,
    Vec3,
    Vec4,
    WakeUp,
    WakeUpAck,
    XbusErrorCode,
    XbusMessage,
    Xdi,
)
from rover_tui.link.xbus.mtdata2 import (
    _ITEMS as _ITEMS,  # private; the tests draw XDIs from the item table
)
from rover_tui.link.xbus.mtdata2 import (
    _PLANS as _PLANS,  # private; the tests check the memo stays bounded
)

__all__ = [
    "BID_MASTER",
    "MAX_EXTENDED_LEN",
    "MAX_OUTPUT_ENTRIES",
    "MAX_STANDARD_LEN",
    "PREAMBLE",
    "RATE_MAX",
    "CoordinateFrame",
    "DeviceID",
    "Error",
    "FirmwareRev",
    "GoToConfig",
    "GoToConfigAck",
    "GoToMeasurement",
    "GoToMeasurementAck",
    "Mid",
    "MtData2",
    "MtData2Packer",
    "MtData2RowDecoder",
    "OutputConfigEntry",
    "Precision",
    "ProductCode",
    "ReqDID",
    "ReqFWRev",
    "ReqProductCode",
    "Reset",
    "ResetAck",
    "SetOutputConfiguration",
    "SetOutputConfigurationAck",
    "UtcTime",
    "Vec3",
    "Vec4",
    "WakeUp",
    "WakeUpAck",
    "XbusDecoder",
    "XbusErrorCode",
    "XbusMessage",
    "Xdi",
    "decode_frame",
    "encode",
]
