"""Telemetry and range reports within the radio's byte budget; message building."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_tui.link.hostlink import LinkDecoder, RangeVerdict, Telemetry, TelemetryFlags
from rover_tui.link.rcm import RangeInfo
from rover_tui.nav.executor import MissionExecutor
from rover_tui.nav.types import Estimate, RunState, WheelCommand
from rover_tui.rover.telemetry import (
    TELEMETRY_FRAME_BYTES,
    RangeReport,
    StreamScheduler,
    anchor_range,
    build_telemetry,
)
from tests.rover.helpers import advance, served_rover


def report(anchor: int, t: float) -> RangeReport:
    info = RangeInfo(1, anchor, 0, 0, 9, 4321, 4300, 4315, 25, 180, 30, 0, 0, 7, 8, 8, 310,
                     9120, 0, 10)
    return RangeReport(t, info, 4.310, 0.011, RangeVerdict.ACCEPTED)


def drive(s: StreamScheduler, seconds: float, dt: float = 0.02,
          frame_cost: int = TELEMETRY_FRAME_BYTES) -> tuple[int, int]:
    tele = batches = 0
    t = 0.0
    while t < seconds:
        s.refill(t)
        for aid in (101, 103, 106):
            s.add_range(aid, report(aid, t))
        if s.telemetry_due(t):
            tele += 1
            s.charge(frame_cost)
        if s.ranges_due(t):
            batches += 1
            s.charge(90)
        t += dt
    return tele, batches


def test_rates_are_honoured_when_the_budget_allows() -> None:
    s = StreamScheduler(budget_bytes_s=6912, telemetry_hz=10, ranges_hz=5)
    tele, batches = drive(s, 10.0)
    assert tele == pytest.approx(100, abs=2) and batches == pytest.approx(50, abs=2)


def test_a_slow_radio_thins_ranges_first_then_telemetry() -> None:
    # 9600 baud at 60 %: 576 B/s. Telemetry at 10 Hz alone would need 850 B/s.
    s = StreamScheduler(budget_bytes_s=576, telemetry_hz=10, ranges_hz=5)
    tele, batches = drive(s, 20.0)
    sent = tele * TELEMETRY_FRAME_BYTES + batches * 90
    assert sent <= 576 * 20 + s.capacity  # never over the budget
    assert tele >= 0.8 * 576 * 20 / (TELEMETRY_FRAME_BYTES + 90) and batches < tele


def test_range_batches_go_round_robin_with_the_latest_per_anchor() -> None:
    s = StreamScheduler(budget_bytes_s=1e5, telemetry_hz=0, ranges_hz=10)
    for t in (0.0, 0.01):
        for aid in (101, 103, 106, 108):
            s.add_range(aid, report(aid, t))
    first = s.ranges_due(0.02)
    second = s.ranges_due(0.13)
    assert [r.info.responder_id for r in first] == [101, 103]
    assert [r.info.responder_id for r in second] == [106, 108]
    assert all(r.t_s == 0.01 for r in first + second)  # the newest of each anchor
    assert s.ranges_due(0.25) == []  # nothing new


def test_telemetry_message_from_an_estimate() -> None:
    cov = np.diag([1e-4, 4e-4, 1e-6, 1e-6])
    est = Estimate(1.0, 1.2346, -0.5, 0.07, 0.0, cov, heading_rad=math.radians(181.0),
                   heading_std_rad=math.radians(1.0), yaw_offset_rad=math.radians(-5.0))
    t = build_telemetry(rover_time_ms=1000, plan_id=0xABCD, snapshot=MissionExecutor().snapshot(),
                        estimate=est, fix=(1.23, -0.49, 0.085), imu_yaw_rad=0.1,
                        wheels=WheelCommand(69.6, -50.4),
                        flags=TelemetryFlags.POSITION_VALID)
    assert (t.x_mm, t.y_mm, t.vx_mm_s) == (1235, -500, 70)
    assert t.heading_deg == pytest.approx(-179.0) and t.yaw_offset_deg == pytest.approx(-5.0)
    assert (t.left_pwm_pct, t.right_pwm_pct) == (70, -50)
    assert t.fix is not None and t.fix.age_ms == 85
    assert t.cov.std_x_mm == pytest.approx(10.0, rel=1e-3)
    unknown = build_telemetry(rover_time_ms=0, plan_id=0, snapshot=MissionExecutor().snapshot(),
                              estimate=None, fix=None, imu_yaw_rad=None, wheels=WheelCommand(0, 0),
                              flags=TelemetryFlags.NONE)
    assert unknown.heading_deg is None and math.isinf(unknown.cov.std_x_mm)
    a = anchor_range(report(101, 0.9), 1.0)
    assert (a.age_ms, a.predicted_mm, a.innovation_mm) == (100, 4310, 11)


def test_a_served_rover_streams_decodable_telemetry() -> None:
    loop, _core, rig, host = served_rover()
    wire = bytearray()
    real_write = host.write

    def tap(data: bytes) -> bool:
        wire.extend(data)
        return real_write(data)

    host.write = tap  # type: ignore[method-assign]
    advance(loop, host, 3.0)
    frames = [f for f in LinkDecoder().feed(bytes(wire)) if hasattr(f, "msg")]
    tele = [f.msg for f in frames if isinstance(f.msg, Telemetry)]  # type: ignore[union-attr]
    assert 25 <= len(tele) <= 31  # 10 Hz
    assert tele[-1].state is RunState.IDLE
    assert tele[-1].flags & TelemetryFlags.POSITION_VALID
    assert abs(tele[-1].x_mm - rig.world.pose_at_now().x_m * 1000) < 30
