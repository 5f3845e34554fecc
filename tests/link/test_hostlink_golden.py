"""Golden byte vectors for every host-link message type (docs/link-protocol.md §10).

The vectors were produced once from the spec and checked in; a change here is a wire
format change (bump the protocol version). Each case is tested encoded, decoded whole,
byte by byte, with junk around it, and its tag is verified. One frame is also rebuilt from
first principles (struct + hmac + crc_hqx) so the vectors do not merely agree with the
encoder that made them.
"""

from __future__ import annotations

import binascii
import hashlib
import hmac
import re
import struct
from pathlib import Path

import pytest

from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import (
    AnchorRange,
    Command,
    CommandAck,
    Fix,
    Fragment,
    FragmentReassembler,
    GetParam,
    HostHeartbeat,
    LinkDecoder,
    LinkFrame,
    LogEvent,
    LogLevel,
    Message,
    MsgType,
    ParamValue,
    RangeBatch,
    RangeVerdict,
    Reason,
    RoverHeartbeat,
    SetParam,
    StateCovariance,
    Telemetry,
    TelemetryFlags,
    Unsupported,
    UploadAck,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    UploadResult,
    UploadStage,
    encode,
    split_message,
)
from rover_tui.link.hostlink_auth import Direction, TagKey, make_signer
from rover_tui.nav.types import OperatorCommand, RunState
from tests.link.test_hostlink_helpers import BOOT, KEY

H, R = Direction.HOST_TO_ROVER, Direction.ROVER_TO_HOST
PLAN = 0x1C291CA3

RANGE_A = AnchorRange(
    anchor_id=101, age_ms=12, range_status=0, measurement_type=7, prm_mm=4321, cre_mm=4300,
    fre_mm=4315, prm_err_mm=25, cre_err_mm=180, fre_err_mm=30, requester_led_flags=0x08,
    responder_led_flags=0x08, noise=310, vpeak=9120, predicted_mm=4310, innovation_mm=11,
    verdict=RangeVerdict.ACCEPTED,
)
RANGE_B = AnchorRange(
    anchor_id=104, age_ms=40, range_status=1, measurement_type=0, prm_mm=0, cre_mm=0, fre_mm=0,
    prm_err_mm=0, cre_err_mm=0, fre_err_mm=0, requester_led_flags=0, responder_led_flags=0x10,
    noise=0, vpeak=0, predicted_mm=None, innovation_mm=None,
    verdict=RangeVerdict.REJECTED_STATUS,
)
TELEMETRY = Telemetry(
    rover_time_ms=123456, plan_id=PLAN, state=RunState.RUNNING,
    flags=(TelemetryFlags.POSITION_VALID | TelemetryFlags.IMU_OK | TelemetryFlags.RCM_OK
           | TelemetryFlags.HOST_LINK_OK),
    step_index=2, step_count=7, x_mm=1523, y_mm=-2048, vx_mm_s=250, vy_mm_s=-12,
    cov=StateCovariance(std_x_mm=12.5, std_y_mm=14.0, std_vx_mm_s=8.0, std_vy_mm_s=8.5,
                        rho_x_y=8192 / 32767, rho_x_vx=16384 / 32767, rho_x_vy=0.0,
                        rho_y_vx=0.0, rho_y_vy=-16384 / 32767, rho_vx_vy=0.0),
    fix=Fix(x_mm=1530, y_mm=-2040, age_ms=85), imu_yaw_deg=-87.25, heading_deg=92.5,
    heading_std_deg=1.75, yaw_offset_deg=179.75, left_pwm_pct=42, right_pwm_pct=38,
)
TELEMETRY_UNKNOWNS = Telemetry(
    rover_time_ms=0, plan_id=0, state=RunState.IDLE, flags=TelemetryFlags.NONE, step_index=0,
    step_count=0, x_mm=0, y_mm=0, vx_mm_s=0, vy_mm_s=0,
    cov=StateCovariance(std_x_mm=float("inf"), std_y_mm=float("inf"), std_vx_mm_s=0.0,
                        std_vy_mm_s=0.0),
    fix=None, imu_yaw_deg=0.0, heading_deg=None, heading_std_deg=None, yaw_offset_deg=None,
    left_pwm_pct=0, right_pwm_pct=0,
)
LONG_EVENT = LogEvent(
    rover_time_ms=99000, level=LogLevel.ERROR, code="MISSION.INVALID",
    text="step 3: target (12.40 m, 3.10 m) is outside the site boundary; "
         "step 5: turn of 400 deg exceeds 360 deg",
)

# name -> (direction, seq, message)
MESSAGES: dict[str, tuple[Direction, int, Message]] = {
    "host_heartbeat": (H, 1, HostHeartbeat(host_id=1, state=RunState.LOADED, plan_id=PLAN,
                                           uptime_ms=5000, software_version="tui-0.1.0")),
    "command_start": (H, 2, Command(request_id=2, rover_time_ref_ms=120000,
                                    command=OperatorCommand.START, plan_id=PLAN)),
    "command_estop": (H, 3, Command(request_id=3, rover_time_ref_ms=120000,
                                    command=OperatorCommand.ESTOP)),
    "set_param": (H, 5, SetParam(request_id=4, rover_time_ref_ms=121000,
                                 name="link.telemetry_hz", value=5.0)),
    "get_param": (H, 7, GetParam(request_id=6, rover_time_ref_ms=121000, name="ekf.gate_sigma")),
    "upload_begin": (H, 9, UploadBegin(transfer_id=8, rover_time_ref_ms=122000, plan_id=PLAN,
                                       total_bytes=130, chunk_count=3, chunk_bytes=64)),
    "upload_chunk": (H, 10, UploadChunk(transfer_id=8, index=2, data=b"\x00\x01\x02")),
    "upload_commit": (H, 11, UploadCommit(transfer_id=8, rover_time_ref_ms=122500)),
    "unsupported_h": (H, 12, Unsupported(msg_type=0x49, version=1, seq=77)),
    "rover_heartbeat": (R, 1, RoverHeartbeat(rover_id=3, state=RunState.LOADED, plan_id=PLAN,
                                             uptime_ms=120000, boot_id=BOOT, auth_hwm=11,
                                             auth_failures=2, software_version="runner-0.1.0")),
    "telemetry": (R, 2, TELEMETRY),
    "telemetry_unknowns": (R, 3, TELEMETRY_UNKNOWNS),
    "ranges": (R, 4, RangeBatch(rover_time_ms=123450, ranges=(RANGE_A, RANGE_B))),
    "log_event": (R, 5, LogEvent(rover_time_ms=123460, level=LogLevel.WARNING, code="EKF.GATE",
                                 text="anchor 104 gated")),
    "command_ack": (R, 6, CommandAck(request_id=2, request_type=MsgType.COMMAND,
                                     command=OperatorCommand.START, accepted=False,
                                     reason=Reason.WRONG_PLAN, text="plan mismatch")),
    "param_value": (R, 7, ParamValue(request_id=6, name="ekf.gate_sigma", value=3.5)),
    "upload_ack": (R, 8, UploadAck(transfer_id=8, stage=UploadStage.CHUNK, index=2, received=3)),
    "upload_result": (R, 9, UploadResult(transfer_id=8, plan_id=PLAN, accepted=True)),
    "unsupported_r": (R, 10, Unsupported(msg_type=0x08, version=1, seq=40)),
    # LONG_EVENT split by split_message(LONG_EVENT, message_id=1), sent as seq 20 and 21
    "fragment_0": (R, 20, split_message(LONG_EVENT, 1)[0]),
    "fragment_1": (R, 21, split_message(LONG_EVENT, 1)[1]),
}

GOLDEN_HEX: dict[str, str] = {  # adjacent literals: one string per frame
    "host_heartbeat": (
        "a54c0101000000011700010100011c291ca300001388097475692d302e312e307460bb71"
        "89357e4e004c"
    ),
    "command_start": (
        "a54c0102000000020d000000020001d4c0011c291ca3736a75c22fa1221f22a3"
    ),
    "command_estop": (
        "a54c0102000000030d000000030001d4c005000000006ff061149eb357819f77"
    ),
    "set_param": (
        "a54c01030000000522000000040001d8a84014000000000000116c696e6b2e74656c656d"
        "657472795f687a6ade72c04bd9e2eef9be"
    ),
    "get_param": (
        "a54c01040000000717000000060001d8a80e656b662e676174655f7369676d61a291ce48"
        "4777cffa0388"
    ),
    "upload_begin": (
        "a54c01050000000913000000080001dc901c291ca300000082000340e034557841ddb14f"
        "2e88"
    ),
    "upload_chunk": (
        "a54c01060000000a0a00000008000203000102afb4a2c3a30fcb3a4108"
    ),
    "upload_commit": (
        "a54c01070000000b08000000080001de84c41b1030ae25537711ff"
    ),
    "unsupported_h": (
        "a54c017f0000000c0649010000004ddf000aa603f11e03be72"
    ),
    "rover_heartbeat": (
        "a54c0141000000012800030100011c291ca30001d4c00123456789abcdef0000000b0002"
        "0c72756e6e65722d302e312e3067067c04bba36977ee62"
    ),
    "telemetry": (
        "a54c014200000002420001e2401c291ca3020f00020007000005f3fffff80000fafff44a"
        "404b00480048402000400000000000c0000000000005fafffff8080055ddeb242200af46"
        "372a266dc3b0811dc26bda9f1e"
    ),
    "telemetry_unknowns": (
        "a54c0142000000034200000000000000000000000000000000000000000000000000007c"
        "007c00000000000000000000000000000000000000000000000000ffff00008000ffff80"
        "000000caeb82f00d70c9ff6aa2"
    ),
    "ranges": (
        "a54c014300000004470001e23a0200000065000c000710e110cc10db001900b4001e0008"
        "0008013623a010d6000b0000000068002801000000000000000000000000000000001000"
        "000000ffff8000041f3cef513404bb05f345"
    ),
    "log_event": (
        "a54c014400000005200001e2441e08454b462e474154450010616e63686f722031303420"
        "676174656485363e968d4da2f5bfab"
    ),
    "command_ack": (
        "a54c0145000000061600000002020100060d706c616e206d69736d617463687713716b85"
        "d8551bbb02"
    ),
    "param_value": (
        "a54c0146000000071b00000006400c0000000000000e656b662e676174655f7369676d61"
        "c5f7ab546e2f03f039c4"
    ),
    "upload_ack": (
        "a54c01470000000809000000080100020003c4c1919844a7858ffd5e"
    ),
    "upload_result": (
        "a54c0148000000090b000000081c291ca3010000a3c55af5140f07266375"
    ),
    "unsupported_r": (
        "a54c017f0000000a0608010000002868b2f610780ea5e93b52"
    ),
    "fragment_0": (
        "a54c017e000000144b440001000245000182b8280f4d495353494f4e2e494e56414c4944"
        "00667374657020333a20746172676574202831322e3430206d2c20332e3130206d292069"
        "73206f757473696465207468f9bebb43b979ccdd2fb6"
    ),
    "fragment_1": (
        "a54c017e000000153e44000101023865207369746520626f756e646172793b2073746570"
        "20353a207475726e206f6620343030206465672065786365656473203336302064656769"
        "54525b28b9b0fc92dc"
    ),
}

CASES = [(name, *MESSAGES[name], bytes.fromhex(GOLDEN_HEX[name])) for name in MESSAGES]
IDS = [c[0] for c in CASES]


def decode_one(data: bytes) -> LinkFrame:
    items = LinkDecoder().feed(data)
    assert len(items) == 1 and isinstance(items[0], LinkFrame), items
    return items[0]


def test_every_message_type_has_a_golden_vector() -> None:
    assert {type(msg).TYPE for _, _, msg in MESSAGES.values()} == set(MsgType)


@pytest.mark.parametrize(("name", "direction", "seq", "msg", "golden"), CASES, ids=IDS)
def test_encode_matches_golden(name: str, direction: Direction, seq: int, msg: Message,
                               golden: bytes) -> None:
    assert encode(msg, seq=seq, signer=make_signer(KEY, direction, BOOT)) == golden
    assert len(golden) <= 94


@pytest.mark.parametrize(("name", "direction", "seq", "msg", "golden"), CASES, ids=IDS)
def test_decode_golden(name: str, direction: Direction, seq: int, msg: Message,
                       golden: bytes) -> None:
    frame = decode_one(golden)
    assert frame.msg == msg
    assert frame.seq == frame.counter == seq
    assert frame.msg_type == type(msg).TYPE
    assert frame.raw == golden and frame.offset == 0
    assert TagKey(KEY).verify(direction, BOOT, frame.mac_input, frame.tag)
    other = R if direction is H else H
    assert not TagKey(KEY).verify(other, BOOT, frame.mac_input, frame.tag)


@pytest.mark.parametrize(("name", "direction", "seq", "msg", "golden"), CASES, ids=IDS)
def test_decode_golden_byte_by_byte(name: str, direction: Direction, seq: int, msg: Message,
                                    golden: bytes) -> None:
    dec = LinkDecoder()
    got: list[LinkFrame | BadFrame] = []
    for i in range(len(golden)):
        got += dec.feed(golden[i : i + 1])
    assert [type(g) for g in got] == [LinkFrame]
    assert isinstance(got[0], LinkFrame) and got[0].msg == msg
    assert dec.flush() == []


@pytest.mark.parametrize(("name", "direction", "seq", "msg", "golden"), CASES, ids=IDS)
def test_decode_golden_with_junk_around(name: str, direction: Direction, seq: int,
                                        msg: Message, golden: bytes) -> None:
    junk_before, junk_after = b"\x00\xa5\xffnoise\xa5", b"\xa5\x4c\x01"
    dec = LinkDecoder()
    got = dec.feed(junk_before + golden + junk_after)
    frames = [g for g in got if isinstance(g, LinkFrame)]
    assert [f.msg for f in frames] == [msg]
    assert frames[0].offset == len(junk_before)
    assert [b.reason for b in dec.flush()] == ["truncated"]
    assert dec.stats.frames == 1
    assert dec.stats.bytes_skipped == len(junk_before) + len(junk_after)


def test_all_golden_frames_as_one_stream() -> None:
    stream = b"".join(c[4] for c in CASES)
    got = LinkDecoder().feed(stream)
    assert [g.msg for g in got if isinstance(g, LinkFrame)] == [c[3] for c in CASES]


def test_golden_fragments_reassemble_to_the_long_event() -> None:
    frames = [decode_one(bytes.fromhex(GOLDEN_HEX[f"fragment_{i}"])) for i in (0, 1)]
    assert all(isinstance(f.msg, Fragment) for f in frames)
    r = FragmentReassembler()
    first, second = frames[0].msg, frames[1].msg
    assert isinstance(first, Fragment) and isinstance(second, Fragment)
    assert r.add(second, 0.0) is None  # order does not matter
    assert r.add(first, 0.0) == LONG_EVENT


def test_command_frame_from_first_principles() -> None:
    """Rebuild command_start with nothing but the spec: struct, hmac, binascii."""
    payload = struct.pack(">IIBI", 2, 120000, 1, PLAN)  # §4.4 Command
    mac_input = struct.pack(">BBIB", 1, 0x02, 2, len(payload)) + payload  # §3 version..payload
    tag = hmac.new(KEY, b"rover_tui/hostlink/1" + b"H" + BOOT.to_bytes(8, "big") + mac_input,
                   hashlib.sha256).digest()[:8]  # §6.1
    body = mac_input + tag
    frame = b"\xa5\x4c" + body + struct.pack(">H", binascii.crc_hqx(body, 0xFFFF))  # §3 CRC
    assert frame == bytes.fromhex(GOLDEN_HEX["command_start"])


def test_docs_show_every_golden_vector() -> None:
    """docs/link-protocol.md §10 prints each vector; keep the two in step."""
    doc = (Path(__file__).resolve().parents[2] / "docs" / "link-protocol.md").read_text()
    flat = re.sub(r"[\s|]", "", doc).lower()
    for name, golden in GOLDEN_HEX.items():
        assert golden in flat, f"{name} is missing from docs/link-protocol.md §10"
