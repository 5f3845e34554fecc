"""End to end on the virtual clock: every mission, several seeds, nuisances and faults.

The whole runner (RoverCore, SimLoop, the link) drives the simulator; the in-process
operator uploads and starts each mission over the link bytes. Figures are on the truth.
"""

from __future__ import annotations

import dataclasses
import statistics

import pytest

from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import RunState
from rover_tui.rover.config import FilterConfig, RangingConfig, RoverConfig
from rover_tui.rover.simrun import SimRun
from rover_tui.sim.config import Fault, NlosEpisode, SimConfig, load_sim_config
from tests.rover.helpers import MISSIONS, ROOT, run_mission

NAMES = sorted(p.stem for p in MISSIONS.glob("*.yaml"))
SIM_CONFIGS = ROOT / "sim-configs"
SEEDS = (0, 1, 2)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", NAMES)
def test_every_mission_completes(name: str, seed: int) -> None:
    run, s = run_mission(name, seed)
    assert s["status"] == "completed", s
    assert s["steps_done"] == s["steps_total"]
    assert max(s["stop_errors_cm"], default=0.0) < 3.0, s
    assert all(abs(h) < 3.0 for h in s["heading_errors_deg"]), s
    assert s["cross_track_rmse_cm"] < 2.0, s
    assert run.rig.motors.last_command.is_stop  # motors off at the end


@pytest.mark.parametrize("mission_name", ["square-1m", "zigzag"])
@pytest.mark.parametrize("config", ["nlos-episode", "dropouts", "motor-mismatch",
                                    "imu-offset"])
def test_the_sim_configs_nuisances_do_not_make_the_mission_fail(config: str,
                                                                 mission_name: str) -> None:
    sim = load_sim_config(SIM_CONFIGS / f"{config}.yaml", DEFAULT_SITE)
    _run, s = run_mission(mission_name, sim=sim)
    assert s["status"] == "completed", s
    assert s["steps_done"] == s["steps_total"]
    # nlos-episode also biases anchor 101 by +4 cm for the whole run (not flagged, so not
    # rejected): its stops are 2-4 cm off at a 10 Hz control rate (2-3 at 50 Hz)
    assert statistics.median(s["stop_errors_cm"]) < 3.5, s


def test_the_unplug_sim_config_faults_safely() -> None:
    sim = load_sim_config(SIM_CONFIGS / "unplug-imu.yaml", DEFAULT_SITE)
    run, s = run_mission("square-1m", sim=sim)
    assert s["status"] == "fault" and "IMU" in s["fault"], s
    assert 30.0 <= s["sim_time_s"] < 30.5 and run.rig.motors.last_command.is_stop


@pytest.mark.parametrize("device, fault", [
    ("rcm", "no position: RCM port lost"), ("imu", "no IMU yaw: IMU port lost")])
def test_a_lost_device_port_stops_the_rover_within_a_control_cycle(device: str,
                                                                   fault: str) -> None:
    """Not after the sensor's timeout: the RCM's 1.5 s of dead reckoning, the IMU's 0.25 s."""
    sim = SimConfig(faults=(Fault(device, unplug_at_s=12.0),))  # mid first leg
    stopped: list[float] = []

    def on_tick(run: SimRun, t: float) -> None:
        if t >= 12.0 and not stopped and run.rig.motors.last_command.is_stop:
            stopped.append(t)

    _run, s = run_mission("straight-3m", sim=sim, on_tick=on_tick)
    assert s["status"] == "fault" and fault in s["fault"], s
    assert stopped and stopped[0] - 12.0 <= 0.1 + 1e-9, stopped


@pytest.mark.parametrize("sim", [
    pytest.param(SimConfig(nlos=(NlosEpisode(anchor=106, bias_mm=300.0, from_s=8.0,
                                             to_s=25.0),)), id="nlos-106-300mm"),
    pytest.param(SimConfig(range_dropout=0.25), id="dropouts-25pct"),
    pytest.param(SimConfig(anchors_in_range=(101, 106)), id="anchor-103-off"),
    pytest.param(SimConfig(motor_gain=(1.7, 1.0, 1.7, 1.0)), id="right-motors-21pct-strong"),
    pytest.param(SimConfig(yaw_offset_deg=73.0, yaw_drift_deg_per_min=0.5), id="imu-offset"),
])
def test_nuisances_do_not_make_the_mission_fail(sim: SimConfig) -> None:
    _run, s = run_mission("square-1m", sim=sim)
    assert s["status"] == "completed", s
    # NLOS under the default policy (inflate, not reject) pulls the estimate: a 300 mm
    # bias costs ~10 cm and ~13 deg on the leg it hits (reported to the nav core).
    limit = 15.0 if sim.nlos else 2.5
    assert statistics.median(s["stop_errors_cm"]) < limit, s
    assert all(abs(h) < (15.0 if sim.nlos else 3.0) for h in s["heading_errors_deg"]), s


def test_strict_policy_rides_out_an_nlos_episode_precisely() -> None:
    rover = dataclasses.replace(RoverConfig(), ranging=RangingConfig(policy="strict"))
    sim = SimConfig(nlos=(NlosEpisode(anchor=106, bias_mm=300.0, from_s=8.0, to_s=25.0),))
    _run, s = run_mission("square-1m", sim=sim, rover=rover)
    assert s["status"] == "completed", s
    assert max(s["stop_errors_cm"]) < 2.0 and max(map(abs, s["heading_errors_deg"])) < 2.0, s


def test_thesis_filter_option_runs_a_mission() -> None:
    # The thesis's KF on fixes, fed every PRM reading (the default policy): it completes.
    rover = dataclasses.replace(RoverConfig(), filter=FilterConfig(kind="thesis"),
                                ranging=RangingConfig(policy="default"))
    run, s = run_mission("straight-3m", 1, rover=rover)
    assert run.core.nav.thesis is not None and run.core.nav.ekf is None
    assert s["status"] == "completed", s
    assert s["stop_errors_cm"][0] < 5.0


def test_thesis_filter_with_the_thesis_policy_is_the_faithful_baseline() -> None:
    # FRE readings with a zero error estimate only, averaged six per anchor: fixes come
    # too seldom while driving and the executor stops the rover (position lost) -- the
    # thesis's chain as published, kept as the baseline; the safe stop is what matters.
    rover = dataclasses.replace(RoverConfig(), filter=FilterConfig(kind="thesis"))
    run, s = run_mission("straight-3m", 1, rover=rover)
    assert run.core.settings.policy == "thesis"
    assert run.core.nav.thesis is not None and run.core.nav.thesis.tracker.fixes >= 1
    assert s["status"] in ("completed", "fault"), s
    assert run.rig.motors.last_command.is_stop


@pytest.mark.parametrize("device", ["imu", "rcm"])
def test_unplugged_device_faults_with_motors_off(device: str) -> None:
    sim = SimConfig(seed=5, faults=(Fault(device, unplug_at_s=2.0, replug_at_s=6.0),))
    seen: dict[str, object] = {}

    def watch(run, t: float) -> None:  # type: ignore[no-untyped-def]
        core = run.core
        if "fault_t" not in seen and core.nav.state is RunState.FAULT:
            seen["fault_t"] = t
            seen["reason"] = core.nav.executor.snapshot().fault_reason
            seen["motors"] = run.rig.motors.last_command  # applied by the faulting tick

    run, s = run_mission("straight-3m", sim=sim, on_tick=watch)
    assert s["status"] == "fault", s
    reason = str(seen["reason"])
    assert ("IMU" in reason) if device == "imu" else ("position" in reason), reason
    assert s["fault"] == reason
    fault_t = float(seen["fault_t"])  # type: ignore[arg-type]
    # The executor's limits: IMU silent 0.25 s, no position fix 1.5 s (+ a tick).
    assert 2.0 < fault_t < 2.0 + (0.3 if device == "imu" else 1.55), fault_t
    assert getattr(seen["motors"], "is_stop", False)
    lost = [e for e in run.client.events if e.log.code == f"{device.upper()}.LOST"]
    assert lost and lost[0].now_s < fault_t + 0.1  # the operator heard about the cable


def test_the_mission_waits_for_the_imus_filter_and_then_completes() -> None:
    """The MTi reports its orientation filter not valid for 4 s after power-up: the runner
    uses no yaw meanwhile (the start waits for the IMU), tells the host once each way, and
    the mission then runs as usual."""
    run, s = run_mission("square-1m", sim=SimConfig(imu_filter_settle_s=4.0))
    assert s["status"] == "completed", s
    assert statistics.median(s["stop_errors_cm"]) < 2.5, s
    assert run.core.imu.stats.filter_invalid >= 250  # ~3.5 s at 100 Hz once measuring
    client = run.client
    assert client is not None and client.started_s is not None
    codes = [(ev.now_s, ev.log.code) for ev in client.events
             if ev.log.code.startswith("IMU.FILTER")]
    assert [c for _, c in codes] == ["IMU.FILTER", "IMU.FILTER.OK"], codes
    assert codes[1][0] <= client.started_s  # started only once the yaw was valid
