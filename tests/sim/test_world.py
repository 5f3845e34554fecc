"""The ground-truth Rover 5: motor lag, dead band, skid steer, slip, trace, history."""

from __future__ import annotations

import math

import pytest

from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import STOP, Pose2D, WheelCommand
from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.config import SimConfig
from rover_tui.sim.world import SimWorld

CLEAN = SimConfig(wheel_slip_sigma=0.0)


ORIGIN = Pose2D(0.0, 0.0, 0.0)


def world(config: SimConfig = CLEAN, start: Pose2D = ORIGIN):
    clock = VirtualClock()
    return clock, SimWorld(DEFAULT_SITE, config, start, clock)


def drive(clock: VirtualClock, w: SimWorld, cmd: WheelCommand, seconds: float) -> None:
    w.set_wheels(cmd)
    clock.advance_to(clock.now_s + seconds)
    w.advance_to(clock.now_s)


def test_thesis_pwms_drive_straight_at_7_cm_s() -> None:
    clock, w = world()
    drive(clock, w, WheelCommand(70.0, 50.0), 10.0)  # thesis 3.3: left ~70, right ~50
    s = w.state_at_now()
    assert s.speed_m_s == pytest.approx(0.07, abs=1e-9)
    assert s.yaw_rate_rad_s == pytest.approx(0.0, abs=1e-12)
    # 10 s at 7 cm/s minus the lag's run-up (tau * v = 7 mm)
    assert s.x_m == pytest.approx(0.7 - 0.1 * 0.07, abs=1e-6)
    assert abs(s.y_m) < 1e-9 and abs(s.heading_rad) < 1e-12


def test_equal_pwms_curve_left_because_the_right_side_is_stronger() -> None:
    clock, w = world()
    drive(clock, w, WheelCommand(60.0, 60.0), 5.0)
    s = w.state_at_now()
    vl, vr = 0.060, 0.084  # 1.0 and 1.4 mm/s per %
    te = 0.19 * (1 + 0.5 * (vr - vl) / (vr + vl))
    assert s.yaw_rate_rad_s == pytest.approx((vr - vl) / te, rel=1e-9)
    assert s.heading_rad > 0.5 and s.y_m > 0.05  # CCW, to the left of +x


def test_balanced_motors_drive_straight_with_equal_pwms() -> None:
    clock, w = world(SimConfig(wheel_slip_sigma=0.0, motor_gain=(1.0, 1.0, 1.0, 1.0)))
    drive(clock, w, WheelCommand(70.0, 70.0), 5.0)
    s = w.state_at_now()
    assert abs(s.heading_rad) < 1e-12 and abs(s.y_m) < 1e-12
    assert s.speed_m_s == pytest.approx(0.07)


def test_turn_in_place_uses_the_slip_track() -> None:
    clock, w = world()
    drive(clock, w, WheelCommand(-70.0, 50.0), 3.0)  # left back, right forward: CCW
    s = w.state_at_now()
    assert s.yaw_rate_rad_s == pytest.approx(0.14 / (0.19 * 1.5), rel=1e-9)
    assert abs(s.speed_m_s) < 1e-12
    assert math.hypot(s.x_m, s.y_m) < 1e-9  # it turns about its centre
    expected = 0.14 / 0.285 * (3.0 - 0.1 * (1 - math.exp(-30)))
    assert s.heading_rad == pytest.approx(expected, rel=1e-6)


def test_first_order_lag_and_dead_band() -> None:
    clock, w = world()
    w.set_wheels(WheelCommand(70.0, 50.0))
    clock.advance_to(0.1)  # one time constant: 1 - 1/e of the final speed
    assert w.state_at_now().speed_m_s == pytest.approx(0.07 * (1 - math.exp(-1)), rel=1e-9)
    clock.advance_to(0.3)
    w.set_wheels(STOP)
    clock.advance_to(0.4)
    s = w.state_at_now()
    assert s.speed_m_s == pytest.approx(0.07 * (1 - math.exp(-3)) * math.exp(-1), rel=1e-9)
    assert s.ax_m_s2 < 0  # decelerating along +x
    clock.advance_to(5.0)
    w.set_wheels(WheelCommand(9.0, 9.0))  # below the 10 % dead band: no motion
    clock.advance_to(8.0)
    assert w.state_at_now().speed_m_s == 0.0
    x = w.pose_at_now().x_m
    w.set_motor_pwm(0, 10.0, 0, 10.0)  # left at the band edge only: it pivots
    clock.advance_to(10.0)
    assert w.pose_at_now().heading_rad < 0 and w.pose_at_now().x_m > x


def test_acceleration_in_the_site_frame() -> None:
    clock, w = world(start=Pose2D(0.0, 0.0, math.pi / 2))
    w.set_wheels(WheelCommand(70.0, 50.0))
    clock.advance_to(0.05)
    s = w.state_at_now()
    a = 0.07 / 0.1 * math.exp(-0.5)  # dv/dt of the first-order lag
    assert s.ay_m_s2 == pytest.approx(a, rel=1e-9) and abs(s.ax_m_s2) < 1e-12
    assert s.vy_m_s == pytest.approx(0.07 * (1 - math.exp(-0.5)))
    w.set_wheels(WheelCommand(60.0, 60.0))  # curving: centripetal v * omega
    clock.advance_to(5.0)
    s = w.state_at_now()
    assert math.hypot(s.ax_m_s2, s.ay_m_s2) == pytest.approx(abs(s.speed_m_s * s.yaw_rate_rad_s),
                                                           rel=1e-6)


def test_trajectory_does_not_depend_on_how_often_it_is_queried() -> None:
    cfg = SimConfig(seed=4, wheel_slip_sigma=0.02)
    (c1, w1), (c2, w2) = world(cfg), world(cfg)
    for k, cmd in enumerate((WheelCommand(70, 50), WheelCommand(-60, 45), WheelCommand(65, 55))):
        for c, w, step in ((c1, w1, 0.0007), (c2, w2, 0.37)):
            w.set_wheels(cmd)
            t_end = 3.0 * (k + 1)
            while c.now_s < t_end:
                c.advance_to(min(t_end, c.now_s + step))
                w.truth_at(c.now_s)
    p1, p2 = w1.pose_at_now(), w2.pose_at_now()
    assert p1.x_m == pytest.approx(p2.x_m, abs=1e-12)
    assert p1.heading_rad == pytest.approx(p2.heading_rad, abs=1e-12)


def test_wheel_slip_is_seeded_noise() -> None:
    def final(seed: int) -> Pose2D:
        c, w = world(SimConfig(seed=seed, wheel_slip_sigma=0.02))
        drive(c, w, WheelCommand(70.0, 50.0), 20.0)
        return w.pose_at_now()

    a, b, other = final(1), final(1), final(2)
    assert a == b
    assert a != other
    assert abs(a.heading_rad) > 1e-4  # slip makes the straight line wander...
    assert abs(a.heading_rad) < math.radians(5)  # ...a little


def test_truth_trace_grid_and_commands() -> None:
    clock, w = world(SimConfig(wheel_slip_sigma=0.0, trace_interval_s=0.1))
    drive(clock, w, WheelCommand(70.0, 50.0), 1.0)
    drive(clock, w, STOP, 1.0)
    times = [s.t_s for s in w.trace]
    assert times[0] == 0.0 and times[-1] == pytest.approx(2.0)
    assert len(w.trace) == 21 + 2  # the 0.1 s grid plus one sample per command
    assert w.trace[1].left_pct == 70.0 and w.trace[1].right_pct == 50.0
    mid = w.trace.pose_at(0.55)
    assert mid.x_m == pytest.approx(w.truth_at(0.55).x_m, abs=2e-4)
    arrays = w.trace.arrays()
    assert arrays["t_s"].shape == (23,) and arrays["x_m"][-1] == pytest.approx(w.pose_at_now().x_m)
    assert w.trace.to_rows()[-1]["left_pct"] == 0.0
    assert w.wheel_command == STOP and w.motor_pwm_pct == (0.0, 0.0, 0.0, 0.0)


def test_a_bounded_truth_trace_keeps_its_window_and_drops_the_rest_in_blocks() -> None:
    clock = VirtualClock()
    w = SimWorld(DEFAULT_SITE, CLEAN, ORIGIN, clock, trace_keep_s=30.0)
    for _ in range(60):  # an hour at the 0.05 s grid: 72000 samples unbounded
        drive(clock, w, WheelCommand(40.0, 40.0), 30.0)
        drive(clock, w, STOP, 30.0)
    assert 30.0 / 0.05 <= len(w.trace) <= 30.0 / 0.05 + 4096 + 2
    assert w.trace[-1].t_s == pytest.approx(3600.0)
    assert w.trace[0].t_s <= 3600.0 - 30.0  # the whole window is there
    _, whole = world()
    assert whole.trace.keep_s is None  # the default: a run scored on all of it


def test_history_and_never_rewinding() -> None:
    clock, w = world()
    w.set_wheels(WheelCommand(70.0, 50.0))
    clock.advance_to(30.0)
    w.advance_to(30.0)
    assert w.truth_at(29.0).x_m < w.truth_at(30.0).x_m  # a moment ago is still known
    for _ in range(6000):  # many checkpoints: old ones are pruned
        clock.advance_to(clock.now_s + 0.01)
        w.set_wheels(WheelCommand(70.0 + (clock.now_s * 100) % 3, 50.0))
    with pytest.raises(ValueError, match="older than the world's history"):
        w.truth_at(1.0)
    w.advance_to(0.0)  # a no-op, never backwards
    assert w.now_s == clock.now_s
    assert w.velocity_m_s[0] != 0.0 and len(w.acceleration_m_s2) == 2
    assert w.heading_rad == w.pose_at_now().heading_rad


def test_the_default_checkpoint_step_matches_a_fine_integration_within_microns() -> None:
    # A command every 0.1 s (a 10 Hz loop keeps the motors in a transient all the time):
    # driving with corrections, turning in place, stops and creeping. The default step
    # must stay within 10 um / 1 arcsec of a 0.5 ms reference (measured: ~1 um).
    def trajectory(step_s: float | None) -> list[tuple[float, float, float]]:
        clock = VirtualClock()
        step = {} if step_s is None else {"max_step_s": step_s}  # None: the default
        w = SimWorld(DEFAULT_SITE, SimConfig(seed=1), Pose2D(0.0, 1.0, 0.0), clock, **step)
        out = []
        for k in range(300):
            phase = (k // 50) % 3
            wiggle = 5.0 * math.sin(0.7 * k)
            cmd = (WheelCommand(70 + wiggle, 50 - wiggle) if phase == 0 else
                   WheelCommand(-60, 45) if phase == 1 else
                   STOP if k % 50 < 25 else WheelCommand(50 + 3 * wiggle, 36))
            clock.advance_to(0.1 * k)
            w.set_wheels(cmd)
            for j in range(10):
                s = w.truth_at(0.1 * k + 0.01 * j)
                out.append((s.x_m, s.y_m, s.heading_rad))
        return out

    ref = trajectory(0.0005)
    got = trajectory(None)
    assert max(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(ref, got)) < 10e-6
    assert max(abs(a[2] - b[2]) for a, b in zip(ref, got)) < math.radians(1 / 3600)
