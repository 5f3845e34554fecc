"""The host-link path end to end: a HostEndpoint uploads, starts, pauses, resumes, e-stops;
tampered and unauthenticated frames are refused; parameters; the link-loss policy."""

from __future__ import annotations

import dataclasses

from rover_tui.link.hostlink import (
    Command,
    Reason,
    TelemetryFlags,
    build_frame,
    encode_payload,
    plan_id_of,
)
from rover_tui.link.hostlink_auth import Direction, make_signer
from rover_tui.link.hostlink_session import (
    CommandAcked,
    EventReceived,
    ParamAcked,
    ParamValueReceived,
    TelemetryReceived,
    UploadFailed,
    UploadSucceeded,
)
from rover_tui.nav.mission import encode_plan, parse_mission
from rover_tui.nav.types import OperatorCommand, RunState
from rover_tui.rover.config import RoverConfig, SafetyConfig
from rover_tui.sim.config import SimConfig
from tests.rover.helpers import advance, mission, served_rover

STRAIGHT = encode_plan(mission("straight-3m"))


def _upload_and_start(loop, core, host, plan: bytes = STRAIGHT) -> int:  # type: ignore[no-untyped-def]
    advance(loop, host, 0.5)
    assert host.endpoint.ready
    host.endpoint.upload(plan, loop.now_s)
    advance(loop, host, 1.0)
    assert host.of(UploadSucceeded), host.of(UploadFailed)
    pid = plan_id_of(plan)
    assert core.nav.executor.plan_id == pid
    host.endpoint.command(OperatorCommand.START, loop.now_s, plan_id=pid)
    advance(loop, host, 1.5)
    acks = [a for a in host.of(CommandAcked) if a.command is OperatorCommand.START]
    assert acks and acks[-1].accepted, acks
    return pid


def test_upload_start_pause_resume_estop_reset() -> None:
    loop, core, rig, host = served_rover(SimConfig(seed=2, start=mission("straight-3m").start))
    _upload_and_start(loop, core, host)
    advance(loop, host, 5.0)
    assert core.nav.state is RunState.RUNNING
    assert not rig.motors.last_command.is_stop
    tele = host.of(TelemetryReceived)[-1].telemetry
    assert tele.state is RunState.RUNNING
    assert tele.flags & TelemetryFlags.POSITION_VALID and tele.flags & TelemetryFlags.IMU_OK
    assert tele.flags & TelemetryFlags.HOST_LINK_OK and tele.flags & TelemetryFlags.MOTORS_ENABLED

    host.endpoint.command(OperatorCommand.PAUSE, loop.now_s)
    advance(loop, host, 6.0)
    assert core.nav.state is RunState.PAUSED and rig.motors.last_command.is_stop
    x_paused = rig.world.pose_at_now().x_m
    advance(loop, host, 8.0)
    assert abs(rig.world.pose_at_now().x_m - x_paused) < 0.005  # it stays put

    host.endpoint.command(OperatorCommand.RESUME, loop.now_s)
    advance(loop, host, 11.0)
    assert core.nav.state is RunState.RUNNING and not rig.motors.last_command.is_stop

    # E-stop: the motors are off at the first step after the frame arrives, before the
    # next control tick.
    host.endpoint.command(OperatorCommand.ESTOP, loop.now_s)
    sent_at = loop.now_s
    ticks = loop.ticks
    while core.nav.state is not RunState.ESTOPPED:
        advance(loop, host, loop.now_s + 0.001)
    assert rig.motors.last_command.is_stop
    assert loop.ticks - ticks <= 1 and loop.now_s - sent_at <= 0.021
    advance(loop, host, 13.0)
    assert rig.motors.last_command.is_stop
    ack = [a for a in host.of(CommandAcked) if a.command is OperatorCommand.ESTOP][-1]
    assert ack.accepted
    codes = [e.log.code for e in host.of(EventReceived)]
    assert "ESTOP" in codes and "MISSION.PAUSE" in codes and "MISSION.RESUME" in codes

    # START is refused while e-stopped (latched), RESET clears it.
    host.endpoint.command(OperatorCommand.START, loop.now_s, plan_id=plan_id_of(STRAIGHT))
    advance(loop, host, 14.0)
    start_acks = [a for a in host.of(CommandAcked) if a.command is OperatorCommand.START]
    assert not start_acks[-1].accepted and start_acks[-1].reason is Reason.BAD_STATE
    host.endpoint.command(OperatorCommand.RESET, loop.now_s)
    advance(loop, host, 15.0)
    assert core.nav.state is RunState.LOADED


def test_tampered_and_unauthenticated_frames_are_refused() -> None:
    loop, core, _rig, host = served_rover()
    advance(loop, host, 0.5)
    ep = host.endpoint
    assert ep.ready
    boot = ep.boot_id
    assert boot is not None
    # A START signed with another key: never reaches the executor, never answered.
    other = make_signer(bytes(32 * [7]), Direction.HOST_TO_ROVER, boot)
    msg = Command(request_id=900_000, rover_time_ref_ms=core.host.endpoint.rover_time_ms(
        loop.now_s), command=OperatorCommand.ESTOP, plan_id=0)
    host.inject(build_frame(msg.TYPE, 900_001, encode_payload(msg)[1], other))
    # A tampered upload: a valid frame with one payload byte flipped (CRC recomputed).
    plan = STRAIGHT
    ep.upload(plan, loop.now_s)
    frames = ep.outgoing()
    good = bytearray(frames[0])
    good[12] ^= 0x01
    body = bytes(good[:-2])
    import binascii

    tampered = body + binascii.crc_hqx(body[2:], 0xFFFF).to_bytes(2, "big")
    host.inject(tampered)
    t_inject = loop.now_s
    advance(loop, host, t_inject + 0.1)  # before the host's retry (0.5 s)
    assert core.auth_rejections >= 2
    assert core.nav.state is RunState.IDLE  # no e-stop, no plan
    assert core.host.endpoint.stats(loop.now_s).auth_failures >= 2
    assert not host.of(UploadSucceeded)
    # The genuine retry of the upload (the host resends after 0.5 s) gets through.
    advance(loop, host, 4.0)
    assert host.of(UploadSucceeded)
    assert core.nav.state is RunState.LOADED


def test_invalid_plans_are_rejected_and_the_old_plan_stays() -> None:
    loop, core, _rig, host = served_rover(SimConfig(seed=3, start=mission("straight-3m").start))
    advance(loop, host, 0.5)
    host.endpoint.upload(STRAIGHT, loop.now_s)
    advance(loop, host, 1.0)
    pid = core.nav.executor.plan_id
    assert pid == plan_id_of(STRAIGHT)
    # A mission that leaves the site boundary: the rover validates and refuses it.
    far = parse_mission("name: far\nstart: {x_cm: 0, y_cm: 0, heading_deg: 0}\n"
                        "steps:\n  - forward: 900\n")
    host.endpoint.upload(encode_plan(far), loop.now_s)
    advance(loop, host, 2.0)
    # Bytes that are not a plan at all (but intact: the CRC-32 is their plan id).
    host.endpoint.upload(b"not a plan", loop.now_s)
    advance(loop, host, 3.0)
    fails = host.of(UploadFailed)
    assert len(fails) == 2 and all(f.reason is Reason.INVALID_MISSION for f in fails)
    assert "leaves the site" in fails[0].text
    assert core.nav.executor.plan_id == pid  # the old plan is still active


def test_parameters_set_and_get() -> None:
    loop, _core, _rig, host = served_rover()
    advance(loop, host, 0.5)
    ep = host.endpoint
    ep.set_param("link.telemetry_hz", 2.0, loop.now_s)
    ep.get_param("rcm.pii", loop.now_s)
    ep.set_param("rcm.pii", 7.0, loop.now_s)  # read-only
    ep.set_param("link.ranges_hz", 99.0, loop.now_s)  # out of range
    ep.get_param("no.such", loop.now_s)
    advance(loop, host, 1.0)
    acks = {a.name: a for a in host.of(ParamAcked)}
    assert acks["link.telemetry_hz"].accepted
    assert not acks["rcm.pii"].accepted and acks["rcm.pii"].reason is Reason.REFUSED
    assert acks["link.ranges_hz"].reason is Reason.BAD_VALUE
    assert acks["no.such"].reason is Reason.UNKNOWN_PARAM
    assert [v.value for v in host.of(ParamValueReceived) if v.name == "rcm.pii"] == [5.0]
    n0 = len(host.of(TelemetryReceived))
    advance(loop, host, 6.0)
    assert 8 <= len(host.of(TelemetryReceived)) - n0 <= 12  # 2 Hz for 5 s


def test_link_loss_pauses_a_running_mission_when_configured() -> None:
    rover = dataclasses.replace(RoverConfig(), safety=SafetyConfig(on_link_lost="pause"))
    loop, core, rig, host = served_rover(
        SimConfig(seed=4, start=mission("straight-3m").start), rover)
    _upload_and_start(loop, core, host)
    advance(loop, host, 4.0)
    assert core.nav.state is RunState.RUNNING
    host.read_available = lambda: b""  # type: ignore[method-assign]  # the radio goes quiet
    advance(loop, host, 9.0)
    assert core.nav.state is RunState.PAUSED and rig.motors.last_command.is_stop


def test_link_loss_continues_by_default() -> None:
    loop, core, _rig, host = served_rover(SimConfig(seed=4, start=mission("straight-3m").start))
    _upload_and_start(loop, core, host)
    host.read_available = lambda: b""  # type: ignore[method-assign]
    advance(loop, host, 9.0)
    assert core.nav.state is RunState.RUNNING


def test_api_mode_radio_one_frame_per_packet() -> None:
    from rover_tui.link.xbee import Rx16Packet, Tx16Request, XbeeDecoder
    from rover_tui.link.xbee import encode as xbee_encode
    from rover_tui.rover.config import XbeeConfig

    rover = dataclasses.replace(RoverConfig(), xbee=XbeeConfig("sim://xbee", mode="api2",
                                                               dest_addr=0x0001))
    loop, core, _rig, host = served_rover(SimConfig(seed=9), rover)
    radio_out = XbeeDecoder(escaped=True)
    ep = host.endpoint
    packets: list[int] = []

    def write(data: bytes) -> bool:  # the rover's TX frames, as the operator's radio gets them
        for item in radio_out.feed(data):
            assert isinstance(item, Tx16Request) and item.dest_addr16 == 0x0001
            packets.append(len(item.data))
            host.events.extend(ep.receive_packet(item.data, host.now_s))
        return True

    def read_available() -> bytes:  # the operator's frames, delivered as RX packets
        host.events.extend(ep.poll(host.now_s))
        return b"".join(xbee_encode(Rx16Packet(0x0002, -40, frame), escaped=True)
                        for frame in ep.outgoing())

    host.write = write  # type: ignore[method-assign]
    host.read_available = read_available  # type: ignore[method-assign]
    advance(loop, host, 0.5)
    ep.upload(STRAIGHT, loop.now_s)
    advance(loop, host, 2.0)
    assert host.of(UploadSucceeded) and core.nav.state is RunState.LOADED
    assert packets and max(packets) <= 94  # one host-link frame per packet
    assert host.of(TelemetryReceived)


def test_the_self_host_drops_range_batches_unread_and_keeps_the_rest() -> None:
    from rover_tui.link.hostlink import (
        AnchorRange,
        LogEvent,
        LogLevel,
        MsgType,
        RangeBatch,
        RangeVerdict,
    )
    from rover_tui.link.hostlink import encode as encode_frame
    from rover_tui.rover.selfhost import drop_frames

    r = AnchorRange(101, 5, 0, 1, 4321, 0, 0, 25, 0, 0, 8, 8, 310, 9120, 4320, 1,
                    RangeVerdict.ACCEPTED)
    ranges = encode_frame(RangeBatch(7, (r, r)), seq=3)
    event = encode_frame(LogEvent(8, LogLevel.INFO, "A.B", "hello"), seq=4)
    assert drop_frames(ranges + event + ranges, int(MsgType.RANGES)) == event
    assert drop_frames(ranges, int(MsgType.RANGES)) == b""
    assert drop_frames(event, int(MsgType.RANGES)) == event
    # a frame cut by the read, or noise: passed on as it is, from there on
    assert drop_frames(event[5:] + ranges, int(MsgType.RANGES)) == event[5:] + ranges
    assert drop_frames(ranges + event[:-3], int(MsgType.RANGES)) == event[:-3]
    assert drop_frames(b"", int(MsgType.RANGES)) == b""
