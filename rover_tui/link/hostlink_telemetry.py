"""Host-link telemetry messages: the estimate (``Telemetry``, with its ``StateCovariance``
and ``Fix``) and log lines (``LogEvent``), rover -> host.

Fixed-point and half-float encodings are chosen so each fits one 94-byte frame with its
tag while keeping mm-level positions and sub-mm standard deviations (§4.3). The per-anchor
range reports (``AnchorRange``, ``RangeBatch``, §4.3.2) are a separate stream and live in
``hostlink_ranges`` (re-exported here for older imports). Import the public names from
``hostlink``, which re-exports them.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Final

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink_enums import LogLevel, MsgType, TelemetryFlags
from rover_tui.link.hostlink_ranges import AnchorRange, RangeBatch
from rover_tui.link.hostlink_wire import (
    I16_NONE,
    MAX_CODE_BYTES,
    MAX_EVENT_TEXT_BYTES,
    RHO_SCALE,
    U16_NONE,
    PayloadInvalid,
    Reader,
    Writer,
    check_int,
    pack_cdeg,
    unpack_cdeg,
)
from rover_tui.nav.types import RunState

__all__ = [
    "AnchorRange",
    "Fix",
    "LogEvent",
    "RangeBatch",
    "StateCovariance",
    "Telemetry",
]


# §4.3 Telemetry, 66 bytes: rover_time_ms u32, plan_id u32, state u8, flags u8, step_index
# u16, step_count u16, x_mm i32, y_mm i32, vx_mm_s i16, vy_mm_s i16, cov (std x, y, vx, vy
# as f16; rho xy, xvx, xvy, yvx, yvy, vxvy as i16), fix x_mm i32, y_mm i32, age_ms u16,
# imu_yaw i16 cdeg, heading i16 cdeg, heading_std u16 cdeg, yaw_offset i16 cdeg, left i8,
# right i8. Packed in one call when every value is plain and in range (``_wire_values``).
_TELEMETRY_STRUCT = struct.Struct(">IIBBHHiihh4e6hiiHhhHhbb")
_F16_MAX: Final = 65504.0  # the largest finite IEEE half
_F16 = struct.Struct(">e")
_F16X4 = struct.Struct(">4e")
_PAIRS: Final = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))  # the correlations' order


def _to_half(v: float) -> float:
    """``v`` rounded to an IEEE half; +inf when it is too large for one."""
    try:
        out: float = _F16.unpack(_F16.pack(v))[0]
    except OverflowError:
        out = math.inf
    return out


_RUN_STATES: Final = {int(s): s for s in RunState}


@dataclass(frozen=True, slots=True)
class StateCovariance:
    """The 4x4 covariance of (x, y, vx, vy) as standard deviations and correlations (§4.3).

    Standard deviations travel as IEEE half floats in mm and mm/s (relative precision
    2^-11: 0.5 um at 1 mm, 1 mm at 2 m; larger than 65504 saturates to +inf). Correlations
    travel as i16 / 32767 (precision 3e-5). ``to_matrix_m`` rebuilds the symmetric matrix.
    """

    std_x_mm: float
    std_y_mm: float
    std_vx_mm_s: float
    std_vy_mm_s: float
    rho_x_y: float = 0.0
    rho_x_vx: float = 0.0
    rho_x_vy: float = 0.0
    rho_y_vx: float = 0.0
    rho_y_vy: float = 0.0
    rho_vx_vy: float = 0.0

    @classmethod
    def from_matrix_m(cls, cov: Sequence[Sequence[float]]) -> StateCovariance:
        """From a 4x4 covariance in m and m/s (e.g. ``Estimate.cov``); correlations of a
        zero-variance axis are 0. Values are rounded to wire precision."""
        if getattr(cov, "shape", None) == (4, 4) and hasattr(cov, "tolist"):
            cov = cov.tolist()  # a 4x4 array as floats: element access without numpy
        if len(cov) != 4 or any(len(row) != 4 for row in cov):
            raise LinkProtocolError("StateCovariance: cov must be 4x4 (x, y, vx, vy)")
        var = [float(cov[i][i]) for i in range(4)]
        if any(not math.isfinite(v) or v < 0 for v in var):
            raise LinkProtocolError(f"StateCovariance: diagonal {var} must be finite and >= 0")
        std = [math.sqrt(v) for v in var]
        rhos: list[float] = []
        for i, j in _PAIRS:  # 10 Hz on the rover: one loop, no closures
            si, sj = std[i], std[j]
            if si == 0.0 or sj == 0.0:
                rhos.append(0.0)
                continue
            r = float(cov[i][j]) / (si * sj)
            if not math.isfinite(r):
                raise LinkProtocolError(f"StateCovariance: cov[{i}][{j}] is not finite")
            rhos.append(round(max(-1.0, min(1.0, r)) * RHO_SCALE) / RHO_SCALE)
        mm = [v * 1000.0 for v in std]
        try:  # to half precision, all four at once; one too large for a half is +inf
            stds: tuple[float, ...] = _F16X4.unpack(_F16X4.pack(*mm))
        except OverflowError:
            stds = tuple(_to_half(v) for v in mm)
        return cls(*stds, *rhos)

    def to_matrix_m(self) -> tuple[tuple[float, float, float, float], ...]:
        """The symmetric 4x4 covariance in m and m/s."""
        s = (self.std_x_mm / 1000.0, self.std_y_mm / 1000.0,
             self.std_vx_mm_s / 1000.0, self.std_vy_mm_s / 1000.0)
        r = {
            (0, 1): self.rho_x_y, (0, 2): self.rho_x_vx, (0, 3): self.rho_x_vy,
            (1, 2): self.rho_y_vx, (1, 3): self.rho_y_vy, (2, 3): self.rho_vx_vy,
        }

        def c(i: int, j: int) -> float:
            a, b = min(i, j), max(i, j)  # same operand order both sides: exactly symmetric
            return s[a] * s[a] if a == b else r[(a, b)] * s[a] * s[b]

        return tuple((c(i, 0), c(i, 1), c(i, 2), c(i, 3)) for i in range(4))

    def _wire_values(self) -> list[float | int] | None:
        """The wire values (4 half-float stds, 6 i16 correlations) when every field is a
        plain in-range number, else None (``_pack`` then checks field by field)."""
        out: list[float | int] = []
        for v in (self.std_x_mm, self.std_y_mm, self.std_vx_mm_s, self.std_vy_mm_s):
            if (type(v) is not float and type(v) is not int) or not 0.0 <= v <= _F16_MAX:
                return None
            out.append(float(v))
        for v in (self.rho_x_y, self.rho_x_vx, self.rho_x_vy, self.rho_y_vx, self.rho_y_vy,
                  self.rho_vx_vy):
            if (type(v) is not float and type(v) is not int) or not math.isfinite(v):
                return None
            out.append(round(max(-1.0, min(1.0, float(v))) * RHO_SCALE))
        return out

    def _pack(self, w: Writer) -> None:
        w.f16_std("std_x_mm", self.std_x_mm)
        w.f16_std("std_y_mm", self.std_y_mm)
        w.f16_std("std_vx_mm_s", self.std_vx_mm_s)
        w.f16_std("std_vy_mm_s", self.std_vy_mm_s)
        for name in ("rho_x_y", "rho_x_vx", "rho_x_vy", "rho_y_vx", "rho_y_vy", "rho_vx_vy"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise LinkProtocolError(f"StateCovariance.{name}: {v!r} is not finite")
            w.i16(name, round(max(-1.0, min(1.0, float(v))) * RHO_SCALE))

    @classmethod
    def _unpack(cls, r: Reader) -> StateCovariance:
        stds = [r.f16_std(n) for n in ("std_x_mm", "std_y_mm", "std_vx_mm_s", "std_vy_mm_s")]
        rhos = [r.i16("rho") for _ in range(6)]
        if any(abs(k) > RHO_SCALE for k in rhos):
            raise PayloadInvalid("bad_payload", "Telemetry.cov: correlation outside [-1, 1]")
        rs = [k / RHO_SCALE for k in rhos]
        return cls(*stds, *rs)


@dataclass(frozen=True, slots=True)
class Fix:
    """The latest raw multilateration fix; ``age_ms`` saturates at 65534."""

    x_mm: int  # i32
    y_mm: int  # i32
    age_ms: int  # u16


@dataclass(frozen=True, slots=True)
class Telemetry:
    """Rover -> host at several Hz; always one frame (66-byte payload, §4.3).

    Angles are degrees at 0.01 deg resolution (encoding rounds), in (-180, 180] except
    ``heading_std_deg`` (0..655.34, saturating). Velocities are mm/s, PWM signed percent.
    """

    TYPE: ClassVar[MsgType] = MsgType.TELEMETRY
    rover_time_ms: int  # u32, rover time of the estimate
    plan_id: int  # u32, the active plan (echoed so a mixed plan can never run unnoticed)
    state: RunState
    flags: TelemetryFlags
    step_index: int  # u16, 0-based current step
    step_count: int  # u16
    x_mm: int  # i32, site frame
    y_mm: int  # i32
    vx_mm_s: int  # i16
    vy_mm_s: int  # i16
    cov: StateCovariance
    fix: Fix | None
    imu_yaw_deg: float
    heading_deg: float | None  # site-frame heading, None while unknown
    heading_std_deg: float | None
    yaw_offset_deg: float | None  # site heading = IMU yaw + offset
    left_pwm_pct: int  # i8, -100..100
    right_pwm_pct: int

    def _wire_values(self) -> list[float | int] | None:
        """Every wire value in ``_TELEMETRY_STRUCT`` order when each field is a plain value
        in range (the same conversions as ``_pack``), else None."""
        cov = self.cov._wire_values() if type(self.cov) is StateCovariance else None
        flags, state = self.flags, self.state
        if (cov is None or type(state) is not RunState or type(flags) is not TelemetryFlags
                or not 0 <= flags <= 0xFF):
            return None
        ints = (self.rover_time_ms, self.plan_id, self.step_index, self.step_count, self.x_mm,
                self.y_mm, self.vx_mm_s, self.vy_mm_s, self.left_pwm_pct, self.right_pwm_pct)
        for v in ints:
            if type(v) is not int:
                return None
        t, plan, si, sc, x, y, vx, vy, left, right = ints
        if not (0 <= t <= 0xFFFF_FFFF and 0 <= plan <= 0xFFFF_FFFF and 0 <= si <= 0xFFFF
                and 0 <= sc <= 0xFFFF and -0x8000_0000 <= x <= 0x7FFF_FFFF
                and -0x8000_0000 <= y <= 0x7FFF_FFFF and -0x8000 <= vx <= 0x7FFF
                and -0x8000 <= vy <= 0x7FFF and -100 <= left <= 100 and -100 <= right <= 100):
            return None
        fix = self.fix
        if fix is None:
            fx, fy, fage = 0, 0, U16_NONE
        else:
            fx, fy, fage = fix.x_mm, fix.y_mm, fix.age_ms
            if (type(fx) is not int or type(fy) is not int or type(fage) is not int
                    or not -0x8000_0000 <= fx <= 0x7FFF_FFFF
                    or not -0x8000_0000 <= fy <= 0x7FFF_FFFF or fage < 0):
                return None
            fage = min(fage, U16_NONE - 1)
        angles: list[int] = []
        for deg in (self.imu_yaw_deg, self.heading_deg, self.yaw_offset_deg):
            if deg is None:
                angles.append(I16_NONE)
            elif (type(deg) is float or type(deg) is int) and -180.0 <= deg <= 180.0:
                angles.append(round(deg * 100))
            else:
                return None
        hs = self.heading_std_deg
        if hs is None:
            hstd = U16_NONE
        elif (type(hs) is float or type(hs) is int) and hs >= 0:
            hstd = min(U16_NONE - 1, round(min(hs, 1e6) * 100))
        else:
            return None
        return [t, plan, int(state), int(flags), si, sc, x, y, vx, vy, *cov, fx, fy, fage,
                angles[0], angles[1], hstd, angles[2], left, right]

    def _pack(self, w: Writer) -> None:
        values = self._wire_values()
        if values is not None:
            w.raw(_TELEMETRY_STRUCT.pack(*values))
            return
        w.u32("rover_time_ms", self.rover_time_ms)
        w.u32("plan_id", self.plan_id)
        w.enum("state", self.state, RunState)
        if not isinstance(self.flags, TelemetryFlags):
            raise LinkProtocolError(f"Telemetry.flags: expected TelemetryFlags, got {self.flags!r}")
        w.u8("flags", int(self.flags))
        w.u16("step_index", self.step_index)
        w.u16("step_count", self.step_count)
        w.i32("x_mm", self.x_mm)
        w.i32("y_mm", self.y_mm)
        w.i16("vx_mm_s", self.vx_mm_s)
        w.i16("vy_mm_s", self.vy_mm_s)
        self.cov._pack(w)
        if self.fix is None:
            w.i32("fix.x_mm", 0)
            w.i32("fix.y_mm", 0)
            w.u16("fix.age_ms", U16_NONE)
        else:
            w.i32("fix.x_mm", self.fix.x_mm)
            w.i32("fix.y_mm", self.fix.y_mm)
            age = check_int("Telemetry", "fix.age_ms", self.fix.age_ms)
            if age < 0:
                raise LinkProtocolError(f"Telemetry.fix.age_ms: {age} < 0")
            w.u16("fix.age_ms", min(age, U16_NONE - 1))
        pack_cdeg(w, "imu_yaw_deg", self.imu_yaw_deg, -180.0, 180.0)
        pack_cdeg(w, "heading_deg", self.heading_deg, -180.0, 180.0)
        if self.heading_std_deg is None:
            w.u16("heading_std_deg", U16_NONE)
        else:
            hs = self.heading_std_deg
            if not isinstance(hs, (int, float)) or math.isnan(hs) or hs < 0:
                raise LinkProtocolError(f"Telemetry.heading_std_deg: {hs!r} < 0 or NaN")
            w.u16("heading_std_deg", min(U16_NONE - 1, round(min(hs, 1e6) * 100)))
        pack_cdeg(w, "yaw_offset_deg", self.yaw_offset_deg, -180.0, 180.0)
        w.int_("b", "left_pwm_pct", self.left_pwm_pct, -100, 100)
        w.int_("b", "right_pwm_pct", self.right_pwm_pct, -100, 100)

    @classmethod
    def _unpack_fast(cls, r: Reader) -> Telemetry | None:
        """The whole payload in one ``unpack`` when it is complete and every value valid,
        else None (``_unpack`` then reads field by field and names the problem)."""
        v = r.peek_struct(_TELEMETRY_STRUCT)
        if v is None:
            return None
        (t, plan, state_b, flags_b, si, sc, x, y, vx, vy, s0, s1, s2, s3, r0, r1, r2, r3, r4,
         r5, fx, fy, fage, yaw, heading, hstd, offset, left, right) = v
        state = _RUN_STATES.get(state_b)
        stds = (s0, s1, s2, s3)
        rhos = (r0, r1, r2, r3, r4, r5)
        if (state is None or yaw == I16_NONE or any(math.isnan(s) or s < 0 for s in stds)
                or any(abs(k) > RHO_SCALE for k in rhos)
                or not (-18000 <= yaw <= 18000)
                or not (heading == I16_NONE or -18000 <= heading <= 18000)
                or not (offset == I16_NONE or -18000 <= offset <= 18000)
                or not (-100 <= left <= 100 and -100 <= right <= 100)):
            return None
        r.skip(_TELEMETRY_STRUCT.size)
        cov = StateCovariance(s0, s1, s2, s3, r0 / RHO_SCALE, r1 / RHO_SCALE,
                              r2 / RHO_SCALE, r3 / RHO_SCALE, r4 / RHO_SCALE,
                              r5 / RHO_SCALE)
        return cls(
            rover_time_ms=t,
            plan_id=plan,
            state=state,
            flags=TelemetryFlags(flags_b),
            step_index=si,
            step_count=sc,
            x_mm=x,
            y_mm=y,
            vx_mm_s=vx,
            vy_mm_s=vy,
            cov=cov,
            fix=None if fage == U16_NONE else Fix(fx, fy, fage),
            imu_yaw_deg=yaw / 100,
            heading_deg=unpack_cdeg(heading),
            heading_std_deg=None if hstd == U16_NONE else hstd / 100,
            yaw_offset_deg=unpack_cdeg(offset),
            left_pwm_pct=left,
            right_pwm_pct=right,
        )

    @classmethod
    def _unpack(cls, r: Reader) -> Telemetry:
        fast = cls._unpack_fast(r)
        if fast is not None:
            return fast
        rover_time_ms = r.u32("rover_time_ms")
        plan_id = r.u32("plan_id")
        state = r.enum("state", RunState)
        flags = TelemetryFlags(r.u8("flags"))
        step_index = r.u16("step_index")
        step_count = r.u16("step_count")
        x_mm, y_mm = r.i32("x_mm"), r.i32("y_mm")
        vx, vy = r.i16("vx_mm_s"), r.i16("vy_mm_s")
        cov = StateCovariance._unpack(r)
        fx, fy, fage = r.i32("fix.x_mm"), r.i32("fix.y_mm"), r.u16("fix.age_ms")
        fix = None if fage == U16_NONE else Fix(fx, fy, fage)
        yaw = r.i16("imu_yaw_deg")
        if yaw == I16_NONE:
            raise PayloadInvalid("bad_payload", "Telemetry.imu_yaw_deg: missing")
        heading = unpack_cdeg(r.i16("heading_deg"))
        hstd = r.u16("heading_std_deg")
        offset = unpack_cdeg(r.i16("yaw_offset_deg"))
        left, right = r.i8("left_pwm_pct"), r.i8("right_pwm_pct")
        for name, ang in (("imu_yaw_deg", yaw / 100), ("heading_deg", heading),
                          ("yaw_offset_deg", offset)):
            if ang is not None and not -180.0 <= ang <= 180.0:
                raise PayloadInvalid("bad_payload", f"Telemetry.{name}: {ang} out of range")
        if not (-100 <= left <= 100 and -100 <= right <= 100):
            raise PayloadInvalid("bad_payload", "Telemetry: PWM outside [-100, 100] %")
        return cls(
            rover_time_ms=rover_time_ms,
            plan_id=plan_id,
            state=state,
            flags=flags,
            step_index=step_index,
            step_count=step_count,
            x_mm=x_mm,
            y_mm=y_mm,
            vx_mm_s=vx,
            vy_mm_s=vy,
            cov=cov,
            fix=fix,
            imu_yaw_deg=yaw / 100,
            heading_deg=heading,
            heading_std_deg=None if hstd == U16_NONE else hstd / 100,
            yaw_offset_deg=offset,
            left_pwm_pct=left,
            right_pwm_pct=right,
        )


@dataclass(frozen=True, slots=True)
class LogEvent:
    """Rover -> host log line (§4.7); fragmented when longer than one frame."""

    TYPE: ClassVar[MsgType] = MsgType.LOG_EVENT
    rover_time_ms: int  # u32
    level: LogLevel
    code: str  # ASCII <= 16, e.g. "EKF.GATE"
    text: str  # UTF-8 <= 1000 bytes

    def _pack(self, w: Writer) -> None:
        w.u32("rover_time_ms", self.rover_time_ms)
        w.enum("level", self.level, LogLevel)
        w.ascii8("code", self.code, MAX_CODE_BYTES)
        w.utf8("text", self.text, MAX_EVENT_TEXT_BYTES, wide=True)

    @classmethod
    def _unpack(cls, r: Reader) -> LogEvent:
        t = r.u32("rover_time_ms")
        level = r.enum("level", LogLevel)
        code = r.ascii8("code")
        return cls(t, level, code, r.utf8("text", wide=True, max_bytes=MAX_EVENT_TEXT_BYTES))
