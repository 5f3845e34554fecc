"""``SimLoop``: the runner on the simulation's virtual clock, jumping from event to event.

This module owns the simulated counterpart of ``RealtimeLoop``. It drives the same
``RoverCore`` with the same ``link.transport.PolledLink`` ports (opened through
``SimRig.open_port``, so an unplugged simulated cable is lost and re-opened exactly like a
USB adapter), but time is the rig's ``VirtualClock``: each step jumps to the earliest of
the next control tick (or the sooner one the executor asks for, ``RoverCore.next_tick_s``),
the core's next device timeout, a port's reconnect time and, with
``ranging.schedule: reply``, the RCM's next complete frame (not before its RANGE_INFO can
be in, as the realtime loop does). There it advances the world (``SimRig.advance_to``),
reads what arrived (at a tick every port, as the realtime loop does: the IMU's samples
carry their own time, and with ``schedule: tick`` the RCM's answer waits for the tick),
ticks, writes requests and applies the motor command (``SimDriver``, whose watchdog rule
is checked on the virtual clock at every step). Cable faults take effect at the next step
after their time.

The host side is either an in-process ``MissionClient`` (bytes passed directly at the
virtual time) or a server port (``hostports``) for a real operator TUI. ``speed``: None
runs as fast as the CPU allows; a factor X paces virtual time to X times the wall clock
(``realtime`` is 1), waiting on the host port meanwhile so that its bytes are handled as
they come. The wait is cut into slices of at most ``PACE_SLICE_S``, so that ``stop()`` (a
signal handler's) takes effect that soon even when a tiny factor makes one step hours long.
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable
from typing import Any

from rover_tui.link.transport import LinkState, PolledLink
from rover_tui.rover.config import DEFAULT_CONTROL_HZ
from rover_tui.rover.core import RoverCore
from rover_tui.rover.motors import SimDriver
from rover_tui.rover.selfhost import MissionClient

PACE_SLICE_S = 0.1  # longest pacing wait (s) before the stop flag is looked at again


class SimLoop:
    """See the module docstring."""

    def __init__(self, core: RoverCore, rig: Any, motors: SimDriver, *,
                 control_hz: float = DEFAULT_CONTROL_HZ, client: MissionClient | None = None,
                 host_port: Any = None, speed: float | None = None, truth_hz: float = 10.0,
                 wall_clock: Callable[[], float] = time.monotonic,
                 sleep_fn: Callable[[float], None] = time.sleep,
                 select_fn: Callable[..., Any] = select.select) -> None:
        self.core = core
        self.rig = rig
        self.motors = motors
        self.period_s = 1.0 / control_hz
        self.client = client
        self.host_port = host_port
        self.speed = speed
        self.wall_clock = wall_clock
        self.sleep_fn = sleep_fn  # injectable with wall_clock and select_fn, so a pacing
        self.select_fn = select_fn  # test needs no real waits
        self.truth_dt_s = 1.0 / truth_hz if truth_hz > 0 else math.inf
        self._next_truth_s = rig.now_s
        self.ticks = 0
        self.steps = 0
        self.watchdog_trips = 0
        self._stop = False
        self.stopped = False  # the last run() ended by stop(), not by its end or the client's
        self.stop_reason = ""
        self._tripped = False
        self.links: dict[str, PolledLink] = {}
        for name in ("rcm", "imu"):
            self.links[name] = PolledLink(f"sim://{name}", self._on_state(name),
                                          opener=rig.open_port)
        self._next_tick_s = rig.now_s
        self._on_reply = core.rcm.schedule == "reply"
        self.on_tick: Callable[[float], None] | None = None  # called after each tick

    def _on_state(self, name: str) -> Callable[[LinkState, str], None]:
        return lambda state, detail: self.core.port_state(name, state, detail, self.rig.now_s)

    def stop(self, reason: str = "stop requested") -> None:
        """End ``run()`` at its next step (or pacing slice); safe in a signal handler."""
        self.stop_reason = reason
        self._stop = True

    @property
    def now_s(self) -> float:
        return float(self.rig.now_s)

    def _write(self, now_s: float) -> None:
        for name, data in self.core.take_writes():
            if name == "host":
                if self.client is not None:
                    self.client.receive(data, now_s)
                if self.host_port is not None:
                    self.host_port.write(data)
            else:
                self.links[name].write(data)

    def _next_event_s(self, now_s: float) -> float:
        t = min(self._next_tick_s, self.core.next_tick_s())
        deadline = self.core.next_deadline_s()
        if deadline is not None and deadline < t:
            t = deadline
        for name, link in self.links.items():
            wait = link.service(now_s)
            if wait is not None:
                t = min(t, now_s + wait)
                continue
            if name == "imu" or not self._on_reply:
                continue  # read once per tick, as the realtime loop does
            device = self.rig.port(name)
            if not (device.plugged and device.is_open):
                continue
            ev: float | None = device.device.next_event_s()
            if ev is not None:
                t = min(t, max(ev, self.core.rcm.quiet_until_s()))
        # Cable faults need no wake-up of their own: the next tick (<= 20 ms) applies them.
        return max(float(t), now_s)

    def _service_host(self) -> None:
        """Accept a waiting host client; a new one gets a heartbeat at once."""
        port = self.host_port
        assert port is not None
        before = getattr(port, "clients", None)
        port.service()
        if before is not None and port.clients != before:
            self.core.host_connected(self.now_s)
            self._write(self.now_s)

    def _pace(self, t_s: float, t0_s: float, wall0_s: float) -> None:
        """Wait until the wall clock reaches ``t_s``'s turn; handle host bytes meanwhile."""
        assert self.speed is not None
        while not self._stop:
            wait = wall0_s + (t_s - t0_s) / self.speed - self.wall_clock()
            if wait <= 0:
                return
            wait = min(wait, PACE_SLICE_S)  # then look at the stop flag again
            port = self.host_port
            if port is None:
                self.sleep_fn(wait)
                continue
            self._service_host()
            try:
                ready, _, _ = self.select_fn([port.fileno()], [], [], wait)
            except (OSError, ValueError):  # the port went away: wait without it, don't spin
                self.sleep_fn(wait)
                continue
            if ready:
                self._service_host()  # a listening socket is readable when a client waits
                data = port.read_available()
                if data:
                    now = min(t_s, t0_s + (self.wall_clock() - wall0_s) * self.speed)
                    self.rig.advance_to(max(now, self.rig.now_s))
                    self.core.receive("host", data, self.now_s)
                    self._write(self.now_s)
                    self._apply_wheels(self.now_s)

    def _apply_wheels(self, now_s: float) -> None:
        cmd = self.core.wheels
        if cmd != self.motors.last_command and not self.motors.tripped:
            self.motors.set(cmd, now_s)

    def run(self, until_s: float = math.inf, *, close: bool = True) -> None:
        """Run until ``until_s`` (virtual), ``stop()``, or the client has finished; then
        (``close``) stop the motors and close the core. ``close=False`` lets a caller run
        on in steps."""
        core, rig = self.core, self.rig
        t0, wall0 = self.now_s, self.wall_clock()
        for link in self.links.values():
            link.service(self.now_s)
        self.stopped = False
        try:
            while not self._stop:  # a stop() before run() (a signal in between) counts
                now = self.now_s
                if self.client is not None and self.client.finished:
                    break
                t = min(self._next_event_s(now), until_s)
                if self.speed is not None:
                    self._pace(t, t0, wall0)
                    if self._stop:
                        break
                    t = max(t, self.now_s)
                rig.advance_to(t)
                self.steps += 1
                if self.motors.check_watchdog(t) and not self._tripped:
                    self._tripped = True
                    self.watchdog_trips += 1
                    core.motor_watchdog_tripped(t)
                is_tick = t >= self._next_tick_s or t >= core.next_tick_s()
                if is_tick or (self._on_reply and t >= core.rcm.quiet_until_s()):
                    data = self.links["rcm"].read_available()
                    if data:
                        core.receive("rcm", data, t)
                        self._write(t)
                if is_tick:
                    data = self.links["imu"].read_available()
                    if data:
                        core.receive("imu", data, t)
                    core.poll_devices(t)  # the tick's range request goes out first
                    self._write(t)
                if self.host_port is not None and self.speed is None:
                    self._service_host()
                    data = self.host_port.read_available()
                    if data:
                        core.receive("host", data, t)
                if is_tick:
                    self._tick(t)
                else:
                    deadline = core.next_deadline_s()
                    if deadline is not None and t >= deadline:
                        core.tick_devices(t)
                self._write(t)
                self._apply_wheels(t)
                if t >= until_s:
                    break
        finally:
            self.stopped, self._stop = self._stop, False  # a later run() runs again
            if close:
                now = self.now_s
                core.close(now, "stopped")
                self.motors.set(core.wheels, now)
                self._write(now)

    def _tick(self, t: float) -> None:
        core = self.core
        if self.client is not None:
            self.client.poll(t)
            data = self.client.take_output()
            if data:
                core.receive("host", data, t)
        core.tick(t)
        self.motors.set(core.wheels, t)
        if self.on_tick is not None:
            self.on_tick(t)
        if self._tripped:
            self._tripped = False
            core.motor_watchdog_cleared(t)
        self.ticks += 1
        if t >= self._next_tick_s:  # a grid tick (not only one the executor asked for)
            self._next_tick_s += self.period_s
            if self._next_tick_s <= t:
                self._next_tick_s = t + self.period_s
        if core.log is not None and t >= self._next_truth_s:
            pose = self.rig.world.pose_at_now()
            core.log.record("truth", t, x=pose.x_m, y=pose.y_m, h=pose.heading_rad)
            self._next_truth_s += self.truth_dt_s
            if self._next_truth_s <= t:
                self._next_truth_s = t + self.truth_dt_s
        if self.client is not None:
            data = self.client.take_output()
            if data:
                core.receive("host", data, t)
