"""A simulated mission that never starts says what the rover's telemetry still lacked."""

from __future__ import annotations

from rover_tui.link.hostlink import TelemetryFlags as F
from rover_tui.rover.selfhost import _not_ready
from rover_tui.sim.config import SimConfig
from tests.rover.helpers import run_mission


def test_one_anchor_in_range_is_named_as_no_valid_position() -> None:
    _run, s = run_mission("straight-3m", sim=SimConfig(seed=1, anchors_in_range=(101,)))
    assert s["status"] != "completed"
    assert s["fault"].endswith("of the upload: the rover still reported no valid position"), s


def test_each_missing_flag_is_named() -> None:
    assert _not_ready(None) == "no telemetry from the rover"
    assert _not_ready(F.RCM_OK) == "the rover still reported no valid position and no IMU yaw"
    assert _not_ready(F.IMU_OK) == \
        "the rover still reported no valid position (the RCM is not ranging)"
    assert _not_ready(F.POSITION_VALID | F.RCM_OK) == "the rover still reported no IMU yaw"
