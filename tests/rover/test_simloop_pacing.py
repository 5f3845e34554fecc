"""``SimLoop`` paced to the wall clock (``--speed X``): accuracy, and a stop that is heard.

The wall clock and the sleep are injected (a fake that jumps by what is slept), so a factor
of 1e-9 (a 100 ms control tick is three years of wall time) costs no real time.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from rover_tui.nav.mission import parse_mission
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.rover.config import RoverConfig
from rover_tui.rover.simloop import PACE_SLICE_S
from rover_tui.rover.simrun import SimRun, build
from rover_tui.sim.config import SimConfig
from rover_tui.sim.trace import SERVED_TRACE_S
from tests.rover.helpers import KEY, mission


class FakeWall:
    """A wall clock that only moves when slept on; ``on_sleep`` runs after each sleep."""

    def __init__(self) -> None:
        self.now_s = 1000.0
        self.sleeps: list[float] = []
        self.on_sleep: Callable[[], object] = lambda: None

    def clock(self) -> float:
        return self.now_s

    def sleep(self, s: float) -> None:
        assert s > 0
        self.sleeps.append(s)
        self.now_s += s
        self.on_sleep()


def paced_run(speed: float | None, wall: FakeWall | None = None) -> SimRun:
    run = build(DEFAULT_SITE, SimConfig(seed=1), RoverConfig(), mission=mission("straight-3m"),
                key=KEY, speed=speed)
    if wall is not None:
        run.loop.wall_clock, run.loop.sleep_fn = wall.clock, wall.sleep
    return run


def test_a_stop_is_heard_within_a_slice_at_a_tiny_factor() -> None:
    wall = FakeWall()
    run = paced_run(1e-9, wall)

    def signal_after_a_while() -> None:  # what SIGTERM's handler does, mid-wait
        if sum(wall.sleeps) >= 0.25:
            run.loop.stop("signal")

    wall.on_sleep = signal_after_a_while
    run.loop.run(run.limit_s)
    assert max(wall.sleeps) <= PACE_SLICE_S  # it was one sleep of the whole step
    assert sum(wall.sleeps) <= 0.25 + PACE_SLICE_S + 1e-9
    assert run.loop.stopped and run.loop.stop_reason == "signal"
    assert run.rig.motors.last_command.is_stop


def test_pacing_keeps_virtual_time_on_the_wall_clock() -> None:
    wall = FakeWall()
    run = paced_run(0.05, wall)  # a 100 ms tick is 2 s of wall time: 20 slices
    wall0, t0 = wall.now_s, run.rig.now_s
    lag: list[float] = []
    run.loop.on_tick = lambda t: lag.append(wall.now_s - (wall0 + (t - t0) / 0.05))
    run.loop.run(t0 + 2.0)
    assert len(lag) >= 19 and max(wall.sleeps) <= PACE_SLICE_S
    assert all(0.0 <= d < 1e-6 for d in lag)  # each step at its turn, neither early nor late
    assert wall.now_s == pytest.approx(wall0 + 2.0 / 0.05)  # to the end of the run
    assert not run.loop.stopped


def test_a_paced_run_is_the_same_run_as_an_unpaced_one() -> None:
    fast = paced_run(None)
    fast.loop.run(12.0)
    slow = paced_run(0.01, FakeWall())
    slow.loop.run(12.0)
    assert (slow.loop.steps, slow.loop.ticks) == (fast.loop.steps, fast.loop.ticks)
    assert slow.rig.trace.samples == fast.rig.trace.samples
    assert fast.rig.trace.samples[-1].x_m != fast.rig.trace.samples[0].x_m  # it drove
    assert slow.core.wheels == fast.core.wheels


class QuietHostPort:
    """A served host port no client ever writes to (the ``SimLoop``'s host-port surface)."""

    def fileno(self) -> int:
        return 99

    def service(self) -> None:
        return

    def write(self, data: bytes) -> bool:
        return True

    def read_available(self) -> bytes:
        return b""


def test_a_served_rover_hears_a_stop_while_waiting_on_its_host_port() -> None:
    wall = FakeWall()
    timeouts: list[float] = []

    def select_fn(r: list[int], w: list[int], x: list[int], timeout: float) -> tuple[
            list[int], list[int], list[int]]:
        timeouts.append(timeout)
        wall.sleep(timeout)  # nothing arrives: select waits its whole timeout
        return [], [], []

    run = build(DEFAULT_SITE, SimConfig(seed=1), RoverConfig(), key=KEY,
                host_port=QuietHostPort(), speed=1e-9)
    run.loop.wall_clock, run.loop.select_fn = wall.clock, select_fn
    wall.on_sleep = lambda: run.loop.stop() if len(timeouts) >= 3 else None
    run.loop.run()
    assert len(timeouts) == 3 and max(timeouts) <= PACE_SLICE_S
    assert run.loop.stopped and run.loop.stop_reason == "stop requested"


def test_a_host_port_that_fails_select_is_waited_out_not_spun_on() -> None:
    wall = FakeWall()
    selects: list[float] = []

    def select_fn(r: list[int], w: list[int], x: list[int], timeout: float) -> tuple[
            list[int], list[int], list[int]]:
        selects.append(timeout)  # returns at once, as select on a closed descriptor does
        assert len(selects) < 1000, "spinning: the fake wall clock only moves when slept on"
        raise OSError(9, "Bad file descriptor")

    run = build(DEFAULT_SITE, SimConfig(seed=1), RoverConfig(), key=KEY,
                host_port=QuietHostPort(), speed=1.0)
    run.loop.wall_clock, run.loop.select_fn, run.loop.sleep_fn = (
        wall.clock, select_fn, wall.sleep)
    start = wall.clock()
    run.loop.run(1.0)  # one second of virtual time, paced at real time
    assert run.rig.now_s >= 1.0 and wall.clock() - start >= 0.99
    assert len(selects) <= 20  # slices of up to 0.1 s, not a spin until the wall clock moves


def test_a_served_rover_keeps_a_minute_of_truth_and_a_mission_run_all_of_it() -> None:
    served = build(DEFAULT_SITE, SimConfig(seed=1), RoverConfig(), key=KEY,
                   host_port=QuietHostPort())
    assert served.rig.trace.keep_s == SERVED_TRACE_S  # it may serve a TUI for days
    mission = parse_mission("name: m\nstart: {x_cm: 0, y_cm: 100, heading_deg: 90}\n"
                            "steps:\n  - forward: 10\n")
    scored = build(DEFAULT_SITE, SimConfig(seed=1), RoverConfig(), key=KEY, mission=mission)
    assert scored.rig.trace.keep_s is None
