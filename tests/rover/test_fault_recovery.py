"""A device unplugged mid-mission: fault, motors off, health flags down; on reconnect the
device is brought up again and RESET + START carry on."""

from __future__ import annotations

import pytest

from rover_tui.link.hostlink import TelemetryFlags, plan_id_of
from rover_tui.link.hostlink_session import CommandAcked, EventReceived, TelemetryReceived
from rover_tui.nav.mission import encode_plan
from rover_tui.nav.types import OperatorCommand, RunState
from rover_tui.sim.config import Fault, SimConfig
from tests.rover.helpers import advance, mission, served_rover

PLAN = encode_plan(mission("straight-3m"))
FLAG = {"imu": TelemetryFlags.IMU_OK, "rcm": TelemetryFlags.RCM_OK}


@pytest.mark.parametrize("device", ["imu", "rcm"])
def test_unplug_fault_then_reconnect_reset_start(device: str) -> None:
    sim = SimConfig(seed=6, start=mission("straight-3m").start,
                    faults=(Fault(device, unplug_at_s=2.0, replug_at_s=4.0),))
    loop, core, rig, host = served_rover(sim)
    ep = host.endpoint
    advance(loop, host, 0.5)
    ep.upload(PLAN, loop.now_s)
    advance(loop, host, 1.0)
    pid = plan_id_of(PLAN)
    ep.command(OperatorCommand.START, loop.now_s, plan_id=pid)
    advance(loop, host, 1.9)
    assert core.nav.state is RunState.RUNNING and not rig.motors.last_command.is_stop

    advance(loop, host, 3.9)  # unplugged at 2.0 s
    assert core.nav.state is RunState.FAULT
    assert rig.motors.last_command.is_stop
    last = host.of(TelemetryReceived)[-1].telemetry
    assert last.state is RunState.FAULT and not last.flags & FLAG[device]
    assert not last.flags & TelemetryFlags.MOTORS_ENABLED
    codes = [e.log.code for e in host.of(EventReceived)]
    assert f"{device.upper()}.LOST" in codes and "MISSION.FAULT" in codes

    advance(loop, host, 8.0)  # replugged at 4.0 s: re-opened, configured again
    ready = [e for e in host.of(EventReceived) if e.log.code == f"{device.upper()}.READY"]
    assert len(ready) >= 2 and ready[-1].now_s > 4.0
    assert host.of(TelemetryReceived)[-1].telemetry.flags & FLAG[device]
    assert core.nav.state is RunState.FAULT  # latched until the operator resets

    ep.command(OperatorCommand.RESET, loop.now_s)
    advance(loop, host, 8.5)
    assert core.nav.state is RunState.LOADED
    ep.command(OperatorCommand.START, loop.now_s, plan_id=pid)
    advance(loop, host, 12.0)
    starts = [a for a in host.of(CommandAcked) if a.command is OperatorCommand.START]
    assert starts[-1].accepted, starts[-1]
    assert core.nav.state is RunState.RUNNING and not rig.motors.last_command.is_stop
