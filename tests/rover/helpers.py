"""Shared helpers for the runner tests: simulated runs on the virtual clock, a test host.

Everything runs on the simulator's ``VirtualClock`` (no sleeps, no wall clock): a run is a
pure function of its seed and inputs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rover_tui.link.hostlink_session import HostEndpoint, HostEvent
from rover_tui.nav.mission import Mission, load_mission
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.rover.config import RoverConfig
from rover_tui.rover.core import RoverCore
from rover_tui.rover.motors import SimDriver
from rover_tui.rover.simloop import SimLoop
from rover_tui.rover.simrun import SimRun, build, summary
from rover_tui.sim.config import SimConfig
from rover_tui.sim.rig import SimRig

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"
KEY = bytes(range(32))


def mission(name: str) -> Mission:
    return load_mission(MISSIONS / f"{name}.yaml", DEFAULT_SITE)


def run_mission(name: str, seed: int = 0, *, sim: SimConfig | None = None,
                rover: RoverConfig | None = None, log_path: Path | None = None,
                on_tick: Callable[[SimRun, float], None] | None = None,
                until_s: float | None = None) -> tuple[SimRun, dict[str, Any]]:
    """Run a mission with the in-process operator; returns the run and its summary."""
    sim_cfg = sim if sim is not None else SimConfig(seed=seed)
    if sim is not None and seed:
        sim_cfg = dataclasses.replace(sim, seed=seed)
    run = build(DEFAULT_SITE, sim_cfg, rover or RoverConfig(), mission=mission(name),
                key=KEY, log_path=log_path)
    if on_tick is not None:
        run.loop.on_tick = lambda t: on_tick(run, t)
    run.loop.run(run.limit_s if until_s is None else until_s)
    return run, summary(run, wall_s=0.0, cpu_s=0.0)


class TestHost:
    """A ``HostEndpoint`` wired to a served ``RoverCore`` by the ``SimLoop``'s host port."""

    def __init__(self, key: bytes = KEY) -> None:
        self.endpoint = HostEndpoint(key, host_id=7, counter_offset=2048)
        self.events: list[HostEvent] = []
        self._to_rover = bytearray()
        self.clock: Any = None  # the rig's VirtualClock, set by served_rover

    @property
    def now_s(self) -> float:
        return float(self.clock.now_s) if self.clock is not None else 0.0

    # the host-port surface the SimLoop uses
    def fileno(self) -> int:
        return -1

    def service(self) -> None:
        return

    def write(self, data: bytes) -> bool:  # rover -> host
        self.events += self.endpoint.receive(data, self.now_s)
        return True

    def read_available(self) -> bytes:  # host -> rover
        self.events += self.endpoint.poll(self.now_s)
        for frame in self.endpoint.outgoing():
            self._to_rover += frame
        out = bytes(self._to_rover)
        self._to_rover.clear()
        return out

    def inject(self, data: bytes) -> None:
        """Raw bytes to the rover (an attacker, line noise)."""
        self._to_rover += data

    def of(self, kind: type) -> list[Any]:
        return [e for e in self.events if isinstance(e, kind)]


def served_rover(sim: SimConfig | None = None, rover: RoverConfig | None = None,
                 ) -> tuple[SimLoop, RoverCore, SimRig, TestHost]:
    """A simulated rover serving its link to a ``TestHost`` (no mission client)."""
    host = TestHost()
    run = build(DEFAULT_SITE, sim or SimConfig(seed=1), rover or RoverConfig(), key=KEY,
                host_port=host)
    host.clock = run.rig.clock
    return run.loop, run.core, run.rig, host


def advance(loop: SimLoop, host: TestHost, until_s: float) -> None:
    """Run the served rover up to ``until_s`` (virtual), the host polled at every step."""
    loop.run(until_s, close=False)


def sim_driver(rig: SimRig) -> SimDriver:
    return SimDriver(rig.motors)
