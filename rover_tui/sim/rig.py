"""The in-process simulation, assembled: clock, world, RCM, MTi, ports, motors, faults.

``SimRig`` is what the runner's ``--sim`` mode builds. Its loop talks to the devices only
through ``rcm_port`` / ``imu_port`` (or ``open_port`` as a ``link.transport`` opener) and
``motors``, exactly as on hardware, and owns time through two calls:

    t = min(my next deadline, rig.next_event_s() or inf)
    rig.advance_to(t)        # clock, world, device output into the ports, faults
    ... read the ports, decode, control, write requests, rig.motors.set(cmd) ...

``next_event_s`` is the earliest moment a port will have a complete frame to read or a
fault fires, so an event-driven loop never wakes for nothing (except right after a write,
whose answer the device has not computed yet: then it is a lower bound).
"""

from __future__ import annotations

import math

from rover_tui.errors import TransportError
from rover_tui.link.transport import io_reason
from rover_tui.nav.site import DEFAULT_SITE, Site
from rover_tui.nav.types import Pose2D
from rover_tui.sim.clock import VirtualClock
from rover_tui.sim.config import SimConfig, check_against_site
from rover_tui.sim.motors import SimMotors
from rover_tui.sim.mti_device import SimMti
from rover_tui.sim.noise import NoiseBank
from rover_tui.sim.ports import SimPort
from rover_tui.sim.rcm_device import SimRcm
from rover_tui.sim.trace import TruthTrace
from rover_tui.sim.world import SimWorld

MAX_CHUNK_S = 1.0  # advance in steps no longer than this (well inside the world's history)


class SimRig:
    """See the module docstring. ``start`` defaults to ``config.start_pose``."""

    def __init__(
        self,
        config: SimConfig | None = None,
        site: Site = DEFAULT_SITE,
        start: Pose2D | None = None,
        *,
        start_s: float = 0.0,
        trace_keep_s: float | None = None,
    ) -> None:
        self.config = config = config if config is not None else SimConfig()
        check_against_site(config, site)
        self.site = site
        self.clock = VirtualClock(start_s)
        self.world = SimWorld(site, config, start or config.start_pose, self.clock,
                              trace_keep_s=trace_keep_s)
        bank = NoiseBank(config.seed)
        self.rcm = SimRcm(config, site, self.world, bank=bank, power_on_s=start_s)
        self.imu = SimMti(config, self.world, bank=bank, power_on_s=start_s)
        self.rcm_port = SimPort(self.rcm, self.clock, "rcm")
        self.imu_port = SimPort(self.imu, self.clock, "imu")
        self.ports: dict[str, SimPort] = {"rcm": self.rcm_port, "imu": self.imu_port}
        self.motors = SimMotors(self.world)
        # (time, sequence, port name, plug in?) in time order
        actions: list[tuple[float, int, str, bool]] = []
        for i, f in enumerate(config.faults):
            actions.append((start_s + f.unplug_at_s, 2 * i, f.device, False))
            if f.replug_at_s is not None:
                actions.append((start_s + f.replug_at_s, 2 * i + 1, f.device, True))
        self._faults = sorted(actions)
        self.fault_log: list[tuple[float, str, str]] = []  # (t_s, port, "unplug"/"replug")
        self._ports = tuple(self.ports.values())
        self._devices = tuple((port, port.device) for port in self._ports)

    @property
    def now_s(self) -> float:
        return self.clock.now_s

    @property
    def trace(self) -> TruthTrace:
        return self.world.trace

    def port(self, name: str) -> SimPort:
        """``"rcm"`` or ``"imu"`` (a ``sim://`` prefix is accepted)."""
        key = name.removeprefix("sim://")
        if key not in self.ports:
            raise KeyError(f"no simulated port {name!r}; expected one of: sim://rcm, sim://imu")
        return self.ports[key]

    def open_port(self, url: str, baudrate: int = 115200, *, timeout: float | None = 0.0,
                  write_timeout: float | None = None) -> SimPort:
        """A ``link.transport.Opener``: reopen ``sim://rcm`` / ``sim://imu`` (TransportError
        while the cable is out, as for a missing /dev node)."""
        try:
            port = self.port(url)
            port.open()
        except KeyError as exc:
            raise TransportError(f"cannot open {url}: {exc.args[0]}") from exc
        except OSError as exc:  # as link.transport.open_port says it for a real device
            raise TransportError(f"cannot open {url}: {io_reason(exc)}") from exc
        port.timeout, port.write_timeout = timeout, write_timeout
        return port

    def next_event_s(self) -> float | None:
        """When a port next has a complete frame, or a fault fires (None: never)."""
        best = self._faults[0][0] if self._faults else math.inf
        for port, device in self._devices:
            if port.live:
                t = device.next_event_s()
                if t is not None and t < best:
                    best = t
        if best == math.inf:
            return None
        now = self.clock.now_s
        return max(now, best)

    def advance_to(self, t_s: float) -> None:
        """Move the clock to ``t_s``: integrate the world, fire faults, fill the ports."""
        clock = self.clock
        if not self._faults and t_s - clock.now_s <= MAX_CHUNK_S:  # the usual, short step
            self._step_to(t_s)
            return
        now = clock.now_s
        while True:
            target = min(t_s, now + MAX_CHUNK_S)
            if self._faults and self._faults[0][0] <= target:
                target = max(self._faults[0][0], now)
            self._step_to(target)
            now = target
            while self._faults and self._faults[0][0] <= now:
                _, _, name, plug = self._faults.pop(0)
                port = self.ports[name]
                if plug:
                    port.replug()
                else:
                    port.unplug()
                self.fault_log.append((now, name, "replug" if plug else "unplug"))
            if now >= t_s:
                return

    def _step_to(self, t_s: float) -> None:
        self.clock.advance_to(t_s)
        self.world.advance_to(t_s)
        # A device whose next event is due handles it now (and its output moves into the
        # port's host buffer), read or not: so an event that emits nothing (the MTi's
        # wake-up deadline) cannot stall an event-driven loop, a port nobody reads keeps
        # its device's queue short, and the world is never asked about the distant past.
        for port, device in self._devices:
            # quiet_until_s <= next_event_s(): before it the answer is no, without a call
            if t_s >= device.quiet_until_s and port.plugged:
                ev = device.next_event_s()
                if ev is not None and ev <= t_s:
                    port.pump()
