"""The pty bridge: real file descriptors, real decoders, wall-clock time (bounded waits)."""

from __future__ import annotations

import io
import json
import os
import select
import time
from pathlib import Path

import pytest

from rover_tui.link.rcm import RangeConfirm, RangeInfo, RangeRequest, RcmDecoder, ReadyInfo
from rover_tui.link.rcm import encode as rcm_encode
from rover_tui.link.xbus import DeviceID, ReqDID, WakeUp, WakeUpAck, XbusDecoder
from rover_tui.link.xbus import encode as xbus_encode
from rover_tui.sim import cli
from rover_tui.sim.config import Fault, SimConfig
from rover_tui.sim.pty_bridge import PtyBridge, serve_on_ptys
from rover_tui.sim.rig import SimRig
from rover_tui.sim.sysfs import DEFAULT_CHANNELS, write_motor_pct

WAIT_S = 5.0  # generous for a loaded 2-core machine; the exchanges take milliseconds


def open_client(path: str) -> int:
    return os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)


def read_until(fd: int, decoder, want, timeout_s: float = WAIT_S) -> list:
    """Decode what arrives on ``fd`` until ``want(messages)`` or the deadline (select waits)."""
    got: list = []
    deadline = time.monotonic() + timeout_s
    while not want(got):
        left = deadline - time.monotonic()
        assert left > 0, f"timed out; got {got}"
        readable, _, _ = select.select([fd], [], [], left)
        if readable:
            got += decoder.feed(os.read(fd, 4096))
    return got


def test_rcm_round_trip_over_a_pty() -> None:
    rig = SimRig(SimConfig(range_dropout=0.0))
    with PtyBridge(rig) as bridge:
        path = bridge.paths["rcm"]
        assert path.startswith("/dev/pts/")
        fd = open_client(path)
        try:
            dec = RcmDecoder()
            assert read_until(fd, dec, lambda g: g) == [ReadyInfo(0)]
            os.write(fd, rcm_encode(RangeRequest(msg_id=42, responder_id=106)))
            got = read_until(fd, dec, lambda g: any(isinstance(m, RangeInfo) for m in g))
            assert got[0] == RangeConfirm(42, 0)
            info = got[1]
            assert info.msg_id == 42 and info.responder_id == 106 and info.range_status == 0
            assert 2500 < info.prm_mm < 3400  # ~3 m from (0, 1) to anchor 106
            assert dec.stats.rejected == {}
        finally:
            os.close(fd)
    assert bridge.error is None


def test_imu_handshake_over_a_pty() -> None:
    rig = SimRig()
    with PtyBridge(rig) as bridge:
        fd = open_client(bridge.paths["imu"])
        try:
            dec = XbusDecoder()
            assert read_until(fd, dec, lambda g: g) == [WakeUp()]
            os.write(fd, xbus_encode(WakeUpAck()) + xbus_encode(ReqDID()))
            got = read_until(fd, dec, lambda g: any(isinstance(m, DeviceID) for m in g))
            assert got == [DeviceID(0x03881234)]  # and no MTData2: it stayed in Config
            assert bridge.wait_until(lambda: rig.imu.state.value == "config", WAIT_S)
        finally:
            os.close(fd)


def test_fake_sysfs_motors_through_the_bridge(tmp_path: Path) -> None:
    out = io.StringIO()
    bridge = serve_on_ptys(SimConfig(wheel_slip_sigma=0.0), sysfs_root=tmp_path, out=out)
    try:
        printed = out.getvalue()
        assert "rcm: /dev/pts/" in printed and "imu: /dev/pts/" in printed
        assert f"sysfs: {tmp_path}" in printed
        for ch, pct in zip(DEFAULT_CHANNELS, (50.0, 70.0, 50.0, 70.0)):
            write_motor_pct(tmp_path, ch, pct)
        w = bridge.rig.world
        assert bridge.wait_until(lambda: w.motor_pwm_pct == (50.0, 70.0, 50.0, 70.0), WAIT_S)
        assert bridge.wait_until(lambda: w.state_at_now().speed_m_s > 0.05, WAIT_S)
    finally:
        bridge.stop()


def test_link_dir_follows_a_cable_pull(tmp_path: Path) -> None:
    rig = SimRig(SimConfig(faults=(Fault("rcm", 0.3, 0.6),)))
    with PtyBridge(rig, link_dir=tmp_path) as bridge:
        link = tmp_path / "rcm"
        assert bridge.paths["rcm"] == str(link)
        fd = open_client(str(link))
        try:
            assert read_until(fd, RcmDecoder(), lambda g: g) == [ReadyInfo(0)]
            assert bridge.wait_until(lambda: len(rig.fault_log) == 2, WAIT_S)
            # the old pty is gone: its client reads EOF or EIO (pyserial: SerialException)
            readable, _, _ = select.select([fd], [], [], WAIT_S)
            assert readable
            with pytest.raises(OSError):
                if os.read(fd, 100) == b"":
                    raise OSError("EOF")
        finally:
            os.close(fd)
        assert os.readlink(link).startswith("/dev/pts/")  # a new pty (its number may repeat)
        fd = open_client(str(link))
        try:
            dec = RcmDecoder()  # the radio booted again: wait for it before asking
            assert bridge.wait_until(lambda: rig.rcm.ready, WAIT_S)
            read_until(fd, dec, lambda g: ReadyInfo(0) in g)
            os.write(fd, rcm_encode(RangeRequest(1, 101)))
            got = read_until(fd, dec, lambda g: any(isinstance(m, RangeInfo) for m in g))
            assert got[-1].msg_id == 1
        finally:
            os.close(fd)


def test_cli_serves_and_writes_the_trace(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "trace.json"
    config = Path(__file__).resolve().parents[2] / "sim-configs" / "default.yaml"
    code = cli.main(["--config", str(config), "--start", "0,50,0", "--duration", "0.2",
                     "--trace", str(trace)])
    assert code == 0
    out = capsys.readouterr().out
    assert out.startswith("rcm: /dev/pts/") and "\nimu: /dev/pts/" in out
    rows = json.loads(trace.read_text())
    assert rows[0]["y_m"] == 0.5 and rows[0]["heading_deg"] == 0.0


def test_cli_reports_config_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("pii: 99\n")
    assert cli.main(["--config", str(bad), "--duration", "0"]) == 2
    assert "pii" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--start", "nonsense"])
