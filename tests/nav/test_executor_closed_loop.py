"""Closed loop: the executor drives a small kinematic Rover 5 model through whole missions.

The model is deliberately written here, not in ``sim/``: a unicycle with per-side motor
gains (PWM to wheel speed), a first-order motor lag, an IMU whose yaw differs from the site
heading by an offset and has 1 deg noise at 100 Hz, and position estimates that come at
10 Hz, 0.15 s late, with 3 mm noise (stamped with the time they describe, so the executor
has to bring them to now). Figures are measured on the *true* pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from rover_tui.nav.control import ControlParams
from rover_tui.nav.executor import (
    EventKind,
    ExecutorEvent,
    ExecutorParams,
    MissionExecutor,
    SensorHealth,
)
from rover_tui.nav.geometry import angle_diff, wrap_angle
from rover_tui.nav.mission import LegKind, Plan, load_mission, parse_mission, plan_id, plan_path
from rover_tui.nav.types import STOP, Estimate, OperatorCommand, RunState, WheelCommand

MISSIONS = Path(__file__).parents[2] / "missions"
CONTROL_DT_S = 0.02  # the runner's ~50 Hz
PHYSICS_DT_S = 0.002


@dataclass
class SkidSteer:
    """Rover 5 kinematics: wheel speed = gain * PWM through a first-order lag."""

    x_m: float
    y_m: float
    heading_rad: float
    right_strength: float = 1.0  # 1.2: the right side is 20 % stronger than modelled
    track_m: float = 0.19
    tau_s: float = 0.09
    v_left_m_s: float = 0.0
    v_right_m_s: float = 0.0

    def step(self, cmd: WheelCommand, dt_s: float) -> None:
        # The thesis pair (70 left, 50 right) drives straight at 7 cm/s.
        target_left = cmd.left_pct * 0.07 / 70.0
        target_right = cmd.right_pct * 0.07 / 50.0 * self.right_strength
        a = dt_s / self.tau_s
        self.v_left_m_s += (target_left - self.v_left_m_s) * a
        self.v_right_m_s += (target_right - self.v_right_m_s) * a
        v = (self.v_left_m_s + self.v_right_m_s) / 2.0
        self.x_m += v * math.cos(self.heading_rad) * dt_s
        self.y_m += v * math.sin(self.heading_rad) * dt_s
        self.heading_rad = wrap_angle(
            self.heading_rad + (self.v_right_m_s - self.v_left_m_s) / self.track_m * dt_s
        )

    @property
    def velocity_m_s(self) -> tuple[float, float]:
        v = (self.v_left_m_s + self.v_right_m_s) / 2.0
        return v * math.cos(self.heading_rad), v * math.sin(self.heading_rad)


@dataclass
class LegResult:
    kind: LegKind
    along_error_m: float = 0.0  # true: + stopped short, - past
    cross_error_m: float = 0.0
    heading_error_rad: float = 0.0


@dataclass
class Run:
    state: RunState
    t_s: float
    legs: list[LegResult]
    commands: list[WheelCommand]
    max_cross_track_m: float
    events: list[ExecutorEvent] = field(default_factory=list)
    trim: float = 0.0
    rotation_rad: float = 0.0  # how far the rover turned in all, either way

    def stop_errors_cm(self) -> list[float]:
        return [abs(r.along_error_m) * 100 for r in self.legs if r.kind is LegKind.FORWARD]

    def turn_errors_deg(self) -> list[float]:
        return [abs(math.degrees(r.heading_error_rad)) for r in self.legs if r.kind is LegKind.TURN]


def fly(
    plan: Plan,
    pid: int,
    *,
    right_strength: float = 1.0,
    yaw_offset_rad: float = 0.7,
    filter_knows_offset: bool = True,
    flip_offset_at_s: float | None = None,
    delay_s: float = 0.15,
    control: ControlParams | None = None,
    seed: int = 0,
    limit_s: float = 400.0,
) -> Run:
    rng = np.random.default_rng(seed)
    ex = MissionExecutor(ExecutorParams(), control or ControlParams())
    s = plan.start
    rover = SkidSteer(s.x_m, s.y_m, s.heading_rad, right_strength)
    history: list[tuple[float, float, float, float, float]] = []
    estimate: Estimate | None = None
    yaw: float | None = None
    last_fix = last_imu = None
    t = 0.0
    k = 0
    cmd = STOP
    assert ex.load(plan, pid, 0.0).accepted
    started = False
    run = Run(RunState.LOADED, 0.0, [], [], 0.0)
    while t < limit_s:
        for _ in range(round(CONTROL_DT_S / PHYSICS_DT_S)):
            before = rover.heading_rad
            rover.step(cmd, PHYSICS_DT_S)
            run.rotation_rad += abs(angle_diff(rover.heading_rad, before))
            k += 1
            t = k * PHYSICS_DT_S
            history.append((t, rover.x_m, rover.y_m, *rover.velocity_m_s))
            if k % 5 == 0:  # MTi-3 at 100 Hz: site heading = IMU yaw + offset
                yaw = wrap_angle(
                    rover.heading_rad - yaw_offset_rad + rng.normal(0.0, math.radians(1.0))
                )
                last_imu = t
            if k % 50 == 0 and t > delay_s:  # a fix at 10 Hz, describing the rover delay_s ago
                then, x, y, vx, vy = history[round((t - delay_s) / PHYSICS_DT_S) - 1]
                estimate = Estimate(
                    then,
                    x + rng.normal(0, 0.003),
                    y + rng.normal(0, 0.003),
                    vx + rng.normal(0, 0.005),
                    vy + rng.normal(0, 0.005),
                    np.eye(4) * 1e-5,
                    yaw_offset_rad=(
                        None
                        if not filter_knows_offset
                        # From flip_offset_at_s on, the same offset written 2 pi lower.
                        else yaw_offset_rad
                        - (
                            2 * math.pi
                            if flip_offset_at_s is not None and t >= flip_offset_at_s
                            else 0
                        )
                    ),
                )
                last_fix = then
        out = ex.update(t, estimate, yaw, SensorHealth(last_fix, last_imu))
        if not started and t >= 1.0:
            result = ex.command(OperatorCommand.START, t, pid)
            assert result.accepted, result.reason
            started = True
            out = ex.update(t, None, None, SensorHealth(last_fix, last_imu))
        cmd = out.command
        run.commands.append(cmd)
        if out.line is not None:
            run.max_cross_track_m = max(run.max_cross_track_m, abs(out.line.cross_track_m))
            run.trim = out.line.trim
        for ev in out.events:
            run.events.append(ev)
            if ev.kind is EventKind.STEP_COMPLETED and ev.leg_index is not None:
                leg = plan.legs[ev.leg_index]
                if leg.kind is LegKind.FORWARD:
                    ux, uy = math.cos(leg.heading_rad), math.sin(leg.heading_rad)
                    along = (leg.end.x_m - rover.x_m) * ux + (leg.end.y_m - rover.y_m) * uy
                    cross = -(rover.x_m - leg.start.x_m) * uy + (rover.y_m - leg.start.y_m) * ux
                    run.legs.append(LegResult(leg.kind, along, cross))
                elif leg.kind is LegKind.TURN:
                    run.legs.append(
                        LegResult(
                            leg.kind,
                            heading_error_rad=angle_diff(rover.heading_rad, leg.end.heading_rad),
                        )
                    )
        if out.state in (RunState.COMPLETED, RunState.FAULT):
            break
    run.state, run.t_s = ex.state, t
    return run


def fly_mission(text_or_path: str | Path, **kw: object) -> tuple[Plan, Run]:
    mission = (
        load_mission(text_or_path)
        if isinstance(text_or_path, Path)
        else parse_mission(text_or_path)
    )
    plan = plan_path(mission)
    return plan, fly(plan, plan_id(mission), **kw)  # type: ignore[arg-type]


def test_square_1m_stops_within_1_cm_and_turns_within_1_degree() -> None:
    _, run = fly_mission(MISSIONS / "square-1m.yaml")
    assert run.state is RunState.COMPLETED
    assert len(run.stop_errors_cm()) == 4 and len(run.turn_errors_deg()) == 4
    assert max(run.stop_errors_cm()) <= 1.0, run.stop_errors_cm()
    assert max(run.turn_errors_deg()) <= 1.0, run.turn_errors_deg()
    assert run.max_cross_track_m < 0.02
    assert 60 < run.t_s < 100  # 4 m at 7 cm/s plus four turns
    assert not [e for e in run.events if e.kind is EventKind.FAULT]


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_square_1m_holds_for_other_noise_draws(seed: int) -> None:
    _, run = fly_mission(MISSIONS / "square-1m.yaml", seed=seed)
    assert run.state is RunState.COMPLETED
    assert max(run.stop_errors_cm()) <= 1.0 and max(run.turn_errors_deg()) <= 1.0


def test_reported_errors_agree_with_the_truth() -> None:
    _, run = fly_mission(MISSIONS / "square-1m.yaml")
    reported = [e for e in run.events if e.kind is EventKind.STEP_COMPLETED]
    forward = [e.along_track_error_m for e in reported if e.along_track_error_m is not None]
    true = [r.along_error_m for r in run.legs if r.kind is LegKind.FORWARD]
    assert np.allclose(forward, true, atol=0.01)


def test_cross_track_correction_with_a_right_side_20_percent_stronger() -> None:
    _, run = fly_mission(MISSIONS / "straight-3m.yaml", right_strength=1.2)
    assert run.state is RunState.COMPLETED
    (leg,) = run.legs
    assert abs(leg.cross_error_m) < 0.01 and abs(leg.along_error_m) < 0.01
    assert run.max_cross_track_m < 0.02
    assert run.trim < -0.03  # it learned that the right side is stronger
    # Yaw alone (no cross-track term, no trim), as the thesis drove: the rover drifts.
    yaw_only = ControlParams(cross_track_gain_per_m=0.0, trim_gain_per_rad_s=0.0)
    _, drift = fly_mission(MISSIONS / "straight-3m.yaml", right_strength=1.2, control=yaw_only)
    assert abs(drift.legs[0].cross_error_m) > 0.10


def test_rate_limit_bounds_every_pwm_change_in_a_whole_mission() -> None:
    _, run = fly_mission(MISSIONS / "zigzag.yaml", right_strength=1.2)
    p = ControlParams()
    for before, after in zip(run.commands, run.commands[1:], strict=False):
        if after.is_stop:
            continue  # stopping is never rate limited
        assert abs(after.left_pct - before.left_pct) <= p.left_rate_pct_s * CONTROL_DT_S + 1e-9
        assert abs(after.right_pct - before.right_pct) <= p.right_rate_pct_s * CONTROL_DT_S + 1e-9


def test_turns_across_180_degrees_in_both_frames() -> None:
    # Site headings 170 -> -170 -> 150 -> -130, and with a zero offset the IMU crosses too.
    text = (
        "name: seam\nstart: {x_cm: 0, y_cm: 200, heading_deg: 170}\nsteps:\n"
        "  - turn: 20\n  - forward: 20\n  - turn: -40\n  - turn: 80\n"
    )
    plan, run = fly_mission(text, yaw_offset_rad=0.0)
    assert [round(math.degrees(leg.end.heading_rad)) for leg in plan.legs] == [
        -170,
        -170,
        150,
        -130,
    ]
    assert run.state is RunState.COMPLETED
    assert max(run.turn_errors_deg()) <= 1.0 and max(run.stop_errors_cm()) <= 1.0
    # Each turn went the written way: 20 + 40 + 80 deg, not 340 the other way.
    assert 135 < math.degrees(run.rotation_rad) < 150


def test_a_full_spin_turns_360_degrees() -> None:
    text = "name: spin\nstart: {x_cm: 0, y_cm: 200, heading_deg: 0}\nsteps:\n  - turn: 360\n"
    _, run = fly_mission(text)
    assert run.state is RunState.COMPLETED and max(run.turn_errors_deg()) <= 1.0
    assert 355 < math.degrees(run.rotation_rad) < 370  # it really went round, once


def test_without_a_known_yaw_offset_it_trusts_the_start_heading() -> None:
    _, run = fly_mission(MISSIONS / "l-shape.yaml", filter_knows_offset=False, yaw_offset_rad=-2.0)
    assert run.state is RunState.COMPLETED
    assert max(run.stop_errors_cm()) <= 1.0 and max(run.turn_errors_deg()) <= 1.0


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_example_mission_completes(path: Path) -> None:
    plan, run = fly_mission(path, right_strength=1.1)
    assert run.state is RunState.COMPLETED, [
        e.message for e in run.events if e.kind is EventKind.FAULT
    ]
    assert max(run.stop_errors_cm()) <= 1.0
    assert max(run.turn_errors_deg(), default=0.0) <= 1.0
    steps = [e.step_index for e in run.events if e.kind is EventKind.STEP_COMPLETED]
    assert steps == list(range(len(plan.mission.steps)))  # each step completes once, in order


def test_an_offset_reported_on_the_other_side_of_pi_does_not_spin_the_rover() -> None:
    # The IMU is mounted backwards (offset ~ pi) and, in the middle of the first turn, the
    # filter starts writing the offset as -pi instead of +pi. The site heading must stay
    # continuous, or the turn would go round once more.
    text = (
        "name: back\nstart: {x_cm: 0, y_cm: 200, heading_deg: 0}\nsteps:\n"
        "  - turn: 90\n  - forward: 20\n  - turn: -90\n"
    )
    _, run = fly_mission(text, yaw_offset_rad=math.pi - 1e-4, flip_offset_at_s=2.5)
    assert run.state is RunState.COMPLETED
    assert max(run.turn_errors_deg()) <= 1.0 and max(run.stop_errors_cm()) <= 1.0
    assert math.degrees(run.rotation_rad) < 200  # two quarter turns, not an extra spin
