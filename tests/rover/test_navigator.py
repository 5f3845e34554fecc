"""The navigation core: filter start-up from a fix, plans, START, range verdicts."""

from __future__ import annotations

import math

import pytest

from rover_tui.link.hostlink import RangeVerdict
from rover_tui.link.rcm import RangeInfo
from rover_tui.nav.mission import encode_plan, parse_mission
from rover_tui.nav.mission import plan_id as mission_plan_id
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import OperatorCommand, RunState
from rover_tui.rover.navigator import Navigator, NavSettings

TRUE = (0.3, 1.2)


def reading(anchor: int, *, status: int = 0, bias_mm: float = 0.0, nlos: bool = False,
            msg_id: int = 1) -> RangeInfo:
    a = DEFAULT_SITE.anchor(anchor)
    dz = a.z_m - DEFAULT_SITE.rover_antenna_height_m
    r_mm = round(1000 * math.sqrt((a.x_m - TRUE[0]) ** 2 + (a.y_m - TRUE[1]) ** 2 + dz * dz)
                 + bias_mm)
    led = 0x10 if nlos else 0x08
    return RangeInfo(msg_id, anchor, status, 0, 9, r_mm if not status else 0, r_mm, r_mm, 20,
                     200, 30, 0, 0, 7 if not status else 0, led, led, 300, 9000, 0, 1)


def feed(nav: Navigator, t0: float, n: int, dt: float = 0.015) -> float:
    t = t0
    for k in range(n):
        aid = DEFAULT_SITE.anchor_ids[k % 3]
        nav.on_imu(t, 0.5)
        nav.on_range(t, t + 0.005, reading(aid))
        t += dt
    return t


def test_the_filter_starts_from_a_fix_once_every_anchor_answered() -> None:
    nav = Navigator(NavSettings(DEFAULT_SITE))
    assert nav.ekf is not None
    nav.on_range(0.0, 0.005, reading(101))
    nav.on_range(0.015, 0.02, reading(103))
    assert not nav.ekf.initialized
    res = nav.on_range(0.03, 0.035, reading(106))
    assert nav.ekf.initialized and res.verdict is RangeVerdict.NOT_USED
    assert "filter started" in nav.notes[0]
    t = feed(nav, 0.05, 60)
    nav.tick(t)
    est = nav.estimate
    assert est is not None and math.hypot(est.x_m - TRUE[0], est.y_m - TRUE[1]) < 0.01
    assert est.heading_rad is None  # unknown until START or driving
    res = nav.on_range(t, t, reading(101))
    assert res.verdict is RangeVerdict.ACCEPTED and res.innovation is not None


def test_verdicts_for_policy_status_and_gate() -> None:
    nav = Navigator(NavSettings(DEFAULT_SITE))
    t = feed(nav, 0.0, 60)
    assert nav.on_range(t, t, reading(101, status=1)).verdict is RangeVerdict.REJECTED_STATUS
    strict = Navigator(NavSettings(DEFAULT_SITE, policy="strict"))
    t2 = feed(strict, 0.0, 60)
    assert strict.on_range(t2, t2, reading(101, nlos=True)).verdict is \
        RangeVerdict.REJECTED_POLICY
    gated = nav.on_range(t + 0.01, t + 0.01, reading(101, bias_mm=800.0))
    assert gated.verdict is RangeVerdict.REJECTED_GATE


def test_plans_are_decoded_validated_and_started_with_the_plan_heading() -> None:
    nav = Navigator(NavSettings(DEFAULT_SITE))
    m = parse_mission("name: t\nstart: {x_cm: 30, y_cm: 120, heading_deg: 90}\n"
                      "steps:\n  - forward: 50\n")
    data = encode_plan(m)
    pid = mission_plan_id(m)
    assert nav.on_plan(0.0, pid, data).accepted and nav.state is RunState.LOADED
    assert not nav.on_plan(0.0, pid ^ 1, data).accepted  # not its plan id
    assert not nav.on_plan(0.0, 7, b"\x00garbage").accepted
    t = feed(nav, 0.01, 80)
    nav.tick(t)
    result = nav.on_command(t, OperatorCommand.START, pid)
    assert result.accepted, result.reason
    assert nav.ekf is not None and nav.ekf.heading_known
    est = nav.ekf.estimate(t)
    assert est.heading_rad == pytest.approx(math.pi / 2, abs=1e-6)
    assert est.yaw_offset_rad == pytest.approx(math.pi / 2 - 0.5, abs=1e-6)


def test_a_mission_without_start_is_planned_from_the_estimate() -> None:
    nav = Navigator(NavSettings(DEFAULT_SITE))
    m = parse_mission("name: here\nsteps:\n  - forward: 20\n")
    no_pos = nav.on_plan(0.0, mission_plan_id(m), encode_plan(m))
    assert not no_pos.accepted and "position and heading" in no_pos.reason
    start = parse_mission("name: s\nstart: {x_cm: 30, y_cm: 120, heading_deg: 0}\n"
                          "steps:\n  - forward: 10\n")
    t = feed(nav, 0.0, 80)
    nav.tick(t)
    assert nav.on_plan(t, mission_plan_id(start), encode_plan(start)).accepted
    assert nav.on_command(t, OperatorCommand.START, mission_plan_id(start)).accepted
    nav.on_command(t, OperatorCommand.ABORT, None)
    nav.tick(t + 0.02)
    ok = nav.on_plan(t + 0.02, mission_plan_id(m), encode_plan(m))
    assert ok.accepted, ok.reason
    plan = nav.executor.plan
    assert plan is not None and plan.start.x_m == pytest.approx(TRUE[0], abs=0.02)


def test_estop_is_immediate_and_latched() -> None:
    nav = Navigator(NavSettings(DEFAULT_SITE))
    assert nav.on_command(0.0, OperatorCommand.ESTOP, None).accepted
    assert nav.wheels.is_stop and nav.state is RunState.ESTOPPED
    assert not nav.on_command(0.1, OperatorCommand.START, 1).accepted


def test_with_one_anchor_silent_the_filter_starts_at_the_plan_start() -> None:
    nav = Navigator(NavSettings(DEFAULT_SITE))
    t = 0.0
    for k in range(20):  # 103 never answers: no fix possible
        nav.on_range(t, t, reading((101, 106)[k % 2]))
        t += 0.015
    assert nav.ekf is not None and not nav.ekf.initialized
    far = parse_mission("name: far\nstart: {x_cm: -150, y_cm: 200, heading_deg: 0}\n"
                        "steps:\n  - forward: 20\n")
    assert nav.on_plan(t, mission_plan_id(far), encode_plan(far)).accepted
    assert not nav.ekf.initialized  # the ranges disagree with that start: not there
    here = parse_mission("name: here\nstart: {x_cm: 32, y_cm: 118, heading_deg: 0}\n"
                         "steps:\n  - forward: 20\n")
    assert nav.on_plan(t, mission_plan_id(here), encode_plan(here)).accepted
    assert nav.ekf.initialized and "only 2 anchors" in nav.notes[-1]
    for k in range(200):
        nav.on_range(t, t, reading((101, 106)[k % 2]))
        t += 0.015
    nav.tick(t)
    assert nav.estimate is not None
    assert math.hypot(nav.estimate.x_m - TRUE[0], nav.estimate.y_m - TRUE[1]) < 0.02
