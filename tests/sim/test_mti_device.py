"""The simulated MTi-3: WakeUp handshake, config state, output configuration, MTData2 values."""

from __future__ import annotations

import itertools
import math
import statistics

import pytest

from rover_tui.link.framing import BadFrame
from rover_tui.link.xbus import (
    DeviceID,
    Error,
    FirmwareRev,
    GoToConfig,
    GoToConfigAck,
    GoToMeasurement,
    MtData2,
    OutputConfigEntry,
    ProductCode,
    ReqDID,
    ReqFWRev,
    ReqProductCode,
    Reset,
    ResetAck,
    SetOutputConfiguration,
    SetOutputConfigurationAck,
    WakeUp,
    WakeUpAck,
    Xdi,
    encode,
)
from rover_tui.nav.geometry import wrap_deg
from rover_tui.nav.types import Pose2D, WheelCommand
from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.config import SimConfig
from rover_tui.sim.mti_device import MtiState, SimMti
from rover_tui.sim.mti_model import (
    apply_output_configuration,
    euler_from_quat,
    in_frame,
    quat_from_euler,
    to_sensor,
)
from rover_tui.sim.uart import byte_time_s

from .helpers import START, decode_xbus, run_device, still_world

B115 = byte_time_s(115200)
EULER_CFG = (
    (Xdi.PACKET_COUNTER, 0xFFFF), (Xdi.SAMPLE_TIME_FINE, 0xFFFF), (Xdi.EULER_ANGLES, 100),
    (Xdi.FREE_ACCELERATION, 100), (Xdi.STATUS_WORD, 0xFFFF),
)  # fmt: skip


DEFAULT = SimConfig()


def imu(config: SimConfig = DEFAULT, start: Pose2D = START):
    clock, w = still_world(config, start)
    return clock, w, SimMti(config, w)


def configure(dev: SimMti, entries, at_s: float) -> list:
    """WakeUpAck at once after WakeUp, then SetOutputConfiguration; returns replies."""
    first = decode_xbus(run_device(dev, at_s))
    assert [m for _, m in first] == [WakeUp()]
    dev.receive(encode(WakeUpAck()), first[0][0] + 0.01)
    dev.receive(encode(SetOutputConfiguration(tuple(entries))), first[0][0] + 0.02)
    return [m for _, m in decode_xbus(run_device(dev, at_s + 0.2, first[0][0]))]


def stream(dev: SimMti, start_s: float, seconds: float) -> list[tuple[float, MtData2]]:
    dev.receive(encode(GoToMeasurement()), start_s)
    return [(t, m) for t, m in decode_xbus(run_device(dev, start_s + seconds, start_s))
            if isinstance(m, MtData2)]


def test_wakeup_ack_within_500_ms_keeps_config() -> None:
    _, _, dev = imu()
    ((t_w, msg),) = decode_xbus(run_device(dev, 0.1))
    assert msg == WakeUp() and t_w == pytest.approx(0.05 + 5 * B115)
    dev.receive(encode(WakeUpAck()), t_w + 0.45)
    assert decode_xbus(run_device(dev, 2.0, t_w)) == []  # no stream: still in Config
    assert dev.state is MtiState.CONFIG


def test_without_wakeup_ack_it_measures_with_the_factory_output() -> None:
    _, _, dev = imu()
    msgs = decode_xbus(run_device(dev, 1.6))
    assert msgs[0][1] == WakeUp()
    data = [(t, m) for t, m in msgs if isinstance(m, MtData2)]
    assert dev.state is MtiState.MEASUREMENT
    assert data[0][0] > msgs[0][0] + 0.5  # only after the 500 ms window
    first = data[0][1]
    assert first.packet_counter == 0 and first.quaternion is not None
    assert first.euler_deg is None and first.sample_time_fine is None  # factory: quat + counter
    assert [m.packet_counter for _, m in data] == list(range(len(data)))
    assert len(data) / (data[-1][0] - data[0][0]) == pytest.approx(100, rel=0.03)
    # yaw of the quaternion ~ heading 90 deg (ENU, offset 0)
    yaw = math.degrees(euler_from_quat(first.quaternion)[2])
    assert yaw == pytest.approx(90.0, abs=5)


def test_writes_handled_in_one_poll_are_answered_once() -> None:
    # WakeUpAck cancels the wake-up deadline while later writes are still queued: each of
    # them must still be handled exactly once (it once was twice: the cancel rebuilt the
    # event list the poll was walking).
    _, _, dev = imu()
    ((t_w, _),) = decode_xbus(run_device(dev, 0.1))
    for msg in (WakeUpAck(), GoToConfig(), ReqDID()):
        dev.receive(encode(msg), t_w + 0.01)
    replies = [m for t in (t_w + 0.05, t_w + 0.5, t_w + 1.0)
               for _, m in decode_xbus([(t, dev.poll(t))])]
    assert replies == [GoToConfigAck(), DeviceID(0x03881234)]
    assert dev.state is MtiState.CONFIG


def test_late_wakeup_ack_is_too_late() -> None:
    _, _, dev = imu()
    ((t_w, _),) = decode_xbus(run_device(dev, 0.1))
    dev.receive(encode(WakeUpAck()), t_w + 0.52)
    run_device(dev, 1.0, t_w)
    assert dev.state is MtiState.MEASUREMENT


def test_config_requests_and_errors() -> None:
    _, _, dev = imu(SimConfig(imu_rate_hz=20))
    replies = configure(dev, EULER_CFG, 0.1)
    assert replies == [SetOutputConfigurationAck(tuple(OutputConfigEntry(*e) for e in EULER_CFG))]
    for req, ans in ((ReqDID(), DeviceID(0x03881234)), (ReqFWRev(), FirmwareRev(1, 8, 2)),
                     (ReqProductCode(), ProductCode("MTi-3-8A7G6")),
                     (GoToConfig(), GoToConfigAck())):
        dev.receive(encode(req), 0.5)
        assert [m for _, m in decode_xbus(run_device(dev, 0.6, 0.5))] == [ans]
    assert (dev.device_id >> 16) == 0x0388
    # a MID the device does not take (a DeviceID sent to it), and an unknown MID
    dev.receive(encode(DeviceID(1)), 0.7)
    dev.receive(bytes.fromhex("FA FF 77 00 8A"), 0.71)
    assert [m for _, m in decode_xbus(run_device(dev, 0.8, 0.7))] == [Error(0x04), Error(0x04)]
    bad = bytearray(encode(ReqDID()))
    bad[-1] ^= 1
    dev.receive(bytes(bad), 0.8)
    assert run_device(dev, 0.9, 0.8) == []  # bad checksum: dropped
    # an empty SetOutputConfiguration is a query
    dev.receive(encode(SetOutputConfiguration(())), 0.9)
    (ack,) = [m for _, m in decode_xbus(run_device(dev, 1.0, 0.9))]
    assert len(ack.entries) == 5


def test_set_output_configuration_is_honoured() -> None:
    _, _, dev = imu()
    entries = ((Xdi.PACKET_COUNTER, 0), (Xdi.EULER_ANGLES | 0x3, 20), (Xdi.FREE_ACCELERATION, 30),
               (Xdi.RATE_OF_TURN, 500), (Xdi.UTC_TIME, 10), (Xdi.ACCELERATION | 0x8, 0xFFFF))
    (ack,) = configure(dev, entries, 0.1)
    assert ack.entries == (
        (Xdi.PACKET_COUNTER, 0xFFFF),  # time items: rate ignored
        (Xdi.EULER_ANGLES | 0x3, 20),  # float64 kept
        (Xdi.FREE_ACCELERATION, 25),  # 30 Hz -> the divisor of 100 below it
        (Xdi.RATE_OF_TURN, 100),  # capped at 100 Hz
        (Xdi.ACCELERATION, 0xFFFF),  # frame bits dropped on a non-orientation item
    )  # UtcTime: no GNSS on an MTi-3, left out
    data = stream(dev, 0.5, 2.0)
    n = {f: sum(getattr(m, f) is not None for _, m in data)
         for f in ("euler_deg", "free_acc_m_s2", "rate_of_turn_rad_s", "packet_counter")}
    assert n["rate_of_turn_rad_s"] == pytest.approx(200, abs=2)
    assert n["euler_deg"] == pytest.approx(40, abs=1)
    assert n["free_acc_m_s2"] == pytest.approx(50, abs=1)
    assert n["packet_counter"] == len(data)  # in every frame
    with_euler = next(m for _, m in data if m.euler_deg is not None)
    assert bytes.fromhex("2033 18") in encode(with_euler)  # float64 Euler XDI, 24 bytes
    # in Measurement, SetOutputConfiguration is refused
    dev.receive(encode(SetOutputConfiguration(((Xdi.QUATERNION, 10),))), 3.0)
    replies = [m for _, m in decode_xbus(run_device(dev, 3.02, 3.0))]
    assert Error(0x04) in replies


def test_output_configuration_survives_a_power_cycle_but_not_the_state() -> None:
    _, _, dev = imu()
    configure(dev, EULER_CFG, 0.1)
    dev.power_off(1.0)
    dev.power_on(2.0)
    msgs = decode_xbus(run_device(dev, 3.0, 2.0))
    assert msgs[0][1] == WakeUp()
    frames = [m for _, m in msgs if isinstance(m, MtData2)]
    assert frames and frames[0].euler_deg is not None and frames[0].quaternion is None


def test_reset_reboots_with_wakeup() -> None:
    _, _, dev = imu()
    configure(dev, EULER_CFG, 0.1)
    dev.receive(encode(Reset()), 1.0)
    msgs = [m for _, m in decode_xbus(run_device(dev, 1.2, 1.0))]
    assert msgs[:2] == [ResetAck(), WakeUp()]


def test_go_to_config_stops_the_stream() -> None:
    _, _, dev = imu()
    configure(dev, EULER_CFG, 0.1)
    data = stream(dev, 0.5, 0.5)
    assert len(data) == pytest.approx(50, abs=1)
    dev.receive(encode(GoToConfig()), 1.0)
    msgs = decode_xbus(run_device(dev, 1.5, 1.0))
    acks = [t for t, m in msgs if isinstance(m, GoToConfigAck)]
    assert acks and all(t < acks[0] + 0.012 for t, m in msgs if isinstance(m, MtData2))
    assert dev.state is MtiState.CONFIG


def test_sample_time_fine_counts_10_khz_ticks() -> None:
    _, _, dev = imu()
    configure(dev, EULER_CFG, 0.1)
    data = stream(dev, 0.5, 0.3)
    stf = [m.sample_time_fine for _, m in data]
    assert all(b - a == 100 for a, b in itertools.pairwise(stf))  # 10 ms at 10 kHz
    t0, _m0 = data[0]
    assert stf[0] / 10000 == pytest.approx(t0 - 0.001 - 29 * 0 - 44 * B115, abs=1e-3)


def test_yaw_offset_drift_and_noise_statistics() -> None:
    cfg = SimConfig(seed=3, yaw_offset_deg=30.0, yaw_drift_deg_per_min=6.0, yaw_sigma_deg=1.0)
    _, _, dev = imu(cfg, Pose2D(0.0, 1.0, math.radians(170.0)))
    configure(dev, EULER_CFG, 0.1)
    data = stream(dev, 0.5, 20.0)
    t_on = dev.power_on_s or 0.0
    errs = []
    for t, m in data:
        sample_t = m.sample_time_fine / 10000 + t_on
        expected = 170.0 - 30.0 + 6.0 * (sample_t - t_on) / 60.0
        errs.append(wrap_deg(m.euler_deg[2] - expected))
        assert -180.0 <= m.euler_deg[2] <= 180.0
    assert statistics.fmean(errs) == pytest.approx(0.0, abs=0.05)
    assert statistics.pstdev(errs) == pytest.approx(1.0, rel=0.05)
    rolls = [m.euler_deg[0] for _, m in data]
    assert statistics.pstdev(rolls) == pytest.approx(0.2, rel=0.1)
    # the drift is visible: 2 deg over 20 s
    assert data[-1][1].euler_deg[2] - data[0][1].euler_deg[2] == pytest.approx(2.0, abs=0.5)


def test_yaw_wraps_across_180() -> None:
    cfg = SimConfig(seed=1, yaw_offset_deg=-10.0, yaw_drift_deg_per_min=0.0)
    _, _, dev = imu(cfg, Pose2D(0.0, 1.0, math.radians(170.0)))  # IMU yaw 180 +- noise
    configure(dev, EULER_CFG, 0.1)
    yaws = [m.euler_deg[2] for _, m in stream(dev, 0.5, 2.0)]
    assert all(abs(abs(y) - 180) < 5 for y in yaws)
    assert min(yaws) < -178 and max(yaws) > 178  # both sides of the seam, wrapped


def test_free_acceleration_follows_the_truth() -> None:
    cfg = SimConfig(seed=2, yaw_offset_deg=90.0, wheel_slip_sigma=0.0)
    _clock, w, dev = imu(cfg, Pose2D(0.0, 1.0, 0.0))  # heading +x; IMU yaw = -90 deg
    configure(dev, EULER_CFG + ((Xdi.ACCELERATION, 100), (Xdi.RATE_OF_TURN, 100)), 0.1)
    w.set_wheels(WheelCommand(70.0, 50.0))  # at t=0: accelerating until ~0.5 s
    data = stream(dev, 0.0, 0.3)
    assert data, "measurement frames"
    early = data[0]
    t_s = early[1].sample_time_fine / 10000
    a = w.truth_at(t_s).ax_m_s2  # along site +x = IMU -y (yaw -90)
    fx, fy, fz = early[1].free_acc_m_s2
    assert fy == pytest.approx(-a, abs=0.08) and abs(fx) < 0.08 and abs(fz) < 0.08
    ax, _ay, az = early[1].acc_m_s2
    assert az == pytest.approx(9.81, abs=0.1) and ax == pytest.approx(a, abs=0.1)  # sensor x fwd
    assert abs(early[1].rate_of_turn_rad_s[2]) < 0.02


def test_frames_ned_and_nwu() -> None:
    q = quat_from_euler(0.0, 0.0, math.radians(30.0))
    assert math.degrees(euler_from_quat(in_frame(q, 0x8))[2]) == pytest.approx(-60.0)
    assert math.degrees(euler_from_quat(in_frame(q, 0x4))[2]) == pytest.approx(60.0)
    r, p, y = euler_from_quat(quat_from_euler(0.1, -0.2, 0.3))
    assert (r, p, y) == pytest.approx((0.1, -0.2, 0.3))
    assert to_sensor(quat_from_euler(0, 0, math.pi / 2), (1.0, 0.0, 0.0)) == pytest.approx(
        (0.0, -1.0, 0.0), abs=1e-12)
    _, _, dev = imu(SimConfig(seed=1, yaw_sigma_deg=0.0))
    configure(dev, ((Xdi.EULER_ANGLES | 0x4, 100), (Xdi.QUATERNION | 0x8, 100)), 0.1)
    (_, m), *_ = stream(dev, 0.5, 0.05)
    assert m.euler_deg[2] == pytest.approx(0.0, abs=0.5)  # heading 90 ENU = north = 0 NED
    assert math.degrees(euler_from_quat(m.quaternion)[2]) == pytest.approx(0.0, abs=0.5)


def test_slow_baud_overflows_with_error_0x29() -> None:
    _, _, dev = imu(SimConfig(imu_baud=19200))
    msgs = decode_xbus(run_device(dev, 3.0))  # factory 100 Hz x 29 B > 1920 B/s
    assert Error(0x29) in [m for _, m in msgs]
    assert dev.stats.dropped_overflow > 50
    assert not any(isinstance(m, BadFrame) for _, m in msgs)
    _, _, slow = imu(SimConfig(imu_baud=19200, imu_rate_hz=20))  # the thesis's setting
    assert Error(0x29) not in [m for _, m in decode_xbus(run_device(slow, 3.0))]


def test_apply_output_configuration_edges() -> None:
    items, acked = apply_output_configuration(
        [(Xdi.QUATERNION, 7), (Xdi.QUATERNION, 50), (Xdi.PACKET_COUNTER | 1, 0xFFFF),
         (Xdi.EULER_ANGLES | 0xC, 10), (0x7777, 10)])
    assert acked == ((Xdi.QUATERNION, 5),)  # 7 Hz -> 5; duplicate, bad bits, unknown dropped
    assert items[0].period_ticks == 20 and items[0].size == 16


def test_clock_is_passed_not_read() -> None:
    # the device works off the times it is given: two identical devices give identical bytes
    a = run_device(imu()[2], 2.0)
    b = run_device(imu()[2], 2.0)
    assert a == b
    assert isinstance(VirtualClock().now_s, float)


def test_polling_rarely_gives_the_same_bytes_as_polling_at_every_event() -> None:
    """The MTi makes the samples a poll has reached in one go (a runner reads ~10 per
    control tick): the bytes and their order, requests in between included, must be those
    of a device polled at each of its events."""
    writes = [(0.5, GoToMeasurement()), (1.2345, GoToConfig()), (1.2346, ReqDID()),
              (1.5, GoToMeasurement()), (2.05, ReqFWRev())]
    config = SimConfig(seed=3, yaw_sigma_deg=1.0)
    _, _, every = imu(config)
    _, _, rare = imu(config)
    got_every: list[bytes] = []
    got_rare: list[bytes] = []
    for dev in (every, rare):
        configure(dev, EULER_CFG, 0.1)
    t_every = t_rare = 0.3
    for at_s, msg in [*writes, (3.0, None)]:
        got_every += [d for _, d in run_device(every, at_s, t_every)]
        t_every = at_s
        while t_rare + 0.097 < at_s:  # a 10 Hz reader, off the 100 Hz grid: its last poll
            t_rare += 0.097  # is up to 97 ms before the write, samples are pending
            got_rare.append(rare.poll(t_rare))
        if msg is not None:
            every.receive(encode(msg), at_s)
            rare.receive(encode(msg), at_s)
    got_rare.append(rare.poll(3.0))
    stream_every, stream_rare = b"".join(got_every), b"".join(got_rare)
    samples = [m for _, m in decode_xbus([(0.0, stream_rare)]) if isinstance(m, MtData2)]
    assert len(samples) == pytest.approx(73 + 150, abs=3)  # 0.5-1.23 s and 1.5-3 s at 100 Hz
    assert stream_rare == stream_every


def test_the_filter_valid_bit_is_clear_while_the_filter_settles() -> None:
    _, _, dev = imu(SimConfig(imu_filter_settle_s=1.0))
    configure(dev, EULER_CFG, 0.1)
    data = stream(dev, 0.5, 1.5)  # measuring from 0.5 s to 2 s after power-up at 0
    words = [(t, m.status_word) for t, m in data]
    assert {w for t, w in words if t < 0.99} == {0x1}  # self-test ok, filter not valid
    assert {w for t, w in words if t > 1.02} == {0x3}
    _, _, settled = imu()
    configure(settled, EULER_CFG, 0.1)
    assert {m.status_word for _, m in stream(settled, 0.5, 0.5)} == {0x3}  # the default: 0 s
