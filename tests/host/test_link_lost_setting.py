"""The rover's safety.on_link_lost as the host learns it (asked once per rover boot) and
the words the operator is shown with it: the quit warning and the last-known note."""

from __future__ import annotations

import pytest

from rover_tui.host.session import ActionRefused
from rover_tui.host.session_link_lost import LINK_LOST_PARAM, MAX_QUERIES, RETRY_AFTER_S
from rover_tui.host.view import CommandStatus, LinkLostAction, RoverView, quit_warning
from rover_tui.link.transport import LinkState
from rover_tui.nav.mission import parse_mission
from rover_tui.nav.types import RunState
from tests.host.fake_rover import FakeRover, Wire, connected, session

LONG = parse_mission("name: long\nsteps:\n  - forward: 300\n")
FALLBACK = quit_warning(None)


def _codes(view: RoverView) -> list[str]:
    return [e.code for e in view.events]


@pytest.mark.parametrize(("value", "action"), [(1.0, "pause"), (0.0, "continue")])
def test_the_rover_is_asked_once_per_boot_and_its_answer_lands_in_the_view(
        value: float, action: LinkLostAction) -> None:
    w = connected(params={LINK_LOST_PARAM: value})
    v = w.host.view(w.now_s)
    assert v.on_link_lost == action
    assert w.rover.gets == [LINK_LOST_PARAM]
    assert v.last_command is None  # the operator asked nothing: not their last command
    assert _codes(v).count("ON_LINK_LOST") == 1 and "PARAM" not in _codes(v)
    w.run(10.0)  # many heartbeats of the same boot: not asked again
    assert w.rover.gets == [LINK_LOST_PARAM]
    assert w.host.view(w.now_s).on_link_lost == action
    # A replayed log (read-only) sends nothing, so it does not ask either.
    replay = Wire(session(read_only=True), FakeRover(params={LINK_LOST_PARAM: value}))
    replay.run(1.5)
    assert replay.host.endpoint.pending_requests == 0 and replay.rover.gets == []
    assert replay.host.view(replay.now_s).on_link_lost is None


def test_a_rover_reboot_forgets_the_answer_and_asks_the_new_boot() -> None:
    w = connected(params={LINK_LOST_PARAM: 1.0})
    assert w.host.view(w.now_s).on_link_lost == "pause"
    w.rover = FakeRover(boot_id=0xBEEF, params={LINK_LOST_PARAM: 0.0})  # another config
    while w.host.view(w.now_s).link.boot_id != 0xBEEF:
        w.run(0.05)
    assert w.host.view(w.now_s).on_link_lost is None  # asked, not answered yet
    w.run(1.0)
    v = w.host.view(w.now_s)
    assert v.on_link_lost == "continue" and w.rover.gets == [LINK_LOST_PARAM]
    assert v.quit_warning == quit_warning("continue")


def test_an_older_runner_without_the_parameter_leaves_it_unknown() -> None:
    w = connected()  # the fake rover has no such parameter: UNKNOWN_PARAM
    w.run(5.0)
    v = w.host.view(w.now_s)
    assert v.on_link_lost is None and w.rover.gets == [LINK_LOST_PARAM]
    assert v.last_command is None and "ON_LINK_LOST" not in _codes(v)
    assert v.quit_warning == FALLBACK


def test_no_answer_leaves_it_unknown_and_is_not_the_operators_failure() -> None:
    w = connected(answer_gets=False)
    assert w.rover.gets[:1] == [LINK_LOST_PARAM]
    w.run(12.0)  # past the request timeout (5 s) and its retries
    v = w.host.view(w.now_s)
    assert w.host.endpoint.pending_requests == 0
    assert v.on_link_lost is None and v.last_command is None
    assert not any(code.endswith(".FAIL") for code in _codes(v))
    assert v.quit_warning == FALLBACK
    # Asked again RETRY_AFTER_S after each unanswered query, MAX_QUERIES in all per boot.
    w.run(MAX_QUERIES * (RETRY_AFTER_S + 12.0))
    asked = len(w.rover.gets)
    queries = {rid for rid, name in w.rover.get_requests if name == LINK_LOST_PARAM}
    assert len(queries) == MAX_QUERIES
    w.run(2 * RETRY_AFTER_S)
    assert len(w.rover.gets) == asked  # then left unknown for this boot
    v = w.host.view(w.now_s)
    assert v.on_link_lost is None and v.last_command is None
    assert not any(code.endswith(".FAIL") for code in _codes(v))


def test_a_query_lost_on_the_radio_is_asked_again_and_answered() -> None:
    w = connected(answer_gets=False, params={LINK_LOST_PARAM: 1.0})
    w.run(12.0)  # the first query and its retransmissions go unanswered
    assert w.host.view(w.now_s).on_link_lost is None
    w.rover.answer_gets = True  # the radio clears up
    w.run(RETRY_AFTER_S + 1.5)
    v = w.host.view(w.now_s)
    assert v.on_link_lost == "pause" and v.quit_warning == quit_warning("pause")
    assert v.last_command is None and _codes(v).count("ON_LINK_LOST") == 1
    asked = len(w.rover.gets)
    w.run(3 * RETRY_AFTER_S)
    assert len(w.rover.gets) == asked  # answered: not asked again


def test_a_successful_set_from_this_session_updates_it() -> None:
    w = connected(params={LINK_LOST_PARAM: 0.0})
    assert w.host.view(w.now_s).on_link_lost == "continue"
    w.host.set_param(LINK_LOST_PARAM, 1.0, w.now_s)
    w.flush()
    assert w.host.view(w.now_s).on_link_lost == "continue"  # not before the rover acks
    w.run(0.3)
    v = w.host.view(w.now_s)
    assert v.on_link_lost == "pause"
    r = v.last_command  # the operator's own write is shown as usual
    assert r is not None and r.name == LINK_LOST_PARAM and r.status is CommandStatus.ACCEPTED


@pytest.mark.parametrize(("action", "value", "shown"), [
    ("link_lost_pause", 1.0, "pause"), ("link_lost_continue", 0.0, "continue")])
def test_the_operator_sets_it_by_action(action: str, value: float,
                                        shown: LinkLostAction) -> None:
    w = connected(params={LINK_LOST_PARAM: 1.0 - value})
    w.host.perform(action, w.now_s)
    w.run(0.3)
    v = w.host.view(w.now_s)
    assert w.rover.params[LINK_LOST_PARAM] == value and v.on_link_lost == shown
    assert v.quit_warning == quit_warning(shown)
    r = v.last_command
    assert r is not None and r.name == LINK_LOST_PARAM and r.status is CommandStatus.ACCEPTED
    replay = session(read_only=True)
    with pytest.raises(ActionRefused, match="replayed log"):
        replay.perform(action, 0.0)


def test_quit_warning_names_the_known_behaviour_else_both() -> None:
    cont, pause = quit_warning("continue"), quit_warning("pause")
    assert "safety.on_link_lost is continue" in cont and "keeps driving" in cont
    assert "pause" not in cont.replace("Pause (p)", "")
    assert "safety.on_link_lost is pause" in pause and "pauses a running mission" in pause
    assert "continue" not in pause
    assert "continue" in FALLBACK and "or pause" in FALLBACK and "is continue" not in FALLBACK
    for text in (cont, pause, FALLBACK):
        assert text.endswith("Pause (p), abort (a) or e-stop (f12) it first to be safe.")


def _lost_while(state: RunState, value: float | None) -> RoverView:
    """The view 3.2 s after the port was lost with the mission ``state``; ``value``: the
    rover's safety.link_lost_pause (None: an older runner without it)."""
    w = connected(params={} if value is None else {LINK_LOST_PARAM: value})
    w.host.upload(LONG, w.now_s)
    w.run(1.0)
    w.host.start(w.now_s)
    w.run(0.5)
    if state is RunState.PAUSED:
        w.host.pause(w.now_s)
        w.run(0.5)
    w.host.transport_changed(LinkState.LOST, "read failed: EOF", w.now_s)
    w.down = w.up = False
    w.run(3.2)
    v = w.host.view(w.now_s)
    assert v.stale and v.state is state
    return v


@pytest.mark.parametrize(("value", "line"), [
    (0.0, "rover drives on (on_link_lost: continue)"),
    (1.0, "rover pauses (on_link_lost: pause)"),
])
def test_the_last_known_note_says_what_a_running_rover_does(value: float, line: str) -> None:
    v = _lost_while(RunState.RUNNING, value)
    age = f"{v.data_age_s:.1f} s ago"
    assert v.stale_note.splitlines() == [f"LAST KNOWN {age} · link lost", line]
    assert all(len(part) <= 40 for part in v.stale_note.splitlines())  # the 42-column panel
    paused = _lost_while(RunState.PAUSED, value)
    assert "\n" not in paused.stale_note  # a paused mission waits whatever the setting
    unknown = _lost_while(RunState.RUNNING, None)
    assert unknown.stale_note == f"LAST KNOWN {unknown.data_age_s:.1f} s ago · link lost"
