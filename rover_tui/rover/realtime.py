"""``RealtimeLoop``: the runner on the wall clock, in one thread, around ``select()``.

This module owns the hardware loop: it drives a ``RoverCore`` with ``time.monotonic()``,
the device ports (``link.transport.PolledLink``: re-opened after an unplug on the loop's
clock) and a ``MotorDriver``. One thread, no busy waiting:

* ``select()`` on the RCM and host-link descriptors, with a timeout to the next control
  tick (or the core's next device timeout, or a port's reconnect time);
* while a range conversation is running the RCM is not waited on before the earliest time
  its RANGE_INFO can be complete (``RcmSession.quiet_until_s``), so the confirm and the
  INFO are read in one wake-up;
* the IMU (100 Hz) is read once per tick, its samples carry their own time (SampleTimeFine);
* the host link is read whenever it has bytes and at every tick, so an e-stop takes effect
  at once, at worst within one control cycle;
* ports without a descriptor (``loop://``) are polled every ``poll_s``.

After every read and every tick the core's writes go out and its wheel command is applied
(``set`` every tick feeds the motor driver's watchdog). ``stop()`` (e.g. from a signal
handler) ends the loop within a tick; ``run`` then stops the motors and closes the core.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Mapping
from typing import Any

from rover_tui.link.transport import LinkState, PolledLink
from rover_tui.rover.core import RoverCore
from rover_tui.rover.motors import MotorDriver


class RealtimeLoop:
    """See the module docstring. ``ports``: "rcm", "imu" (PolledLinks), "host"."""

    def __init__(self, core: RoverCore, ports: Mapping[str, Any], motors: MotorDriver, *,
                 control_hz: float = 50.0, clock: Callable[[], float] = time.monotonic,
                 poll_s: float = 0.005, select_fn: Callable[..., Any] = select.select,
                 sleep_fn: Callable[[float], None] = time.sleep) -> None:
        self.core = core
        self.ports = dict(ports)
        self.motors = motors
        self.period_s = 1.0 / control_hz
        self.clock = clock
        self.poll_s = poll_s
        self.select_fn = select_fn  # injectable, so a test can drive the loop on a
        self.sleep_fn = sleep_fn  # virtual clock
        self.ticks = 0
        self.wakeups = 0
        self.late_ticks = 0
        self._stop = False
        self._tripped = False

    @staticmethod
    def link_callback(core: RoverCore, name: str, clock: Callable[[], float]
                      ) -> Callable[[LinkState, str], None]:
        """An ``on_state`` for a device's PolledLink: tells the core about (re)opens."""
        def on_state(state: LinkState, detail: str) -> None:
            if state is LinkState.OPEN:
                core.port_opened(name, clock())
            elif state is LinkState.LOST:
                core.port_lost(name, clock(), detail)
        return on_state

    def stop(self) -> None:
        self._stop = True

    def _write(self) -> None:
        for name, data in self.core.take_writes():
            port = self.ports.get(name)
            if port is not None:
                port.write(data)

    def _read(self, name: str) -> None:
        port = self.ports.get(name)
        if port is None:
            return
        data = port.read_available()
        if data:
            self.core.receive(name, data, self.clock())
            self._write()

    def _apply_wheels(self, now_s: float) -> None:
        self.motors.set(self.core.wheels, now_s)
        if self._tripped:
            self._tripped = False
            self.core.motor_watchdog_cleared(now_s)

    def run(self, until: Callable[[], bool] | None = None) -> None:
        """Run until ``stop()`` (or ``until()`` is true); always leaves the motors off."""
        core = self.core
        next_tick = self.clock()
        try:
            while not self._stop and not (until is not None and until()):
                now = self.clock()
                waits: list[float] = [next_tick]
                for port in self.ports.values():
                    if isinstance(port, PolledLink):
                        w = port.service(now)
                        if w is not None:
                            waits.append(now + w)
                    else:
                        port.service()
                self._write()
                if now >= next_tick:
                    self._read("imu")
                    self._read("host")
                    core.tick(now)
                    self._write()
                    self.ticks += 1
                    next_tick += self.period_s
                    if next_tick <= now:  # late (a stall): restart the grid, no catch-up burst
                        self.late_ticks += 1
                        next_tick = now + self.period_s
                    self._apply_wheels(now)
                    if self.motors.check_watchdog(now) and not self._tripped:
                        self._tripped = True
                        core.motor_watchdog_tripped(now)
                    continue
                deadline = core.next_deadline_s()
                if deadline is not None:
                    waits.append(deadline)
                fds: list[int] = []
                names: dict[int, str] = {}
                polled = False
                quiet = core.rcm.quiet_until_s()
                for name in ("rcm", "host"):
                    port = self.ports.get(name)
                    if port is None:
                        continue
                    if name == "rcm" and now < quiet:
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
                for fd in ready:
                    self._read(names[fd])
                if polled:
                    for name in ("rcm", "host"):
                        port = self.ports.get(name)
                        if port is not None and port.fileno() is None:
                            self._read(name)
                if deadline is not None and self.clock() >= deadline:
                    core.tick_devices(self.clock())
                    self._write()
                before = core.wheels
                if before != self.motors.last_command and before.is_stop:
                    self._apply_wheels(self.clock())  # e-stop read from the host: now
        finally:
            now = self.clock()
            core.close(now, "stopped")
            self.motors.set(core.wheels, now)
            self.motors.close()
            self._write()
