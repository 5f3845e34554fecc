"""Motor drivers behind one interface, and the motor watchdog.

This module owns the last step from a ``WheelCommand`` (signed PWM % per side) to the four
Rover 5 motors: left side = motor2 and motor4, right side = motor1 and motor3 (thesis 3.3).

* ``SysfsMotors`` (the BeagleBone): Linux sysfs PWM and GPIO, the layout agreed with the
  simulator's ``sim.sysfs.SysfsMotorMirror``::

      <root>/sys/class/pwm/pwmchip<C>/export                 write M if pwm<M>/ is missing
      <root>/sys/class/pwm/pwmchip<C>/pwm<M>/{period,duty_cycle,enable,polarity}   (ns)
      <root>/sys/class/gpio/export                           write N if gpio<N>/ is missing
      <root>/sys/class/gpio/gpio<N>/{direction,value}        "out"; 1 forward, 0 backwards

  Set-up: export, disable, polarity normal, period, duty 0, direction out / value 1, enable.
  A command writes only what changed; a direction change goes duty 0, direction, duty, so
  a wheel is never driven the wrong way for an instant. ``invert`` swaps a motor's
  direction value (a motor mounted the other way round). The duty and value files stay
  open and are rewritten in place (``pwrite``); under a root other than ``/`` (a fake tree
  of plain files) each write is also truncated to its length.
* ``SimDriver``: the simulator's ``SimMotors`` (commands go to ``SimWorld``).
* ``NullMotors``: no motors (``driver: none``, e.g. a bench with the wheels off the floor).

The watchdog: a motor update (``set``) must come at least every ``watchdog_s`` (the loop
calls ``set`` every control tick, changed or not); otherwise the motors are cut (duty 0,
disabled). On hardware a small thread checks this, since the main loop itself may be
what hangs; in simulation ``check_watchdog(now_s)`` applies the same rule on the virtual
clock. The next ``set`` re-enables the motors (and clears ``tripped``): control resumed.
"""

from __future__ import annotations

import errno
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from rover_tui.errors import DeviceError
from rover_tui.nav.types import STOP, WheelCommand
from rover_tui.rover.config import MotorChannelConfig, MotorsConfig


class MotorWatchdog:
    """The rule itself, with time passed in."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.last_feed_s: float | None = None

    def feed(self, now_s: float) -> None:
        self.last_feed_s = now_s

    def expired(self, now_s: float) -> bool:
        return self.last_feed_s is not None and now_s - self.last_feed_s > self.timeout_s


class MotorDriver(Protocol):
    last_command: WheelCommand
    tripped: bool

    def set(self, cmd: WheelCommand, now_s: float) -> None: ...

    def check_watchdog(self, now_s: float) -> bool: ...

    def close(self) -> None: ...


def motor_pcts(cmd: WheelCommand) -> tuple[float, float, float, float]:
    """motor1..motor4 signed duty: right, left, right, left."""
    return (cmd.right_pct, cmd.left_pct, cmd.right_pct, cmd.left_pct)


class NullMotors:
    def __init__(self, watchdog_s: float = 0.2) -> None:
        self.last_command = STOP
        self.tripped = False
        self._dog = MotorWatchdog(watchdog_s)

    def set(self, cmd: WheelCommand, now_s: float) -> None:
        self.last_command = cmd
        self.tripped = False
        self._dog.feed(now_s)

    def check_watchdog(self, now_s: float) -> bool:
        if not self.tripped and self._dog.expired(now_s):
            self.tripped = True
            self.last_command = STOP
        return self.tripped

    def close(self) -> None:
        self.last_command = STOP


class SimDriver:
    """Wraps ``sim.motors.SimMotors`` (anything with ``set(cmd)``) with the watchdog."""

    def __init__(self, sim_motors: object, watchdog_s: float = 0.2) -> None:
        self._motors = sim_motors
        self.last_command = STOP
        self.tripped = False
        self._dog = MotorWatchdog(watchdog_s)

    def set(self, cmd: WheelCommand, now_s: float) -> None:
        self._dog.feed(now_s)
        self.tripped = False
        if cmd != self.last_command:
            self._motors.set(cmd)  # type: ignore[attr-defined]
            self.last_command = cmd

    def check_watchdog(self, now_s: float) -> bool:
        if not self.tripped and self._dog.expired(now_s):
            self.tripped = True
            if not self.last_command.is_stop:
                self._motors.set(STOP)  # type: ignore[attr-defined]
                self.last_command = STOP
        return self.tripped

    def close(self) -> None:
        self._motors.set(STOP)  # type: ignore[attr-defined]
        self.last_command = STOP


def duty_of(pct: float, period_ns: int) -> tuple[int, bool]:
    """A signed PWM % as (duty ns, forward). 0.1 % steps: finer than the motors can tell,
    and most ticks then write nothing. A stopped wheel counts as forward."""
    duty = round(round(min(100.0, abs(pct)), 1) / 100.0 * period_ns)
    return duty, pct >= 0.0 or duty == 0


def channel_dirs(cfg: MotorChannelConfig, root: Path) -> tuple[Path, Path]:
    """A motor's sysfs PWM channel and direction GPIO folders (there once exported)."""
    return (root / "sys/class/pwm" / f"pwmchip{cfg.pwm_chip}" / f"pwm{cfg.pwm_index}",
            root / "sys/class/gpio" / f"gpio{cfg.dir_gpio}")


class _Channel:
    def __init__(self, cfg: MotorChannelConfig, root: Path, truncate: bool) -> None:
        self.cfg = cfg
        self.truncate = truncate
        self.pwm, self.gpio = channel_dirs(cfg, root)
        self.duty_ns = -1
        self.forward: bool | None = None
        self._duty_fd = -1
        self._value_fd = -1
        self._lengths: dict[int, int] = {}  # fd -> length of its content (fake trees)

    def write(self, path: Path, text: str) -> None:
        try:
            fd = os.open(path, os.O_WRONLY | os.O_TRUNC)
            try:
                os.write(fd, text.encode("ascii"))
            finally:
                os.close(fd)
        except OSError as exc:
            hint = " (is this user in the gpio/pwm group? deploy/README.md step 2)" \
                if exc.errno in (errno.EACCES, errno.EPERM) else ""
            raise DeviceError(f"{self.cfg.name}: cannot write {text.strip()!r} to {path}: "
                              f"{exc.strerror}{hint}") from None

    def rewrite(self, fd: int, text: str) -> None:
        data = text.encode("ascii")
        os.pwrite(fd, data, 0)
        # A plain file keeps what was beyond a shorter write: cut it (only then, so a tick
        # that changes "30000" to "31000" costs one system call, not two).
        if self.truncate and len(data) < self._lengths.get(fd, len(data) + 1):
            os.ftruncate(fd, len(data))
        self._lengths[fd] = len(data)

    def setup(self, period_ns: int) -> None:
        if not self.pwm.is_dir():
            self.write(self.pwm.parent / "export", f"{self.cfg.pwm_index}\n")
        if not self.gpio.is_dir():
            self.write(self.gpio.parent / "export", f"{self.cfg.dir_gpio}\n")
        for path in (self.pwm, self.gpio):
            if not path.is_dir():
                raise DeviceError(f"{self.cfg.name}: {path} does not exist after export "
                                  "(check the PWM overlay / pin mux, or the chip number)")
        self.write(self.pwm / "enable", "0\n")
        self.write(self.pwm / "duty_cycle", "0\n")
        self.write(self.pwm / "polarity", "normal\n")
        self.write(self.pwm / "period", f"{period_ns}\n")
        self.write(self.gpio / "direction", "out\n")
        self.write(self.gpio / "value", "0\n" if self.cfg.invert else "1\n")
        self.write(self.pwm / "enable", "1\n")
        self.duty_ns, self.forward = 0, True
        try:
            self._duty_fd = os.open(self.pwm / "duty_cycle", os.O_WRONLY)
            self._value_fd = os.open(self.gpio / "value", os.O_WRONLY)
        except OSError as exc:
            raise DeviceError(f"{self.cfg.name}: cannot open for writing: {exc}") from None

    def apply(self, pct: float, period_ns: int) -> None:
        self.apply_duty(*duty_of(pct, period_ns))

    def apply_duty(self, duty: int, forward: bool) -> None:
        """Write what changed (see ``duty_of``): nothing when the duty and the direction
        are what this channel already has."""
        if self.forward is not None and forward != self.forward and duty:
            if self.duty_ns:
                self.rewrite(self._duty_fd, "0\n")
                self.duty_ns = 0
            self.rewrite(self._value_fd, "1\n" if forward != self.cfg.invert else "0\n")
            self.forward = forward
        if duty != self.duty_ns:
            self.rewrite(self._duty_fd, f"{duty}\n")
            self.duty_ns = duty

    def close(self) -> None:
        for fd in (self._duty_fd, self._value_fd):
            if fd >= 0:
                os.close(fd)
        self._duty_fd = self._value_fd = -1


class SysfsMotors:
    """See the module docstring. ``start_watchdog=False`` and a fake ``clock`` for tests."""

    def __init__(self, cfg: MotorsConfig, watchdog_s: float = 0.2, *,
                 clock: Callable[[], float] = time.monotonic, start_watchdog: bool = True,
                 check_period_s: float = 0.05) -> None:
        if len(cfg.channels) != 4:
            raise DeviceError(f"expected 4 motor channels; got {len(cfg.channels)}")
        self.period_ns = cfg.period_ns
        root = Path(cfg.sysfs_root)
        truncate = root.resolve() != Path("/")
        self.channels = [_Channel(c, root, truncate) for c in cfg.channels]
        self.last_command = STOP
        self.tripped = False
        self.trips = 0
        self._enabled = True
        self._clock = clock
        self._dog = MotorWatchdog(watchdog_s)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.trip_event = threading.Event()  # set while tripped (for whoever waits on it)
        for ch in self.channels:
            ch.setup(self.period_ns)
        self._dog.feed(clock())
        self._thread: threading.Thread | None = None
        if start_watchdog:
            self._thread = threading.Thread(target=self._watch, args=(check_period_s,),
                                            name="motor-watchdog", daemon=True)
            self._thread.start()

    def set(self, cmd: WheelCommand, now_s: float | None = None) -> None:
        """Apply ``cmd`` (and feed the watchdog). ``now_s`` is ignored: the watchdog runs
        on this driver's own clock, independent of the loop's."""
        with self._lock:
            self._dog.feed(self._clock())
            if not self._enabled:
                for ch in self.channels:
                    ch.write(ch.pwm / "enable", "1\n")
                self._enabled = True
            if self.tripped:
                self.tripped = False
                self.trip_event.clear()
            if cmd == self.last_command:
                return
            # Once per side, not per motor: round(x, 1) costs a microsecond or more.
            right = duty_of(cmd.right_pct, self.period_ns)
            left = right if cmd.left_pct == cmd.right_pct else \
                duty_of(cmd.left_pct, self.period_ns)
            for ch, (duty, forward) in zip(self.channels, (right, left, right, left),
                                           strict=True):  # motor_pcts' order
                ch.apply_duty(duty, forward)
            self.last_command = cmd

    def check_watchdog(self, now_s: float | None = None) -> bool:
        """Cut the motors if no update came for ``watchdog_s``; True while tripped."""
        with self._lock:
            t = self._clock() if now_s is None else now_s
            if not self.tripped and self._dog.expired(t):
                self._cut()
                self.tripped = True
                self.trips += 1
                self.trip_event.set()
            return self.tripped

    def _cut(self) -> None:
        for ch in self.channels:
            ch.apply(0.0, self.period_ns)
            ch.write(ch.pwm / "enable", "0\n")
        self._enabled = False
        self.last_command = STOP

    def _watch(self, period_s: float) -> None:
        """Sleep until the watchdog could expire (updates come every tick, so this wakes
        about once per ``watchdog_s``, not per tick); ``period_s`` while tripped or unfed."""
        wait = period_s
        while not self._stop.wait(wait):
            self.check_watchdog()
            last = self._dog.last_feed_s
            if self.tripped or last is None:
                wait = period_s
            else:
                wait = max(period_s / 5.0, last + self._dog.timeout_s - self._clock() + 1e-3)

    @property
    def watchdog_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self) -> None:
        """Motors off and disabled; the watchdog thread stops."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        with self._lock:
            self._cut()
            for ch in self.channels:
                ch.close()


def motors_off(cfg: MotorsConfig) -> list[str]:
    """Every configured channel that is exported: duty 0, then disabled. For after the
    runner died without closing its driver (SIGKILL, out of memory, a crash): its watchdog
    was a thread of the dead process, and a PWM channel keeps its last duty by itself
    (``deploy/rover-runner.service`` runs this as ``ExecStopPost``). Channels not exported
    drive nothing and are left alone. Returns one line per channel; raises ``DeviceError``
    naming the first channel it could not turn off (after trying the others)."""
    if cfg.driver == "none":
        return ["motors.driver is none: nothing to turn off"]
    root = Path(cfg.sysfs_root)
    done: list[str] = []
    failed: list[str] = []
    for c in cfg.channels:
        ch = _Channel(c, root, truncate=False)  # write() truncates; rewrite() is not used
        if not ch.pwm.is_dir():
            done.append(f"{c.name}: {ch.pwm} not exported (off)")
            continue
        try:
            ch.write(ch.pwm / "duty_cycle", "0\n")
            ch.write(ch.pwm / "enable", "0\n")
        except DeviceError as exc:
            failed.append(str(exc))
            continue
        done.append(f"{c.name}: {ch.pwm} duty 0, disabled")
    if failed:
        raise DeviceError("; ".join(failed))
    return done


def make_motors(cfg: MotorsConfig, watchdog_s: float) -> MotorDriver:
    """The hardware driver a config names."""
    if cfg.driver == "none":
        return NullMotors(watchdog_s)
    return SysfsMotors(cfg, watchdog_s)
