"""``RealtimeLoop``: the runner on the wall clock, in one thread, around ``select()``.

This module owns the hardware loop: it drives a ``RoverCore`` with ``time.monotonic()``,
the device ports (``link.transport.PolledLink``: re-opened after an unplug on the loop's
clock) and a ``MotorDriver``. One thread, no busy waiting, and as few wake-ups as the
ranging schedule allows, because on a small ARM (and on a VM) every wake-up costs more
than the work it does: the caches are cold after a sleep.

Every control tick (``control_hz``, and sooner when the core's executor asks for it near a
stop or a turn's end: ``RoverCore.next_tick_s``) the loop reads the devices without
waiting (the RCM, the IMU, whose samples carry their own time, and a host link without a
descriptor; one with a descriptor is read whenever it has bytes), lets the RCM session
send its next request (written at once: its send time is the range's time base), ticks
the core (filter, executor, telemetry) and writes the motors. Between ticks it sleeps in
``select()`` until the next tick, the core's next device timeout or a port's reconnect
time, woken early only by:

* the host link, whenever it has bytes, so an e-stop takes effect at once (at worst
  within one control cycle);
* the RCM, with ``ranging.schedule: reply`` only: not before the earliest time the pending
  RANGE_INFO can be complete (``RcmSession.quiet_until_s``), so the confirm and the INFO
  are read in one wake-up and the next request goes out at once (the radio's full rate,
  one more wake-up per range). With ``schedule: tick`` the RCM is read at ticks only: one
  wake-up per control cycle.

Reads and writes go straight to the port's descriptor (``os.read`` / ``os.write``, which
is all pyserial does on POSIX, without its extra ``select()`` per call); anything
unusual (no descriptor, a blocking descriptor, an error, end of file, a short write) goes
through the ``PolledLink``, which then reports and handles the failure. Ports without a
descriptor (``loop://``) are polled every ``poll_s``.

After every read and every tick the core's writes go out and its wheel command is applied
(``set`` every tick feeds the motor driver's watchdog). ``stop()`` (e.g. from a signal
handler) ends the loop within a tick; ``run`` then stops the motors and closes the core.

A ``PortWatch`` per port tells a person (``report``: the CLI prints it) and the log when
a port cannot be opened, is open again, or is lost: once per change, not at every retry
of the link's backoff, so a missing device is visible without flooding either.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable, Mapping
from typing import Any

from rover_tui.errors import TransportError
from rover_tui.link.transport import Backoff, LinkState, Opener, PolledLink, Port, open_port
from rover_tui.rover.config import DEFAULT_CONTROL_HZ
from rover_tui.rover.core import RoverCore
from rover_tui.rover.motors import MotorDriver

READ_CHUNK = 4096


class _FastPort:
    """Direct descriptor I/O for one port, falling back to the port's own methods.

    The descriptor is looked up again whenever the port may have changed (a PolledLink
    re-opened after a loss counts ``opens``), and used only while it is non-blocking.

    ``lossy`` (the host link): bytes the descriptor does not take now are dropped and
    counted in ``dropped``, never handed to the port's blocking write: a radio that stops
    taking bytes (flow control, a full buffer) must not stall the control loop for the
    port's write timeout at every tick. The link protocol's framing and sequence numbers
    make a dropped frame a lost frame on the host's side, not a corrupt one."""

    __slots__ = ("_fd", "_key", "dropped", "lossy", "port")

    def __init__(self, port: Any, *, lossy: bool = False) -> None:
        self.port = port
        self.lossy = lossy
        self.dropped = 0
        self._key: object = None
        self._fd: int | None = None

    def fd(self) -> int | None:
        port = self.port
        key: object = (port.opens, port.state) if isinstance(port, PolledLink) \
            else port.fileno()
        if key != self._key:
            self._key = key
            fd = port.fileno()
            try:
                self._fd = fd if fd is not None and not os.get_blocking(fd) else None
            except OSError:
                self._fd = None
        return self._fd

    def read(self) -> bytes:
        fd = self.fd()
        if fd is None:  # all there is, as below: a chunk at a time
            size = getattr(self.port, "chunk_size", READ_CHUNK)
            parts: list[bytes] = [self.port.read_available()]
            while len(parts[-1]) == size:
                parts.append(self.port.read_available())
            return parts[0] if len(parts) == 1 else b"".join(parts)
        chunks: list[bytes] = []
        while True:
            try:
                data = os.read(fd, READ_CHUNK)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                chunks.append(self.port.read_available())  # the link sees the failure
                break
            if not data:
                chunks.append(self.port.read_available())  # end of file: the same
                break
            chunks.append(data)
            if len(data) < READ_CHUNK:
                break
        return chunks[0] if len(chunks) == 1 else b"".join(chunks)

    def write(self, data: bytes) -> None:
        fd = self.fd()
        if fd is not None:
            try:
                n = os.write(fd, data)
            except (BlockingIOError, InterruptedError):
                n = 0
            except OSError:
                n = -1
            if n == len(data):
                return
            if n > 0:
                data = data[n:]
            if self.lossy and n >= 0:
                self.dropped += len(data)
                return
        self.port.write(data)  # the rest, with the port's write timeout and loss handling


class PortWatch:
    """One port's state for people: ``report(text)`` and ``core.port_note`` on a change.

    Pass ``opener`` and ``on_state`` to the port's ``PolledLink``. The link calls
    ``on_state(LOST, ...)`` after every failed attempt; this says "cannot open" once, then
    nothing until the port opens ("open") or, once open, fails ("lost"). ``device``: the
    core has a session for the port (rcm, imu), which is told every state as before and
    logs a loss itself; the host port's changes are all logged here."""

    def __init__(self, core: RoverCore, name: str, url: str, clock: Callable[[], float],
                 report: Callable[[str], None], *, device: bool,
                 backoff: Backoff | None = None, opener: Opener = open_port) -> None:
        self.core = core
        self.name = name
        self.url = url
        self.clock = clock
        self.report = report
        self.device = device
        self.backoff = backoff or Backoff()
        self._opener = opener
        self._why = ""  # the OS's reason for the last failed open
        self.shown: str | None = None  # what people were last told: "open" / "down"

    def opener(self, url: str, baudrate: int, *, timeout: float | None,
               write_timeout: float | None) -> Port:
        try:
            return self._opener(url, baudrate, timeout=timeout, write_timeout=write_timeout)
        except TransportError as exc:
            cause = exc.__cause__
            code = getattr(cause, "errno", None)
            # pyserial's message repeats the path twice; the errno says it plainly.
            self._why = os.strerror(code) if isinstance(code, int) else str(cause or exc)
            raise

    def on_state(self, state: LinkState, detail: str) -> None:
        now = self.clock()
        if state is LinkState.OPEN:
            if self.shown == "down":
                self._tell(now, "open", error=False)
            self.shown = "open"
        elif state is LinkState.LOST and self.shown != "down":  # once, not per retry
            retry = f"retrying, backing off to every {self.backoff.max_s:g} s"
            why = detail.rpartition("; retry")[0] or detail
            if self.shown is None:
                self._tell(now, f"cannot open ({self._why or why}); {retry}", error=True)
            else:  # the sessions log a lost device themselves (RCM.LOST)
                self._tell(now, f"lost ({why}); {retry}", error=True, log=not self.device)
            self.shown = "down"
        if self.device:
            self.core.port_state(self.name, state, detail, now)

    def _tell(self, now_s: float, what: str, *, error: bool, log: bool = True) -> None:
        text = f"{self.name} {self.url}: {what}"
        self.report(text)
        if log:
            self.core.port_note(self.name, now_s, text, error=error)


class RealtimeLoop:
    """See the module docstring. ``ports``: "rcm", "imu" (PolledLinks), "host"."""

    def __init__(self, core: RoverCore, ports: Mapping[str, Any], motors: MotorDriver, *,
                 control_hz: float = DEFAULT_CONTROL_HZ,
                 clock: Callable[[], float] = time.monotonic, poll_s: float = 0.005,
                 select_fn: Callable[..., Any] = select.select,
                 sleep_fn: Callable[[float], None] = time.sleep,
                 on_tick: Callable[[float], None] | None = None) -> None:
        self.core = core
        self.ports = dict(ports)
        self._io = {name: _FastPort(port, lossy=name == "host")
                    for name, port in self.ports.items()}
        self._dropping = 0  # host bytes dropped in the current episode (0: none)
        self.motors = motors
        self.period_s = 1.0 / control_hz
        self.clock = clock
        self.poll_s = poll_s
        self.select_fn = select_fn  # injectable, so a test can drive the loop on a
        self.sleep_fn = sleep_fn  # virtual clock
        self.on_tick = on_tick  # after every control tick (the systemd watchdog's keep-alive)
        self.on_reply = core.rcm.schedule == "reply"
        self.ticks = 0
        self.wakeups = 0
        self.late_ticks = 0
        self._stop = False
        self.stop_reason = ""
        self._tripped = False
        self._applied = False  # a wheel command went to the motors (the first tick ran)

    def stop(self, reason: str = "stop requested") -> None:
        """End ``run`` within a tick; ``reason`` (e.g. the signal's name) goes to the log's
        end record and to the host."""
        self.stop_reason = reason
        self._stop = True

    def _write(self) -> None:
        for name, data in self.core.take_writes():
            io = self._io.get(name)
            if io is not None:
                before = io.dropped
                io.write(data)
                if io.lossy:
                    self._host_flow(io.dropped - before)

    def _host_flow(self, dropped: int) -> None:
        """Tell the log once when the host link starts dropping output, and when it flows
        again (with how much was lost), not at every frame."""
        if dropped and not self._dropping:
            self.core.port_note("xbee", self.clock(), "xbee: the radio is not taking bytes "
                                "(flow control or a full buffer): dropping host frames",
                                error=True)
        if dropped:
            self._dropping += dropped
        elif self._dropping:
            self.core.port_note("xbee", self.clock(), f"xbee: taking bytes again; "
                                f"{self._dropping} bytes of host frames dropped", error=False)
            self._dropping = 0

    def _read(self, name: str) -> bool:
        io = self._io.get(name)
        if io is None:
            return False
        data = io.read()
        if data:
            self.core.receive(name, data, self.clock())
            return True
        return False

    def _apply_wheels(self, now_s: float) -> None:
        if self.motors.tripped and not self._tripped and self._applied:
            # The driver's own watchdog thread cut them while this loop stalled: say so
            # before the update that turns them on again. (Before the first tick it is the
            # start-up, between setting the motors up and running, not a stall.)
            self._tripped = True
            self.core.motor_watchdog_tripped(now_s)
        self.motors.set(self.core.wheels, now_s)
        self._applied = True
        if self._tripped:
            self._tripped = False
            self.core.motor_watchdog_cleared(now_s)

    def _tick(self, now: float) -> None:
        core = self.core
        self._read("rcm")
        self._read("imu")
        host = self._io.get("host")
        if host is not None and host.fd() is None:
            self._read("host")  # polled; one with a descriptor is read as soon as it has bytes
        now = self.clock()  # after the reads: the request's send time is a range's time base
        core.poll_devices(now)  # the next range request: out before the tick's work
        self._write()
        core.tick(now)
        self._write()
        self.ticks += 1
        self._apply_wheels(now)
        if self.motors.check_watchdog(now) and not self._tripped:
            self._tripped = True
            core.motor_watchdog_tripped(now)
        if self.on_tick is not None:
            self.on_tick(now)

    def run(self, until: Callable[[], bool] | None = None) -> None:
        """Run until ``stop()`` (or ``until()`` is true); always leaves the motors off."""
        core = self.core
        next_tick = self.clock()
        links = [p for p in self.ports.values() if isinstance(p, PolledLink)]
        others = [p for p in self.ports.values() if not isinstance(p, PolledLink)]
        try:
            while not self._stop and not (until is not None and until()):
                now = self.clock()
                waits: list[float] = [next_tick]
                for link in links:
                    if link.state is not LinkState.OPEN:  # open, or re-open on its backoff
                        w = link.service(now)
                        if w is not None:
                            waits.append(now + w)
                for port in others:
                    port.service()
                self._write()
                wanted = core.next_tick_s()  # the executor near a decision: sooner
                if now >= next_tick or now >= wanted:
                    self._tick(now)
                    if now >= next_tick:
                        next_tick += self.period_s
                        if next_tick <= now:  # late (a stall): restart the grid, no burst
                            self.late_ticks += 1
                            next_tick = now + self.period_s
                    continue
                waits.append(wanted)
                deadline = core.next_deadline_s()
                if deadline is not None:
                    waits.append(deadline)
                fds: list[int] = []
                names: dict[int, str] = {}
                polled = False
                for name in ("rcm", "host") if self.on_reply else ("host",):
                    port = self.ports.get(name)
                    if port is None:
                        continue
                    if name == "rcm":
                        quiet = core.rcm.quiet_until_s()
                        if now < quiet:
                            waits.append(quiet)
                            continue
                    if isinstance(port, PolledLink) and port.state is not LinkState.OPEN:
                        continue  # down: service() re-opens it on its backoff
                    fd = port.fileno()
                    if fd is None:
                        polled = True
                    else:
                        fds.append(fd)
                        names[fd] = name
                timeout = max(0.0, min(waits) - now)
                if polled:
                    timeout = min(timeout, self.poll_s)
                self.wakeups += 1
                ready: list[int] = []
                try:
                    if fds:
                        ready = self.select_fn(fds, [], [], timeout)[0]
                    else:
                        self.sleep_fn(timeout)
                except (OSError, ValueError):
                    ready = []  # a port closed under us: its read reports the loss
                got = False
                for fd in ready:
                    got = self._read(names[fd]) or got
                if polled:
                    for name in ("rcm", "host") if self.on_reply else ("host",):
                        port = self.ports.get(name)
                        if port is not None and port.fileno() is None:
                            got = self._read(name) or got
                if got:
                    self._write()
                if deadline is not None and self.clock() >= deadline:
                    # What the devices sent meanwhile first: after a stall a silence timeout
                    # must not fire (and re-configure the MTi) on bytes already waiting.
                    self._read("rcm")
                    self._read("imu")
                    core.tick_devices(self.clock())
                    self._write()
                before = core.wheels
                if before != self.motors.last_command and before.is_stop:
                    self._apply_wheels(self.clock())  # e-stop read from the host: now
        finally:
            now = self.clock()
            core.close(now, f"stopped ({self.stop_reason})" if self.stop_reason else "stopped")
            self.motors.set(core.wheels, now)
            self.motors.close()
            self._write()
