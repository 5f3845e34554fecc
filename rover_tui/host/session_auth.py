"""Authentication failures in both directions, as the operator is told about them.

The endpoint refuses rover frames that fail authentication (``AuthRejected``), and the
rover counts the host frames it refused (in its heartbeat). ``AuthWatch`` turns both into a
few event-log rows (a wrong key refuses every frame: one row each would bury the log) and
into the numbers the session's alarms are built from. It lives apart from the session
because it is rate-limited logging with its own clocked state, and nothing else in the
session reads that state.
"""

from __future__ import annotations

from collections.abc import Callable

from rover_tui.host.view import EventSource
from rover_tui.link.hostlink import LogLevel
from rover_tui.link.hostlink_session import AuthRejected

__all__ = ["AUTH_LOG_EVERY_S", "ROVER_AUTH_ALARM_S", "AuthWatch", "LogFn"]

AUTH_LOG_EVERY_S = 10.0  # refused frames: log the first, then a count this often
ROVER_AUTH_ALARM_S = 30.0  # show "the rover refused frames" this long after it grew

LogFn = Callable[[float, EventSource, LogLevel, str, str], None]
"""Adds an event-log row: ``(now_s, source, level, code, text)``."""


class AuthWatch:
    """Counts refused frames both ways and logs them sparingly (see the module docstring)."""

    def __init__(self, log: LogFn) -> None:
        self._log = log
        self._logged: tuple[float, int] | None = None
        self.rejected = 0
        """Refused rover frames, not counting ``unknown_boot``."""
        self._rover_base: int | None = None
        self._rover_seen = 0
        self._rover_grew_s: float | None = None

    def on_rejected(self, ev: AuthRejected, now_s: float) -> None:
        """Log the first refused frame, then a count every ``AUTH_LOG_EVERY_S`` (a wrong
        key refuses every frame: one row each would bury the log)."""
        if ev.reason == "unknown_boot":
            return  # rover frames that arrived before its first heartbeat: normal at connect
        self.rejected += 1
        if self._logged is None:
            self._logged = (now_s, 0)
            self._log(now_s, EventSource.LINK, LogLevel.WARNING, "AUTH",
                      f"refused a rover frame ({ev.reason}): wrong key, tampering or replay")
            return
        t0, count = self._logged
        count += 1
        if now_s - t0 >= AUTH_LOG_EVERY_S:
            self._log(now_s, EventSource.LINK, LogLevel.WARNING, "AUTH",
                      f"refused {count} more rover frame(s) (last: {ev.reason})")
            t0, count = now_s, 0
        self._logged = (t0, count)

    def on_rover_count(self, auth_failures: int, now_s: float) -> None:
        """The rover's own count of refused host frames, from a heartbeat: its first value
        is the baseline, growth after it is logged and raises the alarm for a while."""
        if self._rover_base is None:
            self._rover_base = self._rover_seen = auth_failures
        elif auth_failures > self._rover_seen:
            self._log(now_s, EventSource.LINK, LogLevel.WARNING, "AUTH.ROVER",
                      f"the rover refused {auth_failures - self._rover_seen} "
                      "host-direction frame(s): bad tag or replayed counter")
            self._rover_seen = auth_failures
            self._rover_grew_s = now_s

    def rover_rebooted(self) -> None:
        """The rover's count restarts with it: its next heartbeat is the new baseline."""
        self._rover_base = None

    def rover_refused_recently(self, now_s: float) -> int | None:
        """Host frames the rover refused, while the alarm for it lasts; else None."""
        if self._rover_grew_s is None or now_s - self._rover_grew_s > ROVER_AUTH_ALARM_S:
            return None
        return self._rover_seen - (self._rover_base or 0)
