"""The rover's MTi-3 conversation, sans-I/O: the Xbus bring-up, then the MTData2 stream.

This module owns what the runner says to its IMU and what it makes of the stream
(protocols §2), with time passed in; the bytes go through ``link.xbus``'s codec.

Bring-up (every time the port opens, and whenever the device sends WakeUp):

1. a WakeUp is answered with WakeUpAck at once (within the 500 ms window, so the device
   stays in Config); if none comes within ``wakeup_wait_s`` the device is already up (the
   runner restarted, or it went to Measurement), so GoToConfig is sent;
2. ReqDID -> DeviceID;
3. SetOutputConfiguration: packet counter, sample time fine, Euler angles (ENU, float32)
   at ``rate_hz``, status word; the Ack must echo the Euler entry;
4. GoToMeasurement -> GoToMeasurementAck.

Each step waits ``reply_timeout_s`` and is retried ``retries`` times (an Error reply counts
as a failed try); then the IMU is FAILED (a ``DeviceEvent``) and bring-up starts again after
``retry_s``. In Measurement, ``silence_restart_s`` without a sample restarts bring-up.

Sample time. The MTi stamps each sample with SampleTimeFine (10 kHz ticks). The runner
maps it to its own clock with the offset ``min(t_read - frame_uart - ticks / 10 kHz)``
over the last ``offset_window`` samples: the sample read soonest after it was sent gives
the offset, so the loop's read latency (the runner reads the IMU once per control tick,
20-100 ms) does not enter the sample times. Without SampleTimeFine, ``t_read - frame_uart``.

Trust. A sample whose status word has the filter-valid bit (1) clear is not used: the
MTi says its orientation is not to be trusted (its filter converging after power-up). It
does not make the IMU fresh, so a running mission stops safely as for a silent IMU, but it
counts as the device talking (no silence restart, which would only restart the filter).
The change is told once each way (``FILTER``, an error when the filter was valid before,
not while it first settles; ``FILTER.OK``). A NaN or
infinite yaw is not used either (``bad_yaw``), and does not count as the device talking.
Both kinds are kept in ``unused`` (``take_unused``) for the run log, which holds every
sample the MTi sent, used or not.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from rover_tui.link.framing import BadFrame
from rover_tui.link.xbus import (
    RATE_MAX,
    CoordinateFrame,
    DeviceID,
    Error,
    GoToConfig,
    GoToConfigAck,
    GoToMeasurement,
    GoToMeasurementAck,
    MtData2RowDecoder,
    OutputConfigEntry,
    Precision,
    ReqDID,
    SetOutputConfiguration,
    SetOutputConfigurationAck,
    WakeUp,
    WakeUpAck,
    XbusMessage,
    Xdi,
    encode,
)
from rover_tui.rover.rcm_session import DeviceEvent

STF_HZ = 10_000.0
_STF_WRAP = 2**32
# What a sample needs of an MTData2: the decoder hands these over as a plain tuple (then
# the frame's length), not as an MtData2 (building that cost more than the rest).
_SAMPLE_FIELDS = ("euler_deg", "sample_time_fine", "packet_counter", "status_word")
_FILTER_VALID = 0x2  # status word bit 1: the MTi's orientation filter has a valid solution
_MAX_UNUSED = 1000  # unused samples held for take_unused (10 s at 100 Hz)


class ImuState(Enum):
    OFFLINE = "offline"
    CONFIGURING = "configuring"
    MEASURING = "measuring"
    FAILED = "failed"


class UnusedImuSample(NamedTuple):
    """A sample the session did not use, for the log: ``why`` is "filter" (the status word's
    filter-valid bit clear) or "yaw" (not finite)."""

    t_s: float
    yaw_rad: float  # as sent (may be NaN or infinite), wrapped when finite
    packet_counter: int | None
    status_word: int | None
    why: str


class ImuSample(NamedTuple):  # a NamedTuple: made for every sample, 100 a second
    t_s: float  # sample time on the runner's clock
    yaw_rad: float  # ENU yaw, CCW, wrapped to (-pi, pi]
    packet_counter: int | None
    status_word: int | None


@dataclass(slots=True)
class ImuStats:
    samples: int = 0
    lost_samples: int = 0  # packet-counter gaps
    no_euler: int = 0
    bad_yaw: int = 0  # a NaN or infinite yaw (a garbled frame that passed the checksum)
    filter_invalid: int = 0  # the status word said the orientation filter is not valid
    bad_frames: int = 0
    errors: int = 0
    bring_ups: int = 0
    unused_dropped: int = 0  # unused samples past _MAX_UNUSED, not kept for take_unused


def output_configuration(rate_hz: int) -> tuple[OutputConfigEntry, ...]:
    """What the runner asks the MTi-3 for (rates 0xFFFF: in every frame): the fields it
    reads (``_SAMPLE_FIELDS``) and nothing more. No free acceleration: nothing on the rover
    uses it, and it was 15 of a frame's 54 bytes, so at 100 Hz on 115200 baud the stream
    took 47 % of the UART instead of 34 % (the thesis had to cut its IMU to 20 Hz)."""
    euler = int(Xdi.EULER_ANGLES) | int(CoordinateFrame.ENU) | int(Precision.FLOAT32)
    return (
        OutputConfigEntry(int(Xdi.PACKET_COUNTER), RATE_MAX),
        OutputConfigEntry(int(Xdi.SAMPLE_TIME_FINE), RATE_MAX),
        OutputConfigEntry(euler, rate_hz),
        OutputConfigEntry(int(Xdi.STATUS_WORD), RATE_MAX),
    )


class ImuSession:
    """See the module docstring. Call ``start`` when the port opens."""

    def __init__(self, *, rate_hz: int = 100, baud: int = 115200, wakeup_wait_s: float = 0.6,
                 reply_timeout_s: float = 0.5, retries: int = 3, retry_s: float = 2.0,
                 silence_restart_s: float = 1.0, offset_window: int = 200) -> None:
        self.rate_hz = rate_hz
        self.byte_s = 10.0 / baud
        self.wakeup_wait_s = wakeup_wait_s
        self.reply_timeout_s = reply_timeout_s
        self.retries = retries
        self.retry_s = retry_s
        self.silence_restart_s = silence_restart_s
        self.state = ImuState.OFFLINE
        self.stats = ImuStats()
        self.events: list[DeviceEvent] = []
        self.device_id: int | None = None
        self.last_sample_t_s: float | None = None
        self.last_yaw_rad: float | None = None
        self.unused: list[UnusedImuSample] = []  # since the last take_unused
        self._entries = output_configuration(rate_hz)
        self._decoder = MtData2RowDecoder(_SAMPLE_FIELDS)
        self._out: list[bytes] = []
        self._step = ""
        self._deadline_s = 0.0
        self._tries = 0
        self._measuring_since_s = 0.0
        self._last_read_s = 0.0  # when a sample was last read (its time is when it was sent)
        self._last_failure = ""
        self._filter_ok: bool | None = None  # the last status word's filter-valid bit
        self._last_pc: int | None = None
        self._frame_s: float | None = None
        self._stf_prev: int | None = None
        self._stf_wraps = 0
        self._offsets: deque[tuple[int, float]] = deque()  # monotone: increasing offsets
        self._offset_window = offset_window
        self._n = 0

    # -- port ----------------------------------------------------------------------------
    def start(self, now_s: float) -> None:
        self._decoder = MtData2RowDecoder(_SAMPLE_FIELDS)
        self.stats.bring_ups += 1
        self.state = ImuState.CONFIGURING
        self._step = "wakeup"
        self._tries = 0
        self._deadline_s = now_s + self.wakeup_wait_s

    def port_lost(self, now_s: float, detail: str) -> None:
        if self.state is not ImuState.OFFLINE:
            self.events.append(DeviceEvent(now_s, "imu", "LOST", f"IMU port lost: {detail}",
                                           error=True))
        self.state = ImuState.OFFLINE
        self._out.clear()

    def take_unused(self) -> list[UnusedImuSample]:
        unused, self.unused = self.unused, []
        return unused

    def take_output(self) -> bytes:
        out = b"".join(self._out)
        self._out.clear()
        return out

    def next_deadline_s(self) -> float | None:
        if self.state in (ImuState.CONFIGURING, ImuState.FAILED):
            return self._deadline_s
        return None

    def fresh(self, now_s: float, max_age_s: float) -> bool:
        return (self.state is ImuState.MEASURING and self.last_sample_t_s is not None
                and now_s - self.last_sample_t_s <= max_age_s)

    # -- input -----------------------------------------------------------------------------
    def feed(self, data: bytes, t_s: float) -> list[ImuSample]:
        samples: list[ImuSample] = []
        for item in self._decoder.feed(data):
            if type(item) is tuple:  # an MTData2, as the _SAMPLE_FIELDS and its length
                if self.state is ImuState.MEASURING:
                    euler, stf, pc, status, n_bytes = item
                    s = self._sample(euler, stf, pc, status, n_bytes, t_s)
                    if s is not None:
                        samples.append(s)
            elif isinstance(item, BadFrame):
                self.stats.bad_frames += 1
            elif not isinstance(item, tuple):
                self._on_message(item, t_s)
        return samples

    def poll(self, now_s: float) -> None:
        if self.state is ImuState.CONFIGURING and now_s >= self._deadline_s:
            if self._step == "wakeup":
                self._send("config", GoToConfig(), now_s, first=True)
            elif self._tries > self.retries:
                self._fail(now_s, f"no answer to {self._step} after {self._tries} tries")
            else:
                self._send(self._step, self._step_msg, now_s, first=False)
        elif self.state is ImuState.FAILED and now_s >= self._deadline_s:
            self.start(now_s)
        # Silent: no sample read for a while. Not "no recent sample": after the runner
        # stalled, the samples waiting are old but the MTi is talking; configuring it again
        # would cost a second without yaw.
        elif (self.state is ImuState.MEASURING and now_s - max(
                self._last_read_s, self._measuring_since_s) > self.silence_restart_s):
            self.events.append(DeviceEvent(now_s, "imu", "SILENT",
                                           f"no IMU sample for {self.silence_restart_s:g} s;"
                                           " configuring again", error=True))
            self.start(now_s)

    # -- bring-up ----------------------------------------------------------------------------
    def _send(self, step: str, msg: XbusMessage, now_s: float, first: bool) -> None:
        self._step, self._step_msg = step, msg
        self._tries = 1 if first else self._tries + 1
        self._deadline_s = now_s + self.reply_timeout_s
        self._out.append(encode(msg))

    def _fail(self, now_s: float, reason: str) -> None:
        self.state = ImuState.FAILED
        self._deadline_s = now_s + self.retry_s
        if reason != self._last_failure:
            self.events.append(DeviceEvent(now_s, "imu", "FAILED", f"IMU bring-up failed: "
                                           f"{reason}; retrying every {self.retry_s:g} s",
                                           error=True))
        self._last_failure = reason

    def _on_message(self, msg: XbusMessage, t_s: float) -> None:
        if isinstance(msg, WakeUp):
            # Power-up: stay in Config by answering at once, whatever we were doing.
            self._out.append(encode(WakeUpAck()))
            if self.state is ImuState.MEASURING:
                self.events.append(DeviceEvent(t_s, "imu", "BOOT", "IMU rebooted"))
            if self.state is not ImuState.OFFLINE:
                self.state = ImuState.CONFIGURING
                self._send("did", ReqDID(), t_s, first=True)
            return
        if self.state is not ImuState.CONFIGURING:
            return
        step = self._step
        if isinstance(msg, Error):
            self.stats.errors += 1
            self._deadline_s = t_s  # retry (or give up) at the next poll
            return
        if step == "config" and isinstance(msg, GoToConfigAck):
            self._send("did", ReqDID(), t_s, first=True)
        elif step == "did" and isinstance(msg, DeviceID):
            self.device_id = msg.device_id
            self._send("output", SetOutputConfiguration(self._entries), t_s, first=True)
        elif step == "output" and isinstance(msg, SetOutputConfigurationAck):
            euler = self._entries[2].xdi
            if not any(e.xdi == euler for e in msg.entries):
                self._fail(t_s, "the MTi did not accept the Euler angle output")
                return
            self._send("measure", GoToMeasurement(), t_s, first=True)
        elif step == "measure" and isinstance(msg, GoToMeasurementAck):
            self.state = ImuState.MEASURING
            self._measuring_since_s = t_s
            self._last_failure = ""
            self._last_pc = None
            self._offsets.clear()
            self._stf_prev, self._stf_wraps = None, 0  # SampleTimeFine restarts on power-up
            dev = f"0x{self.device_id:08X}" if self.device_id is not None else "?"
            self.events.append(DeviceEvent(t_s, "imu", "READY",
                                           f"MTi {dev} measuring at {self.rate_hz} Hz"))

    # -- samples -----------------------------------------------------------------------------
    def _sample(self, euler_deg: tuple[float, float, float] | None, stf: int | None,
                pc: int | None, status_word: int | None, frame_bytes: int,
                t_read: float) -> ImuSample | None:
        if euler_deg is None:
            self.stats.no_euler += 1
            return None
        if self._frame_s is None:
            self._frame_s = frame_bytes * self.byte_s
        sent = t_read - self._frame_s
        t = sent
        if stf is not None:
            if self._stf_prev is not None and stf < self._stf_prev:
                self._stf_wraps += 1
            self._stf_prev = stf
            dev_s = (stf + self._stf_wraps * _STF_WRAP) / STF_HZ
            t = dev_s + self._offset(sent - dev_s)
        if self.last_sample_t_s is not None and t <= self.last_sample_t_s:
            t = self.last_sample_t_s + 1e-6  # never out of order
        if pc is not None and self._last_pc is not None:
            self.stats.lost_samples += (pc - self._last_pc - 1) & 0xFFFF
        self._last_pc = pc
        if status_word is not None:
            if not status_word & _FILTER_VALID:
                # The MTi says its orientation is not to be trusted (converging after
                # power-up): not a sample, but the device is talking (no silence restart).
                self._last_read_s = t_read
                self.stats.filter_invalid += 1
                self._unused(UnusedImuSample(t, _wrapped(math.radians(euler_deg[2])), pc,
                                             status_word, "filter"))
                if self._filter_ok is not False:
                    # Valid before: an error. From the start (settling): worth a line only.
                    self.events.append(DeviceEvent(
                        t_read, "imu", "FILTER", "the MTi reports its orientation filter not"
                        f" valid (status word 0x{status_word:08X}): its yaw is not used until"
                        " it is", error=self._filter_ok is True))
                    self._filter_ok = False
                return None
            if self._filter_ok is not True:
                if self._filter_ok is False:
                    self.events.append(DeviceEvent(
                        t_read, "imu", "FILTER.OK", "the MTi's orientation filter is valid"))
                self._filter_ok = True
        if not math.isfinite(euler_deg[2]):
            # Not a sample: the yaw filter and the EKF would drop it, but it must not keep
            # the IMU "fresh" either, or a device sending only these would never fault.
            self.stats.bad_yaw += 1
            self._unused(UnusedImuSample(t, math.radians(euler_deg[2]), pc, status_word, "yaw"))
            return None
        yaw = _wrapped(math.radians(euler_deg[2]))
        self._last_read_s = t_read
        self.stats.samples += 1
        self.last_sample_t_s = t
        self.last_yaw_rad = yaw
        return ImuSample(t, yaw, pc, status_word)

    def _unused(self, sample: UnusedImuSample) -> None:
        if len(self.unused) < _MAX_UNUSED:  # bounded for a caller that never takes them
            self.unused.append(sample)
        else:
            self.stats.unused_dropped += 1

    def _offset(self, candidate: float) -> float:
        """Sliding-window minimum of (read - uart - device) times (a monotone deque)."""
        n = self._n
        self._n += 1
        q = self._offsets
        while q and q[-1][1] >= candidate:
            q.pop()
        q.append((n, candidate))
        while q[0][0] <= n - self._offset_window:
            q.popleft()
        return q[0][1]


def _wrapped(yaw_rad: float) -> float:
    """``yaw_rad`` in (-pi, pi] (NaN or infinite: as it is)."""
    return math.atan2(math.sin(yaw_rad), math.cos(yaw_rad)) if math.isfinite(yaw_rad) \
        else yaw_rad
