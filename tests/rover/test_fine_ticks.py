"""The loop ticks when the executor asks (its 20 ms ticks near a stop, a turn's end or a
nudge), whatever else asks for ticks too: a telemetry stream set faster than the control
rate adds ticks, it must never put the executor's off."""

from __future__ import annotations

import dataclasses
from itertools import pairwise

import pytest

from rover_tui.rover.config import LinkConfig, RoverConfig
from rover_tui.rover.simrun import SimRun
from tests.rover.helpers import run_mission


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
