"""Host-link endpoints: commands, parameters, uploads, streams, timers and statistics."""

from __future__ import annotations

from dataclasses import replace

import pytest

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink import (
    MAX_FRAME_BYTES,
    AnchorRange,
    Command,
    CommandAck,
    LinkDecoder,
    LinkFrame,
    LogLevel,
    Message,
    MsgType,
    Reason,
    RoverHeartbeat,
    TelemetryFlags,
    Unsupported,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    UploadResult,
    build_frame,
    plan_id_of,
)
from rover_tui.link.hostlink_auth import Direction, make_signer
from rover_tui.link.hostlink_session import (
    CommandAcked,
    CommandFailed,
    CommandReceived,
    EventReceived,
    HeartbeatReceived,
    HostEndpoint,
    HostHeartbeatReceived,
    HostLinkConfig,
    LinkLost,
    LinkNotReady,
    LinkRestored,
    ParamAcked,
    ParamGetRequested,
    ParamSetRequested,
    ParamValueReceived,
    PeerUnsupported,
    PlanReceived,
    PlanTransferExpired,
    RangesReceived,
    RoverEndpoint,
    RoverLinkConfig,
    TelemetryReceived,
    UploadFailed,
    UploadProgress,
    UploadSucceeded,
    clip_utf8,
)
from rover_tui.nav.types import OperatorCommand, RunState
from tests.link.test_hostlink_golden import RANGE_A, TELEMETRY
from tests.link.test_hostlink_helpers import BOOT, KEY, ROVER_ID, Pair, host_frame, rover_frame

PLAN = bytes(range(256)) * 16  # 4 KiB, a "few KB" plan
PLAN_B = b"another plan" * 40


def msgs(frames: list[bytes]) -> list[Message]:
    out = []
    for item in LinkDecoder().feed(b"".join(frames)):
        assert isinstance(item, LinkFrame)
        out.append(item.msg)
    return out


def rover_answers(p: Pair) -> list[Message]:
    frames = p.rover.outgoing()
    for f in frames:
        p.host_events += p.host.receive_packet(f, p.now_s)
    return msgs(frames)


# --- Commands --------------------------------------------------------------------------------


def test_a_command_is_executed_once_and_acked_with_rtt() -> None:
    p = Pair.make().connect()
    p.now_s = 1.0
    rid = p.host.command(OperatorCommand.PAUSE, p.now_s)
    p.pump()
    assert [(e.request_id, e.command) for e in p.rover_of(CommandReceived)] == [  # type: ignore[union-attr]
        (rid, OperatorCommand.PAUSE)]
    (ack,) = p.host_of(CommandAcked)
    assert isinstance(ack, CommandAcked)
    assert (ack.request_id, ack.accepted, ack.reason, ack.rtt_s) == (rid, True, Reason.OK, 0.0)
    assert p.host.pending_requests == 0
    assert p.host.stats(p.now_s).rtt_last_s == 0.0


def test_refusals_carry_reason_and_text() -> None:
    p = Pair.make(auto=False).connect()
    p.host.command(OperatorCommand.RESUME, p.now_s)
    p.host.command(OperatorCommand.RESET, p.now_s)
    p.pump()
    first, second = p.rover_of(CommandReceived)
    p.rover.ack_command(first.request_id, False, Reason.BAD_STATE, "not paused",  # type: ignore[union-attr]
                        now_s=p.now_s)
    p.rover.ack_command(second.request_id, False, now_s=p.now_s)  # type: ignore[union-attr]
    p.pump()
    assert [(a.accepted, a.reason, a.text) for a in p.host_of(CommandAcked)] == [  # type: ignore[union-attr]
        (False, Reason.BAD_STATE, "not paused"), (False, Reason.REFUSED, "")]


def test_a_lost_command_is_retried_and_executed_once() -> None:
    p = Pair.make().connect()
    rid = p.host.command(OperatorCommand.ABORT, p.now_s)
    assert len(p.host.outgoing()) == 1  # lost on the air
    p.run(0.5)  # retry_interval_s
    assert len(p.rover_of(CommandReceived)) == 1
    (ack,) = p.host_of(CommandAcked)
    assert ack.request_id == rid and ack.rtt_s is None  # type: ignore[union-attr]  # Karn
    assert p.host.stats(p.now_s).retries == 1


def test_a_lost_ack_makes_the_rover_answer_again_without_executing() -> None:
    p = Pair.make().connect()
    p.host.command(OperatorCommand.ABORT, p.now_s)
    for f in p.host.outgoing():
        evs = p.rover.receive_packet(f, p.now_s)
        p.rover_events += evs
        p.app(evs)
    assert len(p.rover.outgoing()) == 1  # the ack is lost
    p.run(0.5)
    assert len(p.rover_of(CommandReceived)) == 1
    assert len(p.host_of(CommandAcked)) == 1
    assert p.rover.stats(p.now_s).duplicate_requests == 1


def test_a_retry_while_the_application_decides_is_not_delivered_twice() -> None:
    p = Pair.make(auto=False).connect()
    p.host.command(OperatorCommand.RESET, p.now_s)
    p.pump()
    p.run(1.2)  # two retries reach the rover while the application sits on it
    (cmd,) = p.rover_of(CommandReceived)
    assert p.rover.stats(p.now_s).duplicate_requests >= 2
    p.rover.ack_command(cmd.request_id, True, now_s=p.now_s)  # type: ignore[union-attr]
    p.pump()
    assert len(p.host_of(CommandAcked)) == 1


def test_a_command_times_out_when_the_rover_is_silent() -> None:
    p = Pair.make().connect()
    rid = p.host.command(OperatorCommand.ESTOP, p.now_s)
    events = []
    t = p.now_s
    while t < 5.0:
        t = round(t + 0.1, 6)
        p.host.outgoing()  # everything is lost
        events += p.host.poll(t)
    failed = [e for e in events if isinstance(e, CommandFailed)]
    assert [(f.request_id, f.kind, f.command, f.reason, f.outcome_known) for f in failed] == [
        (rid, "command", OperatorCommand.ESTOP, Reason.TIMEOUT, False)]
    assert p.host.stats(t).retries == 9
    assert any(isinstance(e, LinkLost) for e in events)


def test_start_is_refused_unless_it_names_the_active_plan() -> None:
    p = Pair.make().connect()
    p.host.command(OperatorCommand.START, p.now_s, plan_id=plan_id_of(PLAN))
    p.pump()
    p.host.upload(PLAN, p.now_s)
    p.run(1.0)
    p.host.command(OperatorCommand.START, p.now_s, plan_id=plan_id_of(PLAN_B))
    p.host.command(OperatorCommand.START, p.now_s, plan_id=plan_id_of(PLAN))
    p.pump()
    assert [(a.accepted, a.reason) for a in p.host_of(CommandAcked)] == [  # type: ignore[union-attr]
        (False, Reason.NO_PLAN), (False, Reason.WRONG_PLAN), (True, Reason.OK)]
    assert [c.plan_id for c in p.rover_of(CommandReceived)] == [plan_id_of(PLAN)]  # type: ignore[union-attr]


def test_host_request_misuse_raises() -> None:
    h = HostEndpoint(KEY)
    for call in (lambda: h.command(OperatorCommand.ESTOP, 0.0),
                 lambda: h.set_param("a", 1.0, 0.0), lambda: h.get_param("a", 0.0),
                 lambda: h.upload(PLAN, 0.0), lambda: h.send_heartbeat(0.0)):
        with pytest.raises(LinkNotReady):
            call()
    p = Pair.make().connect()
    with pytest.raises(LinkProtocolError, match="START needs"):
        p.host.command(OperatorCommand.START, p.now_s)
    with pytest.raises(LinkProtocolError, match="takes no plan id"):
        p.host.command(OperatorCommand.PAUSE, p.now_s, plan_id=5)
    with pytest.raises(LinkProtocolError):
        p.host.set_param("bad name", 1.0, p.now_s)
    assert p.host.pending_requests == 0
    with pytest.raises(LinkProtocolError):
        p.host.upload(b"", p.now_s)
    with pytest.raises(LinkProtocolError):
        p.host.upload(PLAN, p.now_s, chunk_bytes=69)
    with pytest.raises(LinkProtocolError):
        p.host.upload(bytes(70000), p.now_s, chunk_bytes=1)
    with pytest.raises(LinkProtocolError):
        HostEndpoint(KEY, host_id=70000)


def test_rover_answer_misuse_raises() -> None:
    p = Pair.make(auto=False).connect()
    with pytest.raises(LinkProtocolError):
        p.rover.ack_command(99, True, now_s=0.0)
    with pytest.raises(LinkProtocolError):
        p.rover.reply_param(99, "a", 1.0, now_s=0.0)
    with pytest.raises(LinkProtocolError):
        p.rover.accept_plan(5, now_s=0.0)
    with pytest.raises(LinkProtocolError):
        p.rover.reject_plan(5, Reason.OK, now_s=0.0)
    p.host.get_param("ekf.q", p.now_s)
    p.host.command(OperatorCommand.PAUSE, p.now_s)
    p.pump()
    (get,) = p.rover_of(ParamGetRequested)
    (cmd,) = p.rover_of(CommandReceived)
    with pytest.raises(LinkProtocolError, match="reply_param"):
        p.rover.ack_command(get.request_id, True, now_s=0.0)  # type: ignore[union-attr]
    with pytest.raises(LinkProtocolError):
        p.rover.reply_param(cmd.request_id, "a", 1.0, now_s=0.0)  # type: ignore[union-attr]
    with pytest.raises(LinkProtocolError):
        RoverEndpoint(KEY, 70000, 1)
    with pytest.raises(LinkProtocolError):
        RoverEndpoint(KEY, 1, -1)


def test_stop_commands_jump_the_queue_without_breaking_the_counter() -> None:
    p = Pair.make().connect()
    p.host.upload(PLAN, p.now_s)
    p.pump()  # begin acked, four chunks queued
    p.host.command(OperatorCommand.RESET, p.now_s)
    p.host.command(OperatorCommand.ESTOP, p.now_s)
    frames = p.host.outgoing()
    kinds = msgs(frames)
    assert isinstance(kinds[0], Command) and kinds[0].command is OperatorCommand.ESTOP
    seqs = [lf.seq for lf in LinkDecoder().feed(b"".join(frames)) if isinstance(lf, LinkFrame)]
    assert seqs == sorted(seqs)
    for f in frames:
        p.app(p.rover.receive_packet(f, p.now_s))
    assert p.rover.stats(p.now_s).auth_failures == 0


# --- Freshness (held-back frames) ------------------------------------------------------------


def test_a_held_back_command_cannot_act_later_but_a_stop_can() -> None:
    p = Pair.make(auto=False).connect()
    p.host.command(OperatorCommand.RESET, p.now_s)
    p.host.command(OperatorCommand.ESTOP, p.now_s)
    held = p.host.outgoing()  # an attacker jams the rover and records these
    p.now_s = 30.0  # ... and replays them much later, before anything newer arrives
    events = []
    for f in held:
        events += p.rover.receive_packet(f, p.now_s)
    assert [e.command for e in events if isinstance(e, CommandReceived)] == [
        OperatorCommand.ESTOP]
    answers = rover_answers(p)
    (refusal,) = [a for a in answers if isinstance(a, CommandAck)]
    assert refusal.reason is Reason.STALE_REQUEST and "ms old" in refusal.text
    assert p.rover.stats(p.now_s).stale_requests == 1


def test_a_stale_refusal_of_one_copy_does_not_hide_a_later_copys_success() -> None:
    """Copy 1 carries an old time reference; a heartbeat freshens it; the retry (copy 2) is
    accepted. The rover's refusal of copy 1 arrives first: it is not the answer."""
    p = Pair.make(rover_config=RoverLinkConfig(max_request_age_s=1.0)).connect()
    p.now_s = 1.5  # the host's reference (the t=0 heartbeat) is now too old
    rid = p.host.command(OperatorCommand.RESUME, p.now_s)  # not a stop: must be fresh
    copy1 = p.host.outgoing()
    p.rover.send_heartbeat(p.now_s)
    for f in p.rover.outgoing():
        p.host_events += p.host.receive_packet(f, p.now_s)
    p.now_s += p.host.config.retry_interval_s
    p.host_events += p.host.poll(p.now_s)
    copy2 = p.host.outgoing()
    answers: list[bytes] = []
    for f in copy1 + copy2:
        p.app(p.rover.receive_packet(f, p.now_s))
        answers += p.rover.outgoing()
    assert [(a.accepted, a.reason) for a in msgs(answers) if isinstance(a, CommandAck)] == [
        (False, Reason.STALE_REQUEST), (True, Reason.OK)]
    for f in answers:
        p.host_events += p.host.receive_packet(f, p.now_s)
    (acked,) = p.host_of(CommandAcked)
    assert acked.request_id == rid and acked.accepted  # type: ignore[attr-defined]
    assert p.host.pending_requests == 0


def test_a_request_refused_stale_until_its_time_is_up_reports_the_refusal() -> None:
    p = Pair.make(auto=False, rover_config=RoverLinkConfig(max_request_age_s=1.0)).connect()
    p.now_s = 1.5
    rid = p.host.command(OperatorCommand.RESUME, p.now_s)
    end = p.now_s + p.host.config.request_timeout_s + 0.1
    while p.now_s < end:  # the rover's heartbeats never reach the host: one-way link
        for f in p.host.outgoing():
            p.rover.receive_packet(f, p.now_s)
        p.rover.poll(p.now_s)
        for f in p.rover.outgoing():
            if not isinstance(msgs([f])[0], RoverHeartbeat):
                p.host_events += p.host.receive_packet(f, p.now_s)
        p.now_s += 0.1
        p.host_events += p.host.poll(p.now_s)
    (acked,) = p.host_of(CommandAcked)
    assert acked.request_id == rid and not acked.accepted  # type: ignore[attr-defined]
    assert acked.reason is Reason.STALE_REQUEST  # type: ignore[attr-defined]
    assert not p.host_of(CommandFailed) and p.host.pending_requests == 0


def test_a_reference_from_the_future_is_stale() -> None:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT)
    cmd = Command(1, 5000, OperatorCommand.RESET)
    r.receive(host_frame(cmd, 1), 1.0)
    (ack,) = msgs(r.outgoing())
    assert ack.reason is Reason.STALE_REQUEST and "future" in ack.text  # type: ignore[union-attr]


def test_a_request_id_above_the_frame_counter_is_a_bad_request() -> None:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT)
    r.receive(host_frame(Command(9, 0, OperatorCommand.PAUSE), 5), 0.0)
    (ack,) = msgs(r.outgoing())
    assert ack.reason is Reason.BAD_REQUEST  # type: ignore[union-attr]


def test_requests_evicted_from_the_cache_are_not_executed_again() -> None:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT, config=RoverLinkConfig(response_cache=2))
    for rid in (1, 2, 3):
        r.receive(host_frame(Command(rid, 0, OperatorCommand.PAUSE), rid), 0.0)
        r.ack_command(rid, True, now_s=0.0)
    r.outgoing()
    assert r.receive(host_frame(Command(1, 0, OperatorCommand.PAUSE), 10), 0.0) == []
    (ack,) = msgs(r.outgoing())
    assert ack.reason is Reason.STALE_REQUEST  # type: ignore[union-attr]
    assert r.receive(host_frame(Command(3, 0, OperatorCommand.PAUSE), 11), 0.0) == []
    (again,) = msgs(r.outgoing())
    assert again.accepted  # type: ignore[union-attr]  # still cached: re-answered


# --- Parameters --------------------------------------------------------------------------------


def test_set_and_get_parameters() -> None:
    p = Pair.make(auto=False).connect()
    sid = p.host.set_param("link.telemetry_hz", 10.0, p.now_s)
    gid = p.host.get_param("ekf.gate_sigma", p.now_s)
    bad = p.host.get_param("nope", p.now_s)
    p.pump()
    assert [(e.name, e.value) for e in p.rover_of(ParamSetRequested)] == [  # type: ignore[union-attr]
        ("link.telemetry_hz", 10.0)]
    p.rover.ack_command(sid, True, now_s=p.now_s)
    p.rover.reply_param(gid, "ekf.gate_sigma", 3.5, now_s=p.now_s)
    p.rover.ack_command(bad, False, Reason.UNKNOWN_PARAM, "no such parameter", now_s=p.now_s)
    p.rover.send_param_value("ekf.q", 0.25, now_s=p.now_s)
    p.pump()
    assert p.host_of(ParamAcked) == [
        ParamAcked(sid, "link.telemetry_hz", 10.0, True, Reason.OK, "", p.now_s),
        ParamAcked(bad, "nope", None, False, Reason.UNKNOWN_PARAM, "no such parameter",
                   p.now_s)]
    assert p.host_of(ParamValueReceived) == [
        ParamValueReceived(gid, "ekf.gate_sigma", 3.5, p.now_s),
        ParamValueReceived(0, "ekf.q", 0.25, p.now_s)]


# --- Uploads ------------------------------------------------------------------------------------


def test_an_upload_succeeds_and_the_plan_arrives_whole() -> None:
    p = Pair.make().connect()
    tid = p.host.upload(PLAN, p.now_s)
    assert p.host.uploading
    p.run(1.0)
    (received,) = p.rover_of(PlanReceived)
    assert isinstance(received, PlanReceived)
    assert received.data == PLAN and received.plan_id == plan_id_of(PLAN)
    assert received.transfer_id == tid
    progress = [e.chunks_acked for e in p.host_of(UploadProgress)]  # type: ignore[union-attr]
    assert progress == list(range(1, 65))
    (ok,) = p.host_of(UploadSucceeded)
    assert (ok.transfer_id, ok.plan_id) == (tid, plan_id_of(PLAN))  # type: ignore[union-attr]
    assert p.rover.plan_id == plan_id_of(PLAN) and p.rover.state is RunState.LOADED
    assert p.host.rover_plan_id == plan_id_of(PLAN) and not p.host.uploading


@pytest.mark.parametrize(("setup", "reason"), [
    ("reject", Reason.INVALID_MISSION),
    ("running", Reason.BUSY),
    ("small", Reason.TOO_LARGE),
])
def test_refused_uploads_leave_the_old_plan(setup: str, reason: Reason) -> None:
    cfg = RoverLinkConfig(max_plan_bytes=1000) if setup == "small" else None
    p = Pair.make(rover_config=cfg, auto=False).connect()
    p.rover.set_status(RunState.RUNNING if setup == "running" else RunState.LOADED, 0xABC)
    p.host.upload(PLAN, p.now_s)
    p.run(1.0)
    for ev in p.rover_of(PlanReceived):
        p.rover.reject_plan(ev.plan_id, Reason.INVALID_MISSION, "step 3 leaves the site",  # type: ignore[union-attr]
                            now_s=p.now_s)
    p.pump()
    (failed,) = p.host_of(UploadFailed)
    assert isinstance(failed, UploadFailed)
    assert failed.reason is reason and failed.outcome_known
    assert p.rover.plan_id == 0xABC


def test_lost_chunks_and_a_lost_verdict_are_recovered() -> None:
    p = Pair.make().connect()
    p.host.upload(PLAN, p.now_s)
    dropped = 0
    for step in range(400):
        p.now_s = round(p.now_s + 0.05, 6)
        p.poll()
        for f in p.host.outgoing():
            (lf,) = LinkDecoder().feed(f)
            assert isinstance(lf, LinkFrame)
            if isinstance(lf.msg, UploadChunk) and lf.msg.index % 7 == 3 and dropped < 9:
                dropped += 1
                continue
            evs = p.rover.receive_packet(f, p.now_s)
            p.rover_events += evs
            p.app(evs)
        for f in p.rover.outgoing():
            (lf,) = LinkDecoder().feed(f)
            assert isinstance(lf, LinkFrame)
            if isinstance(lf.msg, UploadResult) and dropped < 10:
                dropped += 1  # the verdict is lost once
                continue
            p.host_events += p.host.receive_packet(f, p.now_s)
        if p.host_of(UploadSucceeded):
            break
    assert p.host_of(UploadSucceeded) and dropped == 10
    assert [e.data for e in p.rover_of(PlanReceived)] == [PLAN]  # type: ignore[union-attr]
    assert p.rover.plan_id == plan_id_of(PLAN)
    assert p.host.stats(p.now_s).retries >= 10


def test_the_host_waits_while_the_application_decides() -> None:
    p = Pair.make(auto=False).connect()
    p.host.upload(PLAN_B, p.now_s)
    p.run(3.0)  # chunks done, commit acked (pending), commits retried
    (ev,) = p.rover_of(PlanReceived)
    assert p.host.uploading and not p.host_of(UploadSucceeded)
    p.rover.accept_plan(ev.plan_id, now_s=p.now_s, text="8 steps")  # type: ignore[union-attr]
    p.pump()
    (ok,) = p.host_of(UploadSucceeded)
    assert ok.text == "8 steps"  # type: ignore[union-attr]


def test_an_undecided_plan_times_out_with_unknown_outcome() -> None:
    p = Pair.make(auto=False).connect()
    p.host.upload(PLAN_B, p.now_s)
    p.run(16.0)
    (failed,) = p.host_of(UploadFailed)
    assert isinstance(failed, UploadFailed)
    assert failed.reason is Reason.TIMEOUT and not failed.outcome_known


def test_an_upload_to_a_silent_rover_times_out_with_known_outcome() -> None:
    p = Pair.make().connect()
    p.host.upload(PLAN, p.now_s)
    t, events = p.now_s, []
    while t < 6.0:
        t = round(t + 0.1, 6)
        p.host.outgoing()
        events += p.host.poll(t)
    (failed,) = [e for e in events if isinstance(e, UploadFailed)]
    assert failed.reason is Reason.TIMEOUT and failed.outcome_known
    p2 = Pair.make().connect()  # a rover that answers the begin, then goes silent
    p2.host.upload(PLAN, p2.now_s)
    p2.pump(rounds=2)  # the begin and its ack, then silence
    t, events = p2.now_s, []
    while t < 10.0:
        t = round(t + 0.1, 6)
        p2.host.outgoing()
        events += p2.host.poll(t)
    (failed,) = [e for e in events if isinstance(e, UploadFailed)]
    assert failed.reason is Reason.TIMEOUT and failed.outcome_known
    assert "chunk" in failed.text


def test_a_newer_upload_supersedes_the_old_one_on_both_sides() -> None:
    p = Pair.make().connect()
    first = p.host.upload(PLAN, p.now_s)
    p.pump(rounds=3)
    second = p.host.upload(PLAN_B, p.now_s)
    p.run(1.0)
    (failed,) = p.host_of(UploadFailed)
    assert (failed.transfer_id, failed.reason, failed.outcome_known) == (  # type: ignore[union-attr]
        first, Reason.SUPERSEDED, True)
    (ok,) = p.host_of(UploadSucceeded)
    assert ok.transfer_id == second and p.rover.plan_id == plan_id_of(PLAN_B)  # type: ignore[union-attr]


def test_a_new_upload_while_the_rover_decides_is_busy() -> None:
    p = Pair.make(auto=False).connect()
    p.host.upload(PLAN, p.now_s)
    p.run(1.0)
    (ev,) = p.rover_of(PlanReceived)
    p.host.upload(PLAN_B, p.now_s)
    p.run(0.2)
    fails = [(e.reason, e.outcome_known) for e in p.host_of(UploadFailed)]  # type: ignore[union-attr]
    assert fails == [(Reason.SUPERSEDED, False), (Reason.BUSY, True)]
    p.rover.accept_plan(ev.plan_id, now_s=p.now_s)  # type: ignore[union-attr]
    p.pump()  # the old verdict arrives; the host no longer waits for it
    assert p.rover.plan_id == plan_id_of(PLAN) and not p.host_of(UploadSucceeded)


def test_an_abandoned_transfer_expires_on_the_rover() -> None:
    p = Pair.make().connect()
    tid = p.host.upload(PLAN, p.now_s)
    p.pump(rounds=2)
    p.host.outgoing()
    lost = HostEndpoint(KEY, counter_offset=2000)  # the TUI crashed mid-upload
    p.host = lost
    p.run(31.0, step_s=0.5)
    (exp,) = p.rover_of(PlanTransferExpired)
    assert exp.transfer_id == tid  # type: ignore[union-attr]
    late = host_frame(UploadChunk(tid, 5, PLAN[320:384]), p.rover.auth_hwm + 1)
    p.rover.receive(late, p.now_s)
    (res,) = [m for m in msgs(p.rover.outgoing()) if isinstance(m, UploadResult)]
    assert res.reason is Reason.STALE_TRANSFER and res.transfer_id == tid


def _rover_with_transfer(begin: UploadBegin) -> RoverEndpoint:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT)
    r.receive(host_frame(begin, begin.transfer_id), 0.0)
    return r


@pytest.mark.parametrize(("begin", "frames", "reason"), [
    (UploadBegin(1, 0, plan_id_of(b"abc"), 3, 3, 2), [], Reason.BAD_REQUEST),  # 3 chunks of 2
    (UploadBegin(1, 0, plan_id_of(b"abc"), 3, 1, 0), [], Reason.BAD_REQUEST),  # size 0
    (UploadBegin(1, 0, plan_id_of(b"abc"), 0, 0, 2), [], Reason.BAD_REQUEST),  # empty
    (UploadBegin(1, 0, 12345, 3, 1, 2), [], Reason.BAD_REQUEST),  # 1 chunk of 2
    (UploadBegin(1, 0, 12345, 3, 1, 3), [UploadChunk(1, 0, b"abc"), UploadCommit(1, 0)],
     Reason.CHECKSUM_MISMATCH),
    (UploadBegin(1, 0, plan_id_of(b"abcd"), 4, 2, 2), [UploadChunk(1, 0, b"ab"),
                                                        UploadCommit(1, 0)],
     Reason.OUT_OF_ORDER),  # commit with a chunk missing
    (UploadBegin(1, 0, plan_id_of(b"abcd"), 4, 2, 2), [UploadChunk(1, 1, b"d")],
     Reason.BAD_REQUEST),  # short chunk
    (UploadBegin(1, 0, plan_id_of(b"abcd"), 4, 2, 2), [UploadChunk(1, 2, b"ab")],
     Reason.BAD_REQUEST),  # index past the end
    (UploadBegin(1, 0, plan_id_of(b"abcd"), 4, 2, 2), [UploadChunk(7, 0, b"ab")],
     Reason.OUT_OF_ORDER),  # another transfer
    (UploadBegin(1, 0, plan_id_of(b"abcd"), 4, 2, 2), [UploadCommit(7, 0)],
     Reason.OUT_OF_ORDER),
    (UploadBegin(1, 0, plan_id_of(b"ab"), 2, 1, 2), [UploadChunk(1, 0, b"ab"),
                                                      UploadCommit(1, 4_000_000_000)],
     Reason.STALE_REQUEST),
])
def test_the_rover_refuses_inconsistent_uploads(begin: UploadBegin, frames: list[Message],
                                                reason: Reason) -> None:
    r = _rover_with_transfer(begin)
    events = []
    for i, m in enumerate(frames):
        events += r.receive(host_frame(m, 100 + i), 0.0)
    assert not any(isinstance(e, PlanReceived) for e in events)
    results = [m for m in msgs(r.outgoing()) if isinstance(m, UploadResult)]
    assert [(res.accepted, res.reason) for res in results][-1:] == [(False, reason)]


def test_a_finished_transfer_repeats_its_verdict() -> None:
    r = _rover_with_transfer(UploadBegin(1, 0, plan_id_of(b"ab"), 2, 1, 2))
    r.receive(host_frame(UploadChunk(1, 0, b"ab"), 2), 0.0)
    (ev,) = r.receive(host_frame(UploadCommit(1, 0), 3), 0.0)
    assert isinstance(ev, PlanReceived)
    assert r.receive(host_frame(UploadCommit(1, 0), 4), 0.0) == []  # still deciding: re-ack
    r.accept_plan(ev.plan_id, now_s=0.0)
    r.outgoing()
    r.receive(host_frame(UploadChunk(1, 0, b"ab"), 5), 0.0)
    r.receive(host_frame(UploadCommit(1, 0), 6), 0.0)
    r.receive(host_frame(UploadBegin(1, 0, plan_id_of(b"ab"), 2, 1, 2), 7), 0.0)
    answers = msgs(r.outgoing())
    assert [type(a).__name__ for a in answers] == ["UploadResult", "UploadResult", "UploadAck"]
    assert all(a.accepted for a in answers[:2])  # type: ignore[union-attr]


def test_a_rover_reboot_fails_the_upload() -> None:
    p = Pair.make().connect()
    p.host.upload(PLAN, p.now_s)
    p.pump(rounds=3)
    p.rover = RoverEndpoint(KEY, ROVER_ID, BOOT + 1)
    p.run(1.0)
    (failed,) = p.host_of(UploadFailed)
    assert failed.reason is Reason.ROVER_REBOOTED and failed.outcome_known  # type: ignore[union-attr]


# --- Streams from the rover --------------------------------------------------------------------


def test_telemetry_coalesces_and_reports_the_host_link() -> None:
    p = Pair.make().connect()
    p.run(0.5)  # the host's first heartbeat reaches the rover
    p.rover.send_telemetry(replace(TELEMETRY, rover_time_ms=1), p.now_s)
    p.rover.send_telemetry(replace(TELEMETRY, rover_time_ms=2,
                                   flags=TelemetryFlags.POSITION_VALID), p.now_s)
    p.pump()
    (tel,) = p.host_of(TelemetryReceived)
    assert isinstance(tel, TelemetryReceived)
    assert tel.telemetry.rover_time_ms == 2
    assert tel.telemetry.flags == TelemetryFlags.POSITION_VALID | TelemetryFlags.HOST_LINK_OK
    assert p.rover.state is TELEMETRY.state and p.rover.plan_id == TELEMETRY.plan_id
    p.now_s = 10.0  # no host frame for a while
    p.rover.send_telemetry(TELEMETRY, p.now_s)
    (m,) = msgs(p.rover.outgoing())
    assert not m.flags & TelemetryFlags.HOST_LINK_OK  # type: ignore[union-attr]


def test_ranges_are_batched_two_per_frame() -> None:
    p = Pair.make().connect()
    ranges = [replace(RANGE_A, anchor_id=100 + i) for i in range(5)]
    p.rover.send_ranges(ranges, rover_time_ms=p.rover.rover_time_ms(p.now_s), now_s=p.now_s)
    p.pump()
    got = [e.batch for e in p.host_of(RangesReceived)]  # type: ignore[union-attr]
    assert [len(b.ranges) for b in got] == [2, 2, 1]
    assert [r.anchor_id for b in got for r in b.ranges] == [100, 101, 102, 103, 104]


def test_long_events_are_fragmented_and_clipped() -> None:
    p = Pair.make().connect()
    text = "mission step 4 failed: " + "position lost; " * 40
    p.rover.send_event(LogLevel.ERROR, "EXEC.FAULT", text, now_s=p.now_s)
    p.rover.send_event(LogLevel.INFO, "X", "\u00e9" * 600, now_s=p.now_s, rover_time_ms=7)
    frames = p.rover.outgoing()
    assert len(frames) > 10 and all(len(f) <= MAX_FRAME_BYTES for f in frames)
    for f in frames:
        p.host_events += p.host.receive_packet(f, p.now_s)
    first, second = (e.log for e in p.host_of(EventReceived))  # type: ignore[union-attr]
    assert (first.level, first.code, first.text) == (LogLevel.ERROR, "EXEC.FAULT", text)
    assert second.rover_time_ms == 7 and second.text.endswith("...")
    assert len(second.text.encode()) <= 1000


def test_clip_utf8_cuts_on_a_character_boundary() -> None:
    assert clip_utf8("abc", 3) == "abc"
    assert clip_utf8("\u00e9\u00e9\u00e9", 5) == "\u00e9..."
    assert clip_utf8("abcdef", 2) == "..."


# --- Liveness, heartbeats, statistics ------------------------------------------------------------


def test_heartbeats_flow_both_ways_and_liveness_is_reported() -> None:
    p = Pair.make().connect()
    p.run(3.0)
    assert len(p.host_of(HeartbeatReceived)) == 4
    assert len(p.rover_of(HostHeartbeatReceived)) == 3
    assert p.rover.link_ok(p.now_s) and p.host.link_ok(p.now_s)
    s = p.host.stats(p.now_s)
    assert s.heartbeat_age_s == 0.0 and s.loss_ratio == 0.0 and s.frames_lost == 0
    assert p.rover.stats(p.now_s).host_frame_age_s is not None
    t = p.now_s + 4.0
    assert [type(e) for e in p.rover.poll(t)] == [LinkLost]
    assert [type(e) for e in p.host.poll(t) if isinstance(e, LinkLost)] == [LinkLost]
    p.now_s = t
    p.pump()
    assert any(isinstance(e, LinkRestored) for e in p.rover_events[-3:])


def test_loss_is_counted_from_gaps_in_the_rover_counter() -> None:
    p = Pair.make().connect()
    for i in range(10):
        p.rover.send_telemetry(replace(TELEMETRY, rover_time_ms=i), p.now_s)
        (f,) = p.rover.outgoing()
        if i % 3 != 1:
            p.host.receive_packet(f, p.now_s)
    s = p.host.stats(p.now_s)
    assert (s.frames_lost, s.frames_received) == (3, 8)
    assert s.loss_ratio == pytest.approx(3 / 11)


def test_a_transparent_stream_can_arrive_in_any_pieces() -> None:
    p = Pair.make()
    p.rover.poll(0.0)
    stream = b"".join(p.rover.outgoing())
    for b in stream:  # byte by byte
        p.host_events += p.host.receive(bytes([b]), 0.0)
    assert p.host.ready
    p.host.command(OperatorCommand.PAUSE, 0.0)
    p.host.set_param("a", 2.0, 0.0)
    blob = b"junk" + b"".join(p.host.outgoing()) + b"\xa5"
    events = p.rover.receive(blob[:7], 0.0) + p.rover.receive(blob[7:], 0.0)
    assert [type(e) for e in events if not isinstance(e, LinkRestored)] == [
        CommandReceived, ParamSetRequested]


def test_a_truncated_api_packet_does_not_spoil_the_next() -> None:
    p = Pair.make().connect()
    p.host.command(OperatorCommand.PAUSE, p.now_s)
    p.host.command(OperatorCommand.ABORT, p.now_s)
    a, b = p.host.outgoing()
    assert p.rover.receive_packet(a[:20], p.now_s) == []
    events = p.rover.receive_packet(b, p.now_s)
    assert [e.command for e in events if isinstance(e, CommandReceived)] == [
        OperatorCommand.ABORT]
    assert p.rover.stats(p.now_s).bad_frames == 1


def test_the_counter_exhausts_cleanly() -> None:
    h = HostEndpoint(KEY, counter_offset=1024)
    hb = RoverHeartbeat(ROVER_ID, RunState.IDLE, 0, 0, BOOT, 0xFFFF_FFFF - 2 - 1023)
    h.receive(rover_frame(hb, 1), 0.0)
    h.command(OperatorCommand.PAUSE, 0.0)  # request id 0xFFFFFFFE
    assert len(h.outgoing()) == 1  # seq 0xFFFFFFFF: the last one
    events = h.poll(1.0)  # the heartbeat cannot be sent any more
    assert h.outgoing() == []
    events += h.poll(1.1)
    failed = [e for e in events if isinstance(e, CommandFailed)]
    assert [f.reason for f in failed] == [Reason.COUNTER_EXHAUSTED] and failed[0].outcome_known
    assert not h.ready
    with pytest.raises(LinkNotReady):
        h.command(OperatorCommand.ESTOP, 1.2)


def test_rover_time_wraps_at_32_bits() -> None:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT, start_s=100.0)
    assert r.rover_time_ms(100.0) == 0
    assert r.rover_time_ms(100.0 + 2**32 / 1000 + 1.0) == 1000


# --- Wrong-direction and unknown types ---------------------------------------------------------


def test_each_side_answers_a_confused_authenticated_peer_with_unsupported() -> None:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT)
    r.receive(host_frame(TELEMETRY, 1), 0.0)  # a rover-only type from the host
    r.receive(build_frame(MsgType.FRAGMENT, 2, bytes([MsgType.COMMAND, 0, 1, 0, 2, 1, 0]),
                          make_signer(KEY, Direction.HOST_TO_ROVER, BOOT)), 0.0)
    assert msgs(r.outgoing()) == [Unsupported(MsgType.TELEMETRY, 1, 1),
                                  Unsupported(MsgType.FRAGMENT, 1, 2)]
    events = r.receive(host_frame(Unsupported(0x49, 1, 7), 3), 0.0)
    assert [e for e in events if isinstance(e, PeerUnsupported)] == [
        PeerUnsupported(0x49, 1, 7, 0.0)]
    h = HostEndpoint(KEY)
    h.receive(rover_frame(RoverHeartbeat(ROVER_ID, RunState.IDLE, 0, 0, BOOT, 0), 1), 0.0)
    h.receive(rover_frame(Command(1, 0, OperatorCommand.START), 2), 0.0)  # host-only type
    signer = make_signer(KEY, Direction.ROVER_TO_HOST, BOOT)
    for seq in (3, 4, 5):  # a newer rover streaming a type this host does not know
        h.receive(build_frame(0x60, seq, b"new", signer), 0.0)
    h.receive(build_frame(0x61, 6, b"new", make_signer(KEY, Direction.ROVER_TO_HOST, 1)), 0.0)
    assert msgs(h.outgoing()) == [Unsupported(MsgType.COMMAND, 1, 2),  # answered once each;
                                  Unsupported(0x60, 1, 3)]  # a forged 0x61 not at all


def test_host_config_is_used() -> None:
    cfg = HostLinkConfig(retry_interval_s=0.2, request_timeout_s=1.0)
    p = Pair.make(host_config=cfg).connect()
    p.host.command(OperatorCommand.PAUSE, p.now_s)
    t, events = p.now_s, []
    while t < 1.05:
        t = round(t + 0.05, 6)
        p.host.outgoing()
        events += p.host.poll(t)
    assert [e.reason for e in events if isinstance(e, CommandFailed)] == [Reason.TIMEOUT]
    assert p.host.stats(t).retries == 4


def test_anchor_range_helper_is_the_golden_one() -> None:
    assert isinstance(RANGE_A, AnchorRange)


def test_every_frame_the_endpoints_emit_fits_one_packet() -> None:
    """A busy session with every message at its longest: nothing exceeds 94 bytes."""
    cfg = RoverLinkConfig(max_plan_bytes=20000)
    p = Pair(HostEndpoint(KEY, counter_offset=1024, software_version="v" * 16),
             RoverEndpoint(KEY, ROVER_ID, BOOT, software_version="v" * 16, config=cfg),
             auto=False).connect()
    p.host.upload(bytes(range(256)) * 64, p.now_s, chunk_bytes=68)
    p.host.set_param("n" * 32, 1.0, p.now_s)
    p.host.get_param("n" * 32, p.now_s)
    p.host.command(OperatorCommand.START, p.now_s, plan_id=0xFFFF_FFFF)
    p.run(3.0)
    for ev in p.rover_events:
        if isinstance(ev, PlanReceived):
            p.rover.reject_plan(ev.plan_id, Reason.INVALID_MISSION, "\u20ac" * 300,
                                now_s=p.now_s)
        elif isinstance(ev, ParamSetRequested):
            p.rover.ack_command(ev.request_id, False, Reason.BAD_VALUE, "x" * 500,
                                now_s=p.now_s)
        elif isinstance(ev, ParamGetRequested):
            p.rover.reply_param(ev.request_id, ev.name, -1e300, now_s=p.now_s)
    p.rover.send_telemetry(TELEMETRY, p.now_s)
    p.rover.send_ranges([RANGE_A] * 7, rover_time_ms=1, now_s=p.now_s)
    p.rover.send_event(LogLevel.CRITICAL, "c" * 16, "\U0001f916" * 400, now_s=p.now_s)
    p.rover.send_param_value("n" * 32, 2.0, now_s=p.now_s)
    p.run(2.0)
    frames = p.to_rover + p.to_host
    assert len(frames) > 150
    assert max(len(f) for f in frames) == MAX_FRAME_BYTES  # full chunks and fragments
    failed = p.host_of(UploadFailed)
    (text,) = [f.text for f in failed]  # type: ignore[union-attr]
    assert text.endswith("...") and len(text.encode()) <= 200  # clipped, then fragmented
    (event,) = [e.log for e in p.host_of(EventReceived)]  # type: ignore[union-attr]
    assert 990 < len(event.text.encode()) <= 1000 and event.text.endswith("...")
