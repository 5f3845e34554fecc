"""evaluate(): stop, cross-track, heading and final errors on hand-made truth traces."""

from __future__ import annotations

import math

import pytest

from rover_tui.nav.mission import Forward, Goto, Mission, Turn, Wait, plan_path
from rover_tui.nav.types import Pose2D
from rover_tui.sim.evaluate import cross_track_m, evaluate
from rover_tui.sim.trace import TruthSample, TruthTrace

START = Pose2D(0.0, 0.0, 0.0)


def trace(points: list[tuple[float, float, float, float]]) -> TruthTrace:
    """(t, x, y, heading_deg) rows."""
    return TruthTrace([TruthSample(t, x, y, math.radians(h), 0.0, 0.0) for t, x, y, h in points])


def test_forward_turn_forward() -> None:
    mission = Mission("m", START, (Forward(1.0), Turn(math.radians(90)), Forward(0.5)))
    plan = plan_path(mission)
    tr = trace([
        (0.0, 0.0, 0.0, 0.0),
        (5.0, 0.5, 0.02, 0.0),  # 2 cm left of the line half way
        (10.0, 1.03, 0.0, 0.0),  # 3 cm past the first target
        (12.0, 1.03, 0.0, 88.0),  # turned 2 deg short
        (20.0, 1.03, 0.49, 88.0),  # 1 cm short of (1, 0.5) and 3 cm off in x
    ])
    ev = evaluate(tr, plan, [10.0, 12.0, 20.0])
    assert ev.stop_errors_cm == pytest.approx((3.0, math.hypot(3.0, 1.0)))
    assert ev.heading_errors_deg == pytest.approx((-2.0,))
    assert ev.final_error_cm == pytest.approx(math.hypot(3.0, 1.0))
    # cross track: leg 1 samples ramp 0 -> 2 cm -> 0; leg 3 stays 3 cm right of x = 1
    assert 1.5 < ev.cross_track_rmse_cm < 3.0
    assert ev.legs_scored == 3
    d = ev.as_dict()
    assert d["final_error_cm"] == round(math.hypot(3.0, 1.0), 2) and d["legs_scored"] == 3


def test_perfect_run_scores_zero_and_wait_legs_are_ignored() -> None:
    mission = Mission("m", START, (Forward(0.5), Wait(2.0), Goto(0.5, 0.5)))
    plan = plan_path(mission)
    tr = trace([(0.0, 0.0, 0.0, 0.0), (7.0, 0.5, 0.0, 0.0), (9.0, 0.5, 0.0, 0.0),
                (10.0, 0.5, 0.0, 90.0), (17.0, 0.5, 0.5, 90.0)])
    ev = evaluate(tr, plan, [7.0, 9.0, 10.0, 17.0])
    assert ev.stop_errors_cm == pytest.approx((0.0, 0.0), abs=1e-9)
    assert ev.heading_errors_deg == pytest.approx((0.0,), abs=1e-9)
    assert ev.cross_track_rmse_cm == pytest.approx(0.0, abs=1e-9)
    assert ev.final_error_cm == pytest.approx(0.0, abs=1e-9)


def test_partial_run_and_heading_wrap() -> None:
    mission = Mission("m", Pose2D(0.0, 0.0, math.radians(179.0)),
                      (Turn(math.radians(2.0)), Forward(1.0)))
    plan = plan_path(mission)  # target heading -179 deg
    tr = trace([(0.0, 0.0, 0.0, 179.0), (3.0, 0.0, 0.0, 179.5)])
    ev = evaluate(tr, plan, [3.0])  # stopped after the turn
    assert ev.heading_errors_deg == pytest.approx((-1.5,))
    assert ev.stop_errors_cm == () and ev.cross_track_rmse_cm is None
    assert ev.final_error_cm == pytest.approx(0.0)
    none = evaluate(tr, plan, [])
    assert none.final_error_cm is None and none.as_dict()["final_error_cm"] is None


def test_input_checks() -> None:
    plan = plan_path(Mission("m", START, (Forward(1.0),)))
    with pytest.raises(ValueError, match="empty"):
        evaluate(TruthTrace(), plan, [1.0])
    tr = trace([(0.0, 0.0, 0.0, 0.0)])
    with pytest.raises(ValueError, match="leg end times"):
        evaluate(tr, plan, [1.0, 2.0])
    with pytest.raises(ValueError):
        evaluate(tr, plan, [1.0], sample_dt_s=0.0)
    with pytest.raises(ValueError):
        TruthTrace([TruthSample(1.0, 0, 0, 0, 0, 0), TruthSample(0.5, 0, 0, 0, 0, 0)])


def test_cross_track_sign() -> None:
    assert cross_track_m(0.5, 0.1, 0, 0, 1, 0) == pytest.approx(0.1)  # left is positive
    assert cross_track_m(0.5, -0.1, 0, 0, 1, 0) == pytest.approx(-0.1)
    assert cross_track_m(3.0, 4.0, 0, 0, 0, 0) == pytest.approx(5.0)
