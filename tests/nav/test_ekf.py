"""Our mode: the tightly coupled range EKF (pure steps, convergence, consistency, gate, time)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from rover_tui.errors import ConfigError
from rover_tui.nav import tracking_sim as ts
from rover_tui.nav.ekf import (
    DIM_X,
    IV,
    EkfParams,
    MotionMode,
    RangeEkf,
    RangeInnovation,
    Reason,
    SpeedTarget,
    bootstrap_yaw_offset,
    ekf_predict,
    ekf_update_range,
    motion_mode,
    motion_step,
    range_model,
    state_estimate,
    zupt_needed,
    zupt_update,
)
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.trilateration import locate_on_site
from rover_tui.nav.types import STOP, WheelCommand

FORWARD = WheelCommand(70.0, 50.0)
TURN_LEFT = WheelCommand(-60.0, 60.0)
P = EkfParams()


def exact_range(x_m: float, y_m: float, anchor_id: int) -> float:
    a = DEFAULT_SITE.anchor(anchor_id)
    dz = a.z_m - DEFAULT_SITE.rover_antenna_height_m
    return math.sqrt((x_m - a.x_m) ** 2 + (y_m - a.y_m) ** 2 + dz**2)


def assert_psd(P_: np.ndarray) -> None:
    assert np.allclose(P_, P_.T, rtol=0, atol=1e-15)
    assert float(np.linalg.eigvalsh(0.5 * (P_ + P_.T)).min()) >= -1e-15


def replay(
    sc: ts.Scenario,
    ekf: RangeEkf,
    heading_rad: float | None,
    until_s: float | None = None,
    on_range: Callable[[ts.SimEvent, RangeInnovation], None] | None = None,
    offset_m: tuple[float, float] = (0.0, 0.0),
) -> None:
    """Feed a scenario in arrival order; initialise at the true start (+ offset) at t = 0."""
    x0, y0, _ = sc.truth.pose_at(0.0)
    ekf.set_wheels(0.0, STOP)
    ekf.add_imu_yaw(0.0, float(sc.imu.yaw_rad[0]))
    ekf.initialize(0.0, float(x0) + offset_m[0], float(y0) + offset_m[1], heading_rad)
    for e in ts.events(sc, until_s):
        if e.kind is ts.EventKind.WHEELS:
            ekf.set_wheels(e.t_s, e.wheels)
        elif e.kind is ts.EventKind.IMU:
            ekf.add_imu_yaw(e.t_s, e.value)
        else:
            v = ekf.update_range(e.t_s, e.anchor_id, e.value)
            if on_range is not None:
                on_range(e, v)


def position_error_m(ekf: RangeEkf, sc: ts.Scenario, t_s: float) -> float:
    est = ekf.estimate(t_s)
    x, y, _ = sc.truth.pose_at(t_s)
    return math.hypot(est.x_m - float(x), est.y_m - float(y))


# -- small pieces -------------------------------------------------------------------------------


def test_motion_modes_from_wheel_commands() -> None:
    assert motion_mode(STOP) is MotionMode.STOPPED
    assert motion_mode(FORWARD) is MotionMode.DRIVING
    assert motion_mode(WheelCommand(-50.0, -50.0)) is MotionMode.DRIVING
    assert motion_mode(WheelCommand(50.0, 0.0)) is MotionMode.DRIVING  # a pivot moves the antenna
    assert motion_mode(TURN_LEFT) is MotionMode.TURNING
    assert motion_mode(WheelCommand(60.0, -60.0)) is MotionMode.TURNING


def test_gate_threshold_is_the_chi_square_quantile() -> None:
    assert P.gate_nis == pytest.approx(10.827566, rel=1e-6)  # chi2.ppf(0.999, 1)
    assert EkfParams(gate_probability=0.95).gate_nis == pytest.approx(3.841459, rel=1e-6)


def test_bad_parameters_raise_with_every_field() -> None:
    with pytest.raises(ConfigError) as err:
        EkfParams(range_sigma_m=0.0, gate_probability=1.0, gate_reopen_count=0)
    assert {i.field for i in err.value.issues} == {
        "range_sigma_m",
        "gate_probability",
        "gate_reopen_count",
    }


def test_motion_jacobian_matches_finite_differences() -> None:
    x = np.array([0.3, 1.1, 0.065, 0.2])
    d = (math.cos(0.4), math.sin(0.4), 2)
    for target in (SpeedTarget(None, 0.0), SpeedTarget(0.07, 1e-4)):
        _, F, _ = motion_step(x, 0.0089, d, target, P)
        eps = 1e-7
        for j in range(DIM_X):
            dx = np.zeros(DIM_X)
            dx[j] = eps
            fp, _, _ = motion_step(x + dx, 0.0089, d, target, P)
            fm, _, _ = motion_step(x - dx, 0.0089, d, target, P)
            assert np.allclose((fp - fm) / (2 * eps), F[:, j], atol=1e-7)


def test_motion_step_moves_along_the_mean_imu_direction_rotated_by_delta() -> None:
    x = np.array([0.0, 0.0, 0.07, math.radians(10.0)])
    # Two samples, yaw 0 and 20 deg: mean direction 10 deg in the IMU frame, 20 deg on site.
    c = 0.5 * (1.0 + math.cos(math.radians(20.0)))
    s = 0.5 * math.sin(math.radians(20.0))
    x_new, _, Q = motion_step(x, 1.0, (c, s, 2), SpeedTarget(None, 0.0), P)
    heading = math.atan2(float(x_new[1]), float(x_new[0]))
    assert math.degrees(heading) == pytest.approx(20.0, abs=1e-9)
    # The chord of a 20 deg arc is slightly shorter than its length.
    assert math.hypot(float(x_new[0]), float(x_new[1])) == pytest.approx(
        0.07 * math.cos(math.radians(10.0)), rel=1e-12
    )
    assert_psd(Q)


def test_relaxation_to_a_target_speed() -> None:
    x = np.array([0.0, 0.0, 0.0, 0.0])
    target = SpeedTarget(0.07, 1e-4)
    x_new, _, Q = motion_step(x, 0.07, (1.0, 0.0, 1), target, P)  # one time constant
    assert float(x_new[IV]) == pytest.approx(0.07 * (1 - math.exp(-1.0)))
    # Distance is the integral of v_t + (v0 - v_t) e^(-t/tau).
    assert float(x_new[0]) == pytest.approx(0.07 * 0.07 - 0.07 * 0.07 * (1 - math.exp(-1.0)))
    assert float(Q[IV, IV]) > (1 - math.exp(-2.0)) * 1e-4


def test_range_model_uses_the_height_offset() -> None:
    x = np.array([0.0, 0.0, 0.0, 0.0])
    h, H = range_model(x, (3.0, 4.0, 12.0))
    assert h == pytest.approx(13.0)
    assert np.allclose(H, [-3.0 / 13.0, -4.0 / 13.0, 0.0, 0.0])


# -- pure steps agree with the class ------------------------------------------------------------


def test_pure_functions_agree_with_the_filterpy_class() -> None:
    ekf = RangeEkf(DEFAULT_SITE, P)
    yaw = 0.3
    ekf.add_imu_yaw(0.0, yaw)
    ekf.initialize(0.0, 0.1, 1.2, heading_rad=yaw + 0.05)
    x, P_ = ekf.x, ekf.P
    rng = np.random.default_rng(0)
    anchors = {a.id: (a.x_m, a.y_m, a.z_m - 0.25) for a in DEFAULT_SITE.anchors}
    ids = DEFAULT_SITE.anchor_ids
    ekf.set_wheels(0.0, FORWARD)
    drive_since, mode = 0.0, MotionMode.DRIVING
    t = 0.0
    pos = np.array([0.1, 1.2])
    gated = 0
    for k in range(400):
        if k == 250:  # stop: the speed relaxes to 0, then the ZUPT pins it
            ekf.set_wheels(t, STOP)
            drive_since, mode = t, MotionMode.STOPPED
        t_prev, t = t, t + 1.0 / 113.0
        if mode is MotionMode.DRIVING:
            pos = pos + 0.07 / 113.0 * np.array([math.cos(yaw + 0.05), math.sin(yaw + 0.05)])
        ekf.add_imu_yaw(t - 0.001, yaw)
        aid = ids[k % 3]
        r = exact_range(float(pos[0]), float(pos[1]), aid) + 0.023 * float(rng.standard_normal())
        v = ekf.update_range(t, aid, r)
        assert v.reason in (Reason.OK, Reason.GATE), (k, v)
        gated += v.reason is Reason.GATE
        # The same by hand with the pure steps.
        if mode is MotionMode.DRIVING:
            target = (
                SpeedTarget(0.07, P.nominal_speed_std_m_s**2)
                if t_prev - drive_since <= P.transition_s
                else SpeedTarget(None, 0.0)
            )
        else:
            target = SpeedTarget(0.0, 0.0)
        x, P_ = ekf_predict(x, P_, t - t_prev, (math.cos(yaw), math.sin(yaw), 2), target, P)
        settled = mode is not MotionMode.DRIVING and t - drive_since >= P.zupt_settle_s
        if settled and zupt_needed(x, P_, P.zupt_sigma_m_s):
            x, P_ = zupt_update(x, P_, P.zupt_sigma_m_s)
        x_g, P_g, pred, y, S = ekf_update_range(x, P_, anchors[aid], r, v.sigma_m**2)
        if v.accepted:  # a gated range leaves the prior as it is
            x, P_ = x_g, P_g
        assert v.predicted_m == pytest.approx(pred, rel=1e-12)
        assert v.innovation_m == pytest.approx(y, rel=1e-9, abs=1e-15)
        assert v.innovation_std_m == pytest.approx(math.sqrt(S), rel=1e-9)
        assert np.allclose(ekf.x, x, rtol=1e-9, atol=1e-12), k
        assert np.allclose(ekf.P, P_, rtol=1e-8, atol=1e-15), k
    assert gated <= 2  # ~0.1 % of honest ranges fall outside a 99.9 % gate
    e_class = ekf.estimate(t)
    e_pure = state_estimate(t, x, P_, yaw, P)
    assert e_class.x_m == pytest.approx(e_pure.x_m) and np.allclose(e_class.cov, e_pure.cov)


def test_pure_steps_never_modify_their_inputs() -> None:
    x = np.array([0.1, 0.2, 0.05, 0.1])
    P_ = np.diag([1e-3, 1e-3, 1e-4, 1e-2])
    copies = (x.copy(), P_.copy())
    ekf_predict(x, P_, 0.01, (1.0, 0.0, 1), SpeedTarget(0.07, 1e-4), P)
    ekf_update_range(x, P_, (2.3, 0.0, 0.75), 2.5, 0.023**2)
    zupt_update(x, P_, 0.001)
    state_estimate(0.0, x, P_, 0.0, P)
    assert np.array_equal(x, copies[0]) and np.array_equal(P_, copies[1])


# -- convergence and consistency ------------------------------------------------------------------


def test_static_rover_with_exact_ranges_converges_to_the_truth() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(0.0, 0.0)
    ekf.initialize(0.0, 0.40, 1.10, heading_rad=0.0)  # 11 cm off the truth
    truth = (0.32, 1.17)
    ids = DEFAULT_SITE.anchor_ids
    for k in range(3000):
        t = (k + 1) / 113.0
        v = ekf.update_range(t, ids[k % 3], exact_range(*truth, ids[k % 3]), 0.023)
        assert v.accepted
    x = ekf.x
    assert abs(float(x[0]) - truth[0]) < 1e-6 and abs(float(x[1]) - truth[1]) < 1e-6
    assert abs(float(x[IV])) < 1e-6
    assert_psd(ekf.P)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_errors_are_consistent_with_the_reported_covariance(seed: int) -> None:
    """NEES of the position over a seeded drive: mean near 2 (2 dof), few 99 % outliers."""
    sc = ts.simulate(DEFAULT_SITE, (ts.wait(2.0), ts.forward(1.0), ts.wait(1.0)), seed=seed)
    ekf = RangeEkf(DEFAULT_SITE)
    nees: list[float] = []

    def check(e: ts.SimEvent, v: RangeInnovation) -> None:
        if e.t_s < 3.0:
            return  # let the start-up transient pass
        est = ekf.estimate(e.t_s)
        x, y, _ = sc.truth.pose_at(e.t_s)
        d = np.array([est.x_m - float(x), est.y_m - float(y)])
        nees.append(float(d @ np.linalg.solve(est.cov[:2, :2], d)))

    replay(sc, ekf, heading_rad=0.0, on_range=check, offset_m=(0.02, -0.01))
    n = np.array(nees)
    assert 0.7 < float(n.mean()) < 3.0
    assert float(np.mean(n > 9.21)) < 0.03  # chi2(2) 99 %
    assert_psd(ekf.P)


def test_tracks_a_square_mission_to_under_a_centimetre() -> None:
    sc = ts.simulate(DEFAULT_SITE, ts.square_mission(), seed=5)
    ekf = RangeEkf(DEFAULT_SITE)
    errs: list[float] = []

    def check(e: ts.SimEvent, v: RangeInnovation) -> None:
        if e.t_s > 2.5:
            errs.append(position_error_m(ekf, sc, e.t_s))

    replay(sc, ekf, heading_rad=0.0, on_range=check)
    rmse = math.sqrt(float(np.mean(np.square(errs))))
    assert rmse < 0.008
    assert max(errs) < 0.03


# -- yaw offset ---------------------------------------------------------------------------------


def _straight(offset_deg: float, seed: int = 0) -> ts.Scenario:
    params = ts.ScenarioParams(imu_yaw_offset_rad=math.radians(offset_deg), imu_drift_rad_s=0.0)
    return ts.simulate(DEFAULT_SITE, (ts.wait(2.0), ts.forward(1.0)), params, seed=seed)


def test_delta_converges_on_a_straight_run_from_a_wrong_start_heading() -> None:
    sc = _straight(10.0)
    ekf = RangeEkf(DEFAULT_SITE)
    # The mission says heading 0, the rover was placed 5 deg off: delta starts 5 deg wrong.
    sc_heading = math.radians(5.0)
    replay(sc, ekf, heading_rad=sc_heading, until_s=2.0)
    assert math.degrees(ekf.x[3]) == pytest.approx(15.0, abs=1.5)
    replay_rest(sc, ekf, after_s=2.0)
    assert ekf.heading_known
    assert math.degrees(ekf.x[3]) == pytest.approx(10.0, abs=1.0)
    est = ekf.estimate(sc.duration_s)
    assert est.yaw_offset_rad is not None and est.heading_std_rad is not None
    assert math.degrees(math.sqrt(ekf.P[3, 3])) < 1.5


def replay_rest(sc: ts.Scenario, ekf: RangeEkf, after_s: float) -> None:
    for e in ts.events(sc):
        if e.arrival_s <= after_s:
            continue
        if e.kind is ts.EventKind.WHEELS:
            ekf.set_wheels(e.t_s, e.wheels)
        elif e.kind is ts.EventKind.IMU:
            ekf.add_imu_yaw(e.t_s, e.value)
        else:
            ekf.update_range(e.t_s, e.anchor_id, e.value)


@pytest.mark.parametrize("offset_deg", [10.0, 120.0, -170.0])
def test_delta_is_bootstrapped_from_the_track_without_a_start_heading(offset_deg: float) -> None:
    sc = _straight(offset_deg)
    ekf = RangeEkf(DEFAULT_SITE)
    replay(sc, ekf, heading_rad=None, until_s=2.0)
    assert not ekf.heading_known
    est = ekf.estimate(2.0)
    assert est.heading_rad is None and est.yaw_offset_rad is None
    replay_rest(sc, ekf, after_s=2.0)
    assert ekf.heading_known
    diff = math.degrees(math.remainder(float(ekf.x[3]) - math.radians(offset_deg), math.tau))
    assert abs(diff) < 1.0
    assert position_error_m(ekf, sc, sc.duration_s) < 0.01


def test_bootstrap_offset_formula() -> None:
    # Track along +y (90 deg) while the IMU says 30 deg: delta = 60 deg.
    c, s = 3 * math.cos(math.radians(30)), 3 * math.sin(math.radians(30))
    assert math.degrees(bootstrap_yaw_offset(0.0, 0.2, c, s)) == pytest.approx(60.0)


# -- gate -----------------------------------------------------------------------------------------


def _static_filter(truth: tuple[float, float] = (0.2, 1.3), n: int = 300) -> tuple[RangeEkf, float]:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(0.0, 0.0)
    ekf.initialize(0.0, truth[0] + 0.01, truth[1], heading_rad=0.0)
    rng = np.random.default_rng(1)
    ids = DEFAULT_SITE.anchor_ids
    t = 0.0
    for k in range(n):
        t = (k + 1) / 113.0
        aid = ids[k % 3]
        ekf.update_range(t, aid, exact_range(*truth, aid) + 0.023 * float(rng.standard_normal()))
    return ekf, t


def test_a_single_outlier_is_gated_and_reported() -> None:
    truth = (0.2, 1.3)
    ekf, t = _static_filter(truth)
    x_before = ekf.x
    t += 1.0 / 113.0
    r = exact_range(*truth, 103) + 1.0
    v = ekf.update_range(t, 103, r)
    assert not v.accepted and v.reason is Reason.GATE
    assert v.anchor_id == 103 and v.t_s == t and v.measured_m == r
    assert v.innovation_m == pytest.approx(1.0, abs=0.02)
    assert v.predicted_m == pytest.approx(r - v.innovation_m)
    assert v.nis > P.gate_nis and v.innovation_std_m < 0.03
    assert np.allclose(ekf.x[:2], x_before[:2], atol=1e-6)  # only the (stopped) predict ran
    good = ekf.update_range(t + 0.01, 106, exact_range(*truth, 106))
    assert good.accepted and good.reason is Reason.OK


def test_a_persistent_bias_reopens_the_gate_without_dragging_the_estimate() -> None:
    truth = (0.2, 1.3)
    ekf, t = _static_filter(truth)
    verdicts: list[RangeInnovation] = []
    ids = DEFAULT_SITE.anchor_ids
    k = 0
    while sum(v.anchor_id == 103 for v in verdicts) < 30:  # 30 consecutive biased 103 ranges
        t += 1.0 / 113.0
        aid = ids[k % 3]
        bias = 0.3 if aid == 103 else 0.0
        verdicts.append(ekf.update_range(t, aid, exact_range(*truth, aid) + bias))
        k += 1
    biased = [v for v in verdicts if v.anchor_id == 103]
    reasons = [v.reason for v in biased]
    assert reasons[: P.gate_reopen_count - 1] == [Reason.GATE] * (P.gate_reopen_count - 1)
    assert reasons[P.gate_reopen_count - 1] is Reason.GATE_REOPENED
    assert reasons.count(Reason.GATE_REOPENED) == 3  # every 10th of 30
    reopened = biased[P.gate_reopen_count - 1]
    assert reopened.accepted and reopened.sigma_m > 3 * P.range_sigma_m  # R inflated
    assert reopened.nis == pytest.approx(P.gate_nis, rel=1e-9)
    assert all(v.accepted for v in verdicts if v.anchor_id != 103)
    x = ekf.x
    assert math.hypot(float(x[0]) - truth[0], float(x[1]) - truth[1]) < 0.01


@pytest.mark.parametrize(
    ("moved", "agreeing"),
    [
        ((0.2, 0.7), None),  # 60 cm south: every range disagrees
        ((0.5, 1.6), 103),  # 42 cm north-east: anchor 103's range barely changes
    ],
)
def test_a_lost_filter_resets_the_gate_and_recovers(
    moved: tuple[float, float], agreeing: int | None
) -> None:
    ekf, t = _static_filter((0.2, 1.3))
    ids = DEFAULT_SITE.anchor_ids
    verdicts = []
    for k in range(300):
        t += 1.0 / 113.0
        verdicts.append(ekf.update_range(t, ids[k % 3], exact_range(*moved, ids[k % 3])))
    reasons = [v.reason for v in verdicts]
    first_reset = reasons.index(Reason.GATE_RESET)
    # Two of the three anchors in a streak of 3: within the 3rd round of ranges.
    assert first_reset < 3 * P.gate_reset_streak
    assert all(r in (Reason.GATE, Reason.OK) for r in reasons[:first_reset])
    if agreeing is None:
        assert reasons[:first_reset] == [Reason.GATE] * first_reset
    else:
        assert all(v.accepted for v in verdicts[:first_reset] if v.anchor_id == agreeing)
    assert verdicts[first_reset].accepted
    assert Reason.GATE_REOPENED not in reasons
    x = ekf.x
    assert math.hypot(float(x[0]) - moved[0], float(x[1]) - moved[1]) < 1e-3
    assert reasons[-30:] == [Reason.OK] * 30


def test_an_uncertain_filter_does_not_gate() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.initialize(0.0, 0.0, 1.0, position_cov_m2=np.eye(2))  # sigma 1 m
    v = ekf.update_range(0.01, 101, exact_range(1.0, 1.5, 101))
    assert v.accepted and v.reason is Reason.GATE_OPEN


# -- time -----------------------------------------------------------------------------------------


def test_late_ranges_use_inflated_noise_and_stale_ones_are_dropped() -> None:
    sc = ts.simulate(DEFAULT_SITE, (ts.wait(2.0), ts.forward(0.5)), seed=2)
    ekf = RangeEkf(DEFAULT_SITE)
    replay(sc, ekf, heading_rad=0.0, until_s=5.0)
    t_f = ekf.t_s
    assert t_f is not None
    x_true, y_true, _ = sc.truth.pose_at(t_f - 0.03)
    late = ekf.update_range(t_f - 0.03, 101, exact_range(float(x_true), float(y_true), 101))
    assert late.accepted and late.reason is Reason.LATE
    assert late.late_s == pytest.approx(0.03)
    assert late.sigma_m > P.range_sigma_m  # motion over the lag added to R
    assert ekf.t_s == t_f  # processed at the filter time, which does not go back
    x_before, P_before = ekf.x, ekf.P
    stale = ekf.update_range(t_f - 0.5, 103, 2.5)
    assert not stale.accepted and stale.reason is Reason.STALE
    assert stale.late_s == pytest.approx(0.5)
    assert np.array_equal(ekf.x, x_before) and np.array_equal(ekf.P, P_before)


def test_estimate_extrapolates_along_the_heading_without_mutating() -> None:
    sc = _straight(4.0)
    ekf = RangeEkf(DEFAULT_SITE)
    replay(sc, ekf, heading_rad=0.0, until_s=8.0)
    t_f = ekf.t_s
    assert t_f is not None
    x_before, P_before = ekf.x, ekf.P
    e0 = ekf.estimate(t_f)
    e1 = ekf.estimate(t_f + 0.5)
    assert np.array_equal(ekf.x, x_before) and np.array_equal(ekf.P, P_before)
    assert ekf.t_s == t_f
    step = np.array([e1.x_m - e0.x_m, e1.y_m - e0.y_m])
    assert float(np.linalg.norm(step)) == pytest.approx(0.5 * 0.07, rel=0.1)
    assert e0.heading_rad is not None
    assert math.atan2(step[1], step[0]) == pytest.approx(e0.heading_rad, abs=math.radians(2))
    assert (e0.vx_m_s, e0.vy_m_s) == pytest.approx((0.07, 0.0), abs=0.005)
    assert e1.cov[0, 0] > e0.cov[0, 0]
    # The latency-compensated estimate is closer to the truth "now" than the filter's state.
    now = t_f + 0.3
    x_now, y_now, _ = sc.truth.pose_at(now)
    stale_err = math.hypot(e0.x_m - float(x_now), e0.y_m - float(y_now))
    assert position_error_m(ekf, sc, now) < 0.3 * stale_err
    # A yaw passed in for "now" turns the extrapolated velocity.
    turned = ekf.estimate(t_f + 0.5, imu_yaw_rad=math.radians(90.0) - float(ekf.x[3]))
    assert turned.heading_rad == pytest.approx(math.radians(90.0))
    # Before the filter time: moved back along the velocity.
    back = ekf.estimate(t_f - 0.5)
    assert back.x_m == pytest.approx(e0.x_m - 0.5 * e0.vx_m_s, abs=1e-4)


def test_turning_in_place_holds_position_and_zero_speed() -> None:
    legs = (ts.wait(2.0), ts.turn(math.radians(90.0)), ts.wait(0.5), ts.turn(math.radians(-180.0)))
    sc = ts.simulate(DEFAULT_SITE, legs, seed=6)
    ekf = RangeEkf(DEFAULT_SITE)
    speeds: list[float] = []
    errs: list[float] = []

    def check(e: ts.SimEvent, v: RangeInnovation) -> None:
        if e.t_s > 2.5:
            speeds.append(abs(float(ekf.x[IV])))
            errs.append(position_error_m(ekf, sc, e.t_s))

    replay(sc, ekf, heading_rad=0.0, on_range=check)
    assert ekf.mode is MotionMode.STOPPED
    assert max(speeds) < 0.002
    assert max(errs) < 0.01
    est = ekf.estimate(sc.duration_s)
    assert math.hypot(est.vx_m_s, est.vy_m_s) < 0.002


def test_a_start_while_driving_needs_no_zupt_and_stop_settles() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(0.0, 0.0)
    ekf.initialize(0.0, 0.0, 1.0, heading_rad=0.0)
    ekf.set_wheels(0.0, FORWARD)
    ekf.predict(0.5, imu_yaw_rad=0.0)
    assert ekf.mode is MotionMode.DRIVING
    assert float(ekf.x[IV]) == pytest.approx(P.nominal_speed_m_s, rel=1e-3)
    ekf.predict(1.0, imu_yaw_rad=0.0, wheels=STOP)  # the command since the filter time
    assert ekf.mode is MotionMode.STOPPED
    assert abs(float(ekf.x[IV])) < 1e-3


# -- inputs that are not ranges -------------------------------------------------------------------


def test_bad_ranges_are_reported_not_raised() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    assert ekf.update_range(0.0, 101, 2.0).reason is Reason.NOT_INITIALIZED
    ekf.initialize(0.0, 0.0, 1.0)
    assert ekf.update_range(0.1, 999, 2.0).reason is Reason.UNKNOWN_ANCHOR
    assert ekf.update_range(0.1, 101, math.nan).reason is Reason.INVALID
    assert ekf.update_range(0.1, 101, 2.0, sigma_m=-1.0).reason is Reason.INVALID
    assert ekf.update_range(0.1, 101, -2.0).reason is Reason.INVALID
    assert ekf.t_s == 0.0  # nothing was processed


def test_anchors_from_a_mapping_and_misuse() -> None:
    anchors = {a.id: (a.x_m, a.y_m, a.z_m) for a in DEFAULT_SITE.anchors}
    a = RangeEkf(anchors, rover_antenna_height_m=0.25)
    b = RangeEkf(DEFAULT_SITE)
    assert a.anchors == b.anchors
    with pytest.raises(ConfigError):
        RangeEkf({})
    with pytest.raises(ConfigError):
        a.predict(1.0)
    with pytest.raises(ConfigError):
        a.estimate(1.0)
    with pytest.raises(ConfigError):
        a.initialize(0.0, 0.0, 0.0, position_cov_m2=np.eye(3))


def test_imu_samples_out_of_order_or_not_finite_are_ignored() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(1.0, 0.5)
    ekf.add_imu_yaw(0.5, 2.0)  # older than the last: ignored
    ekf.add_imu_yaw(1.1, math.nan)
    ekf.initialize(1.0, 0.0, 1.0, heading_rad=0.7)
    assert float(ekf.x[3]) == pytest.approx(0.2)  # delta = heading - the 0.5 yaw


def test_an_explicit_start_yaw_overrides_the_buffered_one() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(0.5, 1.0)
    ekf.initialize(1.0, 0.0, 1.0, heading_rad=0.3, yaw_imu_rad=0.1)
    assert float(ekf.x[3]) == pytest.approx(0.2)
    est = ekf.estimate(1.0)
    assert est.heading_rad == pytest.approx(0.3)


def test_the_pwm_to_speed_gain_is_learnt_from_a_leg() -> None:
    """A rover slower than the nominal 7 cm/s: the second leg starts at the learnt speed."""
    params = ts.ScenarioParams(speed_m_s=0.05, speed_wander_m_s=0.0)
    legs = (ts.wait(2.0), ts.forward(0.3), ts.wait(1.0), ts.forward(0.3))
    sc = ts.simulate(DEFAULT_SITE, legs, params, seed=3)
    ekf = RangeEkf(DEFAULT_SITE)
    t_second = sc.leg_start_s[3]
    replay(sc, ekf, heading_rad=0.0, until_s=t_second)
    # No ranges from here on: the speed follows the command model alone.
    ekf.set_wheels(t_second, sc.wheels_at(t_second + 0.01))
    est = ekf.estimate(t_second + 0.4)
    assert est.vx_m_s == pytest.approx(0.05, abs=0.005)  # not the nominal 0.07


def test_a_big_pwm_change_while_driving_retargets_the_speed() -> None:
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(0.0, 0.0)
    ekf.initialize(0.0, 0.0, 1.0, heading_rad=0.0)
    ekf.set_wheels(0.0, FORWARD)
    ekf.predict(2.0, imu_yaw_rad=0.0)  # settled at the nominal 7 cm/s
    ekf.set_wheels(2.0, WheelCommand(71.0, 49.0))  # a steering tweak: same speed
    ekf.predict(2.5, imu_yaw_rad=0.0)
    assert float(ekf.x[IV]) == pytest.approx(0.07, rel=1e-3)
    ekf.set_wheels(2.5, WheelCommand(35.0, 25.0))  # half the PWM: half the speed
    ekf.predict(3.0, imu_yaw_rad=0.0)
    assert float(ekf.x[IV]) == pytest.approx(0.035, rel=0.01)


def test_initialise_from_a_multilateration_fix() -> None:
    truth = (-0.3, 1.4)
    rng = np.random.default_rng(2)
    ranges = {
        a: exact_range(*truth, a) + 0.023 * float(rng.standard_normal())
        for a in DEFAULT_SITE.anchor_ids
    }
    fix = locate_on_site(DEFAULT_SITE, ranges)
    ekf = RangeEkf(DEFAULT_SITE)
    ekf.add_imu_yaw(0.0, 0.1)
    ekf.initialize_from_fix(0.0, fix, heading_rad=0.0)
    assert np.allclose(ekf.x[:2], fix.position)
    assert np.allclose(ekf.P[:2, :2], fix.covariance)
    assert float(ekf.x[3]) == pytest.approx(-0.1)
    assert math.hypot(float(ekf.x[0]) - truth[0], float(ekf.x[1]) - truth[1]) < 0.1


# -- the two engines ----------------------------------------------------------------------------


def test_the_float_steps_agree_with_the_array_steps() -> None:
    from rover_tui.nav.ekf_steps import (
        matrix_from_sym,
        motion_terms,
        predict_sym,
        range_update_sym,
        state_estimate_sym,
        sym_from_matrix,
        zupt_update_sym,
    )

    rng = np.random.default_rng(0)
    for k in range(200):
        x = np.array([rng.uniform(-2, 2), rng.uniform(0, 3), rng.uniform(-0.1, 0.1),
                      rng.uniform(-3, 3)])
        A = rng.standard_normal((4, 4)) * 0.05
        P_ = A @ A.T + np.diag([1e-4, 1e-4, 1e-5, 1e-3])
        P_ = 0.5 * (P_ + P_.T)
        Ps = sym_from_matrix(P_)
        assert np.array_equal(matrix_from_sym(Ps), P_)
        target = (SpeedTarget(0.07, 1e-4), SpeedTarget(None, 0.0), SpeedTarget(0.0, 0.0))[k % 3]
        known = k % 4 != 0
        dir_imu = (math.cos(0.3), math.sin(0.3), 1 + k % 3)
        m = motion_terms(tuple(x.tolist()), 0.02, dir_imu, target, P, known)
        x_a, P_a = ekf_predict(x, P_, 0.02, dir_imu, target, P, known)
        assert np.array_equal(np.array(m.x), x_a)  # the same arithmetic: the same bits
        assert np.allclose(matrix_from_sym(predict_sym(Ps, m)), P_a, rtol=1e-12, atol=1e-18)
        anchor = (2.3, 0.0, 0.75)
        h, H = range_model(x, anchor)
        x_u, P_u, _, y, _ = ekf_update_range(x, P_, anchor, h + 0.01, 0.023**2)
        xs, Pu = range_update_sym(tuple(x.tolist()), Ps, float(H[0]), float(H[1]), y,
                                  0.023**2)
        assert np.allclose(xs, x_u, rtol=1e-12, atol=1e-15)
        assert np.allclose(matrix_from_sym(Pu), P_u, rtol=1e-9, atol=1e-15)
        xz, Pz = zupt_update(x, P_, 0.001)
        xzs, Pzs = zupt_update_sym(tuple(x.tolist()), Ps, 0.001)
        assert np.allclose(xzs, xz, rtol=1e-12, atol=1e-15)
        assert np.allclose(matrix_from_sym(Pzs), Pz, rtol=1e-9, atol=1e-15)
        yaw = None if k % 5 == 0 else 0.4
        e_a = state_estimate(1.0, x, P_, yaw, P, known)
        e_s = state_estimate_sym(1.0, tuple(x.tolist()), Ps, yaw, P, known)
        assert (e_s.x_m, e_s.y_m, e_s.heading_rad, e_s.yaw_offset_rad) == (
            e_a.x_m, e_a.y_m, e_a.heading_rad, e_a.yaw_offset_rad)
        assert e_s.vx_m_s == pytest.approx(e_a.vx_m_s, abs=1e-15)
        assert np.allclose(e_s.cov, e_a.cov, rtol=1e-12, atol=1e-18)
        assert not e_s.cov.flags.writeable and e_s.cov.shape == (4, 4)


@pytest.mark.parametrize("heading", [0.0, None])
def test_the_float_and_filterpy_engines_run_the_same_filter(heading: float | None) -> None:
    """Range by range on a seeded square (with its turns, stops and, without a heading, the
    bootstrap): the same verdicts, and states equal to rounding."""
    sc = ts.simulate(DEFAULT_SITE, ts.square_mission(1.0), seed=3)
    fast = RangeEkf(DEFAULT_SITE, engine="float")
    ref = RangeEkf(DEFAULT_SITE, engine="filterpy")
    got: list[tuple[RangeInnovation, RangeInnovation]] = []
    pairs: list[RangeInnovation] = []
    replay(sc, ref, heading, on_range=lambda e, v: pairs.append(v))
    replay(sc, fast, heading, on_range=lambda e, v: got.append((pairs[len(got)], v)))
    assert len(got) == len(pairs) > 5000
    for a, b in got:
        assert (a.reason, a.accepted) == (b.reason, b.accepted)
        assert b.predicted_m == pytest.approx(a.predicted_m, abs=1e-9)
    assert np.allclose(fast.x, ref.x, rtol=0, atol=1e-9)
    assert np.allclose(fast.P, ref.P, rtol=1e-6, atol=1e-15)
    assert fast.heading_known == ref.heading_known
    t = float(sc.truth.t_s[-1]) + 0.01
    ea, eb = ref.estimate(t), fast.estimate(t)
    assert (eb.x_m, eb.y_m) == pytest.approx((ea.x_m, ea.y_m), abs=1e-9)
    assert np.allclose(eb.cov, ea.cov, rtol=1e-6, atol=1e-15)


def test_an_unknown_engine_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="float, filterpy"):
        RangeEkf(DEFAULT_SITE, engine="numba")


def test_the_float_engine_never_imports_filterpy_or_scipy() -> None:
    """filterpy imports scipy.stats (most of a second of start-up, more on a Cortex-A8)."""
    import subprocess
    import sys

    code = ("import sys\nfrom rover_tui.nav.ekf import RangeEkf\n"
            "from rover_tui.nav.site import DEFAULT_SITE\n"
            "e = RangeEkf(DEFAULT_SITE)\ne.initialize(0.0, 0.1, 1.0, 0.0, 0.0)\n"
            "e.update_range(0.01, DEFAULT_SITE.anchor_ids[0], 2.5)\ne.estimate(0.02)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'filterpy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.strip()
    assert out == "[]"
