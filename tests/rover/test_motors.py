"""Motor drivers: sysfs PWM/GPIO on a fake tree (read back by the simulator's mirror), the
watchdog on hardware (thread) and in simulation (virtual clock)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rover_tui.errors import DeviceError
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import STOP, Pose2D, WheelCommand
from rover_tui.rover.config import DEFAULT_MOTOR_CHANNELS, MotorsConfig, RoverConfig
from rover_tui.rover.motors import NullMotors, SimDriver, SysfsMotors, motor_pcts, motors_off
from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.config import SimConfig
from rover_tui.sim.sysfs import DEFAULT_CHANNELS, make_fake_sysfs, read_motor_pct
from rover_tui.sim.world import SimWorld
from tests.rover.helpers import run_mission


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def read(root: Path, i: int, name: str) -> str:
    ch = DEFAULT_MOTOR_CHANNELS[i]
    if name in ("direction", "value"):
        return (root / f"sys/class/gpio/gpio{ch.dir_gpio}" / name).read_text().strip()
    return (root / f"sys/class/pwm/pwmchip{ch.pwm_chip}/pwm{ch.pwm_index}" / name
            ).read_text().strip()


def driver(tmp_path: Path, clock: FakeClock, **kw: object) -> SysfsMotors:
    make_fake_sysfs(tmp_path)
    cfg = MotorsConfig(sysfs_root=tmp_path, period_ns=50_000, **kw)  # type: ignore[arg-type]
    return SysfsMotors(cfg, 0.2, clock=clock, start_watchdog=False)


def test_setup_and_duty_cycles_per_side(tmp_path: Path) -> None:
    clock = FakeClock()
    m = driver(tmp_path, clock)
    for i in range(4):
        assert read(tmp_path, i, "period") == "50000"
        assert read(tmp_path, i, "enable") == "1" and read(tmp_path, i, "duty_cycle") == "0"
        assert read(tmp_path, i, "direction") == "out" and read(tmp_path, i, "value") == "1"
        assert read(tmp_path, i, "polarity") == "normal"
    m.set(WheelCommand(70.0, 50.0))
    # motor1/3 right, motor2/4 left (thesis 3.3)
    assert [read(tmp_path, i, "duty_cycle") for i in range(4)] == ["25000", "35000",
                                                                   "25000", "35000"]
    m.set(WheelCommand(-60.0, 40.0))  # turning in place: left backwards
    assert [read(tmp_path, i, "value") for i in range(4)] == ["1", "0", "1", "0"]
    assert read(tmp_path, 1, "duty_cycle") == "30000"
    # What the simulator's mirror reads back is what was commanded.
    pcts = [read_motor_pct(tmp_path, ch)[0] for ch in DEFAULT_CHANNELS]
    assert pcts == pytest.approx(list(motor_pcts(WheelCommand(-60.0, 40.0))))
    m.close()
    assert all(read(tmp_path, i, "enable") == "0" for i in range(4))
    assert all(read(tmp_path, i, "duty_cycle") == "0" for i in range(4))


def test_inverted_motor_and_missing_channel(tmp_path: Path) -> None:
    chans = list(DEFAULT_MOTOR_CHANNELS)
    chans[2] = dataclasses.replace(chans[2], invert=True)
    m = driver(tmp_path, FakeClock(), channels=tuple(chans))
    assert read(tmp_path, 2, "value") == "0"  # forward on a motor mounted the other way
    m.set(WheelCommand(50.0, -50.0))  # left forward, right backwards
    assert [read(tmp_path, i, "value") for i in range(4)] == ["0", "1", "1", "1"]
    m.close()
    bad = tuple(dataclasses.replace(c, pwm_chip=9) if c.name == "motor1" else c
                for c in DEFAULT_MOTOR_CHANNELS)
    with pytest.raises(DeviceError, match="motor1"):
        SysfsMotors(MotorsConfig(sysfs_root=tmp_path, channels=bad), start_watchdog=False)


def test_watchdog_cuts_the_motors_and_the_next_update_restores_them(tmp_path: Path) -> None:
    clock = FakeClock()
    m = driver(tmp_path, clock)
    m.set(WheelCommand(70.0, 50.0))
    clock.t += 0.15
    assert not m.check_watchdog()
    clock.t += 0.1  # 0.25 s without an update
    assert m.check_watchdog() and m.tripped and m.trips == 1
    assert all(read(tmp_path, i, "duty_cycle") == "0" for i in range(4))
    assert all(read(tmp_path, i, "enable") == "0" for i in range(4))
    clock.t += 1.0
    assert m.check_watchdog() and m.trips == 1  # tripped once, stays off
    m.set(WheelCommand(70.0, 50.0))  # the loop is back
    assert not m.tripped and read(tmp_path, 1, "enable") == "1"
    assert read(tmp_path, 1, "duty_cycle") == "35000"
    m.close()


def test_watchdog_thread_runs_on_its_own(tmp_path: Path) -> None:
    make_fake_sysfs(tmp_path)
    clock = FakeClock()
    m = SysfsMotors(MotorsConfig(sysfs_root=tmp_path), 0.2, clock=clock, check_period_s=0.001)
    assert m.watchdog_running
    m.set(WheelCommand(70.0, 50.0))
    clock.t += 1.0  # the main loop "hangs": only the thread can notice
    assert m.trip_event.wait(5.0)  # within ~watchdog_s of real time
    m.close()
    assert m.trips == 1 and not m.watchdog_running
    assert read(tmp_path, 0, "duty_cycle") == "0"


def test_sim_and_null_drivers_apply_the_same_rule() -> None:
    clock = VirtualClock(0.0)
    world = SimWorld(DEFAULT_SITE, SimConfig(), Pose2D(0.0, 1.0, 0.0), clock)

    class Motors:
        def __init__(self) -> None:
            self.cmds: list[WheelCommand] = []

        def set(self, cmd: WheelCommand) -> None:
            self.cmds.append(cmd)
            world.set_wheels(cmd)

    sim = Motors()
    d = SimDriver(sim, 0.2)
    d.set(WheelCommand(70.0, 50.0), 0.0)
    assert not d.check_watchdog(0.2)
    assert d.check_watchdog(0.21) and sim.cmds[-1] == STOP
    d.set(WheelCommand(70.0, 50.0), 0.3)
    assert not d.tripped and sim.cmds[-1] == WheelCommand(70.0, 50.0)
    n = NullMotors(0.2)
    n.set(WheelCommand(10.0, 10.0), 0.0)
    assert n.check_watchdog(0.5) and n.last_command == STOP


def test_a_stalled_control_loop_trips_the_simulated_watchdog() -> None:
    # A 2 Hz "control loop" leaves 0.5 s between motor updates: the rule cuts the motors
    # 0.2 s after each one, on the virtual clock, and the operator is told. (The streams
    # slower still: faster than the control rate they would get ticks of their own.)
    slow_link = dataclasses.replace(RoverConfig().link, telemetry_hz=1.0, ranges_hz=1.0)
    rover = dataclasses.replace(RoverConfig(), control_hz=2.0, link=slow_link)
    run, _s = run_mission("straight-3m", 1, rover=rover, until_s=20.0)
    assert run.loop.watchdog_trips > 5
    assert run.client is not None
    assert "MOTOR.WDOG" in {e.log.code for e in run.client.events}


def test_motors_off_stops_channels_a_dead_runner_left_driving(tmp_path: Path) -> None:
    """What ExecStopPost runs after a SIGKILL: the driver object is gone, the PWM is not."""
    m = driver(tmp_path, FakeClock())
    m.set(WheelCommand(70.0, 50.0))  # then the process dies: no close()
    assert [read(tmp_path, i, "enable") for i in range(4)] == ["1"] * 4
    cfg = MotorsConfig(sysfs_root=tmp_path, period_ns=50_000)
    lines = motors_off(cfg)
    assert [read(tmp_path, i, "duty_cycle") for i in range(4)] == ["0"] * 4
    assert [read(tmp_path, i, "enable") for i in range(4)] == ["0"] * 4
    assert len(lines) == 4 and lines[0].startswith("motor1: ") and "disabled" in lines[0]
    # A channel that was never exported drives nothing: reported, not an error.
    other = tmp_path / "other"
    other.mkdir()
    lines = motors_off(dataclasses.replace(cfg, sysfs_root=other))
    assert all("not exported" in ln for ln in lines)
    assert motors_off(dataclasses.replace(cfg, driver="none")) == [
        "motors.driver is none: nothing to turn off"]


def test_motors_off_names_a_channel_it_cannot_write(tmp_path: Path) -> None:
    m = driver(tmp_path, FakeClock())
    m.set(WheelCommand(70.0, 50.0))
    ch = DEFAULT_MOTOR_CHANNELS[2]
    enable = tmp_path / f"sys/class/pwm/pwmchip{ch.pwm_chip}/pwm{ch.pwm_index}/enable"
    enable.unlink()
    enable.mkdir()  # cannot be written
    with pytest.raises(DeviceError, match=f"{ch.name}: cannot write '0' to {enable}"):
        motors_off(MotorsConfig(sysfs_root=tmp_path, period_ns=50_000))
    # ... after turning the others off
    assert [read(tmp_path, i, "enable") for i in (0, 1, 3)] == ["0"] * 3


def test_a_write_the_user_may_not_make_points_at_the_group(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno
    import os as os_module

    real_open = os_module.open

    def denied(path: object, flags: int, *a: object) -> int:
        if str(path).endswith("/export") or str(path).endswith("/enable"):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, flags, *a)  # type: ignore[arg-type]

    make_fake_sysfs(tmp_path)
    monkeypatch.setattr("rover_tui.rover.motors.os.open", denied)
    with pytest.raises(DeviceError, match=r"Permission denied \(is this user in the gpio/pwm "
                                          r"group\? deploy/README.md step 2\)"):
        SysfsMotors(MotorsConfig(sysfs_root=tmp_path), 0.2, start_watchdog=False)
