"""Controllers in isolation: PWM bands and ramps, line geometry and stopping, yaw filter, turns."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import ConfigError
from rover_tui.nav.control import (
    ControlParams,
    LineFollower,
    TurnController,
    YawFilter,
    line_errors,
    ramp,
    yaw_filter_step,
)
from rover_tui.nav.mission import Leg, LegKind
from rover_tui.nav.types import STOP, Estimate, Pose2D, WheelCommand

P = ControlParams()
DT = 0.02


def leg(
    x0: float = 0.0,
    y0: float = 0.0,
    heading_deg: float = 0.0,
    length_m: float = 1.0,
    speed_m_s: float = 0.07,
) -> Leg:
    h = math.radians(heading_deg)
    start = Pose2D(x0, y0, h)
    end = Pose2D(x0 + length_m * math.cos(h), y0 + length_m * math.sin(h), h)
    return Leg(LegKind.FORWARD, 0, start, end, distance_m=length_m, speed_m_s=speed_m_s)


def est(x: float, y: float, vx: float = 0.0, vy: float = 0.0, t_s: float = 0.0) -> Estimate:
    return Estimate(t_s, x, y, vx, vy, np.eye(4) * 1e-4)


def test_defaults_are_the_thesis_values() -> None:
    assert (P.left_base_pct, P.right_base_pct) == (70.0, 50.0)
    assert (P.left_min_pct, P.left_max_pct, P.right_min_pct, P.right_max_pct) == (
        65.0,
        75.0,
        40.0,
        60.0,
    )
    assert P.nominal_speed_m_s == 0.07
    assert P.turn_tolerance_rad == pytest.approx(math.radians(1.0))


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"left_min_pct": 80.0}, "left"),
        ({"right_max_pct": 120.0}, "right"),
        ({"turn_min_left_pct": 90.0}, "turn left"),
        ({"stop_lag_s": -1.0}, "stop_lag_s"),
        ({"nominal_speed_m_s": 0.0}, "nominal_speed_m_s"),
        ({"heading_gain_per_rad": math.nan}, "heading_gain_per_rad"),
        ({"turn_aim_rad": 0.1}, "turn_aim_rad"),
        ({"turn_creep_rad": 1.0}, "turn_creep_rad"),
        ({"yaw_alpha": 1.5}, "yaw filter"),
    ],
)
def test_params_are_checked_when_built(changes: dict[str, float], words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        ControlParams(**changes)  # type: ignore[arg-type]


# --- ramp ------------------------------------------------------------------------------
@given(
    st.floats(-100, 100),
    st.floats(-100, 100),
    st.floats(-100, 100),
    st.floats(-100, 100),
    st.floats(0, 0.5),
)
def test_ramp_bounds_every_change_per_side(
    pl: float, pr: float, dl: float, dr: float, dt: float
) -> None:
    out = ramp(WheelCommand(pl, pr), WheelCommand(dl, dr), dt, P)
    if WheelCommand(dl, dr).is_stop:
        assert out == STOP
        return
    assert abs(out.left_pct - pl) <= P.left_rate_pct_s * dt + 1e-9
    assert abs(out.right_pct - pr) <= P.right_rate_pct_s * dt + 1e-9
    # ...and never past what was asked.
    assert min(pl, dl) - 1e-9 <= out.left_pct <= max(pl, dl) + 1e-9


def test_stop_is_never_rate_limited() -> None:
    assert ramp(WheelCommand(70, 50), STOP, DT, P) == STOP


def test_ramps_keep_the_sides_in_step_from_rest() -> None:
    cmd = STOP
    for _ in range(round(1.0 / DT)):
        cmd = ramp(cmd, WheelCommand(P.left_base_pct, P.right_base_pct), DT, P)
        # Both sides reach their base together, so the rover does not swerve while starting.
        assert cmd.left_pct / P.left_base_pct == pytest.approx(cmd.right_pct / P.right_base_pct)
    assert cmd == WheelCommand(pytest.approx(P.left_base_pct), pytest.approx(P.right_base_pct))


# --- line following --------------------------------------------------------------------
def run_follower(
    follower: LineFollower,
    lg: Leg,
    e: Estimate,
    heading: float,
    n: int = 100,
    start: WheelCommand = STOP,
) -> WheelCommand:
    cmd = start
    for k in range(n):
        cmd = follower.update(lg, e, heading, k * DT, cmd, DT).command
    return cmd


def test_on_the_line_it_drives_the_thesis_base_pwm() -> None:
    cmd = run_follower(LineFollower(P), leg(), est(0.1, 0.0), 0.0)
    assert cmd == WheelCommand(70.0, 50.0)


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 180.0, -135.0])
def test_left_of_the_line_steers_right_and_right_of_it_steers_left(heading_deg: float) -> None:
    lg = leg(heading_deg=heading_deg)
    h = math.radians(heading_deg)
    normal = (-math.sin(h), math.cos(h))  # to the left of travel
    for side, expect_right_turn in ((0.03, True), (-0.03, False)):
        x, y = 0.2 * math.cos(h) + side * normal[0], 0.2 * math.sin(h) + side * normal[1]
        out = LineFollower(P).update(lg, est(x, y), h, 0.0, WheelCommand(70, 50), DT)
        d = out.diagnostics
        assert d.cross_track_m == pytest.approx(side)
        assert d.along_remaining_m == pytest.approx(0.8)
        # A right turn (clockwise) needs the left side faster than its base, the right slower.
        assert (out.command.left_pct > 70) == expect_right_turn
        assert (out.command.right_pct < 50) == expect_right_turn


def test_heading_error_wraps_across_180() -> None:
    lg = leg(heading_deg=180.0)
    d = line_errors(lg, est(-0.2, 0.0), math.radians(-179.0), 0.0, P)
    assert d.heading_error_rad == pytest.approx(math.radians(-1.0))  # not 359 deg


def test_pwm_stays_in_the_thesis_bands_and_scales_with_speed() -> None:
    far_off = est(0.2, 0.4)  # 40 cm left of the line, pointing away
    for speed, scale in ((0.07, 1.0), (0.035, 0.5)):
        cmd = run_follower(LineFollower(P), leg(speed_m_s=speed), far_off, math.radians(40))
        assert cmd == WheelCommand(pytest.approx(75.0 * scale), pytest.approx(40.0 * scale))


def test_trim_learns_a_steady_imbalance_without_winding_up() -> None:
    follower = LineFollower(P)
    # The rover keeps pointing 2 deg left of the line (right side stronger): the trim grows
    # negative (more clockwise) until both sides are pinned at their band limits...
    cmd = run_follower(follower, leg(length_m=5.0), est(0.1, 0.0), math.radians(2.0), n=2000)
    assert cmd == WheelCommand(75.0, 40.0)
    pinned = follower.trim
    assert -P.trim_limit <= pinned < -0.1
    # ...and then stops integrating (anti-windup), so it recovers at once when it can.
    run_follower(follower, leg(length_m=5.0), est(0.1, 0.0), math.radians(2.0), n=2000, start=cmd)
    assert follower.trim == pinned
    small = LineFollower(P, trim=-0.05)
    run_follower(small, leg(length_m=5.0), est(0.1, 0.0), math.radians(-0.5), n=50)
    assert small.trim > -0.05  # integrates the other way when the error does


def test_stops_early_by_the_run_down_distance() -> None:
    lg = leg()
    v = 0.07
    lag_m = v * P.stop_lag_s
    before = LineFollower(P).update(
        lg, est(1.0 - lag_m - 0.002, 0.0, v), 0.0, 0.0, WheelCommand(70, 50), DT
    )
    assert not before.arrived and not before.command.is_stop
    at = LineFollower(P).update(
        lg, est(1.0 - lag_m + 0.001, 0.0, v), 0.0, 0.0, WheelCommand(70, 50), DT
    )
    assert at.arrived and at.command == STOP and at.overshoot_m == 0.0


def test_an_old_estimate_is_brought_to_now() -> None:
    # 0.5 m along, 0.4 s old, moving at 7 cm/s: now it is at 0.528 m.
    d = line_errors(leg(), est(0.5, 0.0, 0.07, t_s=9.6), 0.0, 10.0, P)
    assert d.along_remaining_m == pytest.approx(1.0 - 0.528)
    capped = line_errors(leg(), est(0.5, 0.0, 0.07, t_s=0.0), 0.0, 10.0, P)
    assert capped.along_remaining_m == pytest.approx(1.0 - 0.5 - 0.07 * P.max_extrapolation_s)


def test_past_the_target_it_stops_and_reports_never_reverses() -> None:
    out = LineFollower(P).update(leg(), est(1.05, 0.0, 0.07), 0.0, 0.0, WheelCommand(70, 50), DT)
    assert out.arrived and out.command == STOP
    assert out.overshoot_m == pytest.approx(0.05)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi), st.floats(-0.2, 0.2))
def test_line_following_never_drives_backwards(
    x: float, y: float, heading: float, v: float
) -> None:
    cmd = (
        LineFollower(P).update(leg(), est(x, y, v), heading, 0.0, WheelCommand(70, 50), DT).command
    )
    assert cmd.left_pct >= 0 and cmd.right_pct >= 0


# --- yaw filter ------------------------------------------------------------------------
def test_yaw_filter_is_continuous_across_180() -> None:
    f = YawFilter(P)
    yaws = [179.0, -179.0, -177.0, -175.0]  # +2 deg per sample, crossing the seam
    for k, deg in enumerate(yaws):
        state = f.update(math.radians(deg), k * DT)
    assert math.degrees(state.raw_unwrapped_rad) == pytest.approx(185.0)
    assert 179.0 < math.degrees(state.yaw_rad) < 186.0
    assert math.degrees(state.yaw_wrapped_rad) == pytest.approx(math.degrees(state.yaw_rad) - 360.0)


def test_yaw_filter_tracks_a_steady_turn_without_lag() -> None:
    f = YawFilter(P)
    rate = math.radians(30.0)
    for k in range(200):
        state = f.update(math.remainder(rate * k * DT, 2 * math.pi), k * DT)
    assert state.rate_rad_s == pytest.approx(rate, rel=1e-3)
    assert state.yaw_rad == pytest.approx(rate * 199 * DT, abs=1e-4)


def test_yaw_filter_reduces_noise_and_standstill_removes_bias() -> None:
    rng = np.random.default_rng(0)
    f = YawFilter(P)
    errs = []
    for k in range(500):
        s = f.update(0.3 + rng.normal(0, math.radians(1.0)), k * DT)
        errs.append(s.yaw_rad - 0.3)
    assert np.std(errs[50:]) < math.radians(0.6)
    # A lingering rate estimate cannot bias a standing rover.
    s = yaw_filter_step(s, 0.3, 10.0 + DT, P)
    biased = type(s)(s.yaw_rad + 0.05, 1.0, s.t_s, s.raw_unwrapped_rad, s.raw_rad)
    g = biased
    for k in range(1, 20):
        g = yaw_filter_step(g, 0.3, biased.t_s + k * DT, P, still=True)
    assert g.rate_rad_s == 0.0 and g.yaw_rad == pytest.approx(0.3, abs=1e-9)


def test_yaw_filter_restarts_after_a_gap_and_the_pure_form_matches_the_class() -> None:
    f = YawFilter(P)
    state = None
    for k, yaw in enumerate([0.1, 0.12, 0.15, 0.2]):
        state = yaw_filter_step(state, yaw, k * DT, P)
        assert f.update(yaw, k * DT) == state
    assert state is not None
    later = yaw_filter_step(state, 1.0, 5.0, P)
    assert later.yaw_rad == pytest.approx(1.0) and later.rate_rad_s == 0.0
    # After a gap across the seam it restarts on the nearest branch, not 2 pi away.
    near_seam = yaw_filter_step(None, math.radians(179.0), 0.0, P)
    across = yaw_filter_step(near_seam, math.radians(-179.0), 5.0, P)
    assert math.degrees(across.yaw_rad) == pytest.approx(181.0)


# --- turning ---------------------------------------------------------------------------
def test_ccw_turn_is_left_backwards_right_forwards_and_cw_the_opposite() -> None:
    ccw = TurnController.relative(P, 0.0, math.radians(90)).update(
        0.0, 0.0, 0.0, WheelCommand(-69, 49), DT
    )
    assert ccw.command.left_pct < 0 < ccw.command.right_pct
    cw = TurnController.relative(P, 0.0, math.radians(-90)).update(
        0.0, 0.0, 0.0, WheelCommand(69, -49), DT
    )
    assert cw.command.right_pct < 0 < cw.command.left_pct


def test_turn_to_heading_takes_the_short_way_across_180() -> None:
    t = TurnController.to_heading(P, math.radians(175.0), math.radians(-175.0))
    assert math.degrees(t.target_rad) == pytest.approx(185.0)
    out = t.update(math.radians(175.0), 0.0, 0.0, STOP, DT)
    assert out.diagnostics.remaining_rad == pytest.approx(math.radians(10.0))
    assert out.command.right_pct > 0  # CCW


def test_relative_turn_keeps_a_full_spin() -> None:
    t = TurnController.relative(P, 1.0, 2 * math.pi)
    assert t.update(1.0, 0.0, 0.0, STOP, DT).diagnostics.remaining_rad == pytest.approx(2 * math.pi)


def test_turn_slows_near_the_target_and_creeps_at_the_minimum() -> None:
    def magnitude(remaining_deg: float) -> WheelCommand:
        t = TurnController(P, math.radians(remaining_deg))
        return t.update(0.0, 0.0, 0.0, WheelCommand(-80, 80), 1.0).command  # no rate limit

    assert magnitude(90.0) == WheelCommand(-P.turn_left_pct, P.turn_right_pct)
    assert magnitude(5.0) == WheelCommand(-P.turn_min_left_pct, P.turn_min_right_pct)
    mid = magnitude(21.0)
    assert P.turn_min_left_pct < -mid.left_pct < P.turn_left_pct


def test_turn_stops_by_the_predicted_run_down_then_settles() -> None:
    rate = math.radians(30.0)
    t = TurnController(P, math.radians(10.0))
    remaining = rate * P.turn_stop_lag_s * 0.9
    out = t.update(math.radians(10.0) - remaining, rate, 0.0, WheelCommand(-50, 36), DT)
    assert out.command == STOP and not out.done
    # Still stopped, on target: done only after the settle time.
    assert not t.update(math.radians(10.0), 0.0, P.turn_settle_s - 0.01, STOP, DT).done
    assert t.update(math.radians(10.0), 0.0, P.turn_settle_s + 0.01, STOP, DT).done


def test_turn_nudges_when_it_stops_off_target_then_accepts_the_tolerance() -> None:
    target = math.radians(10.0)
    t = TurnController(P, target)
    t.update(target - math.radians(0.3), 0.0, 0.0, STOP, DT)  # inside the aim: stop
    off = target - math.radians(0.8)  # ...but at rest it reads 0.8 deg short
    out = t.update(off, 0.0, P.turn_settle_s + 0.01, STOP, DT)
    assert not out.done and out.command.right_pct > 0 and t.nudges == 1
    # It never gets into the aim; after the allowed nudges 0.8 deg is within the tolerance.
    now = P.turn_settle_s + 0.02
    while not t.done and now < 10.0:
        t.update(off, math.radians(10.0), now, STOP, DT)  # moving towards: predictive stop
        now += P.turn_settle_s + 0.01
        t.update(off, 0.0, now, STOP, DT)
        now += DT
    assert t.done and t.nudges == P.turn_max_nudges
