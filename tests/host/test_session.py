"""HostSession against a scripted rover on a virtual clock: the view, actions, alarms."""

from __future__ import annotations

import pytest

from rover_tui.host.session import ActionRefused, HistoryLimits
from rover_tui.host.view import (
    AlarmKind,
    CommandStatus,
    EstopStatus,
    EventSource,
    UploadPhase,
    flag_words,
    led_short,
    led_words,
    state_word,
)
from rover_tui.link.hostlink import LogLevel, RangeVerdict, TelemetryFlags
from rover_tui.link.transport import LinkState
from rover_tui.link.xbee import Rx16Packet, Tx16Request, XbeeDecoder
from rover_tui.link.xbee import encode as xbee_encode
from rover_tui.nav.mission import load_mission, parse_mission, plan_id
from rover_tui.nav.types import RunState
from tests.host.fake_rover import (
    KEY,
    WRONG_KEY,
    FakeRover,
    Wire,
    connected,
    session,
    tamper_chunks,
)

SQUARE = load_mission("missions/square-1m.yaml")
SHORT = parse_mission("name: short\nsteps:\n  - forward: 20\n  - turn: 90\n")


def test_before_any_rover_the_view_is_empty_and_actions_are_refused() -> None:
    s = session()
    v = s.view(0.0)
    assert v.state is None and v.telemetry is None and not v.link.ready
    assert v.state_text == "NO DATA"
    for action in (lambda: s.upload(SQUARE, 0.0), lambda: s.start(0.0),
                   lambda: s.pause(0.0), lambda: s.abort(0.0), lambda: s.reset(0.0),
                   lambda: s.set_param("link.telemetry_hz", 5.0, 0.0)):
        with pytest.raises(ActionRefused, match="no rover heard yet"):
            action()
    assert s.outgoing() == []


def test_connected_view_has_telemetry_link_health_and_anchor_rows() -> None:
    w = connected(seconds=2.0)
    v = w.host.view(w.now_s)
    assert v.link.ready and v.link.link_ok
    assert v.state is RunState.IDLE and v.plan_id is None
    assert v.link.rover_id == 3 and v.link.rover_software == "fake-1.0"
    assert v.link.rover_protocol == (1, 0) and not v.link.protocol_mismatch
    assert v.link.heartbeat_age_s is not None and v.link.heartbeat_age_s < 1.1
    assert v.link.loss_ratio == 0.0 and v.link.frames_received > 20
    t = v.telemetry
    assert t is not None and t.state is RunState.IDLE and t.step_text == "no plan"
    assert t.std_x_m == pytest.approx(0.0215, abs=1e-4)
    assert t.fix_x_m == pytest.approx(0.012) and t.fix_age_ms == 40
    assert [a.anchor_id for a in v.anchors] == [101, 103, 106]
    nlos = v.anchors[2]
    assert nlos.nlos and nlos.low_snr and not nlos.saturated
    assert nlos.warnings == ("NLOS", "LOW SNR")
    assert nlos.responder_text == "SNR too low, NLOS" and nlos.requester_text == "NLOS"
    assert nlos.verdict is RangeVerdict.REJECTED_GATE and not nlos.accepted
    assert nlos.verdict_text == "rejected: gate" and nlos.innovation_mm == 310
    good = v.anchors[0]
    assert good.accepted and good.status_ok and good.status_text == "success"
    assert good.rate_hz == pytest.approx(5.0, rel=0.05)
    assert 0.0 <= good.age_s < 0.25
    assert v.alarms == ()
    assert any(e.code == "ROVER" and "rover 3 heard" in e.text for e in v.events)


def test_upload_start_pause_resume_and_completion() -> None:
    w = connected()
    pid = w.host.upload(SHORT, w.now_s)
    assert pid == plan_id(SHORT)
    v = w.host.view(w.now_s)
    assert v.upload.phase is UploadPhase.UPLOADING and v.upload.mission_name == "short"
    w.run(0.5)
    v = w.host.view(w.now_s)
    assert v.upload.phase is UploadPhase.ACCEPTED and v.uploaded_plan_id == pid
    assert v.state is RunState.LOADED and v.plan_id == pid
    w.host.start(w.now_s)
    w.flush()
    w.run(0.2)
    v = w.host.view(w.now_s)
    assert v.state is RunState.RUNNING
    assert v.last_command is not None and v.last_command.name == "START"
    assert v.last_command.status is CommandStatus.ACCEPTED
    assert v.telemetry is not None and v.telemetry.step_text == "step 1 of 2"
    w.host.pause(w.now_s)
    w.run(0.3)
    assert w.host.view(w.now_s).state is RunState.PAUSED
    w.host.resume(w.now_s)
    w.run(3.0)
    v = w.host.view(w.now_s)
    assert v.state is RunState.COMPLETED
    assert v.telemetry is not None and v.telemetry.step_text == "step 2 of 2"
    assert any(e.code == "MISSION.DONE" and e.source is EventSource.ROVER for e in v.events)
    assert len(v.track_m) == 6 and len(v.fixes_m) >= 5  # a point only after >= 5 mm of motion
    assert v.track_m[-1] == pytest.approx((0.2, 0.0), abs=1e-3)


def test_start_needs_an_upload_and_a_refusal_is_shown_with_its_reason() -> None:
    w = connected()
    with pytest.raises(ActionRefused, match="upload a mission first"):
        w.host.start(w.now_s)
    w.host.pause(w.now_s)  # the rover is IDLE: it refuses
    w.run(0.3)
    r = w.host.view(w.now_s).last_command
    assert r is not None and r.status is CommandStatus.REFUSED
    assert r.text == "refused: BAD_STATE"


def test_a_plan_the_rover_refuses_keeps_the_reason() -> None:
    w = connected(refuse_plans="step 2 leaves the site")
    w.host.upload(SHORT, w.now_s)
    w.run(0.5)
    v = w.host.view(w.now_s)
    assert v.upload.phase is UploadPhase.REFUSED
    assert v.upload.reason == "INVALID_MISSION: step 2 leaves the site"
    assert v.uploaded_plan_id is None
    assert any(e.code == "UPLOAD.FAIL" and e.level is LogLevel.ERROR for e in v.events)


def test_estop_is_latched_before_the_rover_is_heard_and_sent_once_it_is() -> None:
    w = Wire(session(), FakeRover())
    w.host.estop(0.0)
    v = w.host.view(0.0)
    assert v.estop is EstopStatus.REQUESTED
    assert v.alarm(AlarmKind.ESTOP) is not None
    assert "no rover heard" in v.alarm(AlarmKind.ESTOP).detail  # type: ignore[union-attr]
    w.run(1.5)
    v = w.host.view(w.now_s)
    assert v.estop is EstopStatus.ACKED and v.state is RunState.ESTOPPED
    alarm = v.alarm(AlarmKind.ESTOP)
    assert alarm is not None and alarm.title == "E-STOPPED"
    assert w.rover.commands.count(w.rover.commands[0]) == 1


def test_estop_is_resent_until_acknowledged_across_a_long_outage() -> None:
    w = connected()
    w.down = False  # acks are lost: the endpoint retries, then gives up after 5 s
    w.host.estop(w.now_s)
    w.flush()
    w.up = False
    w.run(7.0)
    v = w.host.view(w.now_s)
    assert v.estop is EstopStatus.REQUESTED
    fails = [e.text for e in v.events if e.code == "ESTOP.FAIL"]  # the first request timed out
    assert fails and all(t.endswith(": sending it again until the rover acks it") for t in fails)
    w.up = w.down = True
    w.run(1.0)
    v = w.host.view(w.now_s)
    assert v.estop is EstopStatus.ACKED and v.state is RunState.ESTOPPED
    w.host.reset(w.now_s)
    w.run(0.5)
    v = w.host.view(w.now_s)
    assert v.estop is EstopStatus.NONE and v.state is RunState.IDLE
    assert v.alarm(AlarmKind.ESTOP) is None


def test_link_timeout_and_port_loss_are_alarms_and_clear_on_recovery() -> None:
    w = connected()
    w.down = False
    w.run(2.0)
    assert w.host.view(w.now_s).alarm(AlarmKind.LINK_LOST) is None  # within the timeout
    w.run(2.0)
    alarm = w.host.view(w.now_s).alarm(AlarmKind.LINK_LOST)
    assert alarm is not None and alarm.title == "LINK LOST"
    assert "no rover frame for" in alarm.detail
    w.down = True
    w.run(0.5)
    assert w.host.view(w.now_s).alarm(AlarmKind.LINK_LOST) is None
    codes = [e.code for e in w.host.view(w.now_s).events]
    assert "LINK.LOST" in codes and codes.index("LINK.OK", codes.index("LINK.LOST")) > 0
    w.host.transport_changed(LinkState.LOST, "read failed: EOF; retry in 0.2 s", w.now_s)
    alarm = w.host.view(w.now_s).alarm(AlarmKind.LINK_LOST)
    assert alarm is not None and "read failed" in alarm.detail  # at once, no timeout
    w.host.transport_changed(LinkState.OPEN, "socket://x", w.now_s)
    assert w.host.view(w.now_s).alarm(AlarmKind.LINK_LOST) is None


def test_while_the_link_is_lost_state_and_telemetry_are_labelled_last_known() -> None:
    w = connected()
    w.host.upload(SHORT, w.now_s)
    w.run(1.0)
    w.host.start(w.now_s)
    w.run(0.5)
    live = w.host.view(w.now_s)
    assert live.state is RunState.RUNNING and not live.stale
    assert live.state_label == "RUNNING" and live.stale_note == ""
    # A lost port: the alarm is up at once, long before link_ok times out.
    w.host.transport_changed(LinkState.LOST, "read failed: EOF; retry in 0.2 s", w.now_s)
    w.down = w.up = False
    w.run(3.2)
    v = w.host.view(w.now_s)
    assert v.stale and v.state is RunState.RUNNING and v.data_age_s is not None
    age = f"{v.data_age_s:.1f} s ago"
    assert 3.0 < v.data_age_s < 3.4
    assert v.state_label == f"last known: RUNNING ({age})"
    assert v.stale_note == f"LAST KNOWN {age} · link lost"
    # A rover that falls silent on an open port: last known once the timeout has passed.
    w.host.transport_changed(LinkState.OPEN, "socket://x", w.now_s)
    w.down = w.up = True
    w.run(0.5)
    assert not w.host.view(w.now_s).stale
    w.down = False
    w.run(4.0)
    assert w.host.view(w.now_s).stale_note.endswith("· link lost")
    assert not session().view(0.0).stale  # nothing known: nothing to label


def test_port_open_but_no_rover_becomes_an_alarm_after_the_timeout() -> None:
    s = session()
    s.transport_changed(LinkState.OPEN, "loop://", 0.0)
    assert s.view(2.0).alarm(AlarmKind.LINK_LOST) is None
    alarm = s.view(3.5).alarm(AlarmKind.LINK_LOST)
    assert alarm is not None and alarm.title == "NO ROVER"


def test_wrong_key_shows_authentication_failing_and_nothing_is_sent() -> None:
    w = connected(key=WRONG_KEY)
    v = w.host.view(w.now_s)
    assert not v.link.ready
    alarm = v.alarm(AlarmKind.AUTH)
    assert alarm is not None and "wrong key" in alarm.detail
    assert v.link.auth_failures >= 2  # the heartbeats; earlier frames are unknown_boot
    auth_rows = [e for e in v.events if e.code == "AUTH"]
    assert len(auth_rows) == 1  # rate-limited, not one row per frame
    with pytest.raises(ActionRefused):
        w.host.upload(SQUARE, w.now_s)
    w.run(11.0)
    assert len([e for e in w.host.view(w.now_s).events if e.code == "AUTH"]) == 2


def test_a_tampered_upload_is_refused_by_the_rover_and_shown() -> None:
    w = connected()
    w.tamper = tamper_chunks
    w.host.upload(SQUARE, w.now_s)
    w.run(9.0)
    v = w.host.view(w.now_s)
    assert v.upload.phase is UploadPhase.FAILED
    assert v.upload.reason.startswith("TIMEOUT") and v.upload.outcome_known
    assert v.link.rover_auth_failures > 0
    alarm = v.alarm(AlarmKind.AUTH)
    assert alarm is not None and alarm.title == "ROVER REFUSED FRAMES"
    assert v.state is RunState.IDLE  # the rover never saw a plan
    w.tamper = None
    w.run(31.0)
    assert w.host.view(w.now_s).alarm(AlarmKind.AUTH) is None  # an alarm, not forever


def test_fault_alarm_carries_the_rovers_error_text() -> None:
    w = connected()
    w.rover.fault("position lost for 2.0 s", w.now_s)
    w.run(0.3)
    alarm = w.host.view(w.now_s).alarm(AlarmKind.FAULT)
    assert alarm is not None and alarm.detail == "FAULT: position lost for 2.0 s"


def test_set_param_result() -> None:
    w = connected()
    w.host.set_param("link.telemetry_hz", 5.0, w.now_s)
    w.run(0.3)
    r = w.host.view(w.now_s).last_command
    assert r is not None and r.name == "link.telemetry_hz" and r.text == "accepted"
    assert w.rover.params == {"link.telemetry_hz": 5.0}


def test_histories_are_bounded() -> None:
    w = Wire(session(limits=HistoryLimits(track_points=20, fixes=10, events=5,
                                          track_min_step_m=0.0)), FakeRover())
    w.run(5.0)
    v = w.host.view(w.now_s)
    assert len(v.track_m) == 20 and len(v.fixes_m) <= 10 and len(v.events) <= 5


def test_a_standing_rover_does_not_grow_the_track() -> None:
    w = connected(seconds=5.0)
    assert len(w.host.view(w.now_s).track_m) == 1  # 50 telemetry frames, one place


def test_rover_reboot_is_logged_and_clears_the_anchor_rows() -> None:
    w = connected()
    w.rover = FakeRover(boot_id=0xBEEF)
    w.run(1.5)
    v = w.host.view(w.now_s)
    assert any(e.code == "ROVER.REBOOT" for e in v.events)
    assert v.link.boot_id == 0xBEEF and len(v.anchors) == 3


def test_an_estop_pending_when_the_rover_reboots_is_sent_again_not_called_lost() -> None:
    w = connected()
    w.down = False  # the rover never hears it...
    w.host.estop(w.now_s)
    w.flush()
    w.rover = FakeRover(boot_id=0xBEEF)  # ...and restarts
    w.down = True
    w.run(1.5)
    v = w.host.view(w.now_s)
    assert v.estop is EstopStatus.ACKED and v.state is RunState.ESTOPPED
    texts = [e.text for e in v.events if e.code.startswith("ESTOP.")]
    assert not any("may or may not" in t for t in texts), texts


def test_api_mode_round_trip_through_xbee_frames() -> None:
    host = session(api_mode=1)
    rover = FakeRover()
    dec = XbeeDecoder()
    t = 0.0
    for _ in range(30):
        t = round(t + 0.05, 6)
        rover.step(t)
        for f in rover.outgoing():
            host.receive(xbee_encode(Rx16Packet(0x0002, -40, f)), t)
        host.poll(t)
        for b in host.outgoing():
            for fr in dec.feed(b):
                assert isinstance(fr, Tx16Request)
                rover.receive(fr.data, t)
    v = host.view(t)
    assert v.link.ready and v.telemetry is not None


def test_read_only_session_refuses_everything_including_estop() -> None:
    s = session(read_only=True)
    with pytest.raises(ActionRefused, match="replayed log"):
        s.estop(0.0)
    with pytest.raises(ActionRefused, match="replayed log"):
        s.start(0.0)


def test_words() -> None:
    assert led_words(0) == "-"
    assert led_words(0x11) == "saturated, NLOS"
    assert led_short(0x09) == ("LOS", "SATURATED") and led_short(0x09, compact=True) == (
        "LOS", "SAT")
    assert led_short(0x14, compact=True) == ("NLOS", "LOW-SNR")
    assert state_word(RunState.ESTOPPED) == "E-STOPPED" and state_word(None) == "NO DATA"
    words = dict(flag_words(TelemetryFlags.POSITION_VALID | TelemetryFlags.MISSION_STEP_TIMEOUT))
    assert words == {"position": True, "IMU FAULT": False, "UWB FAULT": False,
                     "ROVER DOES NOT HEAR US": False, "STEP OVER TIME": False}


def test_revision_grows_with_data() -> None:
    w = connected()
    r0 = w.host.revision
    w.run(0.2)
    assert w.host.revision > r0
    assert KEY != WRONG_KEY


def test_perform_by_name_and_start_of_a_plan_loaded_before_this_session() -> None:
    w = connected()
    with pytest.raises(ActionRefused, match="no valid mission"):
        w.host.perform("upload", w.now_s)
    with pytest.raises(ActionRefused, match="unknown action"):
        w.host.perform("dance", w.now_s)
    w.host.perform("upload", w.now_s, mission=SHORT)
    w.run(0.5)
    # A new session (the TUI restarted) sees the rover's plan in telemetry and starts it.
    w.host = session()
    w.run(1.5)
    v = w.host.view(w.now_s)
    assert v.uploaded_plan_id is None and v.plan_id == plan_id(SHORT)
    w.host.perform("start", w.now_s)
    w.run(0.3)
    assert w.host.view(w.now_s).state is RunState.RUNNING
    w.host.perform("estop", w.now_s)
    w.run(0.3)
    assert w.host.view(w.now_s).state is RunState.ESTOPPED


def test_the_uploaded_plan_is_drawn_from_where_a_relative_mission_starts() -> None:
    w = connected()
    w.rover.x_m, w.rover.y_m, w.rover.heading_rad = 1.0, 2.0, 0.0
    w.run(0.2)
    w.host.upload(SHORT, w.now_s)  # no start: relative to the rover
    w.run(0.5)
    plan = w.host.view(w.now_s).plan
    assert plan is not None and plan.start.x_m == pytest.approx(1.0)
    assert plan.waypoints_m()[-1] == pytest.approx((1.2, 2.0))
