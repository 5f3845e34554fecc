"""``SdNotify``: the runner's word to systemd (``Type=notify``, ``WatchdogSec=``).

The motor watchdog is a thread of the runner: it stops the motors when the control loop
stalls, but not when the whole process does (SIGSTOP, a swap storm, a deadlock on the
GIL). systemd's service watchdog covers that: the control loop itself sends
``WATCHDOG=1`` (from its ticks, so a loop that stopped ticking stops sending), and when
none comes for ``WatchdogSec`` systemd kills the runner (``WatchdogSignal=SIGKILL``),
after which ``ExecStopPost`` turns the motors off (``rover-runner --motors-off``).

The protocol is one datagram per message to the unix socket named by ``$NOTIFY_SOCKET``
(sd_notify(3); a leading "@" is the abstract namespace); ``$WATCHDOG_USEC`` is the
timeout, and a keep-alive is sent every quarter of it. Without ``$NOTIFY_SOCKET`` (not
under systemd, or ``Type=simple``) every call does nothing. A send that fails is dropped:
telling systemd must never stall the loop (the socket is non-blocking).
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
from collections.abc import Mapping


class SdNotify:
    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        path = env.get("NOTIFY_SOCKET", "")
        self._sock: socket.socket | None = None
        self._addr = "\0" + path[1:] if path.startswith("@") else path
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        # A watchdog meant for this process only (WATCHDOG_PID, when set, says whose).
        mine = not pid or pid == str(os.getpid())
        self.interval_s = int(usec) / 4e6 if usec.isdigit() and int(usec) > 0 and mine \
            else math.inf
        self._next_s = -math.inf
        self.sent = 0
        if path:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._sock.setblocking(False)

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def send(self, state: str) -> None:
        """One message, e.g. ``READY=1``, ``STOPPING=1``, ``STATUS=...``."""
        if self._sock is None:
            return
        with contextlib.suppress(OSError):
            self._sock.sendto(state.encode(), self._addr)
            self.sent += 1

    def alive(self, now_s: float) -> None:
        """A control tick happened: ``WATCHDOG=1`` if the last one is a quarter-timeout old."""
        if now_s >= self._next_s and self.interval_s != math.inf:
            self._next_s = now_s + self.interval_s
            self.send("WATCHDOG=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
