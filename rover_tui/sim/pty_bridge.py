"""The split-process simulation: a rig's devices on pseudo-terminals, in real time.

``PtyBridge`` runs one background thread with one ``select()`` loop that maps the wall
clock onto the rig's virtual clock, moves bytes between each device and the master side of
its pty, and (optionally) mirrors a fake sysfs motor tree into the world. Any program can
then open the slave path as a serial port: the real runner in hardware mode, ``minicom``,
``rover-decode``. Threads are confined to this module (docs/architecture.md).

* Each slave is put in raw mode and the bridge keeps its own slave descriptor open, so a
  client may open and close the port at will without the master seeing a hang-up.
* Writes to a master are non-blocking: when a client does not read and the pty buffer is
  full, bytes are dropped and counted, as a UART overruns.
* ``lock`` is held by the loop while it touches the rig (released while it waits in
  ``select``): hold it to read the rig from another thread; ``wait_until(pred, timeout_s)``
  evaluates ``pred`` under it after every loop iteration (a bounded wait, not a sleep).
* Faults from the config: with ``link_dir`` the bridge publishes ``<link_dir>/rcm`` and
  ``<link_dir>/imu`` symlinks; an unplug closes that pty (the client sees the port vanish)
  and a replug makes a new one and repoints the link, like a USB adapter re-enumerating.
  Without ``link_dir`` the pty stays and the device is simply unpowered meanwhile.
"""

from __future__ import annotations

import errno
import os
import select
import sys
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path
from typing import Self, TextIO

from rover_tui.nav.site import DEFAULT_SITE, Site
from rover_tui.nav.types import Pose2D
from rover_tui.sim.config import SimConfig
from rover_tui.sim.rig import SimRig
from rover_tui.sim.sysfs import SysfsMotorMirror, make_fake_sysfs

SYSFS_POLL_S = 0.02  # 50 Hz, the runner's control rate
MAX_SELECT_S = 0.05


class _Pty:
    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


class PtyBridge:
    """See the module docstring; use as a context manager or ``start()`` / ``stop()``."""

    def __init__(self, rig: SimRig, *, sysfs_root: str | Path | None = None,
                 link_dir: str | Path | None = None) -> None:
        self.rig = rig
        self.mirror = SysfsMotorMirror(sysfs_root, rig.world) if sysfs_root is not None else None
        self.link_dir = Path(link_dir) if link_dir is not None else None
        self.dropped_bytes = 0
        self.error: BaseException | None = None
        self._ptys: dict[str, _Pty | None] = {}
        self._stop = threading.Event()
        self.lock = threading.Lock()
        self._tick = threading.Condition(self.lock)
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        for name in rig.ports:
            self._ptys[name] = self._new_pty(name)

    @property
    def paths(self) -> dict[str, str]:
        """What a client should open: the symlink (with ``link_dir``) or the /dev/pts path."""
        if self.link_dir is not None:
            return {name: str(self.link_dir / name) for name in self._ptys}
        return {name: p.path for name, p in self._ptys.items() if p is not None}

    def _new_pty(self, name: str) -> _Pty:
        p = _Pty()
        if self.link_dir is not None:
            self.link_dir.mkdir(parents=True, exist_ok=True)
            link = self.link_dir / name
            tmp = self.link_dir / f".{name}.tmp"
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(p.path)
            tmp.replace(link)  # atomic: a client never sees a missing link mid-update
        return p

    def start(self) -> Self:
        self._thread = threading.Thread(target=self._run, name="sim-pty-bridge", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout_s)
        for p in self._ptys.values():
            if p is not None:
                p.close()
        self._ptys = {name: None for name in self._ptys}
        for fd in (self._wake_r, self._wake_w):
            os.close(fd)

    def wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Wait (at most ``timeout_s`` of wall time) until ``pred()`` holds; it is evaluated
        under ``lock`` after each loop iteration. Returns the last value of ``pred()``."""
        deadline = time.monotonic() + timeout_s
        with self._tick:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0 or self._stop.is_set() or self.error is not None:
                    return pred()
                self._tick.wait(left)
            return True

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # noqa: BLE001 - the owner reads .error; never lost
            self.error = exc
            with self._tick:
                self._tick.notify_all()

    def _loop(self) -> None:
        rig = self.rig
        wall0, sim0 = time.monotonic(), rig.clock.now_s
        next_sysfs = sim0
        readable: list[int] = []
        while not self._stop.is_set():
            with self._tick:
                now = sim0 + (time.monotonic() - wall0)
                rig.advance_to(now)
                for name, p in self._ptys.items():
                    if p is not None and p.master in readable:
                        self._read_master(name, p)
                if self.mirror is not None and now >= next_sysfs:
                    self.mirror.poll()
                    next_sysfs = now + SYSFS_POLL_S
                self._sync_ptys()
                for name, p in self._ptys.items():
                    if p is not None and rig.ports[name].plugged:
                        self._write_master(p, rig.ports[name].read_available())
                deadline = min(t for t in (rig.next_event_s(),
                                           next_sysfs if self.mirror else None,
                                           now + MAX_SELECT_S) if t is not None)
                fds = [p.master for p in self._ptys.values() if p is not None]
                self._tick.notify_all()
            readable, _, _ = select.select(fds + [self._wake_r], [], [], max(0.0, deadline - now))

    def _sync_ptys(self) -> None:
        """Follow cable pulls when symlinks are published (see the module docstring)."""
        if self.link_dir is None:
            return
        for name, port in self.rig.ports.items():
            p = self._ptys[name]
            if not port.plugged and p is not None:
                p.close()
                self._ptys[name] = None
            elif port.plugged and p is None:
                self._ptys[name] = self._new_pty(name)

    def _write_master(self, p: _Pty, data: bytes) -> None:
        if not data:
            return
        try:
            n = os.write(p.master, data)
        except BlockingIOError:
            n = 0
        self.dropped_bytes += len(data) - n

    def _read_master(self, name: str, p: _Pty) -> None:
        try:
            data = os.read(p.master, 4096)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EIO):
                return
            raise
        port = self.rig.ports[name]
        if data and port.plugged and port.is_open:
            port.write(data)


def serve_on_ptys(
    config: SimConfig | None = None,
    site: Site = DEFAULT_SITE,
    start: Pose2D | None = None,
    *,
    sysfs_root: str | Path | None = None,
    link_dir: str | Path | None = None,
    out: TextIO | None = None,
    trace_keep_s: float | None = None,
) -> PtyBridge:
    """Build a rig, serve it on ptys (a fake sysfs tree is created if missing), print the
    paths as ``rcm: /dev/pts/N`` lines, and return the running bridge (``stop()`` it).
    ``trace_keep_s``: the truth trace's window (None: the whole run)."""
    rig = SimRig(config, site, start, trace_keep_s=trace_keep_s)
    if sysfs_root is not None and not (Path(sysfs_root) / "sys/class/pwm").exists():
        make_fake_sysfs(sysfs_root)
    bridge = PtyBridge(rig, sysfs_root=sysfs_root, link_dir=link_dir).start()
    out = out if out is not None else sys.stdout
    for name, path in bridge.paths.items():
        print(f"{name}: {path}", file=out)
    if sysfs_root is not None:
        print(f"sysfs: {Path(sysfs_root)}", file=out)
    out.flush()
    return bridge
