"""A mission without a start in ``--sim --mission``: it runs from where the rover stands."""

from __future__ import annotations

import dataclasses
import math

from rover_tui.nav.mission import decode_plan, parse_mission
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import Pose2D
from rover_tui.rover.config import RoverConfig
from rover_tui.rover.simrun import build, summary
from rover_tui.sim.config import SimConfig
from tests.rover.helpers import KEY

STARTLESS = "name: from-here\nsteps:\n  - forward: 30\n  - turn: 90\n  - forward: 20\n"


def test_a_startless_mission_runs_from_the_simulated_rovers_pose() -> None:
    here = Pose2D(0.5, 1.5, 0.0)
    mission = parse_mission(STARTLESS)
    assert mission.start is None
    run = build(DEFAULT_SITE, SimConfig(seed=3, start=here), RoverConfig(), mission=mission,
                key=KEY)
    assert run.client is not None
    uploaded = decode_plan(run.client.plan_bytes)  # what the operator side sends
    assert uploaded.start == here and run.plan is not None and run.plan.start == here
    run.loop.run(run.limit_s)
    s = summary(run, wall_s=0.0, cpu_s=0.0)
    assert s["status"] == "completed" and s["steps_done"] == 3, s
    # 30 cm along +x, a quarter turn left, 20 cm along +y: the truth ends near (0.8, 1.7)
    pose = run.rig.world.pose_at_now()
    assert math.hypot(pose.x_m - 0.8, pose.y_m - 1.7) < 0.03


def test_a_mission_with_a_start_is_uploaded_as_written() -> None:
    mission = dataclasses.replace(parse_mission(STARTLESS), start=Pose2D(-1.0, 2.0, 0.0))
    run = build(DEFAULT_SITE, SimConfig(seed=3), RoverConfig(), mission=mission, key=KEY)
    assert run.client is not None and decode_plan(run.client.plan_bytes).start == mission.start
