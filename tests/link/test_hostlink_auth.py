"""Host-link authentication: key loading, tags, and what the endpoints refuse (§6)."""

from __future__ import annotations

import binascii
import hashlib
import hmac
from collections.abc import Sequence
from pathlib import Path

import pytest

from rover_tui.errors import ConfigError, LinkProtocolError
from rover_tui.link.hostlink import (
    Command,
    HostHeartbeat,
    LinkDecoder,
    LinkFrame,
    MsgType,
    Reason,
    RoverHeartbeat,
    Unsupported,
    build_frame,
    encode,
)
from rover_tui.link.hostlink_auth import (
    KEY_MIN_BYTES,
    Direction,
    ReplayGuard,
    TagKey,
    check_key,
    key_from_hex,
    load_key,
    load_key_file,
    make_signer,
    new_boot_id,
    new_key_hex,
)
from rover_tui.link.hostlink_session import (
    AuthRejected,
    CommandAcked,
    CommandFailed,
    CommandReceived,
    HeartbeatReceived,
    HostEndpoint,
    PeerUnsupported,
    RoverEndpoint,
    RoverRebooted,
    TelemetryReceived,
)
from rover_tui.nav.types import OperatorCommand, RunState
from tests.link.test_hostlink_golden import TELEMETRY
from tests.link.test_hostlink_helpers import (
    BOOT,
    KEY,
    OTHER_KEY,
    ROVER_ID,
    Pair,
    host_frame,
    rover_frame,
)

KEY_HEX = KEY.hex()

# --- Keys ----------------------------------------------------------------------------------


def test_hex_keys_parse_with_separators_and_prefix() -> None:
    assert key_from_hex(KEY_HEX) == KEY
    assert key_from_hex("0x" + KEY_HEX.upper()) == KEY
    assert key_from_hex(":".join(KEY_HEX[i : i + 2] for i in range(0, 64, 2))) == KEY
    assert key_from_hex(KEY_HEX[:32] + "\n  " + KEY_HEX[32:]) == KEY


@pytest.mark.parametrize(("text", "problem"), [
    ("00112233445566778899aabbccddee", "too short"),  # 15 bytes
    ("0011223", "odd number"),
    ("zz" * 16, "expected hex digits"),
    ("", "too short"),
])
def test_bad_hex_keys_are_config_errors_that_never_echo_the_key(text: str,
                                                                 problem: str) -> None:
    with pytest.raises(ConfigError, match=problem) as err:
        key_from_hex(text)
    assert err.value.issues[0].field == "key"
    if len(text) > 4:
        assert text not in str(err.value)


def test_minimum_key_length_is_enforced_on_raw_bytes() -> None:
    assert check_key(bytes(KEY_MIN_BYTES)) == bytes(KEY_MIN_BYTES)
    with pytest.raises(ConfigError, match="at least 16 bytes"):
        check_key(bytes(KEY_MIN_BYTES - 1))
    with pytest.raises(ConfigError, match="expected bytes"):
        check_key("not bytes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        HostEndpoint(b"short")
    with pytest.raises(ConfigError):
        RoverEndpoint(b"short", 1, 1)


def test_key_files_hold_hex_text_with_comments(tmp_path: Path) -> None:
    path = tmp_path / "link.key"
    path.write_text(f"# rover 3 link key\n{KEY_HEX[:32]}\n{KEY_HEX[32:]}\n")
    assert load_key_file(path) == KEY
    assert load_key(key_file=path) == KEY
    assert load_key(hex_key=KEY_HEX) == KEY


def test_key_file_problems_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found") as err:
        load_key_file(tmp_path / "missing.key")
    assert err.value.issues[0].file == str(tmp_path / "missing.key")
    assert err.value.issues[0].field is None  # the file is the key: no "field 'key'"
    binary = tmp_path / "binary.key"
    binary.write_bytes(bytes(range(200, 240)))
    with pytest.raises(ConfigError, match=r"not hex text \(byte 0 is not ASCII\)"):
        load_key_file(binary)
    with pytest.raises(ConfigError, match="cannot read link key file: Is a directory"):
        load_key_file(tmp_path)  # as for a file it may not read: the OS's reason
    short = tmp_path / "short.key"
    short.write_text("abcd\n")
    with pytest.raises(ConfigError, match="too short") as err:
        load_key_file(short)
    assert err.value.issues[0].file == str(short)
    with pytest.raises(ConfigError, match="exactly one"):
        load_key()
    with pytest.raises(ConfigError, match="exactly one"):
        load_key(hex_key=KEY_HEX, key_file=short)


def test_fresh_keys_and_boot_ids() -> None:
    assert len(key_from_hex(new_key_hex())) == 32
    assert len(key_from_hex(new_key_hex(4))) == KEY_MIN_BYTES
    assert 0 <= new_boot_id() < 2**64
    assert "00010203" not in repr(TagKey(KEY))


# --- Tags and the replay guard ----------------------------------------------------------------


def test_tag_is_truncated_hmac_sha256_over_domain_direction_boot_and_frame() -> None:
    mac_input = b"\x01\x02\x00\x00\x00\x05\x00"
    expected = hmac.new(KEY, b"rover_tui/hostlink/1R" + BOOT.to_bytes(8, "big") + mac_input,
                        hashlib.sha256).digest()[:8]
    tk = TagKey(KEY)
    assert tk.tag(Direction.ROVER_TO_HOST, BOOT, mac_input) == expected
    assert make_signer(KEY, Direction.ROVER_TO_HOST, BOOT)(mac_input) == expected
    assert tk.verify(Direction.ROVER_TO_HOST, BOOT, mac_input, expected)
    assert not tk.verify(Direction.HOST_TO_ROVER, BOOT, mac_input, expected)
    assert not tk.verify(Direction.ROVER_TO_HOST, BOOT + 1, mac_input, expected)
    assert not tk.verify(Direction.ROVER_TO_HOST, BOOT, mac_input + b"\x00", expected)
    assert not TagKey(OTHER_KEY).verify(Direction.ROVER_TO_HOST, BOOT, mac_input, expected)


def test_replay_guard() -> None:
    g = ReplayGuard()
    assert g.check(1, b"t1") == "fresh"
    g.accept(1, b"t1")
    assert g.check(1, b"t1") == "duplicate"
    assert g.check(1, b"xx") == "replay"
    assert g.check(0, b"t0") == "replay"
    assert g.check(5, b"t5") == "fresh"
    assert ReplayGuard().check(0, b"") == "replay"


# --- Rover refuses -------------------------------------------------------------------------

START = Command(request_id=10, rover_time_ref_ms=0, command=OperatorCommand.START, plan_id=0)
ESTOP = Command(request_id=10, rover_time_ref_ms=0, command=OperatorCommand.ESTOP)


def rover() -> RoverEndpoint:
    return RoverEndpoint(KEY, ROVER_ID, BOOT)


def commands(events: Sequence[object]) -> list[CommandReceived]:
    return [e for e in events if isinstance(e, CommandReceived)]


def test_wrong_key_is_refused_and_not_answered() -> None:
    r = rover()
    events = r.receive(host_frame(ESTOP, 10, key=OTHER_KEY), 0.0)
    assert events == [AuthRejected("bad_tag", 10, MsgType.COMMAND, 0.0)]
    assert r.outgoing() == [] and r.auth_hwm == 0


def test_a_replayed_frame_is_refused() -> None:
    r = rover()
    frame = host_frame(ESTOP, 10)
    assert len(commands(r.receive(frame, 0.0))) == 1
    assert r.receive(frame, 0.1) == []  # an exact radio duplicate: dropped silently
    assert r.stats(0.1).duplicates == 1
    r.receive(host_frame(HostHeartbeat(1, RunState.IDLE, 0, 0), 11), 0.2)
    events = r.receive(frame, 0.3)  # replayed later
    assert events == [AuthRejected("replay", 10, MsgType.COMMAND, 0.3)]


def test_counter_rollback_is_refused_even_with_a_valid_tag() -> None:
    r = rover()
    r.receive(host_frame(HostHeartbeat(1, RunState.IDLE, 0, 0), 50), 0.0)
    later = Command(request_id=40, rover_time_ref_ms=0, command=OperatorCommand.ESTOP)
    events = r.receive(host_frame(later, 49), 0.1)
    assert [type(e) for e in events] == [AuthRejected] and not commands(events)
    assert r.auth_hwm == 50


def test_a_tampered_byte_is_caught_by_the_crc_or_the_tag() -> None:
    r = rover()
    frame = bytearray(host_frame(ESTOP, 10))
    frame[15] ^= 0x01  # command byte: ESTOP -> another command
    assert r.receive(bytes(frame), 0.0) == []  # CRC mismatch: line noise, not an attack
    assert r.stats(0.0).crc_errors == 1
    body = bytes(frame[2:-2])
    forged = bytes(frame[:-2]) + binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "big")
    events = r.receive(forged, 0.1)  # attacker recomputed the CRC: the tag fails
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["bad_tag"]
    assert not commands(events)


def test_a_rover_frame_reflected_back_is_refused() -> None:
    r = rover()
    r.poll(0.0)
    (heartbeat,) = r.outgoing()
    events = r.receive(heartbeat, 0.1)
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["bad_tag"]


def test_a_frame_for_another_rover_boot_is_refused() -> None:
    r = RoverEndpoint(KEY, ROVER_ID, BOOT + 1)
    events = r.receive(host_frame(ESTOP, 10), 0.0)
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["bad_tag"]


def test_unsupported_answers_only_authenticated_frames() -> None:
    r = rover()
    stranger = build_frame(0x30, 5, b"", make_signer(OTHER_KEY, Direction.HOST_TO_ROVER, BOOT))
    assert r.receive(stranger, 0.0) == [] and r.outgoing() == []
    friend = build_frame(0x30, 5, b"", make_signer(KEY, Direction.HOST_TO_ROVER, BOOT))
    r.receive(friend, 0.1)
    (answer,) = r.outgoing()
    (frame,) = LinkDecoder().feed(answer)
    assert isinstance(frame, LinkFrame) and frame.msg == Unsupported(0x30, 1, 5)
    r.receive(friend, 0.2)  # a duplicate is not answered twice
    assert r.outgoing() == []


# --- Host refuses ---------------------------------------------------------------------------

HB = RoverHeartbeat(ROVER_ID, RunState.IDLE, 0, 1000, BOOT, 0)


def test_host_needs_a_heartbeat_before_it_trusts_anything() -> None:
    h = HostEndpoint(KEY)
    events = h.receive(rover_frame(TELEMETRY, 1), 0.0)
    assert events == [AuthRejected("unknown_boot", 1, MsgType.TELEMETRY, 0.0)]
    assert not h.ready
    events = h.receive(rover_frame(HB, 2) + rover_frame(TELEMETRY, 3), 0.1)
    assert [type(e) for e in events][-2:] == [HeartbeatReceived, TelemetryReceived]
    assert h.ready and h.boot_id == BOOT


def test_host_refuses_wrong_key_replays_and_duplicates() -> None:
    h = HostEndpoint(KEY)
    h.receive(rover_frame(HB, 1), 0.0)
    assert [e.reason for e in h.receive(rover_frame(TELEMETRY, 2, key=OTHER_KEY), 0.1)
            if isinstance(e, AuthRejected)] == ["bad_tag"]
    tel = rover_frame(TELEMETRY, 3)
    assert len(h.receive(tel, 0.2)) == 1
    assert h.receive(tel, 0.3) == []  # duplicate
    h.receive(rover_frame(TELEMETRY, 4), 0.4)
    assert [e.reason for e in h.receive(tel, 0.5) if isinstance(e, AuthRejected)] == ["replay"]
    s = h.stats(0.5)
    assert (s.duplicates, s.auth_failures, s.frames_received, s.frames_lost) == (1, 2, 3, 1)


def test_host_refuses_an_old_boots_heartbeat_and_other_rovers() -> None:
    h = HostEndpoint(KEY, rover_id=ROVER_ID)
    old = rover_frame(HB, 1)
    h.receive(old, 0.0)
    new_hb = RoverHeartbeat(ROVER_ID, RunState.IDLE, 0, 10, BOOT + 7, 0)
    events = h.receive(rover_frame(new_hb, 1, boot_id=BOOT + 7), 1.0)
    assert any(isinstance(e, RoverRebooted) for e in events) and h.boot_id == BOOT + 7
    events = h.receive(old, 2.0)  # replaying the previous boot's heartbeat
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["stale_boot"]
    assert h.boot_id == BOOT + 7
    other = RoverHeartbeat(ROVER_ID + 1, RunState.IDLE, 0, 10, BOOT + 9, 0)
    events = h.receive(rover_frame(other, 1, boot_id=BOOT + 9), 3.0)
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["wrong_rover"]


# --- Sessions across restarts ----------------------------------------------------------------


def test_a_restarted_host_works_after_reading_the_heartbeat() -> None:
    p = Pair.make().connect()
    for cmd in (OperatorCommand.PAUSE, OperatorCommand.ABORT):
        p.host.command(cmd, p.now_s)
        p.pump()
    hwm = p.rover.auth_hwm
    assert hwm > 2
    fresh = HostEndpoint(KEY, counter_offset=5000)  # the TUI restarted: no counter yet
    p.host = fresh
    p.host_events.clear()
    p.run(1.0)  # the next rover heartbeat announces the high-water mark
    assert fresh.ready
    rid = fresh.command(OperatorCommand.ESTOP, p.now_s)
    assert rid == hwm + 5000  # clear of anything the dead TUI may still have in flight
    p.pump()
    acks = p.host_of(CommandAcked)
    assert len(acks) == 1 and acks[0].accepted  # type: ignore[union-attr]
    assert p.rover.stats(p.now_s).auth_failures == 0


def test_a_rover_reboot_invalidates_old_frames() -> None:
    p = Pair.make(auto=False).connect()
    p.host.command(OperatorCommand.ABORT, p.now_s)
    captured = p.host.outgoing()
    assert len(captured) == 1
    assert len(commands(p.rover.receive(captured[0], p.now_s))) == 1
    p.rover = RoverEndpoint(KEY, ROVER_ID, BOOT ^ 0xFFFF)  # reboot: new boot id
    events = p.rover.receive(captured[0], p.now_s)
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["bad_tag"]
    p.poll()
    p.pump()  # the new heartbeat reaches the host
    failed = p.host_of(CommandFailed)
    assert [(f.reason, f.outcome_known) for f in failed] == [  # type: ignore[union-attr]
        (Reason.ROVER_REBOOTED, False)]
    assert p.host_of(RoverRebooted) and p.host.boot_id == BOOT ^ 0xFFFF
    p.auto = True
    p.host.command(OperatorCommand.ESTOP, p.now_s)
    p.pump()
    assert p.host_of(CommandAcked)


def test_unsupported_reaches_the_host_as_a_failed_request() -> None:
    p = Pair.make().connect()
    rid = p.host.command(OperatorCommand.RESET, p.now_s)
    (frame,) = p.host.outgoing()
    (lf,) = LinkDecoder().feed(frame)
    assert isinstance(lf, LinkFrame)
    # Pretend the rover is older: answer this very frame with Unsupported.
    answer = rover_frame(Unsupported(MsgType.COMMAND, 1, lf.seq), 1000)
    events = p.host.receive(answer, p.now_s)
    assert any(isinstance(e, PeerUnsupported) for e in events)
    failed = [e for e in events if isinstance(e, CommandFailed)]
    assert [(f.request_id, f.reason, f.outcome_known) for f in failed] == [
        (rid, Reason.UNSUPPORTED, True)]


def test_telemetry_from_a_rover_with_the_wrong_key_is_not_shown() -> None:
    h = HostEndpoint(KEY)
    h.receive(rover_frame(HB, 1), 0.0)
    events = h.receive(encode(TELEMETRY, seq=2), 0.1)  # untagged (zero tag)
    assert [e.reason for e in events if isinstance(e, AuthRejected)] == ["bad_tag"]
    assert not any(isinstance(e, TelemetryReceived) for e in events)


def test_a_reused_request_id_is_refused_not_answered_with_another_ack() -> None:
    """A restarted TUI that lands on its predecessor's ids (same offset here, on purpose)
    gets a refusal, never the predecessor's answer."""
    p = Pair.make().connect()
    old_rid = p.host.command(OperatorCommand.PAUSE, p.now_s)
    in_flight = p.host.outgoing()  # the old TUI dies with this frame on the air
    p.host = HostEndpoint(KEY, counter_offset=1024)
    p.host_events.clear()
    p.rover.send_heartbeat(p.now_s)  # still announces the old high-water mark
    for f in p.rover.outgoing():
        p.host.receive_packet(f, p.now_s)
    rid = p.host.command(OperatorCommand.RESET, p.now_s)
    assert rid == old_rid
    for f in in_flight:  # the predecessor's frame lands first and runs
        p.app(p.rover.receive_packet(f, p.now_s))
    p.pump()
    p.run(1.0)
    acks = p.host_of(CommandAcked)
    assert [(a.request_id, a.accepted, a.reason) for a in acks] == [  # type: ignore[union-attr]
        (rid, False, Reason.BAD_REQUEST)]


def test_the_default_counter_offset_is_random_above_the_margin() -> None:
    for _ in range(3):
        h = HostEndpoint(KEY)
        h.receive(rover_frame(HB, 1), 0.0)
        rid = h.command(OperatorCommand.PAUSE, 0.0)
        assert 1024 <= rid < 1024 + 2**20
    with pytest.raises(LinkProtocolError):
        HostEndpoint(KEY, counter_offset=0)
