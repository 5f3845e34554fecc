"""What the rover tells the operator, and how often: telemetry and range reports within a
radio byte budget.

This module owns two things: building the host-link messages from the navigation core's
state (``Telemetry``, ``AnchorRange``, docs/link-protocol.md §4.3 and §11.1), and
``StreamScheduler``, which decides when to send them so the stream fits what the radio
carries. The budget is a token bucket of ``budget_bytes_s`` (by default 60 % of the XBee
UART's byte rate) holding at most ``burst_s`` of it. Every byte written to the radio is
charged, whatever it is; answers, heartbeats and events are never held back (they are
rare and small), so they can push the bucket below zero. Telemetry is sent at
``telemetry_hz`` when the bucket holds a whole frame, else at the next tick that it does
(the newest estimate then, never a queue of old ones). Range reports come next: at
``ranges_hz``, one RangeBatch with the latest result of the next two anchors in
round-robin order that have a new one. So with a slow radio the range reports thin out
first, then telemetry, and commands are never starved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rover_tui.link.hostlink import (
    AnchorRange,
    Fix,
    RangeVerdict,
    StateCovariance,
    Telemetry,
    TelemetryFlags,
)
from rover_tui.link.rcm import RangeInfo
from rover_tui.nav.executor import ExecutorSnapshot, FaultKind
from rover_tui.nav.geometry import wrap_deg
from rover_tui.nav.types import Estimate, RunState, WheelCommand

TELEMETRY_FRAME_BYTES = 85
RANGE_BATCH_FRAME_BYTES = 90  # two anchors
_UNKNOWN_COV = StateCovariance(math.inf, math.inf, math.inf, math.inf)


def _mm(x_m: float) -> int:
    return round(x_m * 1000.0)


def _clip_i16(v: int) -> int:
    return max(-32767, min(32767, v))


def build_telemetry(*, rover_time_ms: int, plan_id: int, snapshot: ExecutorSnapshot,
                    estimate: Estimate | None, fix: tuple[float, float, float] | None,
                    imu_yaw_rad: float | None, wheels: WheelCommand,
                    flags: TelemetryFlags) -> Telemetry:
    """``fix``: (x_m, y_m, age_s) of the latest multilateration fix, or None."""
    if snapshot.fault is FaultKind.STEP_TIMEOUT:
        flags = TelemetryFlags(int(flags) | int(TelemetryFlags.MISSION_STEP_TIMEOUT))
    step_index = snapshot.step_index if snapshot.step_index is not None else 0
    if estimate is None:
        x = y = vx = vy = 0
        cov = _UNKNOWN_COV
        heading = heading_std = offset = None
    else:
        x, y = _mm(estimate.x_m), _mm(estimate.y_m)
        vx, vy = _clip_i16(_mm(estimate.vx_m_s)), _clip_i16(_mm(estimate.vy_m_s))
        cov = StateCovariance.from_matrix_m(estimate.cov)  # type: ignore[arg-type]  # 4x4 array
        heading = None if estimate.heading_rad is None else \
            wrap_deg(math.degrees(estimate.heading_rad))
        heading_std = None if estimate.heading_std_rad is None else \
            math.degrees(estimate.heading_std_rad)
        offset = None if estimate.yaw_offset_rad is None else \
            wrap_deg(math.degrees(estimate.yaw_offset_rad))
    wire_fix = None
    if fix is not None and math.isfinite(fix[0]) and math.isfinite(fix[1]):
        wire_fix = Fix(_mm(fix[0]), _mm(fix[1]), max(0, round(fix[2] * 1000.0)))
    yaw = 0.0 if imu_yaw_rad is None else wrap_deg(math.degrees(imu_yaw_rad))
    return Telemetry(
        rover_time_ms=rover_time_ms, plan_id=plan_id, state=snapshot.state, flags=flags,
        step_index=min(step_index, 0xFFFF), step_count=min(snapshot.step_count, 0xFFFF),
        x_mm=x, y_mm=y, vx_mm_s=vx, vy_mm_s=vy, cov=cov, fix=wire_fix, imu_yaw_deg=yaw,
        heading_deg=heading, heading_std_deg=heading_std, yaw_offset_deg=offset,
        left_pwm_pct=max(-100, min(100, round(wheels.left_pct))),
        right_pwm_pct=max(-100, min(100, round(wheels.right_pct))),
    )


@dataclass(frozen=True, slots=True)
class RangeReport:
    """The latest result of one anchor, waiting to be reported."""

    t_s: float
    info: RangeInfo
    predicted_m: float | None
    innovation_m: float | None
    verdict: RangeVerdict


def anchor_range(r: RangeReport, batch_t_s: float) -> AnchorRange:
    i = r.info
    pred = None if r.predicted_m is None or not math.isfinite(r.predicted_m) else \
        max(0, _mm(r.predicted_m))
    inn = None if r.innovation_m is None or not math.isfinite(r.innovation_m) else \
        _mm(r.innovation_m)
    return AnchorRange(
        anchor_id=i.responder_id, age_ms=max(0, round((batch_t_s - r.t_s) * 1000.0)),
        range_status=i.range_status, measurement_type=i.measurement_type,
        prm_mm=i.prm_mm, cre_mm=i.cre_mm, fre_mm=i.fre_mm, prm_err_mm=i.prm_err_mm,
        cre_err_mm=i.cre_err_mm, fre_err_mm=i.fre_err_mm,
        requester_led_flags=i.req_led_flags, responder_led_flags=i.resp_led_flags,
        noise=i.noise, vpeak=i.vpeak, predicted_mm=pred, innovation_mm=inn,
        verdict=r.verdict)


class StreamScheduler:
    """The byte budget and the telemetry / range-report timers (see the module docstring)."""

    def __init__(self, *, budget_bytes_s: float, telemetry_hz: float, ranges_hz: float,
                 frame_overhead: int = 0, burst_s: float = 0.25) -> None:
        self.frame_overhead = frame_overhead
        self.burst_s = burst_s
        self.budget_bytes_s = budget_bytes_s
        self.telemetry_hz = telemetry_hz
        self.ranges_hz = ranges_hz
        self._tokens = self.capacity
        self._t: float | None = None
        self._next_telemetry_s = -math.inf
        self._next_ranges_s = -math.inf
        self._pending: dict[int, RangeReport] = {}
        self._order: list[int] = []
        self._cursor = 0
        self.sent_bytes = 0
        self.skipped_telemetry = 0

    @property
    def capacity(self) -> float:
        return max(2.0 * (TELEMETRY_FRAME_BYTES + self.frame_overhead),
                   self.budget_bytes_s * self.burst_s)

    @property
    def tokens(self) -> float:
        return self._tokens

    def set_rates(self, *, telemetry_hz: float | None = None, ranges_hz: float | None = None,
                  budget_bytes_s: float | None = None) -> None:
        if telemetry_hz is not None:
            self.telemetry_hz = telemetry_hz
            self._next_telemetry_s = -math.inf
        if ranges_hz is not None:
            self.ranges_hz = ranges_hz
            self._next_ranges_s = -math.inf
        if budget_bytes_s is not None:
            self.budget_bytes_s = budget_bytes_s

    def refill(self, now_s: float) -> None:
        if self._t is not None and now_s > self._t:
            self._tokens = min(self.capacity,
                               self._tokens + (now_s - self._t) * self.budget_bytes_s)
        self._t = now_s if self._t is None else max(self._t, now_s)

    def charge(self, n_bytes: int) -> None:
        self._tokens -= n_bytes
        self.sent_bytes += n_bytes

    def _fits(self, frame_bytes: int) -> bool:
        return self._tokens >= frame_bytes + self.frame_overhead

    def telemetry_due(self, now_s: float) -> bool:
        """True when a telemetry frame should be built now (and fits the budget)."""
        if self.telemetry_hz <= 0 or now_s < self._next_telemetry_s:
            return False
        if not self._fits(TELEMETRY_FRAME_BYTES):
            self.skipped_telemetry += 1
            return False
        period = 1.0 / self.telemetry_hz
        nxt = self._next_telemetry_s + period
        self._next_telemetry_s = nxt if nxt > now_s else now_s + period
        return True

    def next_due_s(self, faster_than_hz: float) -> float:
        """The earliest time a stream running faster than ``faster_than_hz`` is due again
        (``math.inf``: none is): a loop ticking at that rate ticks sooner for it."""
        t = math.inf
        if self.telemetry_hz > faster_than_hz:
            t = self._next_telemetry_s
        if self.ranges_hz > faster_than_hz and self._pending:
            t = min(t, self._next_ranges_s)
        return t

    def add_range(self, anchor_id: int, report: RangeReport) -> None:
        if anchor_id not in self._pending and anchor_id not in self._order:
            self._order.append(anchor_id)
        self._pending[anchor_id] = report

    def ranges_due(self, now_s: float, per_batch: int = 2) -> list[RangeReport]:
        """The reports of the next batch (up to two anchors), or [] when not due now."""
        if self.ranges_hz <= 0 or now_s < self._next_ranges_s or not self._pending:
            return []
        if not self._fits(RANGE_BATCH_FRAME_BYTES):
            return []
        batch: list[RangeReport] = []
        n = len(self._order)
        for _ in range(n):
            aid = self._order[self._cursor % n]
            self._cursor = (self._cursor + 1) % n
            report = self._pending.pop(aid, None)
            if report is not None:
                batch.append(report)
                if len(batch) == per_batch:
                    break
        period = 1.0 / self.ranges_hz
        nxt = self._next_ranges_s + period
        self._next_ranges_s = nxt if nxt > now_s else now_s + period
        return batch


_POSITION_VALID = int(TelemetryFlags.POSITION_VALID)
_IMU_OK = int(TelemetryFlags.IMU_OK)
_RCM_OK = int(TelemetryFlags.RCM_OK)
_HOST_LINK_OK = int(TelemetryFlags.HOST_LINK_OK)
_MOTORS_ENABLED = int(TelemetryFlags.MOTORS_ENABLED)


def telemetry_flags(*, position_valid: bool, imu_ok: bool, rcm_ok: bool,
                    motors_enabled: bool, host_link_ok: bool = False) -> TelemetryFlags:
    """The health byte (``host_link_ok``: the endpoint's own view, which it sets anyway;
    giving it saves the endpoint a copy of the message)."""
    # Bits as ints, one TelemetryFlags at the end: IntFlag arithmetic costs a microsecond
    # an operation.
    bits = ((_POSITION_VALID if position_valid else 0) | (_IMU_OK if imu_ok else 0)
            | (_RCM_OK if rcm_ok else 0) | (_MOTORS_ENABLED if motors_enabled else 0)
            | (_HOST_LINK_OK if host_link_ok else 0))
    return TelemetryFlags(bits)


def is_active(state: RunState) -> bool:
    return state in (RunState.RUNNING, RunState.PAUSED)
