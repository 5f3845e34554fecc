"""Thesis mode: the CV Kalman filter on fixes, and the averaged-LLS pipeline feeding it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from hypothesis import given
from hypothesis import strategies as st

from rover_tui.errors import ConfigError
from rover_tui.nav import tracking_sim as ts
from rover_tui.nav.kf_thesis import (
    THESIS_PARAMS,
    ThesisKfParams,
    ThesisPipeline,
    ThesisTracker,
    cv_transition,
    kf_predict,
    kf_update,
)
from rover_tui.nav.site import DEFAULT_SITE

# A fixed, irregular sequence of fixes (t_s, x_m, y_m): variable dt as the thesis's loop had.
SEQUENCE = [
    (0.00, 0.010, 0.020),
    (0.16, 0.021, 0.005),
    (0.31, 0.030, 0.041),
    (0.50, 0.052, 0.012),
    (0.66, 0.060, 0.033),
    (0.80, 0.071, 0.018),
    (1.22, 0.102, 0.025),
    (1.37, 0.108, 0.009),
]


def test_thesis_parameters_are_loaded_as_stated() -> None:
    p = ThesisKfParams()
    assert p.q_cm2 == 0.1 and p.q_model == "diagonal"
    assert p.r_cm2 == (16.0, 100.0)
    assert p.p0_cm2 == (160000.0, 160000.0, 49.0, 49.0)
    # In SI: 0.1 cm^2 = 1e-5 m^2 per step whatever dt; R (4 cm)^2, (10 cm)^2;
    # P0 (4 m)^2, (7 cm/s)^2.
    for dt in (0.1, 1.0):
        assert np.allclose(p.Q_si(dt), np.eye(4) * 1e-5, rtol=0, atol=1e-18)
    assert np.allclose(p.R_si(), np.diag([0.04**2, 0.10**2]))
    assert np.allclose(p.P0_si(), np.diag([16.0, 16.0, 0.07**2, 0.07**2]))
    assert np.array_equal(p.x0_si(), np.zeros(4))
    t = ThesisTracker()
    assert np.allclose(t.P, p.P0_si())
    assert np.array_equal(t.x, np.zeros(4))


def test_discrete_white_noise_variant_is_filterpys_in_our_state_order() -> None:
    p = ThesisKfParams(q_model="discrete_white_noise")
    dt, var = 0.16, 0.1 * 1e-4
    Q = p.Q_si(dt)
    expected = Q_discrete_white_noise(dim=2, dt=dt, var=var, block_size=2, order_by_dim=False)
    assert np.allclose(Q, expected, rtol=1e-12, atol=0)
    # State order x, y, vx, vy: x couples with vx (index 2), not with y.
    assert Q[0, 2] == pytest.approx(dt**3 / 2 * var)
    assert Q[0, 1] == 0.0 and Q[0, 3] == 0.0
    assert Q[2, 2] == pytest.approx(dt**2 * var)


def _reference_filterpy() -> KalmanFilter:
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = np.zeros((4, 1))
    kf.P = np.diag([16.0, 16.0, 0.0049, 0.0049])
    kf.R = np.diag([0.0016, 0.01])
    kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    return kf


def test_matches_filterpys_kalman_filter_on_a_fixed_sequence() -> None:
    ours = ThesisTracker()
    ref = _reference_filterpy()
    t_last = None
    for t, x, y in SEQUENCE:
        if t_last is not None:
            ref.F = cv_transition(t - t_last)
            ref.Q = np.eye(4) * 1e-5
            ref.predict()
        ref.update(np.array([[x], [y]]))
        ours.update_fix(t, x, y)
        t_last = t
        assert np.allclose(ours.x, ref.x.reshape(4), rtol=1e-12, atol=1e-15)
        assert np.allclose(ours.P, ref.P, rtol=1e-12, atol=1e-18)
    assert ours.fixes == len(SEQUENCE)
    assert ours.t_s == SEQUENCE[-1][0]


def test_pure_steps_agree_with_the_class() -> None:
    tracker = ThesisTracker()
    x, P = THESIS_PARAMS.x0_si(), THESIS_PARAMS.P0_si()
    t_last = None
    for t, zx, zy in SEQUENCE:
        if t_last is not None:
            x, P = kf_predict(x, P, t - t_last)
        x_prior = x
        x, P, y, S = kf_update(x, P, np.array([zx, zy]), THESIS_PARAMS.R_si())
        assert not np.shares_memory(x, x_prior)
        inn = tracker.update_fix(t, zx, zy)
        t_last = t
        assert np.allclose(tracker.x, x, rtol=1e-12, atol=1e-15)
        assert np.allclose(tracker.P, P, rtol=1e-10, atol=1e-18)
        assert np.allclose(inn.y_m, y)
        assert np.allclose(inn.S, S)
        assert inn.nis == pytest.approx(float(y @ np.linalg.solve(S, y)))


def test_pure_steps_never_modify_their_inputs() -> None:
    x = np.array([0.1, 0.2, 0.01, 0.02])
    P = np.diag([1e-3, 2e-3, 1e-4, 1e-4])
    z = np.array([0.12, 0.18])
    copies = (x.copy(), P.copy(), z.copy())
    kf_predict(x, P, 0.2)
    kf_update(x, P, z, THESIS_PARAMS.R_si())
    assert all(np.array_equal(a, b) for a, b in zip((x, P, z), copies, strict=True))


@given(
    st.lists(
        st.tuples(
            st.floats(0.01, 2.0),
            st.floats(-3.0, 3.0),
            st.floats(-1.0, 5.0),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_covariance_stays_symmetric_positive_definite(
    fixes: list[tuple[float, float, float]],
) -> None:
    tracker = ThesisTracker()
    t = 0.0
    for dt, x, y in fixes:
        t += dt
        tracker.update_fix(t, x, y)
        P = tracker.P
        assert np.allclose(P, P.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(P).max())))
        assert float(np.linalg.eigvalsh(0.5 * (P + P.T)).min()) > 0.0


def test_estimate_extrapolates_without_mutating() -> None:
    tracker = ThesisTracker()
    for k in range(40):
        tracker.update_fix(0.16 * k, 0.07 * 0.16 * k, 0.5)  # 7 cm/s along x
    x_before, P_before = tracker.x, tracker.P
    now = 0.16 * 39 + 0.5
    e = tracker.estimate(now)
    assert np.array_equal(tracker.x, x_before) and np.array_equal(tracker.P, P_before)
    assert e.t_s == now
    assert e.vx_m_s == pytest.approx(0.07, abs=0.01)
    assert e.x_m == pytest.approx(x_before[0] + 0.5 * x_before[2], abs=1e-12)
    assert e.cov[0, 0] > P_before[0, 0]  # one thesis-Q step plus the velocity spread
    held = tracker.estimate_held()
    assert held.t_s == tracker.t_s and held.x_m == pytest.approx(float(x_before[0]))
    assert tracker.estimate(tracker.t_s or 0.0).x_m == pytest.approx(held.x_m)
    back = tracker.estimate(now - 1.0)  # before the filter time: back along the velocity
    assert back.x_m == pytest.approx(x_before[0] - 0.5 * x_before[2], abs=1e-12)
    assert np.array_equal(back.cov, P_before)


def test_update_with_a_custom_r_and_bad_inputs() -> None:
    a, b = ThesisTracker(), ThesisTracker()
    a.update_fix(0.0, 0.1, 0.1, R=np.diag([1e-6, 1e-6]))
    b.update_fix(0.0, 0.1, 0.1)
    assert a.P[0, 0] < b.P[0, 0]
    with pytest.raises(ConfigError, match="R must be"):
        a.update_fix(0.2, 0.1, 0.1, R=np.eye(3))
    with pytest.raises(ConfigError, match="finite"):
        a.update_fix(0.3, math.nan, 0.1)
    a.predict(-0.1)  # earlier than the filter time: ignored
    assert a.t_s == 0.0
    with pytest.raises(ConfigError):
        ThesisTracker().estimate_held()


def test_bad_parameters_raise_with_every_field() -> None:
    with pytest.raises(ConfigError) as err:
        ThesisKfParams(q_cm2=-1.0, r_cm2=(0.0, 1.0), q_model="magic")  # type: ignore[arg-type]
    assert {i.field for i in err.value.issues} == {"q_cm2", "r_cm2", "q_model"}


# -- pipeline ---------------------------------------------------------------------------------


def _static_ranges(
    x_m: float, y_m: float, n: int, sigma_m: float, seed: int
) -> list[tuple[float, int, float]]:
    rng = np.random.default_rng(seed)
    out = []
    anchors = DEFAULT_SITE.anchors
    for k in range(n):
        a = anchors[k % len(anchors)]
        dz = a.z_m - DEFAULT_SITE.rover_antenna_height_m
        r = math.sqrt((x_m - a.x_m) ** 2 + (y_m - a.y_m) ** 2 + dz**2)
        out.append((k / 113.0, a.id, r + sigma_m * float(rng.standard_normal())))
    return out


def test_pipeline_averages_six_per_anchor_then_fixes_and_filters() -> None:
    pipe = ThesisPipeline(DEFAULT_SITE)
    fixes = []
    for t, aid, r in _static_ranges(0.3, 1.2, 18 * 20, 0.0, seed=0):
        f = pipe.add_range(t, aid, r)
        if f is not None:
            fixes.append(f)
    assert len(fixes) == 20  # one fix per 6 readings x 3 anchors
    f0 = fixes[0]
    assert f0.t_s == pytest.approx(17 / 113.0)  # the 18th reading completes the set
    assert f0.window_start_s == 0.0
    assert f0.age_s == pytest.approx(0.5 * 17 / 113.0)
    assert all(a.n == 6 for a in f0.averages)
    assert np.allclose(f0.fix.position, (0.3, 1.2), atol=1e-9)  # exact ranges, heights handled
    assert f0.fix.method == "lls"
    intervals = np.diff([f.t_s for f in fixes])
    assert np.allclose(intervals, 18 / 113.0)
    e = pipe.estimate(fixes[-1].t_s)
    assert (e.x_m, e.y_m) == pytest.approx((0.3, 1.2), abs=2e-3)
    assert pipe.last_fix is fixes[-1]


def test_pipeline_ignores_unknown_anchors_and_invalid_ranges() -> None:
    pipe = ThesisPipeline(DEFAULT_SITE)
    assert pipe.add_range(0.0, 999, 1.0) is None
    assert pipe.ignored == 1
    for _ in range(10):
        assert pipe.add_range(0.0, 101, math.nan) is None
    assert pipe.tracker.fixes == 0


@dataclass(frozen=True)
class _Reading:
    """A RANGE_INFO as ranging.RangeReading sees it (mm, raw fields)."""

    responder_id: int
    fre_mm: int
    fre_err_mm: int = 0
    range_status: int = 0
    prm_mm: int = 0
    cre_mm: int = 0
    prm_err_mm: int = 0
    cre_err_mm: int = 0
    measurement_type: int = 7
    req_led_flags: int = 0
    resp_led_flags: int = 0
    noise: int = 0
    vpeak: int = 0


def test_pipeline_takes_raw_readings_through_the_thesis_policy() -> None:
    pipe = ThesisPipeline(DEFAULT_SITE)
    fix = None
    for k, (t, aid, r) in enumerate(_static_ranges(-0.2, 1.5, 18 * 3, 0.0, seed=0)):
        # Every other reading has a non-zero FRE error estimate: the thesis rejects it.
        err = 5 if k % 2 else 0
        out = pipe.add_reading(t, _Reading(aid, round(r * 1000), fre_err_mm=err))
        fix = out or fix
    assert fix is not None
    assert pipe.tracker.fixes == 1  # half the readings rejected: half the fixes
    assert np.allclose(fix.fix.position, (-0.2, 1.5), atol=2e-3)  # mm rounding


def test_pipeline_on_a_simulated_mission_lags_but_tracks() -> None:
    sc = ts.simulate(DEFAULT_SITE, (ts.wait(2.0), ts.forward(0.5)), seed=4)
    pipe = ThesisPipeline(DEFAULT_SITE)
    for e in ts.events(sc):
        if e.kind is ts.EventKind.RANGE:
            pipe.add_range(e.arrival_s, e.anchor_id, e.value)
    assert pipe.tracker.fixes == pytest.approx(len(sc.ranges.t_s) / 18, abs=1)
    est = pipe.estimate(sc.duration_s)
    x, y, _ = sc.truth.pose_at(sc.duration_s)
    assert math.hypot(est.x_m - float(x), est.y_m - float(y)) < 0.10
