"""Mission progress and the estimate: state, step k of N, plan, position and velocity
with their standard deviations, the raw fix, wheel PWM, health flags and the last
command's outcome (``*`` after the plan id: the plan this session uploaded). With
``detail`` (tall terminals) also the speed, the telemetry's age and the rover's clock.
While the link is lost it is all marked as the last known (``state_text``).

``state_text`` is pure (for the tests); the widget only shows it. Times are the view's
session clock, so a replayed log reads the same as the live run.
"""

from __future__ import annotations

import math

from rich.text import Text

from rover_tui.host.view import CommandStatus, RoverView, flag_words
from rover_tui.link.hostlink import TelemetryFlags
from rover_tui.widgets.live_text import LiveText

__all__ = ["StatePanel", "state_text"]

_STATE_STYLE = {"RUNNING": "bold green", "PAUSED": "bold yellow", "E-STOPPED": "bold red",
                "FAULT": "bold red", "ABORTED": "bold yellow", "COMPLETED": "bold cyan"}
_RESULT_STYLE = {CommandStatus.PENDING: "yellow", CommandStatus.ACCEPTED: "green",
                 CommandStatus.REFUSED: "bold red", CommandStatus.FAILED: "bold red"}


_STALE_S = 1.0
"""Telemetry older than this is shown in red (detail form)."""


def _mm(v_m: float) -> str:
    return f"{1000 * v_m:.1f}"


def state_text(view: RoverView, *, heading: bool = False, detail: bool = False,
               compact: bool = False) -> Text:
    """The panel's lines; ``heading`` adds the heading line (when no yaw gauge is shown),
    ``detail`` the speed and the telemetry's age and rover clock. While the link is lost
    (``view.stale``) a ``LAST KNOWN 3.2 s ago · link lost`` line comes first and the rest
    is dimmed: it is the last known, not live. ``compact`` (a terminal below 24 rows):
    while the link is lost the fix line gives its row to that note (the last known
    position is two lines above it): the Live screen then fits 60x20 with its second line."""
    note = view.stale_note
    text = _body(view, heading=heading, detail=detail, fix=not (compact and note))
    if not note:
        return text
    text.stylize("dim")
    out = Text(f"⚠ {note}", style="bold reverse")
    out.append("\n")
    out.append_text(text)
    return out


def _body(view: RoverView, *, heading: bool, detail: bool, fix: bool = True) -> Text:
    text = Text()
    word = view.state_text
    text.append(word, style=_STATE_STYLE.get(word, "bold"))
    t = view.telemetry
    if t is not None:
        text.append(f"  {t.step_text}")
    if view.plan_id is not None:
        mine = "*" if view.uploaded_plan_id == view.plan_id else ""
        text.append(f"  plan 0x{view.plan_id:08X}{mine}")
    if t is None:
        text.append("\nno telemetry yet")
        return text
    text.append(f"\nx {t.x_m:7.3f} m ±{_mm(t.std_x_m)} mm  vx {t.vx_m_s:6.3f} ±{_mm(t.std_vx_m_s)}")
    text.append(f"\ny {t.y_m:7.3f} m ±{_mm(t.std_y_m)} mm  vy {t.vy_m_s:6.3f} ±{_mm(t.std_vy_m_s)}")
    if fix:
        where = ("none" if t.fix_x_m is None or t.fix_y_m is None
                 else f"({t.fix_x_m:.3f}, {t.fix_y_m:.3f}) m  {t.fix_age_ms} ms old")
        text.append(f"\nfix {where}")
    if detail:
        m, sec = divmod(t.rover_time_ms / 1000.0, 60.0)
        text.append(f"\nspeed {math.hypot(t.vx_m_s, t.vy_m_s):.3f} m/s")
        text.append(f"  rover clock {int(m):02d}:{sec:04.1f}")
        text.append("\ntelemetry ")
        text.append(f"{t.age_s:.1f} s old", style="bold red" if t.age_s > _STALE_S else "")
    motors = "motors on" if t.flags & TelemetryFlags.MOTORS_ENABLED else "motors off"
    pwm = f"PWM {t.left_pwm_pct:+d}/{t.right_pwm_pct:+d} %"
    if heading:
        hd = "unknown" if t.heading_deg is None else f"{t.heading_deg:.2f}°"
        if t.heading_std_deg is not None:
            hd += f" ±{t.heading_std_deg:.2f}°"
        text.append(f"\nheading {hd}  {pwm}")
    else:
        text.append(f"\n{pwm}  {motors}")
    text.append("\n")
    good = [w for w, ok in flag_words(t.flags) if ok]
    bad = [w for w, ok in flag_words(t.flags) if not ok]
    if good:
        text.append("✔ " + " ".join(good) + " ", style="green")
    if bad:
        text.append("✖ " + " ".join(bad) + " ", style="bold red")
    if heading:
        text.append(motors)
    r = view.last_command
    if r is not None:
        text.append(f"\nlast {r.name}: ", style="bold")
        text.append(r.text, style=_RESULT_STYLE[r.status])
    return text


class StatePanel(LiveText):
    """See the module docstring; ``show(view)`` sets it."""

    DEFAULT_CSS = """
    StatePanel {
        height: auto;
        padding: 0 1;
    }
    """

    def show(self, view: RoverView, *, heading: bool = False, detail: bool = False,
             compact: bool = False) -> None:
        text = state_text(view, heading=heading, detail=detail, compact=compact)
        self.show_text(text)
