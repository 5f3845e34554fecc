"""``RealtimeLoop`` (the hardware loop), driven on the simulator's virtual clock.

The loop's clock and its wait are injected: waiting advances the simulated rig instead of
the wall clock, and the device ports are the rig's (no descriptor, so the loop polls them
as it would ``loop://``). So the very loop that runs on the BeagleBone flies a mission.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import os
from pathlib import Path

import pytest
import serial

from rover_tui.errors import TransportError
from rover_tui.link.transport import PolledLink
from rover_tui.nav.mission import encode_plan
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import STOP, OperatorCommand, RunState
from rover_tui.rover.config import RoverConfig
from rover_tui.rover.core import RoverCore
from rover_tui.rover.motors import SimDriver
from rover_tui.rover.realtime import PortWatch, RealtimeLoop, _FastPort
from rover_tui.rover.runlog import RunLog, read_log
from rover_tui.rover.selfhost import MissionClient
from rover_tui.sim.config import Fault, SimConfig
from rover_tui.sim.rig import SimRig
from tests.rover.helpers import KEY, mission


class ClientPort:
    """The in-process operator as the loop's host port (no descriptor: polled)."""

    def __init__(self, client: MissionClient, rig: SimRig) -> None:
        self.client, self.rig = client, rig

    def fileno(self) -> None:
        return None

    def service(self) -> None:
        return

    def read_available(self) -> bytes:
        self.client.poll(self.rig.now_s)
        return self.client.take_output()

    def write(self, data: bytes) -> bool:
        self.client.receive(data, self.rig.now_s)
        return True


def build(name: str, sim: SimConfig | None = None, rover: RoverConfig | None = None
          ) -> tuple[RealtimeLoop, MissionClient, SimRig, RoverCore]:
    m = mission(name)
    rig = SimRig(sim or SimConfig(seed=8), DEFAULT_SITE, m.start)
    clock = lambda: rig.now_s
    core = RoverCore(rover or RoverConfig(), DEFAULT_SITE, KEY, boot_id=9, start_s=0.0)
    client = MissionClient(KEY, encode_plan(m))
    ports = {name: PolledLink(f"sim://{name}",
                              lambda s, d, name=name: core.port_state(name, s, d, clock()),
                              opener=rig.open_port) for name in ("rcm", "imu")}
    ports["host"] = ClientPort(client, rig)  # type: ignore[assignment]
    loop = RealtimeLoop(core, ports, SimDriver(rig.motors), clock=clock,
                        sleep_fn=lambda dt: rig.advance_to(rig.now_s + dt),
                        select_fn=lambda *a: ([], [], []))
    return loop, client, rig, core


def test_the_realtime_loop_flies_a_mission() -> None:
    loop, client, rig, core = build("straight-3m")
    times: list[float] = []
    tick = loop._tick

    def timed(now: float) -> None:
        times.append(now)
        tick(now)

    loop._tick = timed  # type: ignore[method-assign]
    loop.run(until=lambda: client.finished or rig.now_s > 120.0)
    assert client.status == "completed", client.log
    gaps = [b - a for a, b in itertools.pairwise(times)]
    cruising = sum(1 for g in gaps if g > 0.09)
    fine = sum(1 for g in gaps if g < 0.025)  # the executor's 50 Hz close to the stop
    assert cruising > 0.8 * len(gaps) and fine >= 5
    assert 10 <= loop.ticks / rig.now_s <= 14  # the 10 Hz control grid, and the fine ticks
    assert loop.late_ticks == 0
    assert core.closed and rig.motors.last_command.is_stop  # run() always stops the motors
    assert core.rcm.stats.lost_replies == 0 and core.imu.stats.lost_samples == 0


def test_an_estop_takes_effect_within_one_control_cycle() -> None:
    loop, client, rig, core = build("straight-3m")
    state: dict[str, float] = {}

    def until() -> bool:
        if "sent" not in state and core.nav.state is RunState.RUNNING and rig.now_s > 5.0:
            client.command(OperatorCommand.ESTOP, rig.now_s)
            state["sent"] = rig.now_s
        if "sent" in state and rig.motors.last_command.is_stop and "off" not in state:
            state["off"] = rig.now_s
        return "off" in state and rig.now_s > state["off"] + 0.5

    loop.run(until=until)
    assert state["off"] - state["sent"] <= 0.02 + 1e-9
    assert core.nav.state is RunState.ESTOPPED


def test_a_trip_by_the_drivers_own_watchdog_thread_is_reported() -> None:
    """A stalled loop: the driver's thread cut the motors; the loop's next update turns them
    on again, and must say first that they were cut (MOTOR.WDOG, then MOTOR.OK)."""
    loop, _client, rig, core = build("straight-3m")
    said: list[str] = []
    core.motor_watchdog_tripped = lambda now: said.append("tripped")  # type: ignore[method-assign]
    core.motor_watchdog_cleared = lambda now: said.append("cleared")  # type: ignore[method-assign]
    state: dict[str, float] = {}

    def until() -> bool:
        if "cut" not in state and core.nav.state is RunState.RUNNING and rig.now_s > 5.0:
            assert loop.motors.check_watchdog(rig.now_s + 1.0)  # as the thread would see it
            state["cut"] = rig.now_s
        return "cut" in state and rig.now_s > state["cut"] + 0.5

    loop.motors.set(STOP, rig.now_s)  # set up (SysfsMotors: fed at start), then a slow
    assert loop.motors.check_watchdog(rig.now_s + 1.0)  # start-up: not a stall
    loop.run(until=until)
    assert said == ["tripped", "cleared"]


def test_after_a_stall_bytes_already_waiting_are_read_before_a_silence_timeout() -> None:
    """A 2 s stall (SIGSTOP, a swap storm): the MTi kept sending. Its silence timeout must
    not fire on bytes the loop has not read yet (it re-configures the MTi: 1 s without yaw)."""
    loop, _client, rig, core = build("straight-3m")
    codes: list[str] = []
    event = core._event

    def spy(now: float, level: object, code: str, text: str) -> None:
        codes.append(code)
        event(now, level, code, text)  # type: ignore[arg-type]

    core._event = spy  # type: ignore[method-assign]
    stalled: list[float] = []

    def sleep(dt: float) -> None:
        if rig.now_s > 5.0 and not stalled:
            stalled.append(rig.now_s)
            dt += 2.0
        rig.advance_to(rig.now_s + dt)

    loop.sleep_fn = sleep
    loop.run(until=lambda: rig.now_s > 9.0)
    assert stalled and "IMU.READY" in codes
    assert "IMU.SILENT" not in codes, codes


def test_an_unplugged_device_is_reopened_without_busy_polling() -> None:
    sim = SimConfig(seed=8, faults=(Fault("rcm", unplug_at_s=3.0, replug_at_s=6.0),))
    loop, client, rig, core = build("straight-3m", sim)
    ranging_again: list[float] = []

    def until() -> bool:
        if rig.now_s > 6.0 and core.rcm.state.value == "ranging" and not ranging_again:
            ranging_again.append(rig.now_s)
        return rig.now_s > 12.0

    loop.run(until=until)
    assert client.status == "fault"  # position lost while the RCM was out
    assert ranging_again and ranging_again[0] < 8.0  # re-opened and brought up again
    assert loop.wakeups / rig.now_s < 400  # ticks, RCM reads and 5 ms polls of the host


def test_with_the_tick_schedule_the_rcm_is_read_at_ticks_only() -> None:
    loop, client, rig, core = build("straight-3m")
    assert core.rcm.schedule == "tick"
    reads: list[str] = []
    read = loop._read

    def counting(name: str) -> bool:
        reads.append(name)
        return read(name)

    loop._read = counting  # type: ignore[method-assign]
    loop.run(until=lambda: client.finished or rig.now_s > 120.0)
    assert client.status == "completed", client.log
    assert reads.count("rcm") == loop.ticks  # one read, one request per control cycle
    assert core.rcm.stats.ranges >= 0.95 * loop.ticks
    assert core.rcm.stats.lost_replies == 0


def test_the_reply_schedule_still_flies_a_mission_at_the_radios_rate() -> None:
    rover = RoverConfig()
    rover = dataclasses.replace(rover, ranging=dataclasses.replace(rover.ranging,
                                                                   schedule="reply"))
    loop, client, rig, core = build("straight-3m", rover=rover)
    loop.run(until=lambda: client.finished or rig.now_s > 120.0)
    assert client.status == "completed", client.log
    assert core.rcm.stats.ranges / rig.now_s > 55  # ~66/s at PII 5: not one per tick


class PipePort:
    """A port with a real descriptor (a pipe), counting the calls that bypassed it."""

    def __init__(self) -> None:
        self.r, self.w = os.pipe()
        os.set_blocking(self.r, False)
        self.slow_reads = 0
        self.slow_writes: list[bytes] = []

    def fileno(self) -> int:
        return self.r

    def read_available(self) -> bytes:
        self.slow_reads += 1
        return b""

    def write(self, data: bytes) -> bool:
        self.slow_writes.append(data)
        return True


def test_fast_port_io_goes_to_the_descriptor_and_falls_back_on_trouble() -> None:
    p = PipePort()
    io = _FastPort(p)
    assert io.read() == b"" and p.slow_reads == 0  # nothing there: no fallback
    os.write(p.w, b"abc" * 3000)
    assert io.read() == b"abc" * 3000 and p.slow_reads == 0  # more than one chunk
    io.write(b"xyz")  # the pipe's read end cannot be written: the port's write does it
    assert p.slow_writes == [b"xyz"]
    os.close(p.w)
    assert io.read() == b"" and p.slow_reads == 1  # end of file: the port sees it
    os.close(p.r)
    blocking_r, blocking_w = os.pipe()  # a blocking descriptor is never read directly
    q = PipePort()
    q.r = blocking_r
    assert _FastPort(q).read() == b"" and q.slow_reads == 1
    for fd in (blocking_r, blocking_w, q.w):
        os.close(fd)


def test_a_host_port_that_takes_no_bytes_drops_them_instead_of_blocking() -> None:
    p = PipePort()
    p.r, p.w = p.w, p.r  # fileno() is now the write end
    os.set_blocking(p.r, False)
    with contextlib.suppress(BlockingIOError):
        while True:
            os.write(p.r, b"x" * 65536)  # the "radio" took nothing: full
    io = _FastPort(p, lossy=True)
    io.write(b"frame" * 20)
    assert io.dropped == 100 and p.slow_writes == []  # not handed to the blocking write
    assert len(os.read(p.w, 70000)) > 0  # the radio drains some
    io.write(b"abc")
    assert io.dropped == 100
    strict = _FastPort(p)  # a device port keeps the port's own write (and its timeout)
    with contextlib.suppress(BlockingIOError):
        while True:
            os.write(p.r, b"x" * 65536)
    strict.write(b"req")
    assert p.slow_writes == [b"req"] and strict.dropped == 0
    os.close(p.r)
    os.close(p.w)


class FullRadio:
    """A host port whose descriptor is a pipe nobody reads (a radio holding CTS off)."""

    def __init__(self) -> None:
        self.r, self.w = os.pipe()
        os.set_blocking(self.w, False)
        self.fill()
        self.slow_writes = 0

    def fill(self) -> None:
        with contextlib.suppress(BlockingIOError):
            while True:
                os.write(self.w, b"x" * 65536)

    def drain(self) -> None:
        os.set_blocking(self.r, False)
        with contextlib.suppress(BlockingIOError):
            while os.read(self.r, 65536):
                pass

    def fileno(self) -> int:
        return self.w

    def read_available(self) -> bytes:
        return b""

    def write(self, data: bytes) -> bool:
        self.slow_writes += 1  # the blocking path: must not be taken
        return True

    def service(self) -> None:
        return


def test_a_radio_that_takes_no_bytes_is_logged_once_and_when_it_flows_again() -> None:
    loop, _client, rig, core = build("straight-3m")
    radio = FullRadio()
    loop.ports["host"] = radio
    loop._io["host"] = _FastPort(radio, lossy=True)

    def select(r: object, w: object, x: object, timeout: float) -> tuple[list[int], ...]:
        rig.advance_to(rig.now_s + timeout)  # the virtual clock, as sleep_fn does
        return [], [], []

    loop.select_fn = select
    notes: list[tuple[str, bool]] = []
    core.port_note = lambda port, now, text, *, error: notes.append((text, error))  # type: ignore[method-assign]
    loop.run(until=lambda: rig.now_s > 4.0)  # heartbeats (and events) go nowhere
    full = "xbee: the radio is not taking bytes (flow control or a full buffer): dropping"
    assert notes == [(f"{full} host frames", True)]
    assert radio.slow_writes == 0 and loop._io["host"].dropped > 0
    radio.drain()
    loop._stop = False
    loop.run(until=lambda: rig.now_s > 8.0)
    text, error = notes[1]
    assert text.startswith("xbee: taking bytes again; ") and text.endswith(
        " bytes of host frames dropped") and not error
    for fd in (radio.r, radio.w):
        os.close(fd)


def test_a_stream_set_faster_than_the_control_rate_gets_its_own_ticks() -> None:
    fast = dataclasses.replace(RoverConfig(), link=dataclasses.replace(
        RoverConfig().link, telemetry_hz=40.0))
    loop, _client, rig, core = build("straight-3m", rover=fast)
    loop.run(until=lambda: rig.now_s > 8.0)
    assert 38 <= loop.ticks / rig.now_s <= 46  # the stream's 40 Hz, not the 10 Hz grid
    sent = core.host.scheduler.sent_bytes
    assert sent / rig.now_s > 0.8 * 40 * 85  # ~40 telemetry frames a second went out


def test_a_stream_held_back_by_the_byte_budget_does_not_make_the_loop_busy() -> None:
    starved = dataclasses.replace(RoverConfig(), link=dataclasses.replace(
        RoverConfig().link, telemetry_hz=40.0, budget_bytes_s=200.0))  # ~2 frames/s fit
    loop, _client, rig, core = build("straight-3m", rover=starved)
    loop.run(until=lambda: rig.now_s > 8.0)
    assert loop.ticks / rig.now_s <= 46 and loop.wakeups / rig.now_s < 400
    assert core.host.scheduler.skipped_telemetry > 0


class GonePort:
    """Opens, then fails its first read (an unplugged USB adapter)."""

    timeout: float | None = 0.0
    is_open: bool = True

    @property
    def in_waiting(self) -> int:
        return 0

    def read(self, size: int = 1) -> bytes:
        raise OSError(5, "Input/output error")

    def write(self, data: bytes) -> int:
        return len(data)

    def fileno(self) -> int:
        raise AttributeError("no descriptor")

    def close(self) -> None:
        return


@pytest.mark.parametrize("device", [True, False])
def test_a_port_is_reported_once_per_change_not_per_retry(tmp_path: Path, device: bool) -> None:
    """Missing at start, then present, then unplugged, then missing for a while: three
    reports (cannot open, open, lost) over ten attempts, and each is a log event (a lost
    device port is logged by its session, RCM.LOST, so not twice)."""
    now = [0.0]
    log = RunLog(tmp_path / "run.jsonl")
    core = RoverCore(RoverConfig(), DEFAULT_SITE, KEY, boot_id=9, start_s=0.0, log=log)
    attempts: list[float] = []

    def opener(url: str, baudrate: int, *, timeout: float | None,
               write_timeout: float | None) -> GonePort:
        attempts.append(now[0])
        if len(attempts) != 3:
            try:
                os.open(url, os.O_RDONLY)
            except OSError as exc:
                raise TransportError(f"cannot open {url!r}: {exc}") from serial.SerialException(
                    exc.errno, f"could not open port {url}: {exc}")
        return GonePort()

    reports: list[str] = []
    url = str(tmp_path / "ttyO1")
    watch = PortWatch(core, "rcm", url, lambda: now[0], reports.append, device=device,
                      opener=opener)
    link = PolledLink(url, watch.on_state, backoff=watch.backoff, opener=watch.opener)
    while len(attempts) < 10:
        link.service(now[0])
        link.read_available()
        now[0] += 0.5
    core.close(now[0], "stopped")
    retrying = "retrying, backing off to every 5 s"
    assert reports == [
        f"rcm {url}: cannot open (No such file or directory); {retrying}",
        f"rcm {url}: open",
        f"rcm {url}: lost (read failed: Input/output error (errno 5)); {retrying}",
    ]
    events = [(r["code"], r["text"]) for r in read_log(tmp_path / "run.jsonl").of_kind("ev")]
    ports = [text for code, text in events if code == "RCM.PORT"]
    assert ports == (reports if not device else reports[:2])
    assert any(code == "RCM.LOST" for code, _ in events) is device
