"""--autostart: upload, then START once, against the scripted rover."""

from __future__ import annotations

from rover_tui.host.autostart import AutoStart, AutoStartPhase
from rover_tui.nav.mission import parse_mission
from rover_tui.nav.types import RunState
from tests.host.fake_rover import FakeRover, Wire, session

MISSION = parse_mission("name: auto\nsteps:\n  - forward: 20\n")


def drive(w: Wire, auto: AutoStart, seconds: float) -> None:
    end = w.now_s + seconds
    while w.now_s < end - 1e-9:
        w.run(0.05)
        auto.step(w.host, w.now_s)
        w.flush()


def test_waits_for_the_rover_then_uploads_and_starts() -> None:
    w = Wire(session(), FakeRover())
    auto = AutoStart(MISSION)
    auto.step(w.host, 0.0)
    assert auto.phase is AutoStartPhase.WAITING and not auto.done
    drive(w, auto, 3.0)
    assert auto.phase is AutoStartPhase.STARTED and auto.text == "started"
    assert w.rover.state in (RunState.RUNNING, RunState.COMPLETED)
    assert auto.done
    auto.step(w.host, w.now_s)  # done: nothing more
    assert w.rover.commands.count(w.rover.commands[0]) == 1


def test_a_refused_upload_ends_it_with_the_reason() -> None:
    w = Wire(session(), FakeRover(refuse_plans="no floor here"))
    auto = AutoStart(MISSION)
    drive(w, auto, 3.0)
    assert auto.phase is AutoStartPhase.FAILED
    assert "no floor here" in auto.text
    assert any(e.code == "AUTOSTART" for e in w.host.view(w.now_s).events)


def test_a_refused_start_ends_it_once_telemetry_confirms() -> None:
    w = Wire(session(), FakeRover(refuse_start="bumper pressed"))
    auto = AutoStart(MISSION)
    drive(w, auto, 1.8)
    assert auto.phase is AutoStartPhase.STARTING  # refused, waiting for telemetry to agree
    drive(w, auto, 3.0)
    assert auto.phase is AutoStartPhase.FAILED
    assert auto.text == "START refused: REFUSED: bumper pressed"


def test_not_ready_rover_keeps_waiting() -> None:
    w = Wire(session(), FakeRover())
    w.down = False
    auto = AutoStart(MISSION)
    drive(w, auto, 2.0)
    assert auto.phase is AutoStartPhase.WAITING
