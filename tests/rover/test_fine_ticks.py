"""The loop ticks when the executor asks (its 20 ms ticks near a stop, a turn's end or a
nudge), whatever else asks for ticks too: a telemetry stream set faster than the control
rate adds ticks, it must never put the executor's off. So the slowest loop the config
allows (5 Hz, docs/runner-cpu.md) still completes the missions, rides out the simulator's
nuisances and stops on a lost device within its own control cycle."""

from __future__ import annotations

import dataclasses
import statistics
import sys
from itertools import pairwise
from pathlib import Path

import pytest

from rover_tui.errors import ConfigError
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.rover.config import LinkConfig, RoverConfig, parse_config
from rover_tui.rover.simrun import SimRun
from rover_tui.sim.config import Fault, SimConfig, load_sim_config
from tests.rover.helpers import ROOT, run_mission

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import missions


@pytest.mark.parametrize("telemetry_hz", [10.0, 20.0, 40.0])
def test_every_tick_the_executor_asks_for_comes_on_time(telemetry_hz: float) -> None:
    rover = dataclasses.replace(RoverConfig(), link=LinkConfig(telemetry_hz=telemetry_hz))
    asked: list[tuple[float, float]] = []  # (tick time, the executor's next wanted time)

    def on_tick(run: SimRun, t: float) -> None:
        asked.append((t, run.core.nav.executor.next_update_s()))

    _run, summary = run_mission("square-1m", 1, rover=rover, on_tick=on_tick)
    assert summary["status"] == "completed"
    late = [(t, wanted, t_next) for (t, wanted), (t_next, _) in pairwise(asked)
            if t_next > wanted + 1e-9]
    fine = sum(1 for t, wanted in asked if wanted - t < 0.05)
    assert fine > 100  # the square's stops and turns asked for many
    assert late == [], f"{len(late)} of {fine} wanted ticks late, first {late[:3]}"


# The lightest loop the config allows with its watchdog, as bench/missions.py --lean runs
# it (docs/runner-cpu.md): the executor's 20 ms ticks still decide stops and turns, so the
# missions complete within the bounds the 10 Hz loop is tested to (a little less precisely:
# half the ranges).
LEAN = missions.lean_rover()


@pytest.mark.parametrize("name", ["square-1m", "zigzag", "goto-and-wait"])
def test_a_5_hz_loop_completes_the_missions(name: str) -> None:
    run, s = run_mission(name, 1, rover=LEAN)
    assert s["status"] == "completed", s
    # test_e2e_missions' bounds for the shipped 10 Hz loop (this seed's lean square: stops
    # up to 1.7 cm, turns within 0.5 deg, against 1.5 cm and 0.9 deg at 10 Hz).
    assert max(s["stop_errors_cm"]) < 3.0 and max(map(abs, s["heading_errors_deg"])) < 3.0, s
    assert s["cross_track_rmse_cm"] < 2.0, s
    assert run.loop.watchdog_trips == 0
    cruising = run.loop.ticks / s["sim_time_s"]
    assert cruising < 10.0  # the loop did slow down (fine ticks included)


def test_a_5_hz_loop_needs_a_longer_watchdog() -> None:
    with pytest.raises(ConfigError, match="between every two control ticks"):
        parse_config("control_hz: 5\n")  # the default 0.2 s: one period
    with pytest.raises(ConfigError, match=r"at least 1\.5 ticks \(0\.3 s\)"):
        parse_config("control_hz: 5\nsafety: {watchdog_s: 0.25}\n")


@pytest.mark.parametrize("config", ["nlos-episode", "dropouts", "motor-mismatch",
                                    "imu-offset"])
def test_a_5_hz_loop_rides_out_the_sim_configs_nuisances(config: str) -> None:
    sim = load_sim_config(ROOT / "sim-configs" / f"{config}.yaml", DEFAULT_SITE)
    _run, s = run_mission("square-1m", sim=sim, rover=LEAN)
    assert s["status"] == "completed", s
    assert statistics.median(s["stop_errors_cm"]) < 3.5, s  # test_e2e_missions' bound


def test_a_5_hz_loop_stops_within_its_control_cycle_when_the_imu_is_unplugged() -> None:
    stopped: list[float] = []

    def on_tick(run: SimRun, t: float) -> None:
        if t >= 12.0 and not stopped and run.rig.motors.last_command.is_stop:
            stopped.append(t)

    sim = SimConfig(faults=(Fault("imu", unplug_at_s=12.0),))  # mid first leg
    _run, s = run_mission("straight-3m", sim=sim, rover=LEAN, on_tick=on_tick)
    assert s["status"] == "fault" and "IMU port lost" in s["fault"], s
    assert stopped and stopped[0] - 12.0 <= 0.2 + 1e-9, stopped
