"""XBee radio adapters: host-link frames over a radio in API or transparent mode.

This module owns what a link endpoint sees of a radio (``RadioAdapter``): in API mode
(AP=1 / AP=2) ``XbeeApiPacketizer`` puts one payload in each TX frame and turns the
radio's output into ``RadioPayload`` / ``TxReport`` events; in transparent mode (AP=0)
``TransparentPassthrough`` passes the stream through. ``make_radio_adapter`` picks one by
the AP setting. It also owns the AT command-mode helpers that configure a transparent-mode
radio (protocols.md §3.1, §3.5): they return bytes plus guard times, and the caller does
the waiting, so this module stays sans-I/O like the codec it builds on (``xbee.codec``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.xbee.codec import XbeeDecoder, XbeeFrame, encode
from rover_tui.link.xbee.constants import (
    IEEE802154_MAX_PAYLOAD,
    SAFE_802154_PAYLOAD,
    UNKNOWN16,
    ZIGBEE_MAX_PAYLOAD,
    ZIGBEE_UNFRAGMENTED_PAYLOAD,
    DeliveryStatus,
    ReceiveOptions,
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
    _check_bytes,
    _check_command,
    _check_uint,
)

# ---------------------------------------------------------------------------------------
# Radio adapters: host-link frames over an XBee, API or transparent mode


class FrameFamily(Enum):
    """Which TX/RX frames the radio uses for data."""

    IEEE802154_16 = "802.15.4-16"  # 0x01 TX16 / 0x81 RX16 / 0x89 TX Status
    IEEE802154_64 = "802.15.4-64"  # 0x00 TX64 / 0x80 RX64 / 0x89 TX Status
    ZIGBEE = "zigbee"  # 0x10 Transmit Request / 0x90 Receive Packet / 0x8B Transmit Status


@dataclass(frozen=True, slots=True)
class RadioPayload:
    """RF data received from another radio (or a chunk of the stream in transparent mode).

    ``src_addr`` is the 16- or 64-bit source as the RX frame gave it (None in transparent
    mode); ``rssi_dbm`` is None where the frame carries none (0x90, transparent mode).
    When the adapter is ``packetized`` (API mode) ``data`` is exactly one RF packet, i.e. one
    host-link frame: feed it to the host-link decoder and flush, so a damaged packet cannot
    swallow the next one. In transparent mode ``data`` is an arbitrary cut of the stream.
    """

    data: bytes
    src_addr: int | None = None
    rssi_dbm: int | None = None
    broadcast: bool = False


@dataclass(frozen=True, slots=True)
class TxReport:
    """The radio's verdict on one of our transmissions, for either frame family.

    ``retry_count`` is only reported by 0x8B (ZigBee/DigiMesh); None for 0x89.
    """

    frame_id: int
    delivered: bool
    status: TxStatusCode | DeliveryStatus
    retry_count: int | None = None


RadioEvent = RadioPayload | TxReport | XbeeFrame | BadFrame


class RadioAdapter(Protocol):
    """What a link endpoint needs from a radio: wrap outgoing payloads, unwrap the stream."""

    max_payload: int
    packetized: bool  # True: each RadioPayload is one whole RF packet (API mode)

    def wrap(self, payload: bytes) -> bytes: ...

    def unwrap(self, data: bytes) -> list[RadioEvent]: ...

    def flush(self) -> list[RadioEvent]: ...


def _default_max_payload(family: FrameFamily) -> int:
    return ZIGBEE_UNFRAGMENTED_PAYLOAD if family is FrameFamily.ZIGBEE else SAFE_802154_PAYLOAD


def _hard_max_payload(family: FrameFamily) -> int:
    return ZIGBEE_MAX_PAYLOAD if family is FrameFamily.ZIGBEE else IEEE802154_MAX_PAYLOAD


class XbeeApiPacketizer:
    """Carries one payload per TX frame in API mode (AP=1 or AP=2), sans-I/O.

    ``wrap`` builds a TX frame for the configured family with frame ids 1..255 (0 would ask
    the radio for no status frame, so it is skipped on wrap-around); ``last_frame_id`` is the
    id just used, to match the ``TxReport`` that comes back. ``unwrap`` decodes the radio's
    output: any RX packet (0x80, 0x81, 0x90, whatever the family) becomes a ``RadioPayload``,
    0x89/0x8B become ``TxReport``, other frames (AT responses, modem status) are returned
    as they are, and rejected bytes as ``BadFrame``.
    """

    def __init__(
        self,
        api_mode: int,
        family: FrameFamily,
        dest_addr: int,
        max_payload: int | None = None,
        *,
        dest_addr16: int = UNKNOWN16,
        options: int = 0,
    ) -> None:
        if api_mode not in (1, 2):
            raise LinkProtocolError(f"api_mode must be 1 or 2 for API frames; got {api_mode!r}")
        bits = 16 if family is FrameFamily.IEEE802154_16 else 64
        _check_uint("XbeeApiPacketizer", "dest_addr", dest_addr, bits)
        _check_uint("XbeeApiPacketizer", "dest_addr16", dest_addr16, 16)
        _check_uint("XbeeApiPacketizer", "options", options, 8)
        hard = _hard_max_payload(family)
        limit = _default_max_payload(family) if max_payload is None else max_payload
        if not 1 <= limit <= hard:
            raise LinkProtocolError(
                f"max_payload for {family.value} must be in 1..{hard}; got {max_payload}"
            )
        self.api_mode = api_mode
        self.family = family
        self.dest_addr = dest_addr
        self.dest_addr16 = dest_addr16
        self.options = options
        self.max_payload = limit
        self.packetized = True
        self.last_frame_id = 0
        self.decoder = XbeeDecoder(escaped=api_mode == 2)

    def _next_frame_id(self) -> int:
        self.last_frame_id = self.last_frame_id % 255 + 1
        return self.last_frame_id

    def wrap(self, payload: bytes) -> bytes:
        """One TX frame carrying ``payload``; LinkProtocolError if it is over the limit."""
        payload = _check_bytes("XbeeApiPacketizer", "payload", payload)
        if len(payload) > self.max_payload:
            raise LinkProtocolError(
                f"payload of {len(payload)} bytes exceeds the {self.max_payload}-byte "
                f"limit for {self.family.value}"
            )
        frame_id = self._next_frame_id()
        frame: XbeeFrame
        if self.family is FrameFamily.IEEE802154_16:
            frame = Tx16Request(frame_id, self.dest_addr, payload, TxOptions(self.options))
        elif self.family is FrameFamily.IEEE802154_64:
            frame = Tx64Request(frame_id, self.dest_addr, payload, TxOptions(self.options))
        else:
            frame = TransmitRequest(
                frame_id,
                self.dest_addr,
                payload,
                self.dest_addr16,
                0,
                TransmitOptions(self.options),
            )
        return encode(frame, escaped=self.api_mode == 2)

    def unwrap(self, data: bytes) -> list[RadioEvent]:
        return [self._event(item) for item in self.decoder.feed(data)]

    def flush(self) -> list[RadioEvent]:
        return [self._event(item) for item in self.decoder.flush()]

    @staticmethod
    def _event(item: XbeeFrame | BadFrame) -> RadioEvent:
        if isinstance(item, Rx16Packet):
            return RadioPayload(
                item.data,
                item.src_addr16,
                item.rssi_dbm,
                bool(item.options & RxOptions.ADDRESS_BROADCAST),
            )
        if isinstance(item, Rx64Packet):
            return RadioPayload(
                item.data,
                item.src_addr64,
                item.rssi_dbm,
                bool(item.options & RxOptions.ADDRESS_BROADCAST),
            )
        if isinstance(item, ReceivePacket):
            return RadioPayload(
                item.data, item.src_addr64, None, bool(item.options & ReceiveOptions.BROADCAST)
            )
        if isinstance(item, TxStatus):
            return TxReport(item.frame_id, item.status == TxStatusCode.SUCCESS, item.status)
        if isinstance(item, TransmitStatus):
            return TxReport(
                item.frame_id,
                item.delivery_status == DeliveryStatus.SUCCESS,
                item.delivery_status,
                item.retry_count,
            )
        return item


class TransparentPassthrough:
    """Transparent mode (AP=0): the radio is a wire, the bytes are the stream.

    Offers the ``RadioAdapter`` interface so that a link endpoint can switch modes by
    configuration. Received chunks are arbitrary cuts of the stream (no source address,
    no RSSI), which the host-link stream decoder reassembles. ``wrap`` applies the same
    payload limit as API mode, so switching modes does not change what can be sent.
    """

    def __init__(self, max_payload: int = SAFE_802154_PAYLOAD) -> None:
        if max_payload < 1:
            raise LinkProtocolError(f"max_payload must be >= 1; got {max_payload}")
        self.max_payload = max_payload
        self.packetized = False

    def wrap(self, payload: bytes) -> bytes:
        payload = _check_bytes("TransparentPassthrough", "payload", payload)
        if len(payload) > self.max_payload:
            raise LinkProtocolError(
                f"payload of {len(payload)} bytes exceeds the {self.max_payload}-byte limit"
            )
        return payload

    def unwrap(self, data: bytes) -> list[RadioEvent]:
        return [RadioPayload(bytes(data))] if data else []

    def flush(self) -> list[RadioEvent]:
        return []


def make_radio_adapter(
    api_mode: int,
    family: FrameFamily = FrameFamily.IEEE802154_16,
    dest_addr: int = 0,
    max_payload: int | None = None,
) -> RadioAdapter:
    """The adapter for the radio's AP setting: 0 transparent, 1 API, 2 API escaped."""
    if api_mode == 0:
        limit = _default_max_payload(family) if max_payload is None else max_payload
        return TransparentPassthrough(limit)
    return XbeeApiPacketizer(api_mode, family, dest_addr, max_payload)


# ---------------------------------------------------------------------------------------
# Transparent-mode configuration: AT command mode (§3.1, §3.5)

DEFAULT_GUARD_TIME_S = 1.0  # GT default 0x3E8 ms
DEFAULT_COMMAND_TIMEOUT_S = 10.0  # CT default 0x64 x 100 ms
# Commands that act rather than read a value, so answer OK without a parameter (§3.5).
_ACTION_COMMANDS = frozenset({"WR", "AC", "CN", "RE", "FR"})


@dataclass(frozen=True, slots=True)
class CommandModeStep:
    """Send ``data`` after ``silence_before_s`` of silence, keep ``silence_after_s`` after it,
    then read one reply line ending in CR: ``OK\\r`` when ``expect_ok``, else the value of a
    query (``ATSL\\r`` answers with the serial number)."""

    data: bytes
    silence_before_s: float = 0.0
    silence_after_s: float = 0.0
    expect_ok: bool = True


def at_command_line(command: str, parameter: int | str | None = None) -> bytes:
    """``AT<cmd>[ param]\\r``: ints as upper-case hex (command mode reads hex), str as text."""
    cmd = _check_command("at_command_line", command).decode("ascii")
    if parameter is None:
        return f"AT{cmd}\r".encode("ascii")
    if isinstance(parameter, bool) or not isinstance(parameter, int | str):
        raise LinkProtocolError(f"AT{cmd} parameter must be int or str; got {parameter!r}")
    if isinstance(parameter, int):
        if parameter < 0:
            raise LinkProtocolError(f"AT{cmd} parameter must be >= 0; got {parameter}")
        text = f"{parameter:X}"
    else:
        text = parameter
    if not text.isascii() or not text.isprintable() or "\r" in text:
        raise LinkProtocolError(f"AT{cmd} parameter must be printable ASCII; got {text!r}")
    return f"AT{cmd} {text}\r".encode("ascii")


def command_mode_sequence(
    settings: Sequence[tuple[str, int | str | None]],
    *,
    write: bool = True,
    guard_time_s: float = DEFAULT_GUARD_TIME_S,
    command_char: bytes = b"+",
) -> list[CommandModeStep]:
    """Steps to configure a transparent-mode radio: ``+++``, each ``AT..``, ``ATWR``, ``ATCN``.

    ``+++`` must be surrounded by at least the radio's guard time (GT) of silence; the
    caller waits, sends, and reads ``OK\\r`` after each step. The radio leaves command mode by
    itself after CT of inactivity (``DEFAULT_COMMAND_TIMEOUT_S`` by default), so the caller
    should not pause between steps for that long.
    """
    if guard_time_s <= 0:
        raise LinkProtocolError(f"guard_time_s must be > 0; got {guard_time_s}")
    if len(command_char) != 1:
        raise LinkProtocolError(f"command_char must be one byte; got {command_char!r}")
    steps = [CommandModeStep(command_char * 3, guard_time_s, guard_time_s)]
    steps += [
        CommandModeStep(
            at_command_line(cmd, param),
            expect_ok=param is not None or cmd in _ACTION_COMMANDS,
        )
        for cmd, param in settings
    ]
    if write:
        steps.append(CommandModeStep(at_command_line("WR")))
    steps.append(CommandModeStep(at_command_line("CN")))
    return steps
