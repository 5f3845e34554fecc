"""The mission state machine: a verified plan in, one wheel command per control cycle out.

This is the thesis's mission loop (section 5.2, lines 3-10: for each action, forward drives
until the position is reached, turn turns with the IMU) made safe and observable:

- States are ``nav.types.RunState`` (the numbers are on the wire). Operator commands go
  through ``command`` and are accepted or refused with a reason; every transition emits
  an ``ExecutorEvent``. E-stop is accepted in every state and latched until RESET.
- ``update`` is called every control cycle (10 Hz in the runner, and sooner when
  ``next_update_s`` asks: every 20 ms close to a stop, a turn's end or a nudge) with the
  latest estimate and sensor health; IMU yaw samples come through ``on_imu`` as they are
  read (or as ``update``'s ``imu_yaw_rad``). The command is STOP in every state but
  RUNNING, and STOP on the same update that a fault is found: no valid position for
  ``position_timeout_s`` (forward legs), IMU silent for ``imu_timeout_s`` (forward and turn
  legs), a step over its timeout, an overshoot past ``max_overshoot_m`` or a rover more
  than ``max_cross_track_m`` off its line.
- Legs have absolute targets (``mission.plan_path``), so pausing and resuming continues
  towards the same point, and errors do not accumulate from leg to leg.
- How a forward leg or a turn is driven, cycle by cycle, is ``executor_legs`` (a leg run per
  leg); this module keeps the states, the sensor and time checks, and the events.

Headings: the site heading is the filtered IMU yaw plus an offset. The offset is the
estimate's ``yaw_offset_rad`` when the filter knows it; otherwise it is fixed at START from
the estimate's heading or, failing that, from the plan's start heading (the operator placed
the rover as the mission says, as in the thesis).

Pure like the rest of ``nav``: time comes in as ``t_s``; no clocks, ports or threads.
"""

from __future__ import annotations

import math

from rover_tui.nav.control import (
    YAW_REF_PERIOD_S,
    ControlParams,
    LineDiagnostics,
    LineFollower,
    TurnDiagnostics,
    YawFilter,
    YawState,
)
from rover_tui.nav.executor_legs import ForwardRun, LegStep, TurnRun
from rover_tui.nav.executor_types import (
    CommandResult,
    EventKind,
    ExecutorEvent,
    ExecutorOutput,
    ExecutorParams,
    ExecutorSnapshot,
    FaultKind,
    SensorHealth,
    expected_duration_s,
    stale_sensors,
)
from rover_tui.nav.geometry import angle_diff, wrap_angle
from rover_tui.nav.mission import Leg, LegKind, Plan
from rover_tui.nav.mission import plan_id as plan_id_of
from rover_tui.nav.types import STOP, Estimate, OperatorCommand, RunState, WheelCommand

# The state machine, and its inputs and outputs (moved to ``executor_types``, importable here).
__all__ = [
    "CommandResult",
    "EventKind",
    "ExecutorEvent",
    "ExecutorOutput",
    "ExecutorParams",
    "ExecutorSnapshot",
    "FaultKind",
    "MissionExecutor",
    "SensorHealth",
]

# The yaw filter's gains are tuned for 50 Hz samples (control.YAW_REF_PERIOD_S); a 100 Hz
# IMU's samples in between are skipped. Feeding all of them with rescaled gains was tried:
# with worn motors (sim-configs/motor-mismatch.yaml, zigzag and square-1m, seeds 0-5, 10 Hz
# control) turns then hunted around the target and timed out in 6 of 12 runs, against 0 of
# 12 with the samples spaced like this. The tolerance absorbs timestamp jitter.
_YAW_MIN_SPACING_S = YAW_REF_PERIOD_S - 0.002
_MIN_WAKE_S = 0.001  # the soonest next update an executor asks for (s)
_RESETTABLE = (RunState.ESTOPPED, RunState.FAULT, RunState.ABORTED, RunState.COMPLETED)
_LOADABLE = (RunState.IDLE, RunState.LOADED, RunState.COMPLETED, RunState.ABORTED, RunState.FAULT)


class MissionExecutor:
    """The mission state machine. One instance per rover; not thread-safe by design (the
    runner's loop owns it)."""

    def __init__(
        self, params: ExecutorParams | None = None, control: ControlParams | None = None
    ) -> None:
        self.params = params if params is not None else ExecutorParams()
        self.control = control if control is not None else ControlParams()
        self._state = RunState.IDLE
        self._plan: Plan | None = None
        self._plan_id: int | None = None
        self._yaw = YawFilter(self.control)
        self._estimate: Estimate | None = None
        self._health = SensorHealth()
        self._offset_rad: float | None = None
        self._last_t_s: float | None = None
        self._last_motion_t_s: float | None = None  # last non-STOP command: standstill
        self._last_cmd = STOP
        self._fault: FaultKind | None = None
        self._fault_reason: str | None = None
        self._wake_s = math.inf
        self._clear_run()

    # -- state ----------------------------------------------------------------------------
    @property
    def state(self) -> RunState:
        return self._state

    @property
    def plan(self) -> Plan | None:
        return self._plan

    @property
    def plan_id(self) -> int | None:
        return self._plan_id

    def _clear_run(self) -> None:
        self._leg_index: int | None = None
        self._leg_started_t_s = 0.0
        self._paused_total_s = 0.0
        self._paused_at_t_s: float | None = None
        self._follower = LineFollower(self.control)  # the run's: its trim carries over
        self._leg_run: ForwardRun | TurnRun | None = None  # the current leg's, if it moves
        self._timeouts: dict[int, float] = {}  # timeout_s per leg of the plan, by id
        self._last_cmd = STOP

    def _leg(self) -> Leg | None:
        if self._plan is None or self._leg_index is None or self._leg_index >= len(self._plan.legs):
            return None
        return self._plan.legs[self._leg_index]

    def _event(
        self,
        t_s: float,
        kind: EventKind,
        message: str,
        *,
        along_track_error_m: float | None = None,
        cross_track_error_m: float | None = None,
        heading_error_rad: float | None = None,
        fault: FaultKind | None = None,
    ) -> ExecutorEvent:
        leg = self._leg()
        return ExecutorEvent(
            t_s,
            kind,
            message,
            leg.step_index if leg is not None else None,
            self._leg_index if leg is not None else None,
            along_track_error_m,
            cross_track_error_m,
            heading_error_rad,
            fault,
        )

    # -- operator side --------------------------------------------------------------------
    def load(self, plan: Plan, plan_id: int, t_s: float) -> CommandResult:
        """Load a verified plan. Refused while RUNNING, PAUSED or ESTOPPED, for an empty
        plan, or when ``plan_id`` is not the CRC-32 of the plan's mission bytes."""
        if self._state not in _LOADABLE:
            why = "reset the e-stop first" if self._state is RunState.ESTOPPED else "abort it first"
            return self._refuse(f"cannot load while {self._state.name}: {why}")
        if not plan.legs:
            return self._refuse("the plan has no legs")
        expected = plan_id_of(plan.mission)
        if plan_id != expected:
            return self._refuse(
                f"plan id 0x{plan_id:08x} does not match the plan (0x{expected:08x})"
            )
        self._plan, self._plan_id = plan, plan_id
        self._timeouts.clear()  # ids of legs the executor no longer holds may be reused
        self._clear_run()
        self._fault = self._fault_reason = None
        self._state = RunState.LOADED
        name = plan.mission.name
        event = self._event(
            t_s,
            EventKind.LOADED,
            f"loaded {name!r}: {len(plan.mission.steps)} steps, "
            f"{len(plan.legs)} legs, plan 0x{plan_id:08x}",
        )
        return CommandResult(True, "loaded", self._state, (event,))

    def _refuse(self, reason: str) -> CommandResult:
        return CommandResult(False, reason, self._state)

    def command(
        self, cmd: OperatorCommand, t_s: float, plan_id: int | None = None
    ) -> CommandResult:
        """Apply an operator command; ``plan_id`` is required for START."""
        if cmd is OperatorCommand.ESTOP:
            if self._state is RunState.ESTOPPED:
                return CommandResult(True, "already e-stopped", self._state)
            was = self._state
            self._state = RunState.ESTOPPED
            event = self._event(t_s, EventKind.ESTOPPED, f"emergency stop (was {was.name})")
            self._last_cmd = STOP
            return CommandResult(True, "e-stopped", self._state, (event,))
        if cmd is OperatorCommand.START:
            return self._start(t_s, plan_id)
        if cmd is OperatorCommand.PAUSE:
            if self._state is not RunState.RUNNING:
                return self._refuse(f"cannot pause while {self._state.name}: nothing is running")
            self._state = RunState.PAUSED
            self._paused_at_t_s = t_s
            self._last_cmd = STOP
            return CommandResult(
                True, "paused", self._state, (self._event(t_s, EventKind.PAUSED, "paused"),)
            )
        if cmd is OperatorCommand.RESUME:
            if self._state is not RunState.PAUSED:
                return self._refuse(f"cannot resume while {self._state.name}: not paused")
            if self._paused_at_t_s is not None:
                paused = max(0.0, t_s - self._paused_at_t_s)
                self._paused_total_s += paused
                if isinstance(self._leg_run, ForwardRun):
                    self._leg_run.paused(paused)
            self._paused_at_t_s = None
            self._state = RunState.RUNNING
            return CommandResult(
                True,
                "resumed",
                self._state,
                (self._event(t_s, EventKind.RESUMED, "resumed towards the same target"),),
            )
        if cmd is OperatorCommand.ABORT:
            if self._state not in (RunState.RUNNING, RunState.PAUSED):
                return self._refuse(f"cannot abort while {self._state.name}: nothing is running")
            self._state = RunState.ABORTED
            self._last_cmd = STOP
            return CommandResult(
                True, "aborted", self._state, (self._event(t_s, EventKind.ABORTED, "aborted"),)
            )
        if cmd is OperatorCommand.RESET:
            if self._state not in _RESETTABLE:
                return self._refuse(
                    f"cannot reset while {self._state.name}: only after e-stop, fault, "
                    "abort or completion"
                )
            cleared: RunState = self._state
            self._state = RunState.LOADED if self._plan is not None else RunState.IDLE
            self._clear_run()
            self._fault = self._fault_reason = None
            event = self._event(
                t_s, EventKind.RESET, f"reset from {cleared.name} to {self._state.name}"
            )
            return CommandResult(True, f"reset to {self._state.name}", self._state, (event,))
        return self._refuse(f"unknown command {cmd!r}")

    def _start(self, t_s: float, plan_id_: int | None) -> CommandResult:
        if self._state is not RunState.LOADED or self._plan is None:
            return self._refuse(
                f"cannot start while {self._state.name}: load a plan (or reset) first"
            )
        if plan_id_ is None:
            return self._refuse("START needs the id of the plan the operator saw")
        if plan_id_ != self._plan_id:
            return self._refuse(
                f"plan id 0x{plan_id_:08x} is not the loaded plan 0x{self._plan_id or 0:08x}"
            )
        stale = self._stale_sensors(t_s, need_position=True, need_imu=True)
        if stale is not None:
            return self._refuse(f"cannot start: {stale[1]}")
        est = self._estimate
        yaw = self._yaw.state
        assert est is not None and yaw is not None  # _stale_sensors checked both
        start = self._plan.start
        off_m = math.hypot(est.x_m - start.x_m, est.y_m - start.y_m)
        if off_m > self.params.start_tolerance_m:
            return self._refuse(
                f"cannot start: the rover is {off_m * 100:.0f} cm from the plan's start "
                f"({start.x_m * 100:.0f}, {start.y_m * 100:.0f}) cm; limit "
                f"{self.params.start_tolerance_m * 100:.0f} cm"
            )
        if est.yaw_offset_rad is not None:
            self._offset_rad = est.yaw_offset_rad
        elif est.heading_rad is not None:
            self._offset_rad = angle_diff(est.heading_rad, yaw.yaw_wrapped_rad)
        else:
            self._offset_rad = angle_diff(start.heading_rad, yaw.yaw_wrapped_rad)
        self._clear_run()
        self._state = RunState.RUNNING
        events = [self._event(t_s, EventKind.STARTED, f"started {self._plan.mission.name!r}")]
        events.extend(self._begin_leg(0, t_s))
        return CommandResult(True, "started", self._state, tuple(events))

    # -- control cycle --------------------------------------------------------------------
    def update(
        self, t_s: float, estimate: Estimate | None, imu_yaw_rad: float | None, health: SensorHealth
    ) -> ExecutorOutput:
        """One control cycle. ``estimate``/``imu_yaw_rad`` may be None when nothing new
        arrived: the last ones are kept, and ``health`` decides whether they are stale."""
        dt = (
            0.0
            if self._last_t_s is None
            else min(self.params.max_dt_s, max(0.0, t_s - self._last_t_s))
        )
        self._last_t_s = t_s
        if imu_yaw_rad is not None:
            self.on_imu(t_s, imu_yaw_rad)
        if estimate is not None and math.isfinite(estimate.x_m) and math.isfinite(estimate.y_m):
            self._estimate = estimate
            offset = estimate.yaw_offset_rad
            if self._state is RunState.RUNNING and offset is not None and math.isfinite(offset):
                # Keep the offset continuous: a filter that wraps it from +pi to -pi must
                # not make the site heading (and a turn's remaining angle) jump by 2 pi.
                current = self._offset_rad if self._offset_rad is not None else offset
                self._offset_rad = current + angle_diff(offset, current)
        self._health = health
        events: list[ExecutorEvent] = []
        command = STOP
        if self._state is RunState.RUNNING:
            command = self._run(t_s, dt, events)
        self._last_cmd = command
        if not command.is_stop:
            self._last_motion_t_s = t_s
        self._wake_s = self._plan_wake(t_s)
        return self._output(t_s, command, events)

    def on_imu(self, t_s: float, yaw_rad: float) -> None:
        """One IMU yaw sample (its measurement time), for the yaw filter. The runner feeds
        every sample as it is read, so the filter runs on the IMU's clock whatever the
        control rate; ``update``'s ``imu_yaw_rad`` is the same for callers that have only
        the latest sample."""
        if not math.isfinite(yaw_rad):
            return
        st = self._yaw.state
        if st is not None and 0.0 <= t_s - st.t_s < _YAW_MIN_SPACING_S:
            return  # the filter takes samples at its tuned rate (see _YAW_MIN_SPACING_S)
        last = self._last_motion_t_s
        still = last is None or t_s - last >= self.control.standstill_after_s
        self._yaw.update(yaw_rad, t_s, still)

    def next_update_s(self) -> float:
        """When this executor next needs an ``update`` to decide on time (``math.inf``:
        the loop's own control rate is enough). Close to a decision (``fine_horizon_s``
        before a forward leg's stop point or a turn's, and during a nudge) it asks for
        ``fine_period_s``; a settle or a wait asks for its end. So stops and turns are
        decided every 20 ms whatever the control rate, and the loop can run slowly while
        it only cruises (the runner's CPU follows its wake-ups)."""
        return self._wake_s if self._state is RunState.RUNNING else math.inf

    def _plan_wake(self, t_s: float) -> float:
        # Never now or earlier: a deadline computed as start + duration can compare as
        # not yet reached at that very time (rounding), and the loop must move on.
        return max(self._wake_for(t_s), t_s + _MIN_WAKE_S)

    def _wake_for(self, t_s: float) -> float:
        leg = self._leg()
        if leg is None:  # (not running: next_update_s says inf whatever this gives)
            return math.inf
        if self._leg_run is not None:
            return self._leg_run.wake_s(t_s)
        return self._leg_started_t_s + self._paused_total_s + leg.duration_s  # a wait

    def _output(
        self, t_s: float, command: WheelCommand, events: list[ExecutorEvent]
    ) -> ExecutorOutput:
        leg = self._leg()
        plan = self._plan
        return ExecutorOutput(
            t_s,
            self._state,
            command,
            leg.step_index if leg is not None else None,
            len(plan.mission.steps) if plan is not None else 0,
            self._leg_index if leg is not None else None,
            len(plan.legs) if plan is not None else 0,
            leg,
            leg.end if leg is not None else None,
            self._line_diag(),
            self._turn_diag(),
            tuple(events),
        )

    def snapshot(self) -> ExecutorSnapshot:
        leg = self._leg()
        line, turn = self._line_diag(), self._turn_diag()
        heading_error: float | None = None
        if line is not None:
            heading_error = line.heading_error_rad
        elif turn is not None:
            heading_error = turn.remaining_rad
        plan = self._plan
        return ExecutorSnapshot(
            self._state,
            self._plan_id,
            leg.step_index if leg is not None else None,
            len(plan.mission.steps) if plan is not None else 0,
            self._leg_index if leg is not None else None,
            len(plan.legs) if plan is not None else 0,
            leg.kind if leg is not None else None,
            leg.end if leg is not None else None,
            line.cross_track_m if line is not None else None,
            line.along_remaining_m if line is not None else None,
            heading_error,
            self._fault,
            self._fault_reason,
        )

    # -- internals ------------------------------------------------------------------------
    def _line_diag(self) -> LineDiagnostics | None:
        run = self._leg_run
        return run.diag if isinstance(run, ForwardRun) else None

    def _turn_diag(self) -> TurnDiagnostics | None:
        run = self._leg_run
        return run.diag if isinstance(run, TurnRun) else None

    def _heading(self, yaw: YawState) -> float:
        """Continuous site heading: filtered unwrapped yaw + offset."""
        return yaw.yaw_rad + (self._offset_rad or 0.0)

    def _stale_sensors(
        self, t_s: float, *, need_position: bool, need_imu: bool
    ) -> tuple[FaultKind, str] | None:
        return stale_sensors(
            self._health,
            self._estimate is not None,
            self._yaw.state is not None,
            t_s,
            self.params,
            need_position=need_position,
            need_imu=need_imu,
        )

    def _expected_s(self, leg: Leg) -> float:
        return expected_duration_s(leg, self.control, self.params)

    def timeout_s(self, leg: Leg) -> float:
        """How long ``leg`` may take before it is a STEP_TIMEOUT fault."""
        return (
            self.params.step_timeout_factor * self._expected_s(leg)
            + self.params.step_timeout_margin_s
        )

    def _elapsed(self, t_s: float) -> float:
        return t_s - self._leg_started_t_s - self._paused_total_s

    def _begin_leg(self, index: int, t_s: float) -> list[ExecutorEvent]:
        assert self._plan is not None
        previous = self._leg()
        self._leg_index = index
        self._leg_started_t_s = t_s
        self._paused_total_s = 0.0
        leg = self._plan.legs[index]
        if leg.kind is LegKind.FORWARD:
            self._leg_run = ForwardRun(leg, self._follower, self.params, self.control)
        elif leg.kind is LegKind.TURN:
            self._leg_run = TurnRun(leg, self.params, self.control)
        else:
            self._leg_run = None
        if previous is not None and previous.step_index == leg.step_index:
            return []  # the second leg of a goto: the step has already started
        step = self._plan.mission.steps[leg.step_index]
        return [
            self._event(
                t_s,
                EventKind.STEP_STARTED,
                f"step {leg.step_index + 1} of "
                f"{len(self._plan.mission.steps)}: {type(step).__name__.lower()}",
            )
        ]

    def _fault_now(
        self, t_s: float, kind: FaultKind, reason: str, events: list[ExecutorEvent]
    ) -> WheelCommand:
        leg = self._leg()
        where = f"step {leg.step_index + 1}: " if leg is not None else ""
        self._state = RunState.FAULT
        self._fault, self._fault_reason = kind, where + reason
        events.append(self._event(t_s, EventKind.FAULT, where + reason, fault=kind))
        return STOP

    def _run(self, t_s: float, dt: float, events: list[ExecutorEvent]) -> WheelCommand:
        assert self._plan is not None
        # At most two passes: a finished leg hands over to the next one in the same cycle.
        for _ in range(2):
            leg = self._leg()
            assert leg is not None
            stale = self._stale_sensors(
                t_s,
                need_position=leg.kind is LegKind.FORWARD,
                need_imu=leg.kind is not LegKind.WAIT,
            )
            if stale is not None:
                return self._fault_now(t_s, stale[0], stale[1], events)
            elapsed = self._elapsed(t_s)
            limit = self._timeouts.get(id(leg))  # legs are frozen and live in the plan
            if limit is None:
                limit = self._timeouts[id(leg)] = self.timeout_s(leg)
            if elapsed > limit:
                return self._fault_now(
                    t_s,
                    FaultKind.STEP_TIMEOUT,
                    f"the {leg.kind.value} leg took {elapsed:.1f} s (timeout {limit:.1f} s)",
                    events,
                )
            step = self._step_leg(leg, elapsed, t_s, dt)
            if step.fault is not None:
                return self._fault_now(t_s, step.fault[0], step.fault[1], events)
            if step.overshoot is not None:
                msg, past_m = step.overshoot
                events.append(
                    self._event(t_s, EventKind.OVERSHOOT, msg, along_track_error_m=-past_m)
                )
            if step.done is None:
                return step.command
            done = self._event(
                t_s,
                EventKind.STEP_COMPLETED,
                step.done,
                along_track_error_m=step.along_track_error_m,
                cross_track_error_m=step.cross_track_error_m,
                heading_error_rad=step.heading_error_rad,
            )
            assert self._leg_index is not None
            last = self._leg_index + 1 >= len(self._plan.legs)
            if last or self._plan.legs[self._leg_index + 1].step_index != leg.step_index:
                events.append(done)  # a goto's turn leg does not complete its step
            if last:
                self._state = RunState.COMPLETED
                events.append(
                    self._event(t_s, EventKind.COMPLETED, f"completed {self._plan.mission.name!r}")
                )
                return STOP
            events.extend(self._begin_leg(self._leg_index + 1, t_s))
        return STOP

    def _step_leg(self, leg: Leg, elapsed: float, t_s: float, dt: float) -> LegStep:
        run = self._leg_run
        yaw = self._yaw.state
        if isinstance(run, ForwardRun):
            est = self._estimate
            assert est is not None and yaw is not None  # _stale_sensors checked both
            return run.step(est, wrap_angle(self._heading(yaw)), t_s, self._last_cmd, dt)
        if isinstance(run, TurnRun):
            assert yaw is not None
            return run.step(self._heading(yaw), yaw.rate_rad_s, t_s, self._last_cmd, dt)
        if elapsed >= leg.duration_s:  # a wait
            return LegStep(STOP, f"waited {leg.duration_s:g} s")
        return LegStep(STOP)
