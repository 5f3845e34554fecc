"""Deterministic Live-screen data: a scripted rover on a virtual clock, stopped at a fixed
time in a chosen situation (no wall clock, no randomness)."""

from __future__ import annotations

from pathlib import Path

from rover_tui.host.session_link_lost import LINK_LOST_PARAM
from rover_tui.host.view import RoverView
from rover_tui.link.transport import LinkState
from rover_tui.nav.mission import load_mission
from tests.host.fake_rover import FakeRover, Wire, session

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
SCENARIOS = ("running", "saturated", "link_lost", "link_lost_continue", "estopped", "fault",
             "paused", "idle")
"""``saturated``: running, with the LED flags the simulated P410 reports on a small site
(LOS and SATURATED within 4.9 m, NLOS on anchor 106): the longest words the table shows.
``link_lost_continue``: ``link_lost`` from a rover that told us its safety.on_link_lost
(continue), so the last-known note has its second line (what the rover does meanwhile)."""


def wire_in(scenario: str) -> Wire:
    rover = FakeRover(speed_m_s=0.1, saturation_range_m=4.9 if scenario == "saturated" else 0.0,
                      params={LINK_LOST_PARAM: 0.0} if scenario == "link_lost_continue" else {})
    w = Wire(session(url="socket://127.0.0.1:54321"), rover)
    w.host.transport_changed(LinkState.OPEN, "socket://127.0.0.1:54321", 0.0)
    w.run(1.5)
    if scenario == "idle":
        return w
    w.host.upload(load_mission(MISSIONS / "square-1m.yaml"), w.now_s)
    w.run(1.0)
    w.host.start(w.now_s)
    w.flush()
    w.run(14.0)
    if scenario in ("link_lost", "link_lost_continue"):
        w.host.transport_changed(LinkState.LOST, "read failed: end of stream; retry in 0.4 s",
                                 w.now_s)
        w.down = w.up = False
        w.run(4.5)
    elif scenario == "estopped":
        w.host.estop(w.now_s)
        w.flush()
        w.run(1.0)
    elif scenario == "fault":
        w.rover.fault("position lost: no valid fix for 2.0 s", w.now_s)
        w.run(1.0)
    elif scenario == "paused":
        w.host.pause(w.now_s)
        w.flush()
        w.run(1.0)
    return w


def view_in(scenario: str) -> RoverView:
    w = wire_in(scenario)
    return w.host.view(w.now_s)
