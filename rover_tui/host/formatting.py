"""How mission and site values read on screen: file units (cm, degrees, s, mm), named.

The nav core keeps SI inside; the operator thinks in the units of the YAML files. These
helpers convert back for display only and never round a value into something it is not
(1234.56 cm stays 1234.56, -0 shows as 0). They have no UI imports, so they are shared by
the widgets and the modal forms and tested on their own.
"""

from __future__ import annotations

import math
from typing import Literal

from rover_tui.errors import Issue
from rover_tui.nav.mission import DEFAULT_SPEED_M_S, Forward, Goto, Mission, Step, Turn, Wait

__all__ = [
    "StepKind",
    "issue_location",
    "number",
    "step_kind",
    "step_speed_text",
    "step_value_text",
]

StepKind = Literal["forward", "turn", "wait", "goto"]
"""A step's YAML action."""

# Digits that survive the model's quantisation (0.1 mm, 0.001 deg, 1 ms, 0.1 mm/s).
CM_DIGITS = 2
DEG_DIGITS = 3
S_DIGITS = 3
SPEED_DIGITS = 2
MM_DIGITS = 1


def number(value: float, digits: int) -> str:
    """``value`` with at most ``digits`` decimals and no trailing zeros: 100, 7.5, -0.25."""
    if not math.isfinite(value):
        return str(value)
    text = f"{value:.{digits}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def cm(value_m: float) -> str:
    return number(value_m * 100.0, CM_DIGITS)


def deg(value_rad: float) -> str:
    return number(math.degrees(value_rad), DEG_DIGITS)


def speed_cm_s(value_m_s: float) -> str:
    return number(value_m_s * 100.0, SPEED_DIGITS)


def step_kind(step: Step) -> StepKind:
    """The YAML action of a step: forward, turn, wait or goto."""
    if isinstance(step, Forward):
        return "forward"
    if isinstance(step, Turn):
        return "turn"
    if isinstance(step, Wait):
        return "wait"
    return "goto"


def step_value_text(step: Step) -> str:
    """The step's value with its unit: ``100 cm``, ``90° left``, ``3 s``, ``(100, 250) cm``."""
    if isinstance(step, Forward):
        return f"{cm(step.distance_m)} cm"
    if isinstance(step, Turn):
        side = "left" if step.angle_rad > 0 else "right"
        return f"{deg(step.angle_rad)}° {side}"
    if isinstance(step, Wait):
        return f"{number(step.duration_s, S_DIGITS)} s"
    assert isinstance(step, Goto)
    return f"({cm(step.x_m)}, {cm(step.y_m)}) cm"


def step_speed_text(step: Step, mission: Mission) -> tuple[str, bool]:
    """(text, explicit): the speed a moving step drives at; ("", False) for turn and wait.

    ``explicit`` is False when the speed is inherited from the mission or the default.
    """
    if not isinstance(step, Forward | Goto):
        return "", False
    if step.speed_m_s is not None:
        return f"{speed_cm_s(step.speed_m_s)} cm/s", True
    inherited = mission.speed_m_s if mission.speed_m_s is not None else DEFAULT_SPEED_M_S
    return f"{speed_cm_s(inherited)} cm/s", False


def issue_location(issue: Issue, *, with_file: bool = False) -> str:
    """Where an issue is, for a list row: ``line 12 · step 3`` (and file, field if asked)."""
    parts: list[str] = []
    if with_file and issue.file:
        parts.append(issue.file)
    if issue.line is not None:
        parts.append(f"line {issue.line}")
    if issue.step is not None:
        parts.append(f"step {issue.step}")
    if with_file and issue.field:
        parts.append(f"field {issue.field}")
    return " · ".join(parts)
