"""SimPort, SimMotors and SimRig: the runner's view, faults, determinism, transport opener."""

from __future__ import annotations

import pytest
import serial

from rover_tui.errors import ConfigError, TransportError
from rover_tui.link.rcm import RangeInfo, RangeRequest, RcmDecoder, ReadyInfo
from rover_tui.link.rcm import encode as rcm_encode
from rover_tui.link.transport import LinkState, PolledLink
from rover_tui.link.xbus import MtData2, WakeUp, XbusDecoder
from rover_tui.nav.types import STOP, WheelCommand
from rover_tui.sim.config import Fault, NlosEpisode, SimConfig
from rover_tui.sim.rig import SimRig

from .helpers import START, range_loop


def run(rig: SimRig, until_s: float) -> dict[str, bytes]:
    """Event-driven loop reading both ports; returns all bytes read per port."""
    got = {"rcm": b"", "imu": b""}
    while rig.now_s < until_s:
        nxt = rig.next_event_s()
        rig.advance_to(min(until_s, nxt) if nxt is not None else until_s)
        for name, port in rig.ports.items():
            if port.plugged:
                got[name] += port.read_available()
    return got


def test_ports_speak_pyserial() -> None:
    rig = SimRig()
    port = rig.rcm_port
    assert port.fileno() is None and port.is_open and port.timeout == 0.0
    rig.advance_to(0.06)
    assert port.in_waiting == 10  # READY_INFO
    first = port.read(4)
    assert first == b"\xa5\xa5\x00\x04" and port.read(100)[-2:] and port.in_waiting == 0
    assert port.write(rcm_encode(RangeRequest(1, 101))) == 18
    port.reset_input_buffer()
    port.close()
    assert not port.is_open
    with pytest.raises(serial.PortNotOpenError):
        port.read_available()
    port.open()
    assert port.read_available() == b""


def test_motors_forward_to_the_world_at_now() -> None:
    rig = SimRig(SimConfig(wheel_slip_sigma=0.0))
    rig.advance_to(1.0)
    rig.motors.set(WheelCommand(70.0, 50.0))
    assert rig.motors.last_command == WheelCommand(70.0, 50.0)
    rig.advance_to(11.0)
    p = rig.world.pose_at_now()
    assert p.y_m - START.y_m == pytest.approx(0.693, abs=1e-3)  # heading +y at 7 cm/s
    rig.motors.stop()
    assert rig.motors.last_command == STOP and rig.world.wheel_command == STOP
    assert rig.trace[-1].t_s == pytest.approx(11.0)


def test_unplug_raises_serial_exception_and_replug_reboots() -> None:
    rig = SimRig(SimConfig(faults=(Fault("imu", 1.0, 2.0), Fault("rcm", 1.5, 1.7))))
    got = run(rig, 0.99)
    assert XbusDecoder().feed(got["imu"])[0] == WakeUp()
    rig.advance_to(1.0)
    assert not rig.imu_port.plugged and not rig.imu.powered
    with pytest.raises(serial.SerialException, match="disconnected"):
        rig.imu_port.read_available()
    with pytest.raises(serial.SerialException, match="Input/output error"):
        rig.imu_port.write(b"\xfa")
    with pytest.raises(serial.SerialException, match="No such file"):
        rig.imu_port.open()
    rig.advance_to(1.6)
    with pytest.raises(serial.SerialException):
        rig.rcm_port.read_available()
    rig.advance_to(1.9)
    assert rig.rcm_port.plugged
    assert RcmDecoder().feed(rig.rcm_port.read_available()) == [ReadyInfo(0)]  # booted again
    got = run(rig, 2.2)
    assert XbusDecoder().feed(got["imu"]) == [WakeUp()]  # the MTi boots again too
    assert [(round(t, 6), n, a) for t, n, a in rig.fault_log] == [
        (1.0, "imu", "unplug"), (1.5, "rcm", "unplug"), (1.7, "rcm", "replug"),
        (2.0, "imu", "replug")]


def test_a_range_in_flight_is_lost_on_unplug() -> None:
    rig = SimRig(SimConfig(faults=(Fault("rcm", 0.2004, None),)))
    rig.advance_to(0.2)
    rig.rcm_port.read_available()
    rig.rcm_port.write(rcm_encode(RangeRequest(1, 101)))
    rig.advance_to(5.0)
    assert rig.next_event_s() is not None  # only the IMU is left
    assert not rig.rcm_port.plugged and rig.rcm.stats.ranges == 0


def test_host_buffer_overruns_when_nobody_reads() -> None:
    rig = SimRig()
    rig.advance_to(10.0)  # the MTi streams ~29 B x 100 Hz into an unread 4 KiB buffer
    assert rig.imu_port.overrun_bytes > 10_000
    data = rig.imu_port.read_available()
    assert len(data) == 4096


def test_next_event_s_is_exact_for_streamed_frames() -> None:
    rig = SimRig()
    rig.advance_to(0.6)
    rig.imu_port.read_available()
    for _ in range(20):
        t = rig.next_event_s()
        assert t is not None and t > rig.now_s
        rig.advance_to(t)
        data = rig.imu_port.read_available()
        assert data and isinstance(XbusDecoder().feed(data)[-1], MtData2)


def test_same_seed_gives_identical_byte_streams() -> None:
    cfg = SimConfig(seed=42, range_dropout=0.1,
                    nlos=(NlosEpisode(anchor=101, bias_mm=200.0, from_s=0.5, to_s=1.5),))

    def bytes_of(config: SimConfig) -> tuple[bytes, bytes]:
        rig = SimRig(config)
        rig.motors.set(WheelCommand(70.0, 50.0))
        got = {"rcm": b"", "imu": b""}
        dec = RcmDecoder()
        msg_id, pending = 0, False
        while rig.now_s < 3.0:
            if rig.rcm.ready and not pending:
                msg_id += 1
                rig.rcm_port.write(rcm_encode(RangeRequest(msg_id, 101 + 2 * (msg_id % 2))))
                pending = True
            rig.advance_to(min(3.0, rig.next_event_s() or 3.0))
            for name, port in rig.ports.items():
                data = port.read_available()
                got[name] += data
                if name == "rcm" and any(isinstance(m, RangeInfo) for m in dec.feed(data)):
                    pending = False
        return got["rcm"], got["imu"]

    a, b = bytes_of(cfg), bytes_of(cfg)
    assert a == b and len(a[0]) > 5000 and len(a[1]) > 5000
    c = bytes_of(SimConfig(seed=43, range_dropout=0.1))
    assert c[0] != a[0] and c[1] != a[1]


def test_open_port_serves_link_transport_polled_link() -> None:
    rig = SimRig(SimConfig(faults=(Fault("rcm", 1.0, 1.2),)))
    states: list[LinkState] = []
    link = PolledLink("sim://rcm", lambda s, d: states.append(s), opener=rig.open_port)
    assert link.service(rig.now_s) is None and link.state is LinkState.OPEN
    assert link.fileno() is None
    rig.advance_to(0.1)
    assert RcmDecoder().feed(link.read_available()) == [ReadyInfo(0)]
    assert link.write(rcm_encode(RangeRequest(1, 103)))
    rig.advance_to(0.2)
    assert any(isinstance(m, RangeInfo) for m in RcmDecoder().feed(link.read_available()))
    rig.advance_to(1.05)
    assert link.read_available() == b"" and link.state is LinkState.LOST
    t = rig.now_s
    while link.state is not LinkState.OPEN and t < 5.0:  # retries with backoff until replug
        wait = link.service(t)
        t += wait if wait else 0.05
        rig.advance_to(t)
    assert link.state is LinkState.OPEN and rig.now_s > 1.2
    assert states.count(LinkState.OPEN) == 2
    with pytest.raises(TransportError, match="^cannot open sim://gps: no simulated port"):
        rig.open_port("sim://gps")


def test_an_unplugged_port_says_why_once_as_a_real_device_does() -> None:
    rig = SimRig(SimConfig())
    rig.ports["imu"].unplug()
    with pytest.raises(TransportError) as exc:
        rig.open_port("sim://imu")
    assert str(exc.value) == "cannot open sim://imu: No such file or directory (errno 2)"


def test_rig_checks_the_config_against_the_site() -> None:
    with pytest.raises(ConfigError, match="anchor 999 is not on site"):
        SimRig(SimConfig(range_bias_mm=((999, 5.0),)))
    with pytest.raises(KeyError):
        SimRig().port("gps")


def test_range_loop_over_a_long_run_is_stable() -> None:
    rig = SimRig(SimConfig(seed=8), start=START)
    rig.motors.set(WheelCommand(-50.0, 36.0))  # spinning in place for the whole run
    infos = range_loop(rig, 600)
    assert len(infos) == 600 and rig.now_s == pytest.approx(600 / 66.1, rel=0.05)
