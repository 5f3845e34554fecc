"""Assembling a simulated run: rig, core, loop, host side; and its JSON summary.

This module owns what ``rover-runner --sim`` builds (and what the tests and
``bench/missions.py`` build the same way): a ``sim.rig.SimRig`` placed at the mission's
start, a ``RoverCore`` with a fresh boot id, a ``SimLoop`` on the rig's virtual clock, and
either a ``MissionClient`` that uploads and starts the mission over the link bytes, or a
server port for an operator TUI. ``summary`` scores a finished run against the truth
(``sim.evaluate``) and reports CPU and wall time.
"""

from __future__ import annotations

import dataclasses
import math
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rover_tui.link.hostlink_auth import new_boot_id
from rover_tui.link.xbee import make_radio_adapter
from rover_tui.nav.executor import EventKind, MissionExecutor
from rover_tui.nav.mission import Mission, Plan, encode_plan, plan_path
from rover_tui.nav.site import Site
from rover_tui.nav.types import Pose2D
from rover_tui.rover.config import RoverConfig, control_params, executor_params
from rover_tui.rover.core import RoverCore
from rover_tui.rover.motors import SimDriver
from rover_tui.rover.runlog import RunLog, utc_now
from rover_tui.rover.selfhost import MissionClient
from rover_tui.rover.simloop import SimLoop
from rover_tui.sim.config import SimConfig
from rover_tui.sim.evaluate import evaluate
from rover_tui.sim.rig import SimRig
from rover_tui.sim.trace import SERVED_TRACE_S


@dataclass(slots=True)
class SimRun:
    rig: SimRig
    core: RoverCore
    loop: SimLoop
    client: MissionClient | None
    plan: Plan | None
    limit_s: float
    key: bytes


def mission_limit_s(plan: Plan, rover: RoverConfig) -> float:
    """A generous bound on a run: every leg's executor timeout, plus time to start."""
    ex = MissionExecutor(executor_params(rover), control_params(rover))
    return sum(ex.timeout_s(leg) for leg in plan.legs) + 120.0


def build(site: Site, sim: SimConfig, rover: RoverConfig, *, mission: Mission | None = None,
          key: bytes | None = None, log_path: str | Path | None = None,
          speed: float | None = None, host_port: Any = None,
          start: Pose2D | None = None) -> SimRun:
    """A run ready for ``loop.run(run.limit_s)``. The rover starts at ``start``, else the
    sim config's explicit start, else the mission's start, else the sim default.

    A mission without a start runs from where the simulated rover stands, as a lab places
    a rover at a known pose: the plan uploaded carries that pose as its start. (On a rover
    just switched on, a start-less plan is refused: it does not know its heading yet.)"""
    plan = plan_path(mission, site=site) if mission is not None and mission.start else None
    if plan is None and mission is not None:
        plan = plan_path(mission, start or sim.start_pose, site=site)
        mission = dataclasses.replace(mission, start=plan.start)
    where = start or sim.start or (plan.start if plan is not None else None) or sim.start_pose
    # A mission run is scored on its whole truth trace; a served rover is never scored
    # (and may serve for days): it keeps the last minute.
    rig = SimRig(sim, site, where, trace_keep_s=None if mission is not None else SERVED_TRACE_S)
    key = key if key is not None else secrets.token_bytes(32)
    log = RunLog(str(log_path).replace("{boot}", "sim")) if log_path else None
    boot = new_boot_id()
    core = RoverCore(rover, site, key, boot_id=boot, start_s=rig.now_s, log=log)
    core.write_header(rig.now_s, utc=utc_now(),
                      sim={"seed": sim.seed, "config": _sim_json(sim)},
                      mission=mission.name if mission is not None else None)
    client = None
    if mission is not None:
        x = rover.xbee
        client = MissionClient(key, encode_plan(mission), start_s=rig.now_s,
                               radio=make_radio_adapter(x.api_mode, x.family, x.dest_addr))
    loop = SimLoop(core, rig, SimDriver(rig.motors, rover.safety.watchdog_s),
                   control_hz=rover.control_hz, client=client, host_port=host_port,
                   speed=speed, truth_hz=rover.log.truth_hz)
    limit = mission_limit_s(plan, rover) if plan is not None else math.inf
    return SimRun(rig, core, loop, client, plan, limit, key)


def _sim_json(sim: SimConfig) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(sim):
        v = getattr(sim, f.name)
        out[f.name] = v if isinstance(v, (int, float, str, type(None))) else repr(v)
    return out


def summary(run: SimRun, *, wall_s: float, cpu_s: float) -> dict[str, Any]:
    """The JSON summary line of a mission run (see ``rover.cli``). A run that ``stop()``
    (SIGINT/SIGTERM) ended before the mission did is ``aborted``, with when in ``fault``."""
    nav = run.core.nav
    client = run.client
    status = client.status if client is not None and client.status else "fault"
    reason = client.reason if client is not None else ""
    if status == "failed":
        status = "fault"
    stopped = run.loop.stopped and (client is None or not client.finished)
    if stopped:
        status = "aborted"
        reason = (f"stopped at {run.rig.now_s:.1f} s of simulated time "
                  f"({run.loop.stop_reason})")
    elif client is not None and not client.finished:
        ran = run.rig.now_s  # the caller may have stopped it before the mission's limit
        limit = "" if ran >= run.limit_s else f" (the mission's limit is {run.limit_s:.0f} s)"
        reason = f"did not finish within {ran:.1f} s of simulated time{limit}"
    steps_done = 0
    faults: list[str] = []
    for kind, message in run.core.executor_history:
        if kind is EventKind.STEP_COMPLETED:
            steps_done += 1
        elif kind is EventKind.FAULT:
            faults.append(message)
    out: dict[str, Any] = {"status": status, "steps_done": steps_done}
    if run.plan is not None:
        out["steps_total"] = len(run.plan.mission.steps)
        scored = evaluate(run.rig.trace, run.plan, nav.leg_end_s[:len(run.plan.legs)]) \
            if len(run.rig.trace) else None
        scores = scored.as_dict() if scored is not None else {}
        out["final_error_cm"] = scores.get("final_error_cm")
        out["stop_errors_cm"] = scores.get("stop_errors_cm", [])
        out["cross_track_rmse_cm"] = scores.get("cross_track_rmse_cm")
        out["heading_errors_deg"] = scores.get("heading_errors_deg", [])
    out["sim_time_s"] = round(run.rig.now_s, 3)
    out["wall_time_s"] = round(wall_s, 3)
    out["cpu_time_s"] = round(cpu_s, 3)
    if stopped:
        out["fault"] = reason  # an executor fault before the stop did not end the run
    elif status != "completed":
        out["fault"] = faults[-1] if faults else (reason or "stopped")
    return out
