"""The synthetic scenario generator: seeded, physically consistent, frozen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_tui.errors import ConfigError
from rover_tui.nav import tracking_sim as ts
from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import STOP, WheelCommand


@pytest.fixture(scope="module")
def square() -> ts.Scenario:
    return ts.simulate(DEFAULT_SITE, ts.square_mission(), seed=3)


def test_same_seed_same_data_and_different_seed_differs() -> None:
    legs = (ts.wait(1.0), ts.forward(0.2))
    a = ts.simulate(DEFAULT_SITE, legs, seed=7)
    b = ts.simulate(DEFAULT_SITE, legs, seed=7)
    c = ts.simulate(DEFAULT_SITE, legs, seed=8)
    assert np.array_equal(a.ranges.range_m, b.ranges.range_m)
    assert np.array_equal(a.imu.yaw_rad, b.imu.yaw_rad)
    assert np.array_equal(a.truth.x_m, b.truth.x_m)
    assert not np.array_equal(a.ranges.range_m, c.ranges.range_m)


def test_ranges_are_round_robin_at_the_rate_and_3d(square: ts.Scenario) -> None:
    r = square.ranges
    ids = DEFAULT_SITE.anchor_ids
    assert tuple(int(i) for i in r.anchor_id[:6]) == ids + ids
    assert np.allclose(np.diff(r.t_s), 1.0 / 113.0)
    assert np.allclose(r.arrival_s - r.t_s, square.params.range_latency_s)
    x, y, _ = square.truth.pose_at(r.t_s)
    for anchor in DEFAULT_SITE.anchors:
        sel = r.anchor_id == anchor.id
        dz = anchor.z_m - DEFAULT_SITE.rover_antenna_height_m
        expected = np.sqrt((x[sel] - anchor.x_m) ** 2 + (y[sel] - anchor.y_m) ** 2 + dz**2)
        assert np.allclose(r.true_range_m[sel], expected, atol=1e-12)
    noise = r.range_m - r.true_range_m
    assert abs(float(noise.mean())) < 0.002
    assert float(noise.std()) == pytest.approx(0.023, rel=0.05)
    assert not r.nlos.any()


def test_imu_yaw_is_heading_minus_offset_with_one_degree_noise(square: ts.Scenario) -> None:
    imu = square.imu
    _, _, psi = square.truth.pose_at(imu.t_s)
    err = np.array([wrap_angle(float(e)) for e in psi - imu.true_offset_rad - imu.yaw_rad])
    assert float(np.degrees(err.std())) == pytest.approx(1.0, rel=0.05)
    assert np.allclose(np.diff(imu.t_s), 0.01)
    # The offset starts at the parameter and drifts slowly (0.5 deg/min + a small walk).
    assert float(imu.true_offset_rad[0]) == pytest.approx(math.radians(4.0), abs=math.radians(0.01))
    drift_deg = math.degrees(float(imu.true_offset_rad[-1] - imu.true_offset_rad[0]))
    assert 0.0 < drift_deg < 2.0
    assert np.all(np.abs(imu.yaw_rad) <= math.pi)


def test_square_legs_move_and_turn_as_commanded(square: ts.Scenario) -> None:
    starts = square.leg_start_s
    truth = square.truth
    # Leg 1 is the first forward metre, leg 3 the first 90 deg left turn (index 0: wait).
    x0, y0, _ = truth.pose_at(starts[1])
    x1, y1, _ = truth.pose_at(starts[2])
    assert math.hypot(float(x1 - x0), float(y1 - y0)) == pytest.approx(1.0, abs=0.05)
    _, _, h0 = truth.pose_at(starts[3])
    _, _, h1 = truth.pose_at(starts[4] + 0.5)
    assert math.degrees(float(h1 - h0)) == pytest.approx(90.0, abs=2.0)
    assert float(np.max(truth.speed_m_s)) == pytest.approx(0.07, abs=0.01)
    # The speed slews (0 -> 7 cm/s in 0.14 s), it does not jump.
    assert float(np.max(np.abs(np.diff(truth.speed_m_s)))) <= 0.5 * 0.001 + 1e-12
    # Ends on a settled rover.
    assert float(truth.speed_m_s[-1]) == 0.0
    assert float(truth.yaw_rate_rad_s[-1]) == pytest.approx(0.0, abs=1e-12)


def test_wheel_commands_follow_the_legs(square: ts.Scenario) -> None:
    cmds = [c for _, c in square.wheels]
    fwd = square.params.forward_cmd
    assert cmds[:5] == [STOP, fwd, STOP, WheelCommand(-60.0, 60.0), STOP]
    assert square.wheels_at(square.leg_start_s[1] + 1.0) == fwd
    assert square.wheels_at(square.leg_start_s[3] + 1.0) == WheelCommand(-60.0, 60.0)
    right = ts.simulate(DEFAULT_SITE, (ts.turn(-0.5), ts.forward(-0.1)), seed=0)
    assert [c for _, c in right.wheels] == [
        WheelCommand(60.0, -60.0),
        WheelCommand(-fwd.left_pct, -fwd.right_pct),
        STOP,
    ]
    _, _, h = right.truth.pose_at(right.duration_s)
    assert float(h) < -0.4  # a right turn is clockwise


def test_bias_and_nlos_episode_hit_only_their_anchor_and_window() -> None:
    params = ts.ScenarioParams(
        range_bias_m=((103, 0.05),),
        nlos=(ts.NlosEpisode(106, 1.0, 2.0, bias_m=0.4),),
        range_sigma_m=0.0,
    )
    sc = ts.simulate(DEFAULT_SITE, (ts.wait(3.0),), params, seed=1)
    r = sc.ranges
    err = r.range_m - r.true_range_m
    assert np.allclose(err[r.anchor_id == 101], 0.0)
    assert np.allclose(err[r.anchor_id == 103], 0.05)
    in_ep = (r.anchor_id == 106) & (r.t_s >= 1.0) & (r.t_s < 2.0)
    assert np.array_equal(r.nlos, in_ep)
    assert np.allclose(err[in_ep], 0.4)
    assert np.allclose(err[(r.anchor_id == 106) & ~in_ep], 0.0)


def test_results_are_frozen() -> None:
    sc = ts.simulate(DEFAULT_SITE, (ts.wait(0.5),), seed=0)
    with pytest.raises(ValueError):
        sc.ranges.range_m[0] = 1.0
    with pytest.raises(ValueError):
        sc.truth.x_m[0] = 1.0
    with pytest.raises(AttributeError):
        sc.seed = 2  # type: ignore[misc]


def test_bad_parameters_are_all_reported() -> None:
    params = ts.ScenarioParams(
        speed_m_s=-1.0, range_sigma_m=float("nan"), nlos=(ts.NlosEpisode(999, 0, 1, 0.1),)
    )
    with pytest.raises(ConfigError) as err:
        ts.simulate(DEFAULT_SITE, (ts.wait(-1.0),), params)
    fields = {i.field for i in err.value.issues}
    assert {"speed_m_s", "range_sigma_m", "nlos"} <= fields
    assert any(i.step == 1 for i in err.value.issues)


def test_events_merge_streams_in_arrival_order(square: ts.Scenario) -> None:
    evs = ts.events(square, until_s=5.0)
    arrivals = [e.arrival_s for e in evs]
    assert arrivals == sorted(arrivals)
    kinds = {e.kind for e in evs}
    assert kinds == {ts.EventKind.WHEELS, ts.EventKind.IMU, ts.EventKind.RANGE}
    n_ranges = sum(e.kind is ts.EventKind.RANGE for e in evs)
    assert n_ranges == int(np.sum(square.ranges.arrival_s <= 5.0))
    first_range = next(e for e in evs if e.kind is ts.EventKind.RANGE)
    assert first_range.value == float(square.ranges.range_m[0])
    assert first_range.arrival_s - first_range.t_s == pytest.approx(0.005)
    assert evs[0].kind is ts.EventKind.WHEELS and evs[0].wheels == STOP
