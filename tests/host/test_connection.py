"""The I/O edge: Connection + OperatorLink over a real pty, and the sim-rover subprocess."""

from __future__ import annotations

import os
import queue
import select
import sys
import time
import tty
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import pytest

from rover_tui.config import Settings
from rover_tui.host.connection import Connection
from rover_tui.host.operator import OperatorLink, build_operator_link
from rover_tui.host.recorder import LogHeader, SessionRecorder
from rover_tui.host.replay import read_log
from rover_tui.host.sim_rover import SimRover, SimRoverError, runner_command, start_pose_args
from rover_tui.host.view import AlarmKind
from rover_tui.link.transport import LinkState
from rover_tui.nav.types import Pose2D, RunState
from tests.host.fake_rover import FakeRover, session

Event = tuple[str, object, object, float]


class PtyRover:
    """A fake rover on the master side of a pty; the host opens the slave by path."""

    def __init__(self) -> None:
        self.master, slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        self._slave = slave
        os.set_blocking(self.master, False)
        self.rover = FakeRover()

    def service(self, now_s: float) -> None:
        try:
            data = os.read(self.master, 4096)
        except BlockingIOError:
            data = b""
        if data:
            self.rover.receive(data, now_s)
        self.rover.step(now_s)
        for f in self.rover.outgoing():
            os.write(self.master, f)

    def close(self) -> None:
        os.close(self.master)
        os.close(self._slave)


def drive(op: OperatorLink, inbox: queue.Queue[Event], rover: PtyRover,
          until: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Run the app-thread side (drain the reader thread's hand-offs, tick) until ``until``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rover.service(time.monotonic())
        select.select([], [], [], 0.02)  # pace the loop without sleeping in the test body
        while True:
            try:
                kind, a, b, t = inbox.get_nowait()
            except queue.Empty:
                break
            if kind == "bytes":
                op.received(a, t)  # type: ignore[arg-type]
            else:
                op.port_state(a, b, t)  # type: ignore[arg-type]
        op.tick(time.monotonic())
        if until():
            return
    raise AssertionError("condition not reached in time")


def test_operator_link_over_a_pty_records_and_commands(tmp_path: Path) -> None:
    rover = PtyRover()
    inbox: queue.Queue[Event] = queue.Queue()
    s = session()

    def connect(url: str) -> Connection:
        return Connection(url, baudrate=115200,
                          on_bytes=lambda d, t: inbox.put(("bytes", d, None, t)),
                          on_state=lambda st, det, t: inbox.put(("state", st, det, t)))

    def recorder(url: str) -> SessionRecorder:
        hdr = LogHeader("2026-12-14T09:30:05+00:00", url, 0, "k", "tui-test")
        return SessionRecorder.create(tmp_path, hdr, start_s=0.0,
                                      started=datetime(2026, 12, 14, tzinfo=UTC))

    op = OperatorLink(s, connect, url=rover.path, recorder=recorder)
    try:
        op.start(time.monotonic())
        drive(op, inbox, rover, lambda: s.ready and s.telemetry is not None)
        assert op.connection is not None and op.connection.state is LinkState.OPEN
        op.act(lambda ses: ses.estop(time.monotonic()), time.monotonic())
        drive(op, inbox, rover, lambda: rover.rover.state is RunState.ESTOPPED
              and s.view(time.monotonic()).state is RunState.ESTOPPED)
        assert op.bytes_in > 0 and op.bytes_out > 0
        log_path = op.recorder.path  # type: ignore[union-attr]
    finally:
        op.close()
        rover.close()
    log = read_log(log_path)
    kinds = {r.kind for r in log.records}
    assert kinds == {"rx", "tx", "port"}
    assert log.header.url == rover.path


def test_operator_link_shows_a_port_that_cannot_open() -> None:
    inbox: queue.Queue[Event] = queue.Queue()
    s = session()
    op = OperatorLink(s, lambda url: Connection(
        url, on_bytes=lambda d, t: inbox.put(("bytes", d, None, t)),
        on_state=lambda st, det, t: inbox.put(("state", st, det, t))), url="/dev/nonexistent-x")
    try:
        op.start(time.monotonic())
        _, state, detail, t = inbox.get(timeout=5.0)
        while state is not LinkState.LOST:
            _, state, detail, t = inbox.get(timeout=5.0)
        op.port_state(state, detail, t)  # type: ignore[arg-type]
        alarm = s.view(t).alarm(AlarmKind.LINK_LOST)
        assert alarm is not None and "cannot open" in alarm.detail
    finally:
        op.close()
    with pytest.raises(ValueError):
        OperatorLink(s, lambda url: None, url=None, sim=None)  # type: ignore[arg-type,return-value]


STANDIN = """
import signal, sys, time
print("simulating devices", flush=True)
print("host link: socket://127.0.0.1:54321", flush=True)
signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
while True:
    time.sleep(0.05)
"""


def test_sim_rover_reads_the_url_line_and_stops_cleanly(tmp_path: Path) -> None:
    out = tmp_path / "sim.log"
    sim = SimRover(["--speed", "2"], command=[sys.executable, "-c", STANDIN], output_path=out)
    assert sim.argv[-3:] == ["--sim", "--speed", "2"]
    with pytest.raises(SimRoverError, match="not started"):
        sim.poll_url()
    with sim:
        assert sim.wait_url(10.0) == "socket://127.0.0.1:54321"
        assert sim.url == "socket://127.0.0.1:54321" and sim.running
        assert "simulating devices" in sim.output()
        with pytest.raises(SimRoverError, match="already started"):
            sim.start()
    assert not sim.running and sim.stop() == 0
    assert out.exists()  # a caller-chosen output file is kept


def test_sim_rover_that_exits_early_reports_its_output() -> None:
    sim = SimRover(command=[sys.executable, "-c",
                            "import sys; print('bad config: no key'); sys.exit(3)"])
    sim.start()
    try:
        deadline = time.monotonic() + 10.0
        with pytest.raises(SimRoverError, match="status 3.*bad config: no key"):
            while time.monotonic() < deadline:
                sim.poll_url()
                select.select([], [], [], 0.05)
    finally:
        sim.stop()
    assert sim.output_path is not None and not sim.output_path.exists()  # temp file removed


def test_sim_rover_wait_times_out_and_a_missing_program_is_an_error(tmp_path: Path) -> None:
    sim = SimRover(command=[sys.executable, "-c", "import time; time.sleep(30)"])
    sim.start()
    try:
        with pytest.raises(SimRoverError, match="no 'host link:' line"):
            sim.wait_url(0.3)
    finally:
        assert sim.stop(timeout_s=2.0) is not None
    with pytest.raises(SimRoverError, match="cannot start"):
        SimRover(command=[str(tmp_path / "no-such-program")]).start()
    cmd = runner_command()
    assert Path(cmd[0]).exists()


def test_the_simulated_rover_is_placed_at_the_missions_start(tmp_path: Path) -> None:
    args = start_pose_args(Pose2D(0.5, -0.25, 1.5707963267948966), tmp_path / "state")
    assert args[0] == "--sim-config"
    text = Path(args[1]).read_text()
    assert "start: {x_cm: 50.0, y_cm: -25.0, heading_deg: 90.000}" in text
    s = Settings(state_dir=tmp_path / "state", site_file=Path("sites/default.yaml"),
                 sim_args=("--speed", "2"), record=False)
    op = build_operator_link(s, b"k" * 32, on_bytes=lambda d, t: None,
                             on_state=lambda st, d, t: None, clock=time.monotonic,
                             started=datetime(2026, 1, 1, tzinfo=UTC),
                             sim_start=Pose2D(0.0, 0.0, 0.0))
    sim = op.sim
    assert sim is not None
    argv = sim.argv
    assert argv[argv.index("--key-file") + 1] == str(s.sim_key_file)
    assert "--site" in argv and "--sim-config" in argv and argv[-2:] == ["--speed", "2"]
    assert op.url is None and op.waiting_for_sim


def test_operator_link_connects_to_a_started_sim_and_notices_when_it_exits() -> None:
    script = ("import sys, time; print('host link: loop://', flush=True); time.sleep(0.5); "
              "print('crashed: boom', flush=True); sys.exit(1)")
    sim = SimRover(command=[sys.executable, "-c", script])
    inbox: queue.Queue[Event] = queue.Queue()
    s = session()
    op = OperatorLink(s, lambda url: Connection(
        url, on_bytes=lambda d, t: inbox.put(("bytes", d, None, t)),
        on_state=lambda st, det, t: inbox.put(("state", st, det, t))), sim=sim)
    try:
        op.start(time.monotonic())
        assert op.waiting_for_sim
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not any(
                e.code == "SIM" and "exited" in e.text for e in s.view(0.0).events):
            op.tick(time.monotonic())
            select.select([], [], [], 0.05)
        rows = [e.text for e in s.view(0.0).events if e.code == "SIM"]
        assert rows[0] == "starting the simulated rover"
        assert rows[1] == "simulated rover serving loop://" and op.url == "loop://"
        assert rows[-1] == "the simulated rover exited: crashed: boom"
    finally:
        op.close()
    assert not sim.running


def test_a_sim_that_cannot_start_closes_the_link_with_the_reason(tmp_path: Path) -> None:
    s = session()
    op = OperatorLink(s, lambda url: None,  # type: ignore[arg-type,return-value]
                      sim=SimRover(command=[str(tmp_path / "missing")]))
    op.start(0.0)
    v = s.view(0.0)
    assert v.link.transport is LinkState.CLOSED and "cannot start" in v.link.transport_detail
    assert not op.waiting_for_sim
    op.tick(0.1)
    op.close()
