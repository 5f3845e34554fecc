"""The simulated P410: request -> confirm -> RANGE_INFO, timing, noise, faults, config."""

from __future__ import annotations

import math
import statistics

import pytest

from rover_tui.link.rcm import (
    ChannelizedRangeRequest,
    GetConfigConfirm,
    GetConfigRequest,
    GetStatusInfoConfirm,
    GetStatusInfoRequest,
    InvalidMessageConfirm,
    RangeConfirm,
    RangeInfo,
    RangeRequest,
    RcmConfig,
    ReadyInfo,
    SendDataConfirm,
    SendDataRequest,
    SetConfigConfirm,
    SetConfigRequest,
    SetResponseDataConfirm,
    SetResponseDataRequest,
    crc16,
    encode,
)
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import Pose2D
from rover_tui.sim.config import NlosEpisode, SimConfig
from rover_tui.sim.rcm_device import SimRcm
from rover_tui.sim.rig import SimRig
from rover_tui.sim.uart import byte_time_s

from .helpers import START, decode_rcm, range_loop, run_device, still_world

B115 = byte_time_s(115200)


NO_DROPOUTS = SimConfig(range_dropout=0.0)


def radio(config: SimConfig = NO_DROPOUTS, start: Pose2D = START) -> SimRcm:
    _, w = still_world(config, start)
    dev = SimRcm(config, DEFAULT_SITE, w)
    run_device(dev, 0.1)  # boot: READY_INFO
    return dev


def exchange(dev: SimRcm, msg, at_s: float, until_s: float | None = None):
    dev.receive(encode(msg), at_s)
    return decode_rcm(run_device(dev, until_s if until_s is not None else at_s + 0.5, at_s))


def true_range_mm(anchor_id: int, pose: Pose2D = START) -> float:
    a = DEFAULT_SITE.anchor(anchor_id)
    dz = a.z_m - DEFAULT_SITE.rover_antenna_height_m
    return 1000 * math.sqrt((a.x_m - pose.x_m) ** 2 + (a.y_m - pose.y_m) ** 2 + dz * dz)


def test_ready_info_at_power_up_and_bytes_lost_while_booting() -> None:
    _, w = still_world(SimConfig())
    dev = SimRcm(SimConfig(), DEFAULT_SITE, w, power_on_s=1.0)
    assert dev.next_event_s() == pytest.approx(1.05 + 10 * B115)
    dev.receive(encode(GetConfigRequest(3)), 1.01)  # still booting
    msgs = decode_rcm(run_device(dev, 2.0, 1.0))
    assert [m for _, m in msgs] == [ReadyInfo(0)]
    assert dev.stats.dropped_frames == 1 and dev.ready


def test_request_confirm_range_info_bytes_and_timing() -> None:
    dev = radio()
    req = RangeRequest(msg_id=0x1234, responder_id=106)
    msgs = exchange(dev, req, 0.2)
    (t_c, confirm), (t_i, info) = msgs
    assert confirm == RangeConfirm(0x1234, 0)
    assert isinstance(info, RangeInfo)
    assert info.msg_id == 0x1234 and info.responder_id == 106 and info.range_status == 0
    arrive = 0.2 + 18 * B115  # the 18-byte request on the wire
    assert t_c == pytest.approx(arrive + dev.reply_latency_s + 14 * B115)
    # conversation 8.5 ms at PII 5 (thesis fig. 2.6.5), then 58 bytes = 5.03 ms on the wire
    assert t_i == pytest.approx(arrive + 0.0085 + 58 * B115)
    assert info.stopwatch_ms == 9 and info.timestamp_ms == int((arrive + 0.0085) * 1000)
    assert info.measurement_type == 7
    assert abs(info.prm_mm - true_range_mm(106)) < 5 * 23
    assert info.req_led_flags == info.resp_led_flags == 0x08 | 0x01  # LOS, saturated < 4.9 m
    assert 0 < info.noise < 400 and 5000 < info.vpeak < 30000
    assert info.coarse_tof_bins == pytest.approx(info.prm_mm * 12752 / 2035, abs=1)


@pytest.mark.parametrize(("pii", "conversation_s"), [(4, 0.0065), (7, 0.020), (9, 0.067)])
def test_conversation_time_follows_the_pii(pii: int, conversation_s: float) -> None:
    dev = radio(SimConfig(pii=pii, range_dropout=0.0))
    msgs = exchange(dev, RangeRequest(1, 101), 0.2)
    t_i, info = msgs[-1]
    assert t_i == pytest.approx(0.2 + 18 * B115 + conversation_s + 58 * B115)
    assert info.stopwatch_ms == round(conversation_s * 1000 + 1e-9)


def test_baud_sets_the_wire_time() -> None:
    dev = radio(SimConfig(rcm_baud=57600, range_dropout=0.0))
    b = byte_time_s(57600)
    t_i = exchange(dev, RangeRequest(1, 101), 0.2)[-1][0]
    assert t_i == pytest.approx(0.2 + 18 * b + 0.0085 + 58 * b)  # 10 ms per RANGE_INFO


def test_user_data_lengthens_the_conversation() -> None:
    dev = radio()
    t_i, _info = exchange(dev, RangeRequest(1, 101, data=bytes(10)), 0.2)[-1]
    extra = 3 * 32 * 2**5 * 1e-7  # ceil(10/4) * 32 * 2^PII * 0.1 us (protocols 1.7)
    assert t_i == pytest.approx(0.2 + 28 * B115 + 0.0085 + extra + 58 * B115)


def test_noise_statistics_and_bias_over_2000_ranges() -> None:
    cfg = SimConfig(seed=11, range_dropout=0.0, range_bias_mm=((103, 40.0),))
    rig = SimRig(cfg, start=START)
    infos = range_loop(rig, 2000, anchors=(101, 103))
    by = {a: [i.prm_mm for i in infos if i.responder_id == a] for a in (101, 103)}
    for anchor, bias in ((101, 0.0), (103, 40.0)):
        errs = [p - true_range_mm(anchor) for p in by[anchor]]
        assert statistics.fmean(errs) == pytest.approx(bias, abs=2.5)  # 3 x 23/sqrt(1000)
        assert statistics.pstdev(errs) == pytest.approx(23.0, rel=0.08)
    prm_err = [i.prm_err_mm for i in infos]
    assert statistics.fmean(prm_err) == pytest.approx(23.0, rel=0.03)
    assert 0 < statistics.pstdev(prm_err) < 5  # "~ sigma with a little variation"
    cre_err = [i.cre_mm - true_range_mm(i.responder_id) - (40 if i.responder_id == 103 else 0)
               for i in infos]
    # CRE: ~10 % of 2.6 m, doubled because saturated
    assert statistics.pstdev(cre_err) == pytest.approx(0.2 * 2618, rel=0.1)
    frac = 0.1 + 0.2 * 2.618 / 100  # 10 % at short range, growing to 30 % at 100 m
    assert statistics.fmean(i.cre_err_mm for i in infos) == pytest.approx(frac * 2618, rel=0.02)
    # FRE: the on-board filter averages, its mean stays on the PRM's
    fre = [i.fre_mm - true_range_mm(101) for i in infos if i.responder_id == 101][10:]
    assert abs(statistics.fmean(fre)) < 5 and statistics.pstdev(fre) < 20
    zero = sum(i.fre_err_mm == 0 for i in infos) / len(infos)
    assert 0.05 < zero < 0.6  # "most measurements are rejected" by FRE-error-0 when saturated
    # the ranging rate is UART-limited: request + conversation + 5 ms RANGE_INFO
    assert 2000 / rig.now_s == pytest.approx(1 / (18 * B115 + 0.0085 + 58 * B115), rel=0.05)


def test_fre_error_zero_is_common_when_not_saturated() -> None:
    far = Pose2D(0.0, -1.0, 0.0)  # 5.04 m from anchor 106: beyond 4.9 m, no saturation
    rig = SimRig(SimConfig(seed=3, range_dropout=0.0), start=far)
    infos = range_loop(rig, 400, anchors=(106,))
    assert all(i.req_led_flags == 0x08 for i in infos)
    zero = sum(i.fre_err_mm == 0 for i in infos[10:]) / len(infos[10:])
    assert 0.3 < zero < 0.8


def test_dropouts_are_timeouts_without_ranges() -> None:
    rig = SimRig(SimConfig(seed=5, range_dropout=0.2), start=START)
    infos = range_loop(rig, 1000)
    timeouts = [i for i in infos if i.range_status == 1]
    assert len(timeouts) / len(infos) == pytest.approx(0.2, abs=0.04)
    t = timeouts[0]
    assert (t.prm_mm, t.cre_mm, t.fre_mm, t.measurement_type, t.req_led_flags) == (0, 0, 0, 0, 0)
    assert t.stopwatch_ms == round(1.5 * 8.5)  # the radio waits 1.5 conversations
    assert rig.rcm.stats.timeouts == len(timeouts)


def test_nlos_episode_flags_and_bias_only_inside_the_window() -> None:
    ep = NlosEpisode(anchor=106, bias_mm=300.0, from_s=2.0, to_s=4.0, sigma_mm=60.0)
    rig = SimRig(SimConfig(seed=2, range_dropout=0.0, nlos=(ep,)), start=START)
    infos = range_loop(rig, 600, anchors=(101, 106))
    t_of = {i.msg_id: i.timestamp_ms / 1000 for i in infos}
    inside = [i for i in infos if i.responder_id == 106 and 2.0 <= t_of[i.msg_id] < 4.0]
    outside = [i for i in infos if i.responder_id == 106 and not 2.0 <= t_of[i.msg_id] < 4.0]
    assert len(inside) > 50 and len(outside) > 50
    assert all(i.req_led_flags == 0x10 and i.resp_led_flags == 0x10 for i in inside)
    assert all(i.req_led_flags & 0x08 and not i.req_led_flags & 0x10 for i in outside)
    err_in = statistics.fmean(i.prm_mm - true_range_mm(106) for i in inside)
    err_out = statistics.fmean(i.prm_mm - true_range_mm(106) for i in outside)
    assert err_in == pytest.approx(300.0, abs=25) and abs(err_out) < 8
    assert statistics.fmean(i.prm_err_mm for i in inside) == pytest.approx(60, rel=0.05)
    assert statistics.fmean(i.vpeak for i in inside) < 0.5 * statistics.fmean(
        i.vpeak for i in outside)  # attenuated
    other = [i for i in infos if i.responder_id == 101]
    assert all(not i.req_led_flags & 0x10 for i in other)


def test_busy_radio_rejects_a_second_request() -> None:
    dev = radio()
    dev.receive(encode(RangeRequest(1, 101)), 0.2)
    dev.receive(encode(RangeRequest(2, 103)), 0.2015)  # arrives inside conversation 1
    msgs = [m for _, m in decode_rcm(run_device(dev, 0.5, 0.2))]
    assert RangeConfirm(1, 0) in msgs and RangeConfirm(2, 1) in msgs
    infos = [m for m in msgs if isinstance(m, RangeInfo)]
    assert [i.msg_id for i in infos] == [1] and infos[0].range_status == 0
    assert dev.stats.busy_rejects == 1


@pytest.mark.parametrize("responder", [999, 102])  # not an anchor; our own id
def test_unknown_node_times_out(responder: int) -> None:
    dev = radio()
    msgs = exchange(dev, RangeRequest(7, responder), 0.2)
    assert msgs[0][1] == RangeConfirm(7, 0)
    t_i, info = msgs[1]
    assert info.range_status == 1 and info.responder_id == responder
    assert t_i == pytest.approx(0.2 + 18 * B115 + 1.5 * 0.0085 + 58 * B115)


def test_anchor_out_of_range_and_broadcast() -> None:
    dev = radio(SimConfig(range_dropout=0.0, anchors_in_range=(101, 103)))
    assert exchange(dev, RangeRequest(1, 106), 0.2)[1][1].range_status == 1
    assert exchange(dev, RangeRequest(2, 103), 0.3)[1][1].range_status == 0
    msgs = exchange(dev, RangeRequest(3, 0xFFFFFFFF), 0.4)
    assert [m for _, m in msgs] == [RangeConfirm(3, 3)]


def test_channelized_request_uses_its_code_channel() -> None:
    dev = radio()
    ok = exchange(dev, ChannelizedRangeRequest(1, 101, code_channel=0), 0.2)
    assert ok[1][1].range_status == 0
    other = exchange(dev, ChannelizedRangeRequest(2, 101, code_channel=3), 0.3)
    assert other[1][1].range_status == 1


def test_get_set_config_round_trip_and_persistence() -> None:
    dev = radio()
    (_, got), = exchange(dev, GetConfigRequest(5), 0.2)
    assert isinstance(got, GetConfigConfirm) and got.status == 0
    assert got.config == RcmConfig(node_id=102, pii=5) and got.timestamp_ms == 200
    new = RcmConfig(node_id=77, pii=7, antenna_mode=1, tx_gain=40, persist=0)
    assert [m for _, m in exchange(dev, SetConfigRequest(6, new), 0.3)] == [SetConfigConfirm(6, 0)]
    (_, got), = exchange(dev, GetConfigRequest(7), 0.4)
    assert got.config == new
    # the new PII changes the conversation time; the antenna mode is the default; gain vPeak
    t_i, info = exchange(dev, RangeRequest(8, 106, antenna_mode=0xFF), 0.5)[-1]
    assert t_i == pytest.approx(0.5 + 18 * B115 + 0.020 + 58 * B115)
    assert info.antenna_mode == 0x11 and info.vpeak < 8000
    # RAM only: a power cycle restores the flash config; persist 1 survives it
    dev.power_off(0.6)
    dev.power_on(0.7)
    run_device(dev, 0.8, 0.7)
    assert exchange(dev, GetConfigRequest(9), 0.8)[0][1].config.node_id == 102
    exchange(dev, SetConfigRequest(10, RcmConfig(node_id=55, pii=6, persist=1)), 0.9)
    dev.power_off(1.0)
    dev.power_on(1.1)
    run_device(dev, 1.2, 1.1)
    cfg = exchange(dev, GetConfigRequest(11), 1.2)[0][1].config
    assert (cfg.node_id, cfg.pii, cfg.persist) == (55, 6, 0)


def test_antenna_toggle_alternates_a_and_b() -> None:
    dev = radio()
    exchange(dev, SetConfigRequest(1, RcmConfig(node_id=102, pii=5, antenna_mode=0x80)), 0.2)
    modes = [exchange(dev, RangeRequest(k, 101, antenna_mode=0xFF), 0.3 + 0.05 * k)[-1][1]
             .antenna_mode for k in range(4)]
    assert modes == [0x00, 0x11, 0x00, 0x11]


def test_other_requests_are_confirmed() -> None:
    dev = radio()
    (_, st), = exchange(dev, GetStatusInfoRequest(1), 0.2)
    assert isinstance(st, GetStatusInfoConfirm) and st.model == 2 and st.status == 0
    assert [m for _, m in exchange(dev, SendDataRequest(2, data=b"hi"), 0.3)] == [
        SendDataConfirm(2, 0)]
    assert [m for _, m in exchange(dev, SetResponseDataRequest(3, data=b"x"), 0.4)] == [
        SetResponseDataConfirm(3, 0)]


def _frame(payload: bytes) -> bytes:
    return (b"\xa5\xa5" + len(payload).to_bytes(2, "big") + payload
            + crc16(payload).to_bytes(2, "big"))


def test_invalid_messages() -> None:
    dev = radio()
    # a type no host sends (a RANGE_CONFIRM): unrecognized, status 8
    assert [m for _, m in exchange(dev, RangeConfirm(4, 0), 0.2)] == [
        InvalidMessageConfirm(4, 0x0103, 4, 8)]
    # an unknown type with a good CRC
    dev.receive(_frame(bytes.fromhex("00f0 0005")), 0.3)
    assert [m for _, m in decode_rcm(run_device(dev, 0.4, 0.3))] == [
        InvalidMessageConfirm(5, 0x00F0, 5, 8)]
    # a known type with the wrong size: status 5
    dev.receive(_frame(bytes.fromhex("0002 0006 00")), 0.4)
    assert [m for _, m in decode_rcm(run_device(dev, 0.5, 0.4))] == [
        InvalidMessageConfirm(6, 0x0002, 6, 5)]
    # a SET_CONFIG with PII 12 (bad_payload): SET_CONFIG_CONFIRM status 3
    bad = bytearray(encode(SetConfigRequest(7, RcmConfig(node_id=102, pii=7))))
    bad[4 + 8 + 1] = 12
    payload = bytes(bad[4:-2])
    dev.receive(_frame(payload), 0.5)
    assert [m for _, m in decode_rcm(run_device(dev, 0.6, 0.5))] == [SetConfigConfirm(7, 3)]
    # a bad CRC is dropped silently
    frame = bytearray(encode(GetConfigRequest(8)))
    frame[-1] ^= 0xFF
    dev.receive(bytes(frame), 0.6)
    assert run_device(dev, 0.7, 0.6) == []
    assert dev.stats.invalid == 4 and dev.stats.dropped_frames == 1


def test_moving_rover_ranges_follow_the_truth() -> None:
    from rover_tui.nav.types import WheelCommand

    rig = SimRig(SimConfig(seed=9, range_dropout=0.0, range_sigma_mm=0.0), start=START)
    rig.motors.set(WheelCommand(70.0, 50.0))
    infos = range_loop(rig, 300, anchors=(106,))
    # anchor 106 is straight ahead: the range shrinks at ~7 cm/s, FRV follows
    late = infos[-50:]
    assert statistics.fmean(i.frv_mm_s for i in late) == pytest.approx(-70 * 0.97, rel=0.1)
    for i in infos[::25]:
        truth = rig.world.truth_at(i.timestamp_ms / 1000.0 + (rig.rcm.power_on_s or 0.0))
        r = true_range_mm(106, truth.pose)
        assert abs(i.prm_mm - r) <= 8  # 1 ms timestamp resolution x 7 cm/s + rounding
