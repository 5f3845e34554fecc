"""A simulated Time Domain P410 RCM on the host UART: requests in, real RCM frames out.

This module owns the radio's protocol behaviour (protocols §1.2-1.8): what it answers,
when, and with which status. Every frame is built with ``rover_tui.link.rcm.encode`` and
every request parsed with ``RcmDecoder``, so the simulator cannot drift from the codec.
The physics of a measurement is ``rcm_model``.

Behaviour
---------
* Power-up: after ``boot_s`` a READY_INFO (msgId 0); bytes written while booting are lost.
* SEND_RANGE_REQUEST (and the CHANNELIZED variant): RANGE_CONFIRM status 0 after
  ``reply_latency_s``, then RANGE_INFO (58 bytes on the wire) when the conversation ends:
  the PII's precision range time (§1.7: PII 5 8.5 ms, 7 20 ms, 9 67 ms) plus the user-data
  time ceil(n/4) * 32 * 2^PII * 0.1 us. The range is the true 3-D antenna distance at
  that moment. ``stopwatch_ms`` is the conversation time rounded, ``timestamp_ms`` counts
  from power-up.
* No answer from the responder (a node that is not an anchor of the site, an anchor not in
  ``anchors_in_range``, our own id, another code channel, beyond the PII's maximum range,
  or a ``range_dropout``): the radio cannot know in advance, so it confirms with status 0
  and sends RANGE_INFO status 1 (timeout, no ranges, measurement type 0) after
  ``TIMEOUT_FACTOR`` conversation times (assumed; the vendor does not document it).
* A request while a conversation is running: RANGE_CONFIRM status 1 (generic failure) and
  no RANGE_INFO for it (§1.8: a RANGE_INFO follows a *successful* confirm); the running
  conversation is unaffected. Broadcast (0xFFFFFFFF): status 3 (unsupported value).
* GET_CONFIG / SET_CONFIG: the 20-byte record is honoured: node id, PII (changes the
  conversation time; the anchors are assumed to be reconfigured alike, §1.7 needs equal
  PIIs), antenna mode (0xFF in a request means this; bit 0x80 toggles A/B after each
  range), code channel (anchors listen on channel 0), TX gain (scales vPeak). persistFlag
  1 or 2 also writes "flash", which survives a power cycle; 0 and 3 are RAM only.
* GET_STATUS_INFO, SEND_DATA, SET_RESPONSE_DATA: confirmed (status 0).
* A well-formed frame of a type the radio does not take from a host: INVALID_MESSAGE_CONFIRM
  status 8; a wrong-size one: status 5; a value out of range (bad_payload): the type's
  confirm with status 3. Frames with a bad CRC are dropped silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

from rover_tui.link.framing import BadFrame
from rover_tui.link.rcm import (
    ChannelizedRangeConfirm,
    ChannelizedRangeRequest,
    ConfirmStatus,
    GetConfigConfirm,
    GetConfigRequest,
    GetStatusInfoConfirm,
    GetStatusInfoRequest,
    InvalidMessageConfirm,
    MeasurementType,
    MsgType,
    RangeConfirm,
    RangeInfo,
    RangeRequest,
    RangeStatus,
    RcmConfig,
    RcmDecoder,
    RcmMessage,
    ReadyInfo,
    SendDataConfirm,
    SendDataRequest,
    SetConfigConfirm,
    SetConfigRequest,
    SetResponseDataConfirm,
    SetResponseDataRequest,
    encode,
    encode_payload,
)
from rover_tui.link.rcm.constants import (
    PII_CONVERSATION_S,
    RANGE_INFO_FRAME_BYTES,
    READY_INFO_FRAME_BYTES,
)
from rover_tui.nav.site import Site
from rover_tui.sim.config import SimConfig
from rover_tui.sim.device import TruthSource, UartDevice
from rover_tui.sim.noise import NoiseBank
from rover_tui.sim.rcm_model import RangeModel

BOOT_S = 0.05
TIMEOUT_FACTOR = 1.5
BROADCAST_ID = 0xFFFF_FFFF
ANCHOR_CODE_CHANNEL = 0
_MEASURED = MeasurementType.PRM | MeasurementType.CRE | MeasurementType.FRE
_EV_BOOT, _EV_DONE = 1, 2
_new_tuple = tuple.__new__  # NamedTuple construction without its Python-level __new__
# Confirm class of each request type, for status replies to a bad_payload request.
_CONFIRM_OF: dict[int, type] = {
    MsgType.SET_CONFIG_REQUEST: SetConfigConfirm,
    MsgType.SEND_RANGE_REQUEST: RangeConfirm,
    MsgType.SEND_CHANNELIZED_RANGE_REQUEST: ChannelizedRangeConfirm,
    MsgType.SEND_DATA_REQUEST: SendDataConfirm,
}


@dataclass(slots=True)
class RcmStats:
    """What the radio did, for tests and run summaries."""

    requests: int = 0
    ranges: int = 0
    timeouts: int = 0
    busy_rejects: int = 0
    invalid: int = 0
    dropped_frames: int = 0  # bad CRC / truncated, or written while booting


class _Conversation(NamedTuple):  # a NamedTuple: made for every range request
    msg_id: int
    responder_id: int
    antenna_mode: int
    answered: bool
    duration_s: float


class SimRcm(UartDevice):
    """The rover's P410 as seen from its UART; see the module docstring."""

    min_reply_bytes = 14  # the smallest confirm

    def __init__(
        self,
        config: SimConfig,
        site: Site,
        world: TruthSource,
        *,
        bank: NoiseBank | None = None,
        power_on_s: float | None = 0.0,
        boot_s: float = BOOT_S,
    ) -> None:
        self._world = world
        self._boot_s = boot_s
        self._model = RangeModel(config, site, bank or NoiseBank(config.seed))
        in_range = config.anchors_in_range
        self._answering = frozenset(site.anchor_ids if in_range is None else in_range)
        self._flash = RcmConfig(node_id=site.rover_radio_id, pii=config.pii)
        self.radio_config = self._flash
        self.stats = RcmStats()
        self._decoder = RcmDecoder()
        self._busy_until = float("-inf")
        self._ready = False
        self._ranges_done = 0
        super().__init__("rcm", config.rcm_baud, power_on_s)
        self._dispatch[_EV_DONE] = self._finish

    @property
    def ready(self) -> bool:
        """Booted (READY_INFO sent) and taking requests."""
        return self._powered and self._ready

    # ------------------------------------------------------------------ lifecycle
    def _on_power_on(self, now_s: float) -> None:
        self.radio_config = self._flash
        self._decoder = RcmDecoder()
        self._busy_until = float("-inf")
        self._ready = False
        self._ranges_done = 0
        self._model.reset()
        self._schedule(now_s + self._boot_s, _EV_BOOT)

    def _on_power_off(self, now_s: float) -> None:
        self._ready = False

    def _timestamp_ms(self, t_s: float) -> int:
        return int((t_s - (self.power_on_s or 0.0)) * 1000.0) & 0xFFFF_FFFF

    def _reply(self, msg: RcmMessage, t_s: float) -> None:
        self._send(encode(msg), t_s + self.reply_latency_s)

    # ------------------------------------------------------------------ events
    def _predict(self, t_s: float, kind: int, payload: object) -> float | None:
        n = READY_INFO_FRAME_BYTES if kind == _EV_BOOT else RANGE_INFO_FRAME_BYTES
        return self._tx.end_of_frame_s(n, t_s)

    def _handle(self, t_s: float, kind: int, payload: object) -> None:
        if kind == _EV_DONE:
            self._finish(t_s, payload)  # type: ignore[arg-type]
        else:  # _EV_BOOT
            self._ready = True
            self._send(encode(ReadyInfo(msg_id=0)), t_s)

    def _on_bytes(self, t_s: float, data: bytes) -> None:
        if not self._ready:
            self.stats.dropped_frames += 1
            return
        for item in self._decoder.feed(data):
            if isinstance(item, BadFrame):
                self._bad_frame(t_s, item)
            else:
                self._request(t_s, item)

    # ------------------------------------------------------------------ requests
    def _request(self, t: float, msg: RcmMessage) -> None:
        cfg = self.radio_config
        if isinstance(msg, RangeRequest):
            self._range(t, msg.msg_id, msg.responder_id, msg.antenna_mode, len(msg.data),
                        cfg.code_channel, RangeConfirm)
        elif isinstance(msg, ChannelizedRangeRequest):
            self._range(t, msg.msg_id, msg.responder_id, msg.antenna_mode, len(msg.data),
                        msg.code_channel, ChannelizedRangeConfirm)
        elif isinstance(msg, GetConfigRequest):
            self._reply(GetConfigConfirm(msg.msg_id, cfg, self._timestamp_ms(t)), t)
        elif isinstance(msg, SetConfigRequest):
            applied = replace(msg.config, persist=0)
            self.radio_config = applied
            if msg.config.persist in (1, 2):
                self._flash = applied
            self._reply(SetConfigConfirm(msg.msg_id, ConfirmStatus.SUCCESS), t)
        elif isinstance(msg, GetStatusInfoRequest):
            self._reply(self._status_info(msg.msg_id), t)
        elif isinstance(msg, SendDataRequest):
            self._reply(SendDataConfirm(msg.msg_id, ConfirmStatus.SUCCESS), t)
        elif isinstance(msg, SetResponseDataRequest):
            self._reply(SetResponseDataConfirm(msg.msg_id, ConfirmStatus.SUCCESS), t)
        else:  # a confirm or an INFO: not something a host sends
            msg_type = int.from_bytes(encode_payload(msg)[:2], "big")
            self.stats.invalid += 1
            self._reply(InvalidMessageConfirm(msg.msg_id, msg_type, msg.msg_id,
                                              ConfirmStatus.UNRECOGNIZED_MESSAGE_TYPE), t)

    def _bad_frame(self, t: float, bad: BadFrame) -> None:
        raw = bad.raw
        if bad.reason in ("bad_checksum", "truncated") or len(raw) < 8:
            self.stats.dropped_frames += 1
            return
        msg_type = int.from_bytes(raw[4:6], "big")
        msg_id = int.from_bytes(raw[6:8], "big")
        self.stats.invalid += 1
        if bad.reason == "bad_payload":
            confirm = _CONFIRM_OF.get(msg_type)
            if confirm is not None:
                self._reply(confirm(msg_id, ConfirmStatus.UNSUPPORTED_VALUE), t)
                return
            status = ConfirmStatus.UNSUPPORTED_VALUE
        elif bad.reason == "bad_length":
            status = ConfirmStatus.WRONG_MESSAGE_SIZE
        else:
            status = ConfirmStatus.UNRECOGNIZED_MESSAGE_TYPE
        self._reply(InvalidMessageConfirm(msg_id, msg_type, msg_id, status), t)

    def _range(self, t: float, msg_id: int, responder: int, antenna_mode: int, n_data: int,
               channel: int, confirm: type) -> None:
        self.stats.requests += 1
        if t < self._busy_until:
            self.stats.busy_rejects += 1
            self._reply(confirm(msg_id, ConfirmStatus.GENERIC_FAILURE), t)
            return
        if responder == BROADCAST_ID:
            self._reply(confirm(msg_id, ConfirmStatus.UNSUPPORTED_VALUE), t)
            return
        self._reply(confirm(msg_id, ConfirmStatus.SUCCESS), t)
        cfg = self.radio_config
        pii = cfg.pii
        conversation = PII_CONVERSATION_S[pii] + math.ceil(n_data / 4) * 32 * 2**pii * 1e-7
        answered = (
            responder in self._answering
            and responder != cfg.node_id
            and channel == ANCHOR_CODE_CHANNEL
            and not self._model.dropped()
        )
        duration = conversation if answered else conversation * TIMEOUT_FACTOR
        if antenna_mode == 0xFF:
            antenna_mode = cfg.antenna_mode & 0x03
            if cfg.antenna_mode & 0x80:
                antenna_mode ^= self._ranges_done & 1
        self._busy_until = t + duration
        self._schedule(t + duration, _EV_DONE,
                       _new_tuple(_Conversation, (msg_id, responder, antenna_mode, answered,
                                                  duration)))

    def _finish(self, t: float, c: _Conversation) -> None:
        self._ranges_done += 1
        msg_id, responder, antenna_mode, answered, duration_s = c
        stopwatch = int(duration_s * 1000.0 + 0.5)
        antenna = (antenna_mode & 0x0F) | ((antenna_mode & 0x0F) << 4)
        ts = self._timestamp_ms(t)
        if answered:
            x_m, y_m = self._world.position_at(t)
            cfg = self.radio_config
            reading = self._model.measure_from(responder, x_m, y_m, t, cfg.pii, cfg.tx_gain)
            if reading is not None:
                (prm, cre, fre, prm_err, cre_err, fre_err, frv, frv_err, led, noise, vpeak,
                 tof) = reading
                self.stats.ranges += 1
                self._send(encode(RangeInfo(
                    msg_id, responder, RangeStatus.SUCCESS, antenna, stopwatch, prm, cre, fre,
                    prm_err, cre_err,
                    fre_err, frv, frv_err, _MEASURED, led, led, noise, vpeak, tof, ts)), t)
                return
        self.stats.timeouts += 1
        self._send(encode(RangeInfo(msg_id, responder, RangeStatus.TIMEOUT, antenna, stopwatch,
                                    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, ts)), t)

    def _status_info(self, msg_id: int) -> GetStatusInfoConfirm:
        return GetStatusInfoConfirm(
            msg_id, 3, 1, 2, 1, 4, 0, 3, 15, 6, 1,
            serial_number=self.radio_config.node_id, board_rev=1, bit_results=0, model=2,
            pulser_config=0, temperature_quarter_c=140, package_version=b"SIM P410 RCM",
        )
