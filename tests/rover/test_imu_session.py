"""The MTi-3 conversation: Xbus bring-up with retries, the sample stream and its times."""

from __future__ import annotations

import itertools
import math

import pytest

from rover_tui.link.xbus import (
    DeviceID,
    Error,
    GoToConfig,
    GoToConfigAck,
    GoToMeasurement,
    GoToMeasurementAck,
    MtData2,
    ReqDID,
    SetOutputConfiguration,
    SetOutputConfigurationAck,
    WakeUp,
    WakeUpAck,
    XbusDecoder,
    XbusErrorCode,
    Xdi,
    encode,
)
from rover_tui.rover.imu_session import ImuSession, ImuState, output_configuration
from rover_tui.sim.mti_model import apply_output_configuration, frame_bytes


def sent(s: ImuSession) -> list[object]:
    return list(XbusDecoder().feed(s.take_output()))


def measuring(s: ImuSession, t: float = 0.0) -> None:
    s.start(t)
    s.feed(encode(WakeUp()), t + 0.05)
    assert [type(m) for m in sent(s)] == [WakeUpAck, ReqDID]
    s.feed(encode(DeviceID(0x03881234)), t + 0.06)
    (cfg,) = sent(s)
    assert isinstance(cfg, SetOutputConfiguration)
    s.feed(encode(SetOutputConfigurationAck(cfg.entries)), t + 0.07)
    (go,) = sent(s)
    assert isinstance(go, GoToMeasurement)
    s.feed(encode(GoToMeasurementAck()), t + 0.08)
    assert s.state is ImuState.MEASURING


def sample(k: int, yaw_deg: float = 10.0, status: int = 3) -> bytes:
    return encode(MtData2(packet_counter=k & 0xFFFF, sample_time_fine=1000 + 100 * k,
                          euler_deg=(0.0, 0.0, yaw_deg), free_acc_m_s2=(0.0, 0.0, 0.0),
                          status_word=status))


def test_wakeup_is_answered_and_the_output_is_configured() -> None:
    s = ImuSession(rate_hz=100)
    measuring(s)
    assert s.device_id == 0x03881234
    assert [e.code for e in s.events] == ["READY"]
    # What the session reads and nothing more (free acceleration would be 15 bytes a frame
    # on the UART, decoded and thrown away).
    xdis = [e.xdi & 0xFFF0 for e in output_configuration(100)]
    assert xdis == [Xdi.PACKET_COUNTER, Xdi.SAMPLE_TIME_FINE, Xdi.EULER_ANGLES,
                    Xdi.STATUS_WORD]
    items, _ = apply_output_configuration(output_configuration(100))
    assert frame_bytes(items) == 39  # 34 % of 115200 baud at 100 Hz (54 bytes: 47 %)


def test_without_wakeup_it_goes_to_config_and_retries_errors() -> None:
    s = ImuSession(wakeup_wait_s=0.6, reply_timeout_s=0.5, retries=2, retry_s=2.0)
    s.start(0.0)
    s.poll(0.5)
    assert not sent(s)
    s.poll(0.6)
    assert isinstance(sent(s)[0], GoToConfig)
    s.feed(sample(0), 0.62)  # still measuring: ignored
    s.feed(encode(GoToConfigAck()), 0.63)
    assert isinstance(sent(s)[0], ReqDID)
    s.feed(encode(Error(XbusErrorCode.INVALID_MESSAGE)), 0.64)
    s.poll(0.64)
    assert isinstance(sent(s)[0], ReqDID)  # retried at once
    s.poll(1.15)
    assert isinstance(sent(s)[0], ReqDID)
    s.poll(1.66)
    assert s.state is ImuState.FAILED and s.events[-1].code == "FAILED"
    s.poll(3.67)
    assert s.state is ImuState.CONFIGURING


def test_sample_times_come_from_sample_time_fine_not_the_read_time() -> None:
    s = ImuSession(rate_hz=100, baud=115200)
    measuring(s)
    frame = len(sample(0)) * 10 / 115200
    times = []
    # samples sent every 10 ms from t = 0.1 s, read in pairs at 50 Hz ticks + jitter
    for k in range(0, 200, 2):
        t_read = 0.1 + 0.01 * (k + 1) + frame + (0.003 if k % 6 else 0.0)
        got = s.feed(sample(k) + sample(k + 1), t_read)
        times += [g.t_s for g in got]
    assert len(times) == 200
    steps = [b - a for a, b in itertools.pairwise(times[10:])]
    assert max(abs(d - 0.01) for d in steps) < 1e-9  # exactly the device's 10 ms
    true = [0.1 + 0.01 * k for k in range(200)]
    assert max(abs(a - b) for a, b in zip(times[10:], true[10:])) < 1e-9
    assert s.last_yaw_rad == pytest.approx(math.radians(10.0))
    assert s.fresh(2.1, 0.25) and not s.fresh(3.0, 0.25)


def test_packet_counter_gaps_and_silence_restart() -> None:
    s = ImuSession(silence_restart_s=1.0)
    measuring(s)
    s.feed(sample(1) + sample(2) + sample(5), 0.2)
    assert s.stats.lost_samples == 2
    s.poll(1.1)
    assert s.state is ImuState.MEASURING
    s.poll(1.3)
    assert s.state is ImuState.CONFIGURING and s.events[-1].code == "SILENT"


def test_a_reboot_while_measuring_is_configured_again() -> None:
    s = ImuSession()
    measuring(s)
    s.feed(encode(WakeUp()), 5.0)
    assert [type(m) for m in sent(s)] == [WakeUpAck, ReqDID]
    assert s.events[-1].code == "BOOT" and s.state is ImuState.CONFIGURING
    s.port_lost(6.0, "gone")
    assert s.state is ImuState.OFFLINE and s.events[-1].code == "LOST"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_yaw_is_not_a_sample_and_does_not_keep_the_imu_fresh(bad: float) -> None:
    s = ImuSession(rate_hz=100)
    measuring(s)
    assert len(s.feed(sample(0), 0.10)) == 1
    got = s.feed(b"".join(sample(k, bad) for k in range(1, 40)), 0.50)
    assert got == [] and s.stats.bad_yaw == 39 and s.stats.samples == 1
    unused = s.take_unused()  # for the log: every sample the MTi sent
    assert [u.packet_counter for u in unused] == list(range(1, 40))
    assert {u.why for u in unused} == {"yaw"} and not any(math.isfinite(u.yaw_rad) for u in unused)
    assert all(a.t_s < b.t_s for a, b in itertools.pairwise(unused)) and s.take_unused() == []
    assert s.last_sample_t_s is not None and s.last_sample_t_s < 0.2
    assert not s.fresh(0.50, 0.2)
    (ok,) = s.feed(sample(40, 12.0), 0.51)  # the counter ran on: no samples were lost
    assert ok.yaw_rad == pytest.approx(math.radians(12.0)) and s.stats.lost_samples == 0


def test_yaw_is_not_used_while_the_mti_says_its_filter_is_not_valid() -> None:
    """Status word bit 1 clear (the orientation filter converging after power-up): not a
    sample and not fresh, told once; the device is talking, so no silence restart."""
    s = ImuSession(rate_hz=100, silence_restart_s=1.0)
    measuring(s)
    t = 0.1
    for k in range(20):  # 2 s of samples saying "not valid" (self-test bit only)
        t = 0.1 + 0.1 * (k + 1)
        assert s.feed(b"".join(sample(10 * k + i, status=1) for i in range(10)), t) == []
        s.poll(t)
    assert s.state is ImuState.MEASURING and not sent(s)  # not re-configured
    assert s.stats.filter_invalid == 200 and s.stats.samples == 0
    unused = s.take_unused()  # kept for the log, as sent: yaw 10 deg, status word 1
    assert len(unused) == 200 and {(u.why, u.status_word) for u in unused} == {("filter", 1)}
    assert all(u.yaw_rad == pytest.approx(math.radians(10.0)) for u in unused)
    assert [u.packet_counter for u in unused] == list(range(200))
    assert not s.fresh(t, 0.5)
    assert [e.code for e in s.events] == ["READY", "FILTER"]
    assert not s.events[-1].error  # settling from the start: a line, not an alarm
    assert "0x00000001" in s.events[-1].text
    (ok,) = s.feed(sample(200, 12.0), t + 0.01)  # valid: used again, said once
    assert ok.yaw_rad == pytest.approx(math.radians(12.0)) and s.fresh(t + 0.01, 0.5)
    s.feed(sample(201), t + 0.02)
    assert [e.code for e in s.events] == ["READY", "FILTER", "FILTER.OK"]
    assert not s.events[-1].error and s.stats.lost_samples == 0
    assert s.feed(sample(202, status=1), t + 0.03) == []  # valid, then not: an error
    assert [u.packet_counter for u in s.take_unused()] == [202]
    assert s.events[-1].code == "FILTER" and s.events[-1].error


def test_unused_samples_not_taken_are_bounded() -> None:
    """A caller that never takes them (a test, a tool) does not grow the session forever."""
    s = ImuSession(rate_hz=100)
    measuring(s)
    for k in range(12):
        s.feed(b"".join(sample(100 * k + i, status=1) for i in range(100)), 1.0 + k)
    assert s.stats.filter_invalid == 1200 and len(s.unused) == 1000
    assert s.unused[0].packet_counter == 0  # the first ones: the start of the trouble
    assert s.stats.unused_dropped == 200  # and what was not kept is counted
    s.take_unused()
    s.feed(sample(1200, status=1), 13.0)
    assert len(s.unused) == 1 and s.stats.unused_dropped == 200
