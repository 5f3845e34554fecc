"""What a host session remembers of where the rover went and what it heard, bounded.

``HostSession`` keeps the estimated track, the raw multilateration fixes and one record per
anchor here, and the view is rebuilt from them at 10 Hz. The histories live apart from the
session because they are plain bookkeeping over telemetry and range reports (thinning a
standing rover's noise, de-duplicating repeated fixes, measuring each anchor's update rate):
none of it sends anything, raises or logs, so it is read and tested without the link.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from rover_tui.host.view import AnchorRow
from rover_tui.link.hostlink import AnchorRange, Telemetry, TelemetryFlags
from rover_tui.link.rcm import describe_range_status

__all__ = ["AnchorHistory", "HistoryLimits", "TrackHistory", "anchor_row"]


@dataclass(frozen=True, slots=True)
class HistoryLimits:
    """Bounds on what the session remembers (the view is rebuilt from these at 10 Hz)."""

    track_points: int = 3000
    """Estimated positions kept for the trajectory plot."""
    track_min_step_m: float = 0.005
    """A new track point only when the estimate moved this far (a standing rover does not
    fill the history with noise, and 3000 points cover 15 m of driving)."""
    fixes: int = 3000
    """Raw multilateration fixes kept."""
    events: int = 500
    """Event-log rows kept (rover log lines, operator actions, link changes)."""
    anchor_rate_window_s: float = 5.0
    """An anchor's update rate is measured over its reports in this window."""


@dataclass(slots=True)
class AnchorHistory:
    """One anchor as the session last heard it, and when its recent reports arrived."""

    entry: AnchorRange
    heard_s: float
    arrivals: deque[float]
    reports: int = 1


class TrackHistory:
    """The estimated track, the raw fixes and the anchors, within ``HistoryLimits``."""

    def __init__(self, limits: HistoryLimits) -> None:
        self._limits = limits
        self._track: deque[tuple[float, float]] = deque(maxlen=limits.track_points)
        self._fixes: deque[tuple[float, float]] = deque(maxlen=limits.fixes)
        self._last_fix: tuple[int, int, int] | None = None
        self._anchors: dict[int, AnchorHistory] = {}

    @property
    def track_m(self) -> tuple[tuple[float, float], ...]:
        return tuple(self._track)

    @property
    def fixes_m(self) -> tuple[tuple[float, float], ...]:
        return tuple(self._fixes)

    def add_telemetry(self, t: Telemetry) -> None:
        """The estimate (when valid) extends the track; a new raw fix is kept once."""
        if t.flags & TelemetryFlags.POSITION_VALID:
            p = (t.x_mm / 1000.0, t.y_mm / 1000.0)
            prev = self._track[-1] if self._track else None
            if prev is None or math.hypot(p[0] - prev[0], p[1] - prev[1]) >= (
                    self._limits.track_min_step_m):
                self._track.append(p)
        fix = t.fix
        if fix is not None:
            key = (fix.x_mm, fix.y_mm, fix.age_ms)
            last = self._last_fix
            if last is None or (fix.x_mm, fix.y_mm) != last[:2] or fix.age_ms < last[2]:
                self._fixes.append((fix.x_mm / 1000.0, fix.y_mm / 1000.0))
            self._last_fix = key

    def add_range(self, entry: AnchorRange, now_s: float) -> None:
        a = self._anchors.get(entry.anchor_id)
        if a is None:
            self._anchors[entry.anchor_id] = AnchorHistory(entry, now_s,
                                                           deque([now_s], maxlen=64))
            return
        a.entry, a.heard_s = entry, now_s
        a.reports += 1
        a.arrivals.append(now_s)
        window = self._limits.anchor_rate_window_s
        while len(a.arrivals) > 2 and now_s - a.arrivals[0] > window:
            a.arrivals.popleft()

    def clear_anchors(self) -> None:
        """Forget every anchor (the rover restarted: its anchors are heard afresh)."""
        self._anchors.clear()

    def anchor_rows(self, now_s: float) -> tuple[AnchorRow, ...]:
        """One row per anchor, by anchor id, at ``now_s``."""
        return tuple(anchor_row(a, now_s) for _, a in sorted(self._anchors.items()))


def anchor_row(a: AnchorHistory, now_s: float) -> AnchorRow:
    """The range table's row for one anchor: its last report, rate and age at ``now_s``."""
    e = a.entry
    arr = a.arrivals
    span = arr[-1] - arr[0] if len(arr) > 1 else 0.0
    rate = (len(arr) - 1) / span if span > 0 else None
    return AnchorRow(
        anchor_id=e.anchor_id,
        prm_mm=e.prm_mm, cre_mm=e.cre_mm, fre_mm=e.fre_mm,
        prm_err_mm=e.prm_err_mm, cre_err_mm=e.cre_err_mm, fre_err_mm=e.fre_err_mm,
        measurement_type=e.measurement_type,
        range_status=e.range_status,
        status_text=describe_range_status(e.range_status),
        requester_led=e.requester_led_flags,
        responder_led=e.responder_led_flags,
        predicted_mm=e.predicted_mm,
        innovation_mm=e.innovation_mm,
        verdict=e.verdict,
        rate_hz=rate,
        age_s=now_s - a.heard_s + e.age_ms / 1000.0,
        reports=a.reports,
    )
