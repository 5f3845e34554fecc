"""The mission state machine: every transition, refusals with reasons, faults, e-stop, pause.

Sensors here are scripted (a rover that stands where the test says); the closed-loop
behaviour is in test_executor_closed_loop.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from rover_tui.errors import ConfigError
from rover_tui.nav.control import ControlParams
from rover_tui.nav.executor import (
    CommandResult,
    EventKind,
    ExecutorOutput,
    ExecutorParams,
    FaultKind,
    MissionExecutor,
    SensorHealth,
)
from rover_tui.nav.mission import LegKind, Plan, parse_mission, plan_id, plan_path
from rover_tui.nav.types import STOP, Estimate, OperatorCommand, RunState

DT = 0.02
START = "name: {name}\nstart: {{x_cm: 0, y_cm: 0, heading_deg: 0}}\nsteps:\n"


def make_plan(steps: str, name: str = "t") -> tuple[Plan, int]:
    mission = parse_mission(START.format(name=name) + steps)
    return plan_path(mission), plan_id(mission)


WAIT_PLAN = make_plan("  - wait: 1\n", "wait")
FORWARD_PLAN = make_plan("  - forward: 50\n", "forward")
TURN_PLAN = make_plan("  - turn: 90\n", "turn")


@dataclass
class Bench:
    """An executor fed at 50 Hz by a scripted rover standing at (x, y) facing yaw."""

    ex: MissionExecutor = field(default_factory=MissionExecutor)
    t: float = 0.0
    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    yaw: float = 0.0
    last_fix: float | None = 0.0
    last_imu: float | None = 0.0
    fix_fresh: bool = True
    imu_fresh: bool = True

    def step(self) -> ExecutorOutput:
        self.t = round(self.t + DT, 9)
        if self.fix_fresh:
            self.last_fix = self.t
        if self.imu_fresh:
            self.last_imu = self.t
        est = Estimate(self.t, self.x, self.y, self.vx, 0.0, np.eye(4) * 1e-4)
        return self.ex.update(self.t, est, self.yaw, SensorHealth(self.last_fix, self.last_imu))

    def run(self, seconds: float) -> list[ExecutorOutput]:
        return [self.step() for _ in range(round(seconds / DT))]

    def cmd(self, c: OperatorCommand, pid: int | None = None) -> CommandResult:
        return self.ex.command(c, self.t, pid)

    def load(self, plan: tuple[Plan, int]) -> CommandResult:
        return self.ex.load(plan[0], plan[1], self.t)


def bench_in(state: RunState) -> Bench:
    """A bench whose executor is in ``state`` (reached the ordinary way)."""
    b = Bench()
    b.step()
    if state is RunState.IDLE:
        return b
    if state is RunState.ESTOPPED:
        b.load(WAIT_PLAN)
        assert b.cmd(OperatorCommand.ESTOP).accepted
        return b
    plan = TURN_PLAN if state is RunState.FAULT else WAIT_PLAN
    assert b.load(plan).accepted
    if state is RunState.LOADED:
        return b
    assert b.cmd(OperatorCommand.START, plan[1]).accepted
    if state is RunState.PAUSED:
        assert b.cmd(OperatorCommand.PAUSE).accepted
    elif state is RunState.ABORTED:
        assert b.cmd(OperatorCommand.ABORT).accepted
    elif state is RunState.COMPLETED:
        b.run(1.2)
    elif state is RunState.FAULT:
        b.imu_fresh = False
        b.run(0.5)
    assert b.ex.state is state
    return b


C = OperatorCommand
S = RunState
# (state, command) -> state after, or None when refused. START is given the right plan id.
TABLE: dict[tuple[RunState, OperatorCommand], RunState | None] = {
    **{(s, C.ESTOP): S.ESTOPPED for s in S},
    (S.IDLE, C.START): None,
    (S.IDLE, C.PAUSE): None,
    (S.IDLE, C.RESUME): None,
    (S.IDLE, C.ABORT): None,
    (S.IDLE, C.RESET): None,
    (S.LOADED, C.START): S.RUNNING,
    (S.LOADED, C.PAUSE): None,
    (S.LOADED, C.RESUME): None,
    (S.LOADED, C.ABORT): None,
    (S.LOADED, C.RESET): None,
    (S.RUNNING, C.START): None,
    (S.RUNNING, C.PAUSE): S.PAUSED,
    (S.RUNNING, C.RESUME): None,
    (S.RUNNING, C.ABORT): S.ABORTED,
    (S.RUNNING, C.RESET): None,
    (S.PAUSED, C.START): None,
    (S.PAUSED, C.PAUSE): None,
    (S.PAUSED, C.RESUME): S.RUNNING,
    (S.PAUSED, C.ABORT): S.ABORTED,
    (S.PAUSED, C.RESET): None,
    **{
        (s, c): None
        for s in (S.COMPLETED, S.ABORTED, S.ESTOPPED, S.FAULT)
        for c in (C.START, C.PAUSE, C.RESUME, C.ABORT)
    },
    **{(s, C.RESET): S.LOADED for s in (S.COMPLETED, S.ABORTED, S.ESTOPPED, S.FAULT)},
}


def test_the_table_covers_every_state_and_command() -> None:
    assert set(TABLE) == {(s, c) for s in S for c in C}


@pytest.mark.parametrize(
    ("state", "cmd"), sorted(TABLE, key=lambda k: (k[0], k[1])), ids=lambda v: v.name
)
def test_transition_table(state: RunState, cmd: OperatorCommand) -> None:
    b = bench_in(state)
    pid = b.ex.plan_id
    result = b.cmd(cmd, pid)
    expected = TABLE[(state, cmd)]
    if expected is None:
        assert not result.accepted
        assert result.reason and state.name in result.reason, result.reason
        assert result.state is state and b.ex.state is state and result.events == ()
    else:
        assert result.accepted, result.reason
        assert b.ex.state is expected is result.state
        if not (state is S.ESTOPPED and cmd is C.ESTOP):  # a repeated e-stop changes nothing
            assert len(result.events) >= 1
    assert b.step().command == STOP or b.ex.state is S.RUNNING


def test_reset_without_a_plan_goes_back_to_idle() -> None:
    b = bench_in(S.IDLE)
    b.cmd(C.ESTOP)
    assert b.cmd(C.RESET).state is S.IDLE


@pytest.mark.parametrize("state", list(S), ids=lambda s: s.name)
def test_load_is_refused_while_running_paused_or_estopped(state: RunState) -> None:
    b = bench_in(state)
    result = b.load(FORWARD_PLAN)
    if state in (S.RUNNING, S.PAUSED, S.ESTOPPED):
        assert not result.accepted and state.name in result.reason
        assert b.ex.state is state
    else:
        assert result.accepted and b.ex.state is S.LOADED
        assert [e.kind for e in result.events] == [EventKind.LOADED]
        assert b.ex.plan is FORWARD_PLAN[0]


def test_load_checks_the_plan_id_and_start_needs_the_loaded_one() -> None:
    b = bench_in(S.IDLE)
    plan, pid = FORWARD_PLAN
    refused = b.ex.load(plan, pid ^ 1, b.t)
    assert not refused.accepted and "does not match" in refused.reason
    assert b.load(FORWARD_PLAN).accepted
    assert "needs the id" in b.cmd(C.START).reason
    wrong = b.cmd(C.START, WAIT_PLAN[1])
    assert not wrong.accepted and "is not the loaded plan" in wrong.reason
    assert b.cmd(C.START, pid).accepted


def test_start_needs_fresh_sensors_and_the_rover_at_the_start() -> None:
    b = Bench()
    b.load(FORWARD_PLAN)
    assert "no position estimate yet" in b.cmd(C.START, FORWARD_PLAN[1]).reason
    b.step()
    b.x = 0.4
    b.step()
    far = b.cmd(C.START, FORWARD_PLAN[1])
    assert not far.accepted and "40 cm from the plan's start" in far.reason
    b.x, b.imu_fresh = 0.0, False
    b.run(0.5)
    assert "IMU silent" in b.cmd(C.START, FORWARD_PLAN[1]).reason
    b.imu_fresh = True
    b.step()
    assert b.cmd(C.START, FORWARD_PLAN[1]).accepted


def test_start_emits_started_and_the_first_step() -> None:
    b = bench_in(S.LOADED)
    r = b.cmd(C.START, WAIT_PLAN[1])
    assert [e.kind for e in r.events] == [EventKind.STARTED, EventKind.STEP_STARTED]
    assert r.events[1].step_index == 0
    out = b.step()
    assert (out.state, out.step_index, out.step_count, out.leg_index, out.leg_count) == (
        S.RUNNING,
        0,
        1,
        0,
        1,
    )
    assert out.leg is not None and out.leg.kind is LegKind.WAIT


def test_outputs_stop_unless_running() -> None:
    for state in S:
        if state is not S.RUNNING:
            assert bench_in(state).step().command == STOP


# --- moving, then stopping on the same update -------------------------------------------
def moving_forward() -> Bench:
    b = bench_in(S.IDLE)
    b.load(FORWARD_PLAN)
    b.cmd(C.START, FORWARD_PLAN[1])
    outs = b.run(0.5)
    assert not outs[-1].command.is_stop and outs[-1].command.left_pct > 0
    return b


def test_position_lost_faults_and_stops_on_that_update() -> None:
    b = moving_forward()
    b.fix_fresh = False
    timeout = b.ex.params.position_timeout_s
    outs = b.run(timeout + 0.1)
    i = next(k for k, o in enumerate(outs) if o.state is S.FAULT)
    assert not outs[i - 1].command.is_stop and outs[i].command == STOP
    assert b.t - DT * (len(outs) - i - 1) - b.last_fix > timeout  # type: ignore[operator]
    (fault,) = outs[i].events
    assert fault.kind is EventKind.FAULT and fault.fault is FaultKind.POSITION_LOST
    assert "no valid position fix" in fault.message and fault.step_index == 0
    assert all(o.command == STOP for o in outs[i:])
    snap = b.ex.snapshot()
    assert (
        snap.state is S.FAULT
        and snap.fault is FaultKind.POSITION_LOST
        and "step 1" in (snap.fault_reason or "")
    )


def test_imu_silent_faults_and_stops_on_that_update() -> None:
    b = moving_forward()
    b.imu_fresh = False
    outs = b.run(b.ex.params.imu_timeout_s + 0.1)
    i = next(k for k, o in enumerate(outs) if o.state is S.FAULT)
    assert not outs[i - 1].command.is_stop and outs[i].command == STOP
    assert outs[i].events[0].fault is FaultKind.IMU_SILENT


def test_step_timeout_faults_and_stops_on_that_update() -> None:
    b = moving_forward()  # ...but the scripted rover never moves
    leg = FORWARD_PLAN[0].legs[0]
    limit = b.ex.timeout_s(leg)
    assert limit == pytest.approx(2.0 * (0.5 / 0.07 + 1.0 + 0.4) + 5.0)
    outs = b.run(limit)
    i = next(k for k, o in enumerate(outs) if o.state is S.FAULT)
    assert not outs[i - 1].command.is_stop and outs[i].command == STOP
    ev = outs[i].events[0]
    assert (ev.fault is FaultKind.STEP_TIMEOUT
            and "step 1: the forward leg took" in ev.message), ev.message
    assert f"(timeout {limit:.1f} s)" in ev.message  # the plan's leg number is not the step's


def test_a_late_fix_far_past_the_target_is_an_overshoot_fault() -> None:
    b = moving_forward()
    b.x = 0.5 + 0.2  # the next fix says 20 cm past the 50 cm target
    out = b.step()
    assert (
        out.state is S.FAULT and out.command == STOP and out.events[0].fault is FaultKind.OVERSHOOT
    )


def test_a_small_overshoot_is_reported_and_the_leg_completes() -> None:
    b = moving_forward()
    b.x, b.vx = 0.53, 0.07
    out = b.step()
    assert out.command == STOP and out.state is S.RUNNING
    (ev,) = out.events
    assert ev.kind is EventKind.OVERSHOOT and ev.along_track_error_m == pytest.approx(-0.03)
    b.vx = 0.0
    outs = b.run(0.5)
    done = [e for o in outs for e in o.events if e.kind is EventKind.STEP_COMPLETED]
    assert len(done) == 1 and done[0].along_track_error_m == pytest.approx(-0.03)
    assert outs[-1].state is S.COMPLETED


def test_far_off_the_line_is_a_fault() -> None:
    b = moving_forward()
    b.y = 0.6
    out = b.step()
    assert (
        out.state is S.FAULT and out.command == STOP and out.events[0].fault is FaultKind.OFF_PATH
    )


def test_estop_takes_effect_on_the_very_next_update_and_latches() -> None:
    b = moving_forward()
    r = b.cmd(C.ESTOP)
    assert r.accepted and r.state is S.ESTOPPED and r.events[0].kind is EventKind.ESTOPPED
    out = b.step()
    assert out.command == STOP and out.state is S.ESTOPPED
    assert all(o.command == STOP for o in b.run(1.0))
    assert not b.cmd(C.START, FORWARD_PLAN[1]).accepted
    assert not b.cmd(C.RESUME).accepted
    assert b.cmd(C.RESET).state is S.LOADED
    assert b.cmd(C.START, FORWARD_PLAN[1]).accepted  # from the start again
    assert b.step().step_index == 0


def test_wait_and_turn_legs_do_not_need_a_position() -> None:
    b = bench_in(S.IDLE)
    plan = make_plan("  - wait: 3\n")
    b.load(plan)
    b.cmd(C.START, plan[1])
    b.fix_fresh = b.imu_fresh = False  # a person stands in front of an anchor
    outs = b.run(3.1)
    assert outs[-1].state is S.COMPLETED


# --- pause and resume ------------------------------------------------------------------
def test_pause_stops_the_motors_and_resume_keeps_the_same_target() -> None:
    b = moving_forward()
    before = b.step()
    r = b.cmd(C.PAUSE)
    assert r.accepted and r.events[0].kind is EventKind.PAUSED
    paused = b.run(5.0)
    assert all(o.command == STOP and o.state is S.PAUSED for o in paused)
    assert paused[-1].target == before.target and paused[-1].leg_index == before.leg_index
    assert b.cmd(C.RESUME).events[0].kind is EventKind.RESUMED
    after = b.run(0.5)
    assert after[-1].target == before.target and after[-1].leg is before.leg
    assert not after[-1].command.is_stop
    # The pause does not count towards the step timeout.
    assert b.ex.snapshot().state is S.RUNNING


def test_a_pause_while_settling_resumes_with_the_settle_time_it_had_left() -> None:
    b = moving_forward()
    settle = b.ex.params.stop_settle_s  # 0.4 s
    b.x, b.vx = 0.499, 0.07
    assert b.step().command == STOP  # within the stop lag: the settle starts
    b.vx = 0.0
    b.run(0.2)
    b.cmd(C.PAUSE)
    b.run(5.0)
    b.cmd(C.RESUME)
    assert b.run(settle - 0.2 - 2 * DT)[-1].state is S.RUNNING  # still settling
    assert b.run(4 * DT)[-1].state is S.COMPLETED


def test_a_paused_wait_resumes_with_the_time_it_had_left() -> None:
    b = bench_in(S.IDLE)
    plan = make_plan("  - wait: 2\n")
    b.load(plan)
    b.cmd(C.START, plan[1])
    b.run(1.0)
    b.cmd(C.PAUSE)
    b.run(10.0)
    b.cmd(C.RESUME)
    outs = b.run(0.9)
    assert outs[-1].state is S.RUNNING
    outs = b.run(0.2)
    assert outs[-1].state is S.COMPLETED


def test_pause_during_a_turn_resumes_towards_the_same_heading() -> None:
    b = bench_in(S.IDLE)
    b.load(TURN_PLAN)
    b.cmd(C.START, TURN_PLAN[1])
    outs = b.run(0.5)
    assert outs[-1].command.right_pct > 0 > outs[-1].command.left_pct  # CCW
    b.yaw = math.radians(30.0)  # it got a third of the way
    b.step()
    b.cmd(C.PAUSE)
    b.run(2.0)
    b.cmd(C.RESUME)
    out = b.run(0.1)[-1]
    assert out.turn is not None and math.degrees(out.turn.remaining_rad) == pytest.approx(
        60.0, abs=1.0
    )
    assert out.target is not None and math.degrees(out.target.heading_rad) == pytest.approx(90.0)


# --- telemetry and params --------------------------------------------------------------
def test_snapshot_reports_the_active_leg_and_errors() -> None:
    b = moving_forward()
    b.y = 0.02
    b.step()
    snap = b.ex.snapshot()
    assert snap.state is S.RUNNING and snap.plan_id == FORWARD_PLAN[1]
    assert (snap.step_index, snap.step_count, snap.leg_index, snap.leg_count) == (0, 1, 0, 1)
    assert snap.leg_kind is LegKind.FORWARD and snap.target == FORWARD_PLAN[0].legs[0].end
    assert snap.cross_track_m == pytest.approx(0.02) and snap.along_remaining_m == pytest.approx(
        0.5
    )
    assert (
        snap.heading_error_rad is not None and snap.heading_error_rad < 0
    )  # steer right, back to the line
    assert MissionExecutor().snapshot().state is S.IDLE


def test_params_are_checked_when_built() -> None:
    with pytest.raises(ConfigError, match="position_timeout_s"):
        ExecutorParams(position_timeout_s=0.0)
    ex = MissionExecutor(ExecutorParams(imu_timeout_s=0.5), ControlParams(stop_lag_s=0.2))
    assert ex.params.imu_timeout_s == 0.5 and ex.control.stop_lag_s == 0.2


def test_the_same_inputs_give_the_same_outputs() -> None:
    def trace() -> list[tuple[float, float, RunState]]:
        b = moving_forward()
        b.y = 0.01
        return [(o.command.left_pct, o.command.right_pct, o.state) for o in b.run(2.0)]

    assert trace() == trace()


# --- when the executor asks for its next update ----------------------------------------
def test_no_early_update_is_asked_for_unless_running_or_while_cruising() -> None:
    assert bench_in(S.IDLE).ex.next_update_s() == math.inf
    b = moving_forward()  # at x = 0, 50 cm from the target: cruising
    assert b.ex.next_update_s() == math.inf
    b.cmd(C.PAUSE)
    assert b.ex.next_update_s() == math.inf


def test_close_to_a_forward_stop_it_asks_for_fine_updates_then_for_the_settle_end() -> None:
    b = moving_forward()
    p = b.ex.params
    b.x, b.vx = 0.45, 0.07  # 5 cm to go: more than (0.25 s + the stop lag) at 7 cm/s
    b.step()
    assert b.ex.next_update_s() == math.inf
    b.x = 0.5 - 0.07 * (p.fine_horizon_s + b.ex.control.stop_lag_s) + 0.001
    b.step()
    assert b.ex.next_update_s() == pytest.approx(b.t + p.fine_period_s)
    b.x = 0.499  # within the stop lag: STOP, then the settle
    out = b.step()
    assert out.command == STOP
    assert b.ex.next_update_s() == pytest.approx(b.t + p.stop_settle_s)


def test_a_wait_asks_for_its_end_and_the_loop_is_never_asked_for_now() -> None:
    b = bench_in(S.IDLE)
    plan = make_plan("  - wait: 3\n")
    b.load(plan)
    b.t = 1.0
    b.step()  # at 1.02, with fresh sensors: (1.02 + 3.0) - 1.02 < 3.0 in floating point
    assert b.cmd(C.START, plan[1]).accepted
    b.step()
    assert b.ex.next_update_s() == pytest.approx(1.02 + 3.0)
    end = 1.02 + 3.0  # an update at the very time it asked for: by rounding, not yet over
    b.ex.update(end, None, None, SensorHealth(end, end))
    assert b.ex.state is S.RUNNING
    assert b.ex.next_update_s() > end  # never that same time again: the loop moves on


def test_a_turn_asks_for_fine_updates_near_its_end_and_for_its_settle_judgement() -> None:
    b = bench_in(S.IDLE)
    b.load(TURN_PLAN)
    b.cmd(C.START, TURN_PLAN[1])
    b.step()
    assert b.ex.next_update_s() == math.inf  # 90 deg to go
    rate = math.radians(30.0)
    for _ in range(500):  # the scripted rover turns at 30 deg/s (90 deg: ~150 steps)
        b.yaw += rate * DT
        out = b.step()
        if out.command == STOP:
            break
        diag = out.turn
        assert diag is not None
        near = abs(diag.remaining_rad) <= math.radians(0.5) + abs(diag.rate_rad_s) * 0.35
        want = b.t + b.ex.params.fine_period_s if near else math.inf
        assert b.ex.next_update_s() == pytest.approx(want)
    else:
        pytest.fail("the turn never stopped")
    assert b.ex.next_update_s() == pytest.approx(b.t + b.ex.control.turn_settle_s)


def test_the_yaw_filter_takes_imu_samples_at_its_50_hz_whatever_the_imu_rate() -> None:
    ex = MissionExecutor()
    for k in range(10):  # 100 Hz
        ex.on_imu(k * 0.01, 0.001 * k)
    snap = ex._yaw.state
    assert snap is not None and snap.t_s == pytest.approx(0.08)  # 0, .02, ... .08 taken
    assert snap.raw_rad == pytest.approx(0.008)
