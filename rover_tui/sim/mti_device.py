"""A simulated Xsens MTi-3 on its UART: the Xbus state machine and the MTData2 stream.

This module owns the device's protocol behaviour (protocols §2.1-2.3); frames are built
with ``rover_tui.link.xbus.encode`` (the MTData2 stream with an ``MtData2Packer``: the same
bytes without building the message) and requests parsed with ``XbusDecoder``. Values come
from ``mti_model.ImuSampler``.

Behaviour
---------
* Power-up (or Reset): after ``boot_s`` the device sends WakeUp. A WakeUpAck arriving within
  500 ms of the WakeUp's last byte keeps it in Config; otherwise it enters Measurement and
  streams its stored output configuration (factory: packet counter + quaternion at
  ``imu_rate_hz``).
* GoToConfig / GoToMeasurement: acknowledged and obeyed in any state (§2.1).
* ReqDID -> DeviceID (``device_id``, an MTi-3 id 0x0388xxxx), ReqFWRev -> FirmwareRev,
  ReqProductCode -> "MTi-3-8A7G6", Reset -> ResetAck then reboot.
* SetOutputConfiguration: in Config it is applied (see ``mti_model``) and stored, so it
  survives a power cycle like the real device's settings; the Ack echoes what was applied;
  no entries is a query. In Measurement: Error 0x04.
* MTData2 at the configured rates on a 100 Hz tick grid from power-up; SampleTimeFine
  counts 10 kHz ticks from power-up; the packet counter restarts on entering Measurement.
  A frame is ready ``SAMPLE_LATENCY_S`` after its sample. When the UART cannot keep up
  (more than ``TX_BUFFER_BYTES`` waiting, e.g. 100 Hz at 19200 baud), frames are dropped
  and one Error 0x29 (data overflow) is sent per overflow episode.
* A frame with a good checksum and a MID the device does not take, or a bad length:
  Error 0x04 (invalid message). Bad checksums are dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from rover_tui.link.framing import BadFrame
from rover_tui.link.xbus import (
    DeviceID,
    Error,
    FirmwareRev,
    GoToConfig,
    GoToConfigAck,
    GoToMeasurement,
    GoToMeasurementAck,
    MtData2Packer,
    OutputConfigEntry,
    ProductCode,
    ReqDID,
    ReqFWRev,
    ReqProductCode,
    Reset,
    ResetAck,
    SetOutputConfiguration,
    SetOutputConfigurationAck,
    WakeUp,
    WakeUpAck,
    XbusDecoder,
    XbusErrorCode,
    XbusMessage,
    encode,
)
from rover_tui.sim.config import SimConfig
from rover_tui.sim.device import TruthSource, UartDevice
from rover_tui.sim.mti_model import (
    TICK_S,
    ImuSampler,
    OutputItem,
    OutputPlan,
    apply_output_configuration,
    factory_output,
)
from rover_tui.sim.noise import NoiseBank

BOOT_S = 0.05
WAKEUP_WINDOW_S = 0.5  # §2.1
SAMPLE_LATENCY_S = 0.001
TX_BUFFER_BYTES = 256
DEFAULT_DEVICE_ID = 0x0388_1234
PRODUCT_CODE = "MTi-3-8A7G6"
FIRMWARE = (1, 8, 2)
_EV_BOOT, _EV_DEADLINE, _EV_TICK = 1, 2, 3
_WAKEUP_FRAME_BYTES = 5


class MtiState(Enum):
    OFF = "off"
    BOOTING = "booting"
    WAKEUP = "wakeup"  # WakeUp sent, waiting up to 500 ms for WakeUpAck
    CONFIG = "config"
    MEASUREMENT = "measurement"


@dataclass(slots=True)
class MtiStats:
    frames: int = 0
    dropped_overflow: int = 0
    errors_sent: int = 0


class SimMti(UartDevice):
    """The rover's MTi-3 as seen from its UART; see the module docstring."""

    reply_latency_s = 0.0005
    min_reply_bytes = 5  # an empty ack

    def __init__(
        self,
        config: SimConfig,
        world: TruthSource,
        *,
        bank: NoiseBank | None = None,
        power_on_s: float | None = 0.0,
        boot_s: float = BOOT_S,
        device_id: int = DEFAULT_DEVICE_ID,
    ) -> None:
        self._world = world
        self._boot_s = boot_s
        self.device_id = device_id
        self._sampler = ImuSampler(config, bank or NoiseBank(config.seed))
        self._stored = OutputPlan(factory_output(config.imu_rate_hz))
        self._plan = self._stored
        self.state = MtiState.OFF
        self.stats = MtiStats()
        self._decoder = XbusDecoder()
        self._epoch_s = 0.0
        self._counter = 0
        self._overflowing = False
        self._packers: dict[tuple[int, ...], MtData2Packer] = {}  # per layout: a few
        super().__init__("imu", config.imu_baud, power_on_s)
        self._dispatch[_EV_TICK] = self._tick

    @property
    def output(self) -> tuple[OutputItem, ...]:
        """The items being streamed in Measurement (the stored output configuration)."""
        return self._plan.items

    # ------------------------------------------------------------------ lifecycle
    def _boot(self, t_s: float) -> None:
        self.state = MtiState.BOOTING
        self._epoch_s = t_s
        self._plan = self._stored
        self._decoder = XbusDecoder()
        self._overflowing = False
        self._schedule(t_s + self._boot_s, _EV_BOOT)

    def _on_power_on(self, now_s: float) -> None:
        self._boot(now_s)

    def _on_power_off(self, now_s: float) -> None:
        self.state = MtiState.OFF

    def _enter_measurement(self, t_s: float) -> None:
        self._cancel(_EV_DEADLINE)
        self.state = MtiState.MEASUREMENT
        self._counter = 0
        tick = self._plan.next_tick(int((t_s - self._epoch_s) / TICK_S + 1e-9))
        if tick is not None:
            self._schedule(self._epoch_s + tick * TICK_S, _EV_TICK, tick)

    def _enter_config(self) -> None:
        self._cancel(_EV_DEADLINE)
        self._cancel(_EV_TICK)
        self.state = MtiState.CONFIG

    # ------------------------------------------------------------------ events
    def _predict(self, t_s: float, kind: int, payload: object) -> float | None:
        if kind == _EV_TICK:
            return self._tx.end_of_frame_s(self._plan.frame_bytes(payload),  # type: ignore[arg-type]
                                           t_s + SAMPLE_LATENCY_S)
        if kind == _EV_BOOT:
            return self._tx.end_of_frame_s(_WAKEUP_FRAME_BYTES, t_s)
        return t_s  # the wake-up deadline emits nothing itself; measurement starts then

    def _handle(self, t_s: float, kind: int, payload: object) -> None:
        if kind == _EV_TICK:
            self._tick(t_s, payload)  # type: ignore[arg-type]
        elif kind == _EV_BOOT:
            end = self._send(encode(WakeUp()), t_s)
            self.state = MtiState.WAKEUP
            self._schedule(end + WAKEUP_WINDOW_S, _EV_DEADLINE)
        elif kind == _EV_DEADLINE and self.state is MtiState.WAKEUP:
            self._enter_measurement(t_s)

    def _tick(self, t_s: float, tick: int) -> None:
        """The sample of ``tick`` (at ``t_s``), and those of the ticks after it that the
        poll handling it has reached, in one call (as many as ten per control tick): a
        later tick goes through the event queue only when another event comes first or
        it is past the poll's time, so the order of events is the queue's."""
        if self.state is not MtiState.MEASUREMENT:
            return
        events, until, plan, tx = self._events, self._poll_s, self._plan, self._tx
        while True:
            due, layout, _, step = plan.slot(tick)
            if due:
                ready = t_s + SAMPLE_LATENCY_S
                if tx.backlog_bytes(ready) > TX_BUFFER_BYTES:
                    self.stats.dropped_overflow += 1
                    if not self._overflowing:
                        self._overflowing = True
                        self._error(XbusErrorCode.DATA_OVERFLOW, 0xFF, t_s)
                else:
                    self._overflowing = False
                    counter = self._counter
                    values = self._sampler.values(self._world.truth_at(t_s),
                                                  t_s - self._epoch_s, due, counter, tick * 100)
                    packer = self._packers.get(layout)
                    if packer is None:
                        packer = self._packers[layout] = MtData2Packer(layout)
                    self._counter = (counter + 1) & 0xFFFF
                    self.stats.frames += 1
                    self._send(packer.frame(values), ready)
            if step is None:
                return
            tick += step
            t_s = self._epoch_s + tick * TICK_S
            if t_s > until or (events and events[0][0] <= t_s):
                self._schedule(t_s, _EV_TICK, tick)
                return

    # ------------------------------------------------------------------ requests
    def _reply(self, msg: XbusMessage, t_s: float) -> float:
        return self._send(encode(msg), t_s + self.reply_latency_s)

    def _error(self, code: int, bid: int, t_s: float) -> None:
        self.stats.errors_sent += 1
        self._reply(Error(code, bid), t_s)

    def _on_bytes(self, t_s: float, data: bytes) -> None:
        if self.state is MtiState.BOOTING:
            return
        for item in self._decoder.feed(data):
            if isinstance(item, BadFrame):
                if item.reason in ("unknown_type", "bad_length", "bad_payload"):
                    self._error(XbusErrorCode.INVALID_MESSAGE, item.raw[1], t_s)
            else:
                self._request(t_s, item)

    def _request(self, t: float, msg: XbusMessage) -> None:
        bid = msg.bid
        if isinstance(msg, WakeUpAck):
            if self.state is MtiState.WAKEUP:
                self._enter_config()
        elif isinstance(msg, GoToConfig):
            self._enter_config()
            self._reply(GoToConfigAck(bid), t)
        elif isinstance(msg, GoToMeasurement):
            end = self._reply(GoToMeasurementAck(bid), t)
            if self.state is not MtiState.MEASUREMENT:
                self._enter_measurement(end)
        elif isinstance(msg, ReqDID):
            self._reply(DeviceID(self.device_id, bid), t)
        elif isinstance(msg, ReqFWRev):
            self._reply(FirmwareRev(*FIRMWARE, bid=bid), t)
        elif isinstance(msg, ReqProductCode):
            self._reply(ProductCode(PRODUCT_CODE, bid), t)
        elif isinstance(msg, Reset):
            end = self._reply(ResetAck(bid), t)
            self._events.clear()
            self._boot(end)
        elif isinstance(msg, SetOutputConfiguration):
            if self.state is MtiState.MEASUREMENT:
                self._error(XbusErrorCode.INVALID_MESSAGE, bid, t)
                return
            acked: tuple[OutputConfigEntry, ...]
            if msg.entries:
                items, acked = apply_output_configuration(msg.entries)
                self._plan = self._stored = OutputPlan(items)
            else:
                acked = tuple(OutputConfigEntry(i.xdi, i.rate_hz) for i in self._plan.items)
            self._reply(SetOutputConfigurationAck(acked, bid), t)
        else:  # messages only a device sends
            self._error(XbusErrorCode.INVALID_MESSAGE, bid, t)
