"""What an MTi-3 outputs: which MTData2 items, at which rates, with which values.

Kept apart from ``mti_device`` (the Xbus state machine). Two parts:

* Output configuration (protocols §2.3): ``apply_output_configuration`` turns requested
  (XDI, rate) entries into the items the device will stream and the entries its Ack
  echoes. Rates: 0 / 0xFFFF = 100 Hz (the MTi-3 maximum); above 100 -> 100; otherwise the
  largest divisor of 100 not above the request (30 -> 25). Time and status items ignore the
  rate (echoed as 0xFFFF) and ride in every frame. Frame bits are kept on orientation items
  only (§4: "LLCP notes say orientation only") and cleared elsewhere. Unsupported XDIs
  (UtcTime: no GNSS; RotationMatrix: element order unconfirmed, §4) are left out of the Ack.
* Values (``ImuSampler``), from the world's truth (site frame, SI):
  yaw (ENU, CCW from East) = site heading - ``yaw_offset_deg`` + drift since power-up +
  N(0, ``yaw_sigma_deg``), wrapped to (-180, 180]; roll, pitch ~ N(0, roll_pitch_sigma).
  The IMU's local frame L is the site frame turned by (drift - offset); free acceleration
  is the truth's acceleration in L plus noise; acceleration is the specific force in the
  sensor frame (gravity 9.81 up); rate of turn is (0, 0, yaw rate) + noise. NWU is L turned
  -90 deg about z; NED follows Xsens' aerospace form (sensor x forward, z down), so a level
  sensor reads yaw_NED = 90 - yaw_ENU (unconfirmed on hardware, §4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rover_tui.link.xbus import OutputConfigEntry, Xdi
from rover_tui.sim.config import IMU_MAX_RATE_HZ, SimConfig
from rover_tui.sim.noise import NoiseBank
from rover_tui.sim.world import TruthState

GRAVITY_M_S2 = 9.81
TICK_S = 1.0 / IMU_MAX_RATE_HZ
STATUS_OK = 0x3  # b0 self-test ok, b1 filter valid (§2.4)
STATUS_SETTLING = 0x1  # self-test ok, the orientation filter not valid yet
MAG_INCLINATION_RAD = math.radians(60.0)
_RATE_MAX = 0xFFFF
_TYPE_MASK = 0xF8F0
_FRAME_MASK = 0x000C
_PRECISION_MASK = 0x0003
_FLOAT_COUNT = {
    Xdi.TEMPERATURE: 1, Xdi.QUATERNION: 4, Xdi.EULER_ANGLES: 3, Xdi.DELTA_V: 3,
    Xdi.ACCELERATION: 3, Xdi.FREE_ACCELERATION: 3, Xdi.RATE_OF_TURN: 3, Xdi.DELTA_Q: 4,
    Xdi.MAGNETIC_FIELD: 3,
}  # fmt: skip
_INT_SIZE = {Xdi.PACKET_COUNTER: 2, Xdi.SAMPLE_TIME_FINE: 4, Xdi.STATUS_BYTE: 1,
             Xdi.STATUS_WORD: 4}
_PRECISION_BYTES = (4, 4, 6, 8)  # float32, 12.20, 16.32, float64 (§2.4)
_ORIENTATION = (Xdi.QUATERNION, Xdi.EULER_ANGLES)
_FIELD = {
    Xdi.TEMPERATURE: "temperature_c", Xdi.PACKET_COUNTER: "packet_counter",
    Xdi.SAMPLE_TIME_FINE: "sample_time_fine", Xdi.QUATERNION: "quaternion",
    Xdi.EULER_ANGLES: "euler_deg", Xdi.DELTA_V: "delta_v_m_s", Xdi.ACCELERATION: "acc_m_s2",
    Xdi.FREE_ACCELERATION: "free_acc_m_s2", Xdi.RATE_OF_TURN: "rate_of_turn_rad_s",
    Xdi.DELTA_Q: "delta_q", Xdi.MAGNETIC_FIELD: "mag_au", Xdi.STATUS_BYTE: "status_byte",
    Xdi.STATUS_WORD: "status_word",
}  # fmt: skip
_PC, _STF, _SW, _SB = (int(Xdi.PACKET_COUNTER), int(Xdi.SAMPLE_TIME_FINE),
                       int(Xdi.STATUS_WORD), int(Xdi.STATUS_BYTE))
_TEMP, _FREE, _ROT, _DQ = (int(Xdi.TEMPERATURE), int(Xdi.FREE_ACCELERATION),
                           int(Xdi.RATE_OF_TURN), int(Xdi.DELTA_Q))
_QUAT, _EULER, _MAG, _ACC = (int(Xdi.QUATERNION), int(Xdi.EULER_ANGLES),
                             int(Xdi.MAGNETIC_FIELD), int(Xdi.ACCELERATION))
# ImuSampler's per-item operations; every other item depends on the orientation.
_OP_PC, _OP_STF, _OP_ORIENTATION, _OP_FREE, _OP_SW, _OP_SB, _OP_TEMP, _OP_ROT, _OP_DQ = range(9)
_OPS = {_PC: _OP_PC, _STF: _OP_STF, _FREE: _OP_FREE, _SW: _OP_SW, _SB: _OP_SB, _TEMP: _OP_TEMP,
        _ROT: _OP_ROT, _DQ: _OP_DQ}
_RATES = tuple(r for r in range(IMU_MAX_RATE_HZ, 0, -1) if IMU_MAX_RATE_HZ % r == 0)
_H = math.sqrt(0.5)
Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class OutputItem:
    """One streamed item: full XDI, its rate, how many 100 Hz ticks apart, value bytes."""

    xdi: int
    base: int  # XDI with frame and precision bits clear
    rate_hz: int  # as echoed (0xFFFF for time/status items and "max")
    period_ticks: int  # 0 for time/status items (every frame)
    size: int

    @property
    def field(self) -> str:
        return _FIELD[Xdi(self.base)]


def _applied_rate(rate: int) -> tuple[int, int]:
    """(echoed rate, period in ticks) for a data item's requested rate."""
    if rate in (0, _RATE_MAX) or rate >= IMU_MAX_RATE_HZ:
        echoed = rate if rate in (0, _RATE_MAX) else IMU_MAX_RATE_HZ
        return echoed, 1
    hz = next(r for r in _RATES if r <= rate)
    return hz, IMU_MAX_RATE_HZ // hz


def apply_output_configuration(
    entries: tuple[OutputConfigEntry, ...] | list[tuple[int, int]],
) -> tuple[tuple[OutputItem, ...], tuple[OutputConfigEntry, ...]]:
    """(items to stream, entries the Ack echoes) for a SetOutputConfiguration request."""
    items: list[OutputItem] = []
    seen: set[int] = set()
    for xdi, rate in entries:
        base = xdi & _TYPE_MASK
        if base in seen:
            continue
        if base in _INT_SIZE:
            if xdi != base:
                continue  # integers carry no frame or precision bits
            items.append(OutputItem(base, base, _RATE_MAX, 0, _INT_SIZE[Xdi(base)]))
        elif base in _FLOAT_COUNT:
            frame = xdi & _FRAME_MASK
            if frame == _FRAME_MASK:
                continue  # 0xC is not a frame
            full = base | (xdi & _PRECISION_MASK) | (frame if base in _ORIENTATION else 0)
            echoed, period = _applied_rate(rate)
            size = _FLOAT_COUNT[Xdi(base)] * _PRECISION_BYTES[xdi & _PRECISION_MASK]
            items.append(OutputItem(full, base, echoed, period, size))
        else:
            continue
        seen.add(base)
    acked = tuple(OutputConfigEntry(i.xdi, i.rate_hz) for i in items)
    return tuple(items), acked


def factory_output(rate_hz: int) -> tuple[OutputItem, ...]:
    """The factory configuration: packet counter and quaternion at ``rate_hz`` (§2.1)."""
    return apply_output_configuration([(Xdi.PACKET_COUNTER, _RATE_MAX),
                                       (Xdi.QUATERNION, rate_hz)])[0]


def items_due(items: tuple[OutputItem, ...], tick: int) -> tuple[OutputItem, ...]:
    """The items of the frame at 100 Hz tick ``tick`` (empty: no frame then)."""
    data = [i for i in items if i.period_ticks]
    if data and not any(tick % i.period_ticks == 0 for i in data):
        return ()
    return tuple(i for i in items if not i.period_ticks or tick % i.period_ticks == 0)


def next_tick(items: tuple[OutputItem, ...], after: int) -> int | None:
    """The first tick after ``after`` with a frame (None when nothing is configured)."""
    periods = [i.period_ticks for i in items if i.period_ticks]
    if not periods:
        return after + 1 if items else None
    return min(after + p - after % p for p in periods)


def frame_bytes(due: tuple[OutputItem, ...]) -> int:
    """Bytes of the MTData2 frame holding ``due`` (§2.1 header, items, checksum)."""
    data = sum(3 + i.size for i in due)
    return 5 + data + (2 if data > 254 else 0)


class OutputPlan:
    """``items_due`` / ``frame_bytes`` / ``next_tick`` of one configuration, tabulated over
    its cycle (the LCM of the item periods, a divisor of 100 ticks): the device asks these
    at every tick and every ``next_event_s``."""

    __slots__ = ("_bytes", "_cycle", "_due", "_layouts", "_slots", "_steps", "items")

    def __init__(self, items: tuple[OutputItem, ...]) -> None:
        self.items = items
        periods = [i.period_ticks for i in items if i.period_ticks]
        self._cycle = cycle = math.lcm(*periods) if periods else 1
        self._due = tuple(items_due(items, k) for k in range(cycle))
        self._bytes = tuple(frame_bytes(d) if d else 0 for d in self._due)
        self._layouts = tuple(tuple(i.xdi for i in d) for d in self._due)
        steps: list[int | None] = []
        for k in range(cycle):
            step = next_tick(items, k)
            steps.append(None if step is None else step - k)
        self._steps = tuple(steps)
        self._slots = tuple(zip(self._due, self._layouts, self._bytes, self._steps))

    def due(self, tick: int) -> tuple[OutputItem, ...]:
        return self._due[tick % self._cycle]

    def layout(self, tick: int) -> tuple[int, ...]:
        return self._layouts[tick % self._cycle]

    def frame_bytes(self, tick: int) -> int:
        return self._bytes[tick % self._cycle]

    def next_tick(self, after: int) -> int | None:
        step = self._steps[after % self._cycle]
        return None if step is None else after + step

    def slot(self, tick: int) -> tuple[tuple[OutputItem, ...], tuple[int, ...], int, int | None]:
        """``(due, layout, frame_bytes, next_tick - tick)`` of ``tick`` in one look-up."""
        return self._slots[tick % self._cycle]


# ---------------------------------------------------------------------- orientation maths
def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """q_LS of the Z-Y'-X'' rotation (yaw, pitch, roll), radians (§2.5)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_from_quat(q: Quat) -> Vec3:
    """(roll, pitch, yaw) in radians by the §2.5 formulas."""
    q0, q1, q2, q3 = q
    roll = math.atan2(2 * q2 * q3 + 2 * q0 * q1, 2 * q0 * q0 + 2 * q3 * q3 - 1)
    pitch = -math.asin(max(-1.0, min(1.0, 2 * q1 * q3 - 2 * q0 * q2)))
    yaw = math.atan2(2 * q1 * q2 + 2 * q0 * q3, 2 * q0 * q0 + 2 * q1 * q1 - 1)
    return roll, pitch, yaw


def quat_mul(a: Quat, b: Quat) -> Quat:
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def to_sensor(q: Quat, v: Vec3) -> Vec3:
    """A local-frame vector in the sensor frame: q* v q for q = q_LS."""
    q0, q1, q2, q3 = q
    x, y, z = v
    # rows of R_LS^T
    return (
        (1 - 2 * (q2 * q2 + q3 * q3)) * x + 2 * (q1 * q2 + q0 * q3) * y
        + 2 * (q1 * q3 - q0 * q2) * z,
        2 * (q1 * q2 - q0 * q3) * x + (1 - 2 * (q1 * q1 + q3 * q3)) * y
        + 2 * (q2 * q3 + q0 * q1) * z,
        2 * (q1 * q3 + q0 * q2) * x + 2 * (q2 * q3 - q0 * q1) * y
        + (1 - 2 * (q1 * q1 + q2 * q2)) * z,
    )  # fmt: skip


def in_frame(q_enu: Quat, frame: int) -> Quat:
    """q_LS of an ENU orientation expressed in the frame of XDI frame bits (0, 4 NED, 8 NWU)."""
    if frame == 0x8:  # NWU: L turned -90 deg about z
        return quat_mul((_H, 0.0, 0.0, -_H), q_enu)
    if frame == 0x4:  # NED, sensor x forward / z down: 180 deg about (1,1,0) and about x
        return quat_mul(quat_mul((0.0, _H, _H, 0.0), q_enu), (0.0, 1.0, 0.0, 0.0))
    return q_enu


def _wrap_deg(a: float) -> float:
    a = math.fmod(a + 180.0, 360.0)
    if a <= 0.0:
        a += 360.0
    return a - 180.0


class ImuSampler:
    """Builds the MTData2 of one sample from the truth; one noise stream per quantity."""

    def __init__(self, config: SimConfig, bank: NoiseBank) -> None:
        self._offset_deg = config.yaw_offset_deg
        self._settle_s = config.imu_filter_settle_s
        self._drift_deg_s = config.yaw_drift_deg_per_min / 60.0
        self._yaw_sigma = config.yaw_sigma_deg
        self._rp_sigma = math.radians(config.roll_pitch_sigma_deg)
        self._gyro_sigma = config.gyro_sigma_rad_s
        self._acc_sigma = config.acc_sigma_m_s2
        self._yaw = bank.stream("imu.yaw")
        self._tilt = bank.stream("imu.roll_pitch")
        self._gyro = bank.stream("imu.gyro")
        self._acc = bank.stream("imu.acc")
        self._other = bank.stream("imu.mag_temperature")
        self._recipes: dict[int, tuple[tuple[OutputItem, ...],
                                       tuple[tuple[int, OutputItem], ...]]] = {}

    def yaw_true_deg(self, truth: TruthState, since_power_up_s: float) -> float:
        """The noise-free IMU yaw (ENU), unwrapped."""
        return (math.degrees(truth.heading_rad) - self._offset_deg
                + self._drift_deg_s * since_power_up_s)

    def values(self, truth: TruthState, since_power_up_s: float, due: tuple[OutputItem, ...],
               packet_counter: int, sample_time_fine: int) -> dict[str, Any]:
        """The MtData2 fields of one sample by name (the device packs them straight into a
        frame with an ``MtData2Packer``)."""
        values: dict[str, Any] = {}
        heading_deg = math.degrees(truth.heading_rad)
        yaw_deg = heading_deg - self._offset_deg + self._drift_deg_s * since_power_up_s  # true
        q: Quat | None = None
        euler_deg: Vec3 | None = None
        roll = pitch = noisy_yaw = 0.0
        delta = math.radians(yaw_deg - heading_deg)  # site -> L
        status = STATUS_OK if since_power_up_s >= self._settle_s else STATUS_SETTLING
        memo = self._recipes.get(id(due))
        recipe = memo[1] if memo is not None and memo[0] is due else self._recipe(due)
        for op, item in recipe:
            # ops in the order of the items (the draws' order); the commonest first
            if op == _OP_PC:
                values["packet_counter"] = packet_counter & 0xFFFF
            elif op == _OP_STF:
                values["sample_time_fine"] = sample_time_fine & 0xFFFF_FFFF
            elif op == _OP_ORIENTATION:  # quaternion, Euler, acc, delta v, mag
                if euler_deg is None:  # one noisy orientation per sample
                    roll = self._rp_sigma * self._tilt.normal()
                    pitch = self._rp_sigma * self._tilt.normal()
                    noisy_yaw = math.fmod(yaw_deg + self._yaw_sigma * self._yaw.normal()
                                          + 180.0, 360.0)  # _wrap_deg, inline
                    noisy_yaw = (noisy_yaw + 360.0 if noisy_yaw <= 0.0 else noisy_yaw) - 180.0
                    euler_deg = (math.degrees(roll), math.degrees(pitch), noisy_yaw)
                if item.xdi == _EULER:  # ENU Euler (the runner's stream) needs no quaternion
                    values["euler_deg"] = euler_deg
                else:
                    if q is None:
                        q = quat_from_euler(roll, pitch, math.radians(noisy_yaw))
                    self._orientation_item(item, q, euler_deg, truth, delta, values)
            elif op == _OP_FREE:
                c, s = math.cos(delta), math.sin(delta)
                ax, ay, n = truth.ax_m_s2, truth.ay_m_s2, self._acc_sigma
                normal = self._acc.normal
                values["free_acc_m_s2"] = (c * ax - s * ay + n * normal(),
                                           s * ax + c * ay + n * normal(),
                                           n * normal())
            elif op == _OP_SW:
                values["status_word"] = status
            elif op == _OP_SB:
                values["status_byte"] = status
            elif op == _OP_TEMP:
                values["temperature_c"] = 35.0 + 0.1 * self._other.normal()
            elif op == _OP_ROT:
                g = self._gyro_sigma
                values["rate_of_turn_rad_s"] = (g * self._gyro.normal(), g * self._gyro.normal(),
                                                truth.yaw_rate_rad_s + g * self._gyro.normal())
            else:  # _OP_DQ
                half = 0.5 * item.period_ticks * TICK_S * truth.yaw_rate_rad_s
                values["delta_q"] = (math.cos(half), 0.0, 0.0, math.sin(half))
        return values

    def _recipe(self, due: tuple[OutputItem, ...]) -> tuple[tuple[int, OutputItem], ...]:
        """(op, item) for each item of ``due``: the per-item dispatch, worked out once per
        frame kind (an output plan has at most a few; memoized by the tuple's identity, and
        the memo keeps the tuple alive so that the identity stays its own)."""
        recipe = tuple((_OPS.get(item.base, _OP_ORIENTATION), item) for item in due)
        if len(self._recipes) >= 256:
            self._recipes.clear()
        self._recipes[id(due)] = (due, recipe)
        return recipe

    def _orientation_item(self, item: OutputItem, q: Quat, euler_deg: Vec3, truth: TruthState,
                          delta: float, values: dict[str, Any]) -> None:
        base, frame = item.base, item.xdi & _FRAME_MASK
        if base == _QUAT:
            values["quaternion"] = in_frame(q, frame)
        elif base == _EULER:
            if frame == 0:
                values["euler_deg"] = euler_deg
            else:
                r, p, y = euler_from_quat(in_frame(q, frame))
                values["euler_deg"] = (math.degrees(r), math.degrees(p), math.degrees(y))
        elif base == _MAG:
            m = to_sensor(q, (0.0, math.cos(MAG_INCLINATION_RAD), -math.sin(MAG_INCLINATION_RAD)))
            values["mag_au"] = tuple(v + 0.01 * self._other.normal() for v in m)
        else:  # ACCELERATION, DELTA_V: specific force in the sensor frame
            c, s = math.cos(delta), math.sin(delta)
            ax, ay = truth.ax_m_s2, truth.ay_m_s2
            f = to_sensor(q, (c * ax - s * ay, s * ax + c * ay, GRAVITY_M_S2))
            n = self._acc_sigma
            acc = (f[0] + n * self._acc.normal(), f[1] + n * self._acc.normal(),
                   f[2] + n * self._acc.normal())
            if base == _ACC:
                values["acc_m_s2"] = acc
            else:
                dt = item.period_ticks * TICK_S
                values["delta_v_m_s"] = (acc[0] * dt, acc[1] * dt, acc[2] * dt)
