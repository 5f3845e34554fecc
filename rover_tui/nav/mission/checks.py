"""Mission value checks, shared by YAML parsing, plan decoding and the structured editor.

This module owns the per-field limit checks (each returns an operator-readable message or
None) and ``check_mission``, which runs them over an already-built ``Mission`` (a decoded
plan, or one the TUI's structured editor built) and then the path checks of
``mission.plan``. The YAML parser runs the same field checks with exact line numbers.
"""

from __future__ import annotations

import math

from rover_tui.errors import Issue
from rover_tui.nav.mission.model import (
    MAX_COORD_CM,
    MAX_DESCRIPTION_CHARS,
    MAX_FORWARD_CM,
    MAX_HEADING_DEG,
    MAX_NAME_CHARS,
    MAX_SPEED_CM_S,
    MAX_STEPS,
    MAX_TURN_DEG,
    MAX_WAIT_S,
    MIN_FORWARD_CM,
    MIN_SPEED_CM_S,
    MIN_TURN_DEG,
    Forward,
    Mission,
    SiteLike,
    Turn,
    Wait,
    _cm,
    _deg,
    _fmt,
)
from rover_tui.nav.mission.plan import path_issues


def _check_forward_cm(v: float) -> str | None:
    if v < 0:
        return (
            f"forward: expected a positive distance in cm, got {_fmt(v)} (the rover only "
            "drives forward: turn 180 first to come back)"
        )
    if v == 0:
        return "forward: 0 cm does nothing; remove the step"
    if v < MIN_FORWARD_CM:
        return f"forward: {_fmt(v)} cm is below the {_fmt(MIN_FORWARD_CM)} cm minimum"
    if v > MAX_FORWARD_CM:
        return (
            f"forward: {_fmt(v)} cm is more than the {_fmt(MAX_FORWARD_CM)} cm "
            f"({_fmt(MAX_FORWARD_CM / 100)} m) limit; split it into several steps"
        )
    return None


def _check_turn_deg(v: float) -> str | None:
    if v == 0:
        return (
            "turn: 0 degrees does nothing; remove the step (positive turns "
            "counter-clockwise, negative clockwise)"
        )
    if abs(v) < MIN_TURN_DEG:
        return f"turn: {_fmt(v)} degrees is below the {_fmt(MIN_TURN_DEG)} degree minimum"
    if abs(v) > MAX_TURN_DEG:
        rest = round(math.remainder(v, 360.0), 3)  # the same end heading, within +-180
        if abs(rest) < MIN_TURN_DEG:  # whole turns: "use 0" would be refused as above
            spin = "-360" if v < 0 else "360"
            advice = f"it ends facing as it began: use {spin} for one spin, or remove the step"
        else:
            advice = f"use {_fmt(rest)}"
        return (
            f"turn: {_fmt(v)} degrees is more than one full turn (limit "
            f"+-{_fmt(MAX_TURN_DEG)}); {advice}"
        )
    return None


def _check_wait_s(v: float) -> str | None:
    if v <= 0:
        return f"wait: expected a positive number of seconds, got {_fmt(v)}"
    if v > MAX_WAIT_S:
        return f"wait: {_fmt(v)} s is more than the {_fmt(MAX_WAIT_S)} s (1 h) limit"
    return None


def _check_speed_cm_s(v: float) -> str | None:
    if not MIN_SPEED_CM_S <= v <= MAX_SPEED_CM_S:
        return (
            f"speed_cm_s: {_fmt(v)} cm/s is outside {_fmt(MIN_SPEED_CM_S)}.."
            f"{_fmt(MAX_SPEED_CM_S)} cm/s (the thesis drove at 7 cm/s)"
        )
    return None


def _check_coord_cm(name: str, v: float) -> str | None:
    if abs(v) > MAX_COORD_CM:
        return f"{name}: {_fmt(v)} cm is beyond +-{_fmt(MAX_COORD_CM)} cm"
    return None


def _check_heading_deg(v: float) -> str | None:
    if abs(v) > MAX_HEADING_DEG:
        return f"heading_deg: {_fmt(v)} is outside +-{_fmt(MAX_HEADING_DEG)} degrees"
    return None


def _check_name(name: str) -> str | None:
    if not name.strip():
        return "name: the mission needs a name"
    if len(name) > MAX_NAME_CHARS:
        return f"name: {len(name)} characters is more than the {MAX_NAME_CHARS} allowed"
    if not name.isprintable():
        return "name: must be one line of printable text"
    return None


def _check_description(text: str) -> str | None:
    if len(text) > MAX_DESCRIPTION_CHARS:
        return (
            f"description: {len(text)} characters is more than the {MAX_DESCRIPTION_CHARS} allowed"
        )
    if not all(line.replace("\t", " ").isprintable() for line in text.split("\n")):
        return "description: only printable text, tabs and line breaks are allowed"
    return None


def _finite(name: str, v: float) -> str | None:
    return None if math.isfinite(v) else f"{name}: expected a finite number, got {v!r}"


def check_mission(mission: Mission, site: SiteLike | None = None) -> list[Issue]:
    """Every problem with an already-built mission (limits; and the path when ``site``).

    Used on decoded plans and on missions the TUI's structured editor builds; the parser
    runs the same checks with exact field positions.
    """
    file = mission.source_file
    issues: list[Issue] = []

    def add(msg: str | None, step: int | None, fld: str, line: int | None) -> None:
        if msg is not None:
            issues.append(Issue(msg, file=file, line=line, step=step, field=fld))

    add(_check_name(mission.name), None, "name", None)
    add(_check_description(mission.description), None, "description", None)
    if mission.start is not None:
        s = mission.start
        for fld, v in (("x_cm", s.x_m * 100), ("y_cm", s.y_m * 100)):
            add(_finite(fld, v) or _check_coord_cm(fld, v), None, fld, None)
        add(_finite("heading_deg", s.heading_rad), None, "heading_deg", None)
    if mission.speed_m_s is not None:
        v = mission.speed_m_s * 100
        add(_finite("speed_cm_s", v) or _check_speed_cm_s(v), None, "speed_cm_s", None)
    if not mission.steps:
        add("steps: the mission is empty; add at least one step", None, "steps", None)
    if len(mission.steps) > MAX_STEPS:
        add(
            f"steps: {len(mission.steps)} steps is more than the {MAX_STEPS} allowed",
            None,
            "steps",
            None,
        )
    for n, step in enumerate(mission.steps, start=1):
        ln = step.line
        if isinstance(step, Forward):
            v = _cm(step.distance_m)
            add(_finite("forward", v) or _check_forward_cm(v), n, "forward", ln)
        elif isinstance(step, Turn):
            v = _deg(step.angle_rad)
            add(_finite("turn", v) or _check_turn_deg(v), n, "turn", ln)
        elif isinstance(step, Wait):
            add(_finite("wait", step.duration_s) or _check_wait_s(step.duration_s), n, "wait", ln)
        else:
            for fld, c in (("x_cm", step.x_m * 100), ("y_cm", step.y_m * 100)):
                add(_finite(fld, c) or _check_coord_cm(fld, c), n, fld, ln)
        speed = getattr(step, "speed_m_s", None)
        if speed is not None:
            v = speed * 100
            add(_finite("speed_cm_s", v) or _check_speed_cm_s(v), n, "speed_cm_s", ln)
    if not issues:
        issues.extend(path_issues(mission, site))
    return issues
