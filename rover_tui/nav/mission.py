"""Missions: the YAML an operator writes, its frozen model, its plan and its radio bytes.

This module owns everything between the text typed in the TUI and the list of absolute
targets the executor follows:

- ``parse_mission`` / ``load_mission`` / ``validate``: YAML (cm, degrees, seconds) to a
  frozen ``Mission`` (SI inside), reporting *every* problem with file, line, step and field.
  Line numbers come from ``yaml.compose``'s node marks, so they are exact.
- ``dump_mission``: the model back to YAML (the TUI's structured editor writes this).
- ``plan_path``: the thesis algorithm's ``decompose`` (section 5.2, lines 1-3): the steps
  become ``Leg``s with absolute site-frame targets, so errors do not accumulate from step
  to step and the TUI can draw the path before it is run.
- ``encode_plan`` / ``decode_plan``: the canonical bytes that travel over the XBee; their
  CRC-32 is the plan id (``plan_id``).

Values are quantised when a model is built (0.1 mm, 0.001 deg, 1 ms, 0.1 mm/s), so YAML,
bytes and model round-trip exactly and the same mission always gives the same plan id.

It is pure: no files except in ``load_mission``, no clocks, no site import (any object with
a ``boundary_m`` polygon will do).
"""

from __future__ import annotations

import difflib
import math
import re
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import Enum
from functools import partial
from pathlib import Path
from typing import Protocol, TypeAlias

import yaml
from yaml.constructor import SafeConstructor
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from rover_tui.errors import ConfigError, Issue, MissionError
from rover_tui.nav.geometry import angle_diff, point_in_polygon, wrap_angle
from rover_tui.nav.types import Pose2D

# --- Limits (file units). Named so the TUI can show them next to the fields. ------------
MIN_FORWARD_CM = 1.0  # below this the UWB fix noise (~2 cm) is larger than the move
MAX_FORWARD_CM = 2000.0  # 20 m: longer than any indoor lab; split longer moves
MIN_TURN_DEG = 0.5  # smaller turns are inside the turn tolerance (1 deg by default)
MAX_TURN_DEG = 360.0  # one full turn; |turn| may be 360 (a spin on the spot)
MAX_WAIT_S = 3600.0  # 1 h
MIN_SPEED_CM_S = 1.0
MAX_SPEED_CM_S = 15.0  # ~2x the thesis's 7 cm/s; faster cannot stop on a 0.8 s fix
MAX_COORD_CM = 100_000.0  # 1 km: keeps coordinates inside the int32 wire fields
MAX_HEADING_DEG = 360.0
MAX_STEPS = 200  # keeps the encoded plan under ~2.6 KB
MAX_NAME_CHARS = 64
MAX_DESCRIPTION_CHARS = 2000

DEFAULT_SPEED_M_S = 0.07  # thesis 3.3: 7 cm/s at the base PWM
GOTO_MIN_TURN_RAD = math.radians(0.5)  # a goto already facing its point gets no turn leg

# --- Quantisation: integer counts per SI unit. -------------------------------------------
_M_SCALE = 10_000  # 0.1 mm
_DEG_SCALE = 1_000  # 0.001 deg
_S_SCALE = 1_000  # 1 ms
_M_S_SCALE = 10_000  # 0.1 mm/s

PLAN_MAGIC = b"RM"
PLAN_VERSION = 1


def _q(value: float, scale: int) -> float:
    scaled = value * scale
    if not math.isfinite(scaled):
        return value  # left for the checks to report
    return round(scaled) / scale


def _q_angle(angle_rad: float) -> float:
    deg = math.degrees(angle_rad) * _DEG_SCALE
    if not math.isfinite(deg):
        return angle_rad
    return math.radians(round(deg) / _DEG_SCALE)


def _q_heading(heading_rad: float) -> float:
    if not math.isfinite(heading_rad):
        return heading_rad
    return wrap_angle(_q_angle(wrap_angle(heading_rad)))


# --- Model ----------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Forward:
    """Drive ``distance_m`` along the current heading (``forward: <cm>``)."""

    distance_m: float
    speed_m_s: float | None = None  # None: the mission's default speed
    line: int | None = field(default=None, compare=False)  # 1-based source line

    def __post_init__(self) -> None:
        object.__setattr__(self, "distance_m", _q(self.distance_m, _M_SCALE))
        if self.speed_m_s is not None:
            object.__setattr__(self, "speed_m_s", _q(self.speed_m_s, _M_S_SCALE))


@dataclass(frozen=True, slots=True)
class Turn:
    """Turn in place by ``angle_rad``, counter-clockwise positive; 270 deg stays 270 deg."""

    angle_rad: float
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle_rad", _q_angle(self.angle_rad))


@dataclass(frozen=True, slots=True)
class Wait:
    """Hold still for ``duration_s``."""

    duration_s: float
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", _q(self.duration_s, _S_SCALE))


@dataclass(frozen=True, slots=True)
class Goto:
    """Turn towards the site point (``x_m``, ``y_m``), then drive to it."""

    x_m: float
    y_m: float
    speed_m_s: float | None = None
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_m", _q(self.x_m, _M_SCALE))
        object.__setattr__(self, "y_m", _q(self.y_m, _M_SCALE))
        if self.speed_m_s is not None:
            object.__setattr__(self, "speed_m_s", _q(self.speed_m_s, _M_S_SCALE))


Step: TypeAlias = Forward | Turn | Wait | Goto


@dataclass(frozen=True, slots=True)
class Mission:
    """A parsed mission, SI inside. ``source_file`` is for messages and not compared."""

    name: str
    start: Pose2D | None
    steps: tuple[Step, ...]
    description: str = ""
    source_file: str | None = field(default=None, compare=False)
    speed_m_s: float | None = None  # top-level default speed; None: DEFAULT_SPEED_M_S

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", tuple(self.steps))
        if self.start is not None:
            s = self.start
            object.__setattr__(
                self,
                "start",
                Pose2D(_q(s.x_m, _M_SCALE), _q(s.y_m, _M_SCALE), _q_heading(s.heading_rad)),
            )
        if self.speed_m_s is not None:
            object.__setattr__(self, "speed_m_s", _q(self.speed_m_s, _M_S_SCALE))


class SiteLike(Protocol):
    """What mission checks need from ``nav.site.Site``: the boundary polygon in metres."""

    @property
    def boundary_m(self) -> tuple[tuple[float, float], ...]: ...


# --- Plan -----------------------------------------------------------------------------
class LegKind(Enum):
    FORWARD = "forward"
    TURN = "turn"
    WAIT = "wait"


@dataclass(frozen=True, slots=True)
class Leg:
    """One primitive motion with absolute site-frame targets.

    ``end`` is the target: position for forward legs, heading for turn legs. ``turn_rad``
    is the signed rotation as planned (a ``turn: 270`` keeps 270 deg so the executor turns
    the way the operator wrote). ``step_index`` is 0-based into ``Mission.steps``.
    """

    kind: LegKind
    step_index: int
    start: Pose2D
    end: Pose2D
    distance_m: float = 0.0
    turn_rad: float = 0.0
    speed_m_s: float = 0.0  # forward legs only
    duration_s: float = 0.0  # wait legs only

    @property
    def heading_rad(self) -> float:
        """Direction of travel of a forward leg (its segment's heading)."""
        return self.start.heading_rad


@dataclass(frozen=True, slots=True)
class Plan:
    mission: Mission
    start: Pose2D
    legs: tuple[Leg, ...]

    @property
    def end(self) -> Pose2D:
        return self.legs[-1].end if self.legs else self.start

    @property
    def total_distance_m(self) -> float:
        return sum(leg.distance_m for leg in self.legs)

    def waypoints_m(self) -> tuple[tuple[float, float], ...]:
        """The planned polyline (start, then the end of every forward leg) for drawing."""
        points = [(self.start.x_m, self.start.y_m)]
        points.extend(
            (leg.end.x_m, leg.end.y_m) for leg in self.legs if leg.kind is LegKind.FORWARD
        )
        return tuple(points)


def _walk(
    mission: Mission, start: Pose2D, default_speed_m_s: float
) -> Iterator[tuple[Leg | None, int, Step]]:
    """Decompose the steps from ``start``; yields (leg, step index, step).

    A goto to the current position yields ``(None, i, step)`` so callers can report it.
    """
    pose = start
    default = mission.speed_m_s if mission.speed_m_s is not None else default_speed_m_s
    for i, step in enumerate(mission.steps):
        if isinstance(step, Forward):
            end = Pose2D(
                pose.x_m + step.distance_m * math.cos(pose.heading_rad),
                pose.y_m + step.distance_m * math.sin(pose.heading_rad),
                pose.heading_rad,
            )
            speed = step.speed_m_s if step.speed_m_s is not None else default
            yield (
                Leg(LegKind.FORWARD, i, pose, end, distance_m=step.distance_m, speed_m_s=speed),
                i,
                step,
            )
            pose = end
        elif isinstance(step, Turn):
            end = Pose2D(pose.x_m, pose.y_m, wrap_angle(pose.heading_rad + step.angle_rad))
            yield Leg(LegKind.TURN, i, pose, end, turn_rad=step.angle_rad), i, step
            pose = end
        elif isinstance(step, Wait):
            yield Leg(LegKind.WAIT, i, pose, pose, duration_s=step.duration_s), i, step
        else:
            dx, dy = step.x_m - pose.x_m, step.y_m - pose.y_m
            distance = math.hypot(dx, dy)
            if distance < MIN_FORWARD_CM / 100.0:
                yield None, i, step
                continue
            heading = math.atan2(dy, dx)
            turn = angle_diff(heading, pose.heading_rad)
            if abs(turn) >= GOTO_MIN_TURN_RAD:
                faced = Pose2D(pose.x_m, pose.y_m, heading)
                yield Leg(LegKind.TURN, i, pose, faced, turn_rad=turn), i, step
            begin = Pose2D(pose.x_m, pose.y_m, heading)
            end = Pose2D(step.x_m, step.y_m, heading)
            speed = step.speed_m_s if step.speed_m_s is not None else default
            yield Leg(LegKind.FORWARD, i, begin, end, distance_m=distance, speed_m_s=speed), i, step
            pose = end


def plan_path(
    mission: Mission,
    start: Pose2D | None = None,
    *,
    site: SiteLike | None = None,
    default_speed_m_s: float = DEFAULT_SPEED_M_S,
) -> Plan:
    """Decompose ``mission`` into legs with absolute targets (thesis 5.2, lines 1-3).

    The start pose is ``start`` when given (the rover's current estimate: the caller knows
    best where the rover is), else ``mission.start``. When neither is known the relative
    steps cannot be placed on the floor, so this raises ``MissionError`` rather than guess
    (a TUI that only wants the shape can pass ``Pose2D(0, 0, 0)`` explicitly). With a
    ``site`` the planned path is checked against its boundary. Speeds resolve as: the
    step's, else the mission's ``speed_cm_s``, else ``default_speed_m_s``.
    """
    if not default_speed_m_s > 0:
        raise ConfigError(
            f"plan_path: default_speed_m_s must be positive, got {default_speed_m_s!r}"
        )
    origin = start if start is not None else mission.start
    file = mission.source_file
    if origin is None:
        raise MissionError(
            Issue(
                "the mission has no start and no current position was given: add "
                "'start: {x_cm, y_cm, heading_deg}' or plan from the rover's estimate",
                file=file,
                field="start",
            )
        )
    legs: list[Leg] = []
    issues: list[Issue] = []
    for leg, i, step in _walk(mission, origin, default_speed_m_s):
        if leg is None:
            issues.append(_goto_here_issue(step, i, file))
        else:
            legs.append(leg)
    if site is not None:
        issues.extend(_boundary_issues(origin, legs, mission, site, start_given=start is not None))
    if issues:
        raise MissionError(issues)
    return Plan(mission, origin, tuple(legs))


# --- Checks shared by parsing, decoding and the structured editor ----------------------
def _fmt(value: float) -> str:
    """A number as an operator would write it: 100, not 100.0."""
    if math.isfinite(value) and value == round(value) and abs(value) < 1e15:
        return str(round(value))
    return repr(value)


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
        return (
            f"turn: {_fmt(v)} degrees is more than one full turn (limit "
            f"+-{_fmt(MAX_TURN_DEG)}); use {_fmt(math.remainder(v, 360.0))}"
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


def _cm(v_m: float) -> float:
    return _q(v_m * 100.0, 100)


def _deg(v_rad: float) -> float:
    return round(math.degrees(v_rad) * _DEG_SCALE) / _DEG_SCALE if math.isfinite(v_rad) else v_rad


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


def _goto_here_issue(step: Step, index: int, file: str | None) -> Issue:
    assert isinstance(step, Goto)
    return Issue(
        f"goto: ({_fmt(_cm(step.x_m))}, {_fmt(_cm(step.y_m))}) cm is where the rover "
        "already is at this step; remove the step",
        file=file,
        line=step.line,
        step=index + 1,
        field="goto",
    )


def _bounds_text(polygon: tuple[tuple[float, float], ...]) -> str:
    xs = [p[0] * 100 for p in polygon]
    ys = [p[1] * 100 for p in polygon]
    return (
        f"the site spans x {_fmt(round(min(xs)))}..{_fmt(round(max(xs)))} cm, "
        f"y {_fmt(round(min(ys)))}..{_fmt(round(max(ys)))} cm"
    )


def _exit_point(
    p0: tuple[float, float], p1: tuple[float, float], polygon: tuple[tuple[float, float], ...]
) -> tuple[float, float] | None:
    """First point (1 cm sampling, as geometry.segment_in_polygon) outside the polygon."""
    length = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
    n = max(1, int(length / 0.01))
    for i in range(n + 1):
        f = i / n
        x, y = p0[0] + f * (p1[0] - p0[0]), p0[1] + f * (p1[1] - p0[1])
        if not point_in_polygon(x, y, polygon):
            return x, y
    return None


def _boundary_issues(
    origin: Pose2D, legs: list[Leg], mission: Mission, site: SiteLike, *, start_given: bool
) -> list[Issue]:
    polygon = tuple(site.boundary_m)
    file = mission.source_file
    issues: list[Issue] = []
    if not point_in_polygon(origin.x_m, origin.y_m, polygon):
        what = "the rover's position" if start_given else "start"
        issues.append(
            Issue(
                f"start: {what} ({_fmt(_cm(origin.x_m))}, {_fmt(_cm(origin.y_m))}) cm is "
                f"outside the site; {_bounds_text(polygon)}",
                file=file,
                field="start",
            )
        )
        return issues
    reported: set[int] = set()
    for leg in legs:
        if leg.kind is not LegKind.FORWARD or leg.step_index in reported:
            continue
        out = _exit_point((leg.start.x_m, leg.start.y_m), (leg.end.x_m, leg.end.y_m), polygon)
        if out is None:
            continue
        step = mission.steps[leg.step_index]
        kind = "goto" if isinstance(step, Goto) else "forward"
        reported.add(leg.step_index)
        issues.append(
            Issue(
                f"{kind}: the path leaves the site near ({_fmt(_cm(out[0]))}, "
                f"{_fmt(_cm(out[1]))}) cm on the way from ({_fmt(_cm(leg.start.x_m))}, "
                f"{_fmt(_cm(leg.start.y_m))}) to ({_fmt(_cm(leg.end.x_m))}, "
                f"{_fmt(_cm(leg.end.y_m))}) cm; {_bounds_text(polygon)}",
                file=file,
                line=step.line,
                step=leg.step_index + 1,
                field=kind,
            )
        )
    return issues


def path_issues(mission: Mission, site: SiteLike | None = None) -> list[Issue]:
    """Problems of the planned path itself: gotos to where the rover already is and, with
    a ``site``, a path that leaves the boundary.

    Without a start only what is known for sure is checked: goto targets outside the site
    and a goto to the point the previous goto reached.
    """
    file = mission.source_file
    if mission.start is not None:
        legs: list[Leg] = []
        issues: list[Issue] = []
        for leg, i, step in _walk(mission, mission.start, DEFAULT_SPEED_M_S):
            if leg is None:
                issues.append(_goto_here_issue(step, i, file))
            else:
                legs.append(leg)
        if site is not None:
            issues.extend(_boundary_issues(mission.start, legs, mission, site, start_given=False))
        return issues
    issues = []
    last: tuple[float, float] | None = None
    for i, step in enumerate(mission.steps):
        if not isinstance(step, Goto):
            last = None  # after a relative step the position is unknown again
            continue
        if (
            last is not None
            and math.hypot(step.x_m - last[0], step.y_m - last[1]) < MIN_FORWARD_CM / 100
        ):
            issues.append(_goto_here_issue(step, i, file))
        if site is not None and not point_in_polygon(step.x_m, step.y_m, tuple(site.boundary_m)):
            issues.append(
                Issue(
                    f"goto: ({_fmt(_cm(step.x_m))}, {_fmt(_cm(step.y_m))}) cm is outside the "
                    f"site; {_bounds_text(tuple(site.boundary_m))}",
                    file=file,
                    line=step.line,
                    step=i + 1,
                    field="goto",
                )
            )
        last = (step.x_m, step.y_m)
    return issues


# --- YAML parsing ---------------------------------------------------------------------
_TOP_KEYS = ("name", "description", "start", "speed_cm_s", "steps")
_START_KEYS = ("x_cm", "y_cm", "heading_deg")
_GOTO_KEYS = ("x_cm", "y_cm")
_ACTIONS = ("forward", "turn", "wait", "goto")
_OPTIONS: dict[str, tuple[str, ...]] = {
    "forward": ("speed_cm_s",),
    "goto": ("speed_cm_s",),
    "turn": (),
    "wait": (),
}
_UNITS = {
    "forward": "a number of cm",
    "turn": "a number of degrees",
    "wait": "a number of seconds",
    "speed_cm_s": "a number of cm/s",
    "x_cm": "a number of cm",
    "y_cm": "a number of cm",
    "heading_deg": "a number of degrees",
}
# Words operators reach for that are not keys, with what to write instead.
_HINTS = {
    "left": "write 'turn: 90' for a left turn (counter-clockwise is positive)",
    "right": "write 'turn: -90' for a right turn (clockwise is negative)",
    "back": "the rover only drives forward: 'turn: 180', then 'forward'",
    "backward": "the rover only drives forward: 'turn: 180', then 'forward'",
    "backwards": "the rover only drives forward: 'turn: 180', then 'forward'",
    "reverse": "the rover only drives forward: 'turn: 180', then 'forward'",
    "speed": "did you mean 'speed_cm_s'?",
    "sleep": "did you mean 'wait'?",
    "pause": "did you mean 'wait'?",
    "move": "did you mean 'forward' or 'goto'?",
    "rotate": "did you mean 'turn'?",
}
_UNIT_SUFFIX = re.compile(r"^\s*[-+]?\d+(?:\.\d*)?\s*(?:cm|m|mm|deg|degrees?|°|s|sec|cm/s)\s*$")


class _Parser:
    """One pass over the composed node tree, collecting every issue."""

    def __init__(self, filename: str) -> None:
        self.file = filename
        self.issues: list[Issue] = []
        # The valid steps before the first bad one, so their path can still be checked.
        self.prefix: Mission | None = None
        self._constructor = SafeConstructor()

    def issue(
        self, msg: str, node: Node | None, step: int | None = None, fld: str | None = None
    ) -> None:
        line = node.start_mark.line + 1 if node is not None else None
        col = node.start_mark.column + 1 if node is not None else None
        self.issues.append(Issue(msg, file=self.file, line=line, column=col, step=step, field=fld))

    # -- scalars ------------------------------------------------------------------------
    def _describe(self, node: Node) -> str:
        if isinstance(node, MappingNode):
            return "a mapping"
        if isinstance(node, SequenceNode):
            return "a list"
        value = self._construct(node)
        if value is None:
            return "nothing"
        if isinstance(value, bool):
            return f"{str(value).lower()} (a yes/no value)"
        if isinstance(value, str):
            return repr(value)
        return f"{node.value!r}"

    def _construct(self, node: Node) -> object:
        try:
            return self._constructor.construct_object(node)
        except (yaml.YAMLError, ValueError, OverflowError):
            return node.value if isinstance(node, ScalarNode) else None

    def number(self, node: Node, fld: str, step: int | None) -> float | None:
        """A finite number, or None after reporting why it is not one."""
        unit = _UNITS[fld]
        if isinstance(node, ScalarNode) and not node.tag.startswith("tag:yaml.org,2002:"):
            self.issue(
                f"{fld}: unsupported YAML tag {node.tag!r}; write the number alone", node, step, fld
            )
            return None
        value = None if not isinstance(node, ScalarNode) else self._construct(node)
        number: float | None = None
        if isinstance(value, bool) or value is None:
            number = None
        elif isinstance(value, int | float):
            try:
                number = float(value)
            except OverflowError:
                self.issue(f"{fld}: {node.value} is far too large", node, step, fld)
                return None
        elif isinstance(value, str) and isinstance(node, ScalarNode):
            try:
                parsed = float(value)
            except ValueError:
                parsed = None
            if parsed is not None and node.style is None:
                number = parsed  # e.g. 1e3, which YAML 1.1 reads as text
            elif parsed is not None:
                self.issue(
                    f"{fld}: expected {unit}, got the text {value!r} (remove the quotes)",
                    node,
                    step,
                    fld,
                )
                return None
            elif _UNIT_SUFFIX.match(value):
                self.issue(
                    f"{fld}: expected {unit}, got {value!r} "
                    "(write the number alone: the unit is in the key)",
                    node,
                    step,
                    fld,
                )
                return None
        if number is None:
            self.issue(f"{fld}: expected {unit}, got {self._describe(node)}", node, step, fld)
            return None
        if not math.isfinite(number):
            self.issue(f"{fld}: expected a finite number, got {node.value!r}", node, step, fld)
            return None
        return number

    def checked(
        self, node: Node, fld: str, step: int | None, check: Callable[[float], str | None]
    ) -> float | None:
        value = self.number(node, fld, step)
        if value is None:
            return None
        msg = check(value)
        if msg is not None:
            self.issue(msg, node, step, fld)
            return None
        return value

    def text(self, node: Node, fld: str) -> str | None:
        if not isinstance(node, ScalarNode) or self._construct(node) is None:
            self.issue(f"{fld}: expected text, got {self._describe(node)}", node, None, fld)
            return None
        return str(node.value)

    # -- mappings -----------------------------------------------------------------------
    def mapping(
        self, node: MappingNode, known: tuple[str, ...], where: str, step: int | None
    ) -> dict[str, tuple[Node, Node]]:
        """Keys to (key node, value node); reports duplicates and unknown keys."""
        out: dict[str, tuple[Node, Node]] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, ScalarNode):
                self.issue(
                    f"{where}: keys must be plain words, got {self._describe(key_node)}",
                    key_node,
                    step,
                )
                continue
            key = str(key_node.value)
            if key in out:
                first = out[key][0].start_mark.line + 1
                self.issue(
                    f"{where}: duplicate key {key!r} (first given on line {first})",
                    key_node,
                    step,
                    key,
                )
                continue
            if key not in known:
                self.issue(f"{where}: {self._unknown(key, known)}", key_node, step, key)
                continue
            out[key] = (key_node, value_node)
        return out

    @staticmethod
    def _unknown(key: str, known: tuple[str, ...]) -> str:
        msg = f"unknown key {key!r}"
        hint = _HINTS.get(key.lower())
        close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
        if close:
            return f"{msg} (did you mean {close[0]!r}?)"
        if hint:
            return f"{msg} ({hint})"
        return f"{msg} (expected one of {', '.join(known)})"

    # -- document -----------------------------------------------------------------------
    def document(self, root: Node | None) -> Mission | None:
        if root is None:
            self.issue("the mission is empty: expected 'name:' and 'steps:'", None)
            return None
        if not isinstance(root, MappingNode):
            hint = (
                " (did you forget 'name:' and 'steps:'?)" if isinstance(root, SequenceNode) else ""
            )
            self.issue(
                "expected a mapping with 'name' and 'steps' at the top, "
                f"got {self._describe(root)}{hint}",
                root,
            )
            return None
        keys = self.mapping(root, _TOP_KEYS, "mission", None)
        name: str | None = None
        if "name" in keys:
            name = self.text(keys["name"][1], "name")
            if name is not None and (msg := _check_name(name)):
                self.issue(msg, keys["name"][1], None, "name")
                name = None
        else:
            self.issue("mission: missing 'name'", root, None, "name")
        description = ""
        if "description" in keys:
            text = self.text(keys["description"][1], "description")
            if text is not None and (msg := _check_description(text)):
                self.issue(msg, keys["description"][1], None, "description")
            elif text is not None:
                description = text
        start = self.start(keys["start"][1]) if "start" in keys else None
        speed = None
        if "speed_cm_s" in keys:
            speed = self.checked(keys["speed_cm_s"][1], "speed_cm_s", None, _check_speed_cm_s)
        steps: list[Step | None] = []
        if "steps" not in keys:
            self.issue(
                "mission: missing 'steps' (a list such as '- forward: 100')", root, None, "steps"
            )
        else:
            steps = self.steps(keys["steps"][1])
        if self.issues or name is None:
            # Still check the path of the valid prefix: a typo in step 5 should not hide
            # that step 2 leaves the site.
            self.prefix = Mission(name or "?", start, _valid_prefix(steps), description, self.file)
            return None
        valid = tuple(s for s in steps if s is not None)
        return Mission(name, start, valid, description, self.file, _per_s(speed))

    def start(self, node: Node) -> Pose2D | None:
        if not isinstance(node, MappingNode):
            self.issue(
                f"start: expected {{x_cm, y_cm, heading_deg}}, got {self._describe(node)}",
                node,
                None,
                "start",
            )
            return None
        keys = self.mapping(node, _START_KEYS, "start", None)
        values: dict[str, float] = {}
        for fld in _START_KEYS:
            if fld not in keys:
                extra = (
                    " (degrees counter-clockwise from the site's +x axis)"
                    if fld == "heading_deg"
                    else ""
                )
                self.issue(f"start: missing {fld!r}{extra}", node, None, fld)
                continue
            check = _check_heading_deg if fld == "heading_deg" else partial(_check_coord_cm, fld)
            v = self.checked(keys[fld][1], fld, None, check)
            if v is not None:
                values[fld] = v
        if len(values) < 3:
            return None
        return Pose2D(
            values["x_cm"] / 100.0, values["y_cm"] / 100.0, math.radians(values["heading_deg"])
        )

    def steps(self, node: Node) -> list[Step | None]:
        if isinstance(node, ScalarNode) and self._construct(node) is None:
            self.issue("steps: the mission is empty; add at least one step", node, None, "steps")
            return []
        if not isinstance(node, SequenceNode):
            self.issue(
                f"steps: expected a list of steps ('- forward: 100'), got {self._describe(node)}",
                node,
                None,
                "steps",
            )
            return []
        if not node.value:
            self.issue("steps: the mission is empty; add at least one step", node, None, "steps")
            return []
        if len(node.value) > MAX_STEPS:
            self.issue(
                f"steps: {len(node.value)} steps is more than the {MAX_STEPS} allowed",
                node,
                None,
                "steps",
            )
        return [self.step(item, n) for n, item in enumerate(node.value[:MAX_STEPS], start=1)]

    def step(self, node: Node, n: int) -> Step | None:
        line = node.start_mark.line + 1
        if isinstance(node, ScalarNode):
            value = self._construct(node)
            words = str(node.value).split()
            if isinstance(value, str) and len(words) == 2 and words[0] in _ACTIONS:
                self.issue(
                    f"step: write '{words[0]}: {words[1]}' (a colon after the action), "
                    f"got {node.value!r}",
                    node,
                    n,
                )
            else:
                self.issue(
                    f"step: expected an action such as 'forward: 100', got {self._describe(node)}",
                    node,
                    n,
                )
            return None
        if not isinstance(node, MappingNode):
            self.issue(
                f"step: expected an action such as 'forward: 100', got {self._describe(node)}",
                node,
                n,
            )
            return None
        all_keys = _ACTIONS + ("speed_cm_s",)
        keys = self.mapping(node, all_keys, "step", n)
        actions = [k for k in keys if k in _ACTIONS]
        if not actions:
            if keys:  # only options: the action itself is missing
                self.issue(f"step: no action; expected one of {', '.join(_ACTIONS)}", node, n)
            elif not node.value:
                self.issue(f"step: empty; expected one of {', '.join(_ACTIONS)}", node, n)
            return None
        if len(actions) > 1:
            self.issue(
                f"step: {' and '.join(repr(a) for a in actions)} in one step; "
                "put each on its own '- ' line",
                node,
                n,
                actions[1],
            )
            return None
        action = actions[0]
        ok = True
        for opt in keys:
            if opt != action and opt not in _OPTIONS[action]:
                self.issue(f"{opt}: does not apply to {action}", keys[opt][0], n, opt)
                ok = False
        speed: float | None = None
        if "speed_cm_s" in keys and ok:
            speed = self.checked(keys["speed_cm_s"][1], "speed_cm_s", n, _check_speed_cm_s)
            ok = speed is not None
        value_node = keys[action][1]
        if action == "forward":
            v = self.checked(value_node, "forward", n, _check_forward_cm)
            return Forward(v / 100.0, _per_s(speed), line) if v is not None and ok else None
        if action == "turn":
            v = self.checked(value_node, "turn", n, _check_turn_deg)
            return Turn(math.radians(v), line) if v is not None and ok else None
        if action == "wait":
            v = self.checked(value_node, "wait", n, _check_wait_s)
            return Wait(v, line) if v is not None and ok else None
        return self.goto(value_node, n, line, speed, ok)

    def goto(self, node: Node, n: int, line: int, speed: float | None, ok: bool) -> Step | None:
        if not isinstance(node, MappingNode):
            self.issue(
                f"goto: expected {{x_cm: .., y_cm: ..}}, got {self._describe(node)}",
                node,
                n,
                "goto",
            )
            return None
        keys = self.mapping(node, _GOTO_KEYS, "goto", n)
        values: dict[str, float] = {}
        for fld in _GOTO_KEYS:
            if fld not in keys:
                self.issue(f"goto: missing {fld!r}", node, n, fld)
                continue
            v = self.checked(keys[fld][1], fld, n, partial(_check_coord_cm, fld))
            if v is not None:
                values[fld] = v
        if len(values) < 2 or not ok:
            return None
        return Goto(values["x_cm"] / 100.0, values["y_cm"] / 100.0, _per_s(speed), line)


def _per_s(speed_cm_s: float | None) -> float | None:
    return None if speed_cm_s is None else speed_cm_s / 100.0


def _valid_prefix(steps: list[Step | None]) -> tuple[Step, ...]:
    out: list[Step] = []
    for s in steps:
        if s is None:
            break
        out.append(s)
    return tuple(out)


def _compose(text: str, parser: _Parser) -> tuple[Node | None, bool]:
    """(root node, ok). YAML syntax errors carry yaml's own line/column."""
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader), True
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid YAML"
        if "\\t" in problem or "'\\t'" in problem:
            problem += " (indent with spaces, not tabs)"
        context = f" ({exc.context})" if exc.context and exc.problem else ""
        parser.issues.append(
            Issue(
                f"YAML syntax error: {problem}{context}",
                file=parser.file,
                line=mark.line + 1 if mark else None,
                column=mark.column + 1 if mark else None,
            )
        )
    except yaml.reader.ReaderError as exc:
        before = text[: exc.position]
        parser.issues.append(
            Issue(
                f"YAML syntax error: character {exc.character!r} is not allowed in a YAML file",
                file=parser.file,
                line=before.count("\n") + 1,
                column=exc.position - (before.rfind("\n") + 1) + 1,
            )
        )
    except yaml.YAMLError as exc:
        parser.issues.append(Issue(f"YAML error: {exc}", file=parser.file))
    except RecursionError:
        parser.issues.append(Issue("YAML is nested too deeply to be a mission", file=parser.file))
    return None, False


def _sorted(issues: list[Issue]) -> list[Issue]:
    return sorted(issues, key=lambda i: (i.line if i.line is not None else 0, i.step or 0))


def _parse(text: str, filename: str, site: SiteLike | None) -> tuple[Mission | None, list[Issue]]:
    parser = _Parser(filename)
    root, ok = _compose(text, parser)
    if not ok:
        return None, parser.issues
    mission = parser.document(root)
    if mission is not None:
        issues = path_issues(mission, site)
        return (None if issues else mission), _sorted(issues)
    if parser.prefix is not None and parser.prefix.steps:
        parser.issues.extend(path_issues(parser.prefix, site))
    return None, _sorted(parser.issues)


def validate(text: str, filename: str = "<string>", site: SiteLike | None = None) -> list[Issue]:
    """Every issue in ``text`` (empty when it is a valid mission); never raises.

    For the TUI's live validation while an operator types.
    """
    return _parse(text, filename, site)[1]


def parse_mission(text: str, filename: str = "<string>", site: SiteLike | None = None) -> Mission:
    """Parse mission YAML; raises ``MissionError`` listing every issue found."""
    mission, issues = _parse(text, filename, site)
    if mission is None:
        raise MissionError(issues)
    return mission


def load_mission(path: str | Path, site: SiteLike | None = None) -> Mission:
    """Read and parse a mission file (UTF-8)."""
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(Issue(f"cannot read the mission file: {exc}", file=name)) from exc
    return parse_mission(text, name, site)


# --- YAML writing ---------------------------------------------------------------------
def _speed_text(speed_m_s: float | None) -> str:
    return "" if speed_m_s is None else f", speed_cm_s: {_fmt(_q(speed_m_s * 100, 100))}"


def _step_yaml(step: Step) -> str:
    if isinstance(step, Forward):
        body = f"forward: {_fmt(_cm(step.distance_m))}"
        return f"{{{body}{_speed_text(step.speed_m_s)}}}" if step.speed_m_s is not None else body
    if isinstance(step, Turn):
        return f"turn: {_fmt(_deg(step.angle_rad))}"
    if isinstance(step, Wait):
        return f"wait: {_fmt(step.duration_s)}"
    body = f"goto: {{x_cm: {_fmt(_cm(step.x_m))}, y_cm: {_fmt(_cm(step.y_m))}}}"
    return f"{{{body}{_speed_text(step.speed_m_s)}}}" if step.speed_m_s is not None else body


def dump_mission(mission: Mission) -> str:
    """YAML text that ``parse_mission`` reads back to an equal mission."""
    header: dict[str, str] = {"name": mission.name}
    if mission.description:
        header["description"] = mission.description
    out = [
        yaml.safe_dump(header, sort_keys=False, allow_unicode=True, width=1_000_000).rstrip("\n")
    ]
    if mission.start is not None:
        s = mission.start
        out.append(
            f"start: {{x_cm: {_fmt(_cm(s.x_m))}, y_cm: {_fmt(_cm(s.y_m))}, "
            f"heading_deg: {_fmt(_deg(s.heading_rad))}}}"
        )
    if mission.speed_m_s is not None:
        out.append(f"speed_cm_s: {_fmt(_q(mission.speed_m_s * 100, 100))}")
    out.append("steps:")
    out.extend(f"  - {_step_yaml(step)}" for step in mission.steps)
    return "\n".join(out) + "\n"


# --- Radio bytes ----------------------------------------------------------------------
# Plan encoding v1, big-endian, fixed-point integers (exact, canonical, no float text):
#   "RM" magic, u8 version, u8 flags (bit0 start, bit1 default speed), u8 name length,
#   name UTF-8, [start: i32 x, i32 y (0.1 mm), i32 heading (0.001 deg)],
#   [u16 default speed (0.1 mm/s)], u16 step count, then per step u8 tag
#   (low nibble kind, bit7 speed present) and its fields:
#   forward u32 distance (0.1 mm) [u16 speed]; turn i32 angle (0.001 deg);
#   wait u32 duration (ms); goto i32 x, i32 y (0.1 mm) [u16 speed].
# The description stays on the operator side: the plan id identifies the motion.
_HEAD = struct.Struct(">BBB")  # after the magic: version, flags, name length
_START = struct.Struct(">iii")
_U16 = struct.Struct(">H")
_U32 = struct.Struct(">I")
_I32 = struct.Struct(">i")
_GOTO = struct.Struct(">ii")
_TAG_FORWARD, _TAG_TURN, _TAG_WAIT, _TAG_GOTO = 1, 2, 3, 4
_TAG_SPEED = 0x80
_FLAG_START, _FLAG_SPEED = 0x01, 0x02


def _count(value: float, scale: int) -> int:
    return round(value * scale)


def _angle_count(angle_rad: float) -> int:
    return round(math.degrees(angle_rad) * _DEG_SCALE)


def encode_plan(mission: Mission) -> bytes:
    """The canonical bytes of ``mission`` (see the layout above); raises ``MissionError``
    for a mission that does not pass ``check_mission``."""
    issues = check_mission(mission)
    if issues:
        raise MissionError(issues)
    name = mission.name.encode("utf-8")
    if len(name) > 255:
        raise MissionError(Issue("name: more than 255 bytes of UTF-8", field="name"))
    flags = (_FLAG_START if mission.start is not None else 0) | (
        _FLAG_SPEED if mission.speed_m_s is not None else 0
    )
    out = bytearray(PLAN_MAGIC + _HEAD.pack(PLAN_VERSION, flags, len(name)))
    out += name
    if mission.start is not None:
        s = mission.start
        out += _START.pack(
            _count(s.x_m, _M_SCALE), _count(s.y_m, _M_SCALE), _angle_count(s.heading_rad)
        )
    if mission.speed_m_s is not None:
        out += _U16.pack(_count(mission.speed_m_s, _M_S_SCALE))
    out += _U16.pack(len(mission.steps))
    for step in mission.steps:
        if isinstance(step, Forward):
            out.append(_TAG_FORWARD | (_TAG_SPEED if step.speed_m_s is not None else 0))
            out += _U32.pack(_count(step.distance_m, _M_SCALE))
        elif isinstance(step, Turn):
            out.append(_TAG_TURN)
            out += _I32.pack(_angle_count(step.angle_rad))
        elif isinstance(step, Wait):
            out.append(_TAG_WAIT)
            out += _U32.pack(_count(step.duration_s, _S_SCALE))
        else:
            out.append(_TAG_GOTO | (_TAG_SPEED if step.speed_m_s is not None else 0))
            out += _GOTO.pack(_count(step.x_m, _M_SCALE), _count(step.y_m, _M_SCALE))
        speed = getattr(step, "speed_m_s", None)
        if speed is not None:
            out += _U16.pack(_count(speed, _M_S_SCALE))
    return bytes(out)


def plan_id(mission: Mission) -> int:
    """CRC-32 of ``encode_plan(mission)``: what the link and the executor call the plan."""
    return zlib.crc32(encode_plan(mission))


class _Reader:
    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def take(self, fmt: struct.Struct, what: str) -> tuple[int, ...]:
        """Integer fields of ``fmt`` (every format here is integers only)."""
        values = fmt.unpack(self.raw(fmt.size, what))
        return tuple(int(v) for v in values)

    def raw(self, n: int, what: str) -> bytes:
        end = self.pos + n
        if end > len(self.data):
            raise _bad(
                f"truncated at byte {len(self.data)}: {what} needs "
                f"{end - len(self.data)} more bytes"
            )
        chunk = self.data[self.pos : end]
        self.pos = end
        return chunk


_PLAN_FILE = "<plan bytes>"


def _bad(reason: str) -> MissionError:
    return MissionError(Issue(f"bad plan bytes: {reason}", file=_PLAN_FILE))


def decode_plan(data: bytes) -> Mission:
    """The mission in ``data``; raises ``MissionError`` with the reason on bad bytes."""
    r = _Reader(bytes(data))
    magic = r.raw(len(PLAN_MAGIC), "the magic")
    if magic != PLAN_MAGIC:
        raise _bad(f"magic {magic!r} is not {PLAN_MAGIC!r}: not a mission plan")
    version, flags, name_len = r.take(_HEAD, "the header")
    if version != PLAN_VERSION:
        raise _bad(
            f"unsupported encoding version {version} (this build reads version {PLAN_VERSION})"
        )
    if flags & ~(_FLAG_START | _FLAG_SPEED):
        raise _bad(f"unknown flags 0x{flags:02x} at byte 3")
    try:
        name = r.raw(name_len, "the name").decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _bad(f"the name is not UTF-8 ({exc.reason})") from exc
    start = None
    if flags & _FLAG_START:
        x, y, h = r.take(_START, "the start pose")
        start = Pose2D(x / _M_SCALE, y / _M_SCALE, math.radians(h / _DEG_SCALE))
    speed = r.take(_U16, "the default speed")[0] / _M_S_SCALE if flags & _FLAG_SPEED else None
    (count,) = r.take(_U16, "the step count")
    steps: list[Step] = []
    for n in range(1, count + 1):
        at = r.pos
        (tag,) = r.raw(1, f"step {n}")
        kind, has_speed = tag & 0x7F, bool(tag & _TAG_SPEED)
        if kind not in (_TAG_FORWARD, _TAG_TURN, _TAG_WAIT, _TAG_GOTO):
            raise _bad(f"byte {at}: unknown step tag 0x{tag:02x} in step {n}")
        if has_speed and kind not in (_TAG_FORWARD, _TAG_GOTO):
            raise _bad(f"byte {at}: step {n} is a turn or wait but carries a speed")
        step: Step
        if kind == _TAG_FORWARD:
            distance = r.take(_U32, f"step {n}")[0] / _M_SCALE
            step_speed = r.take(_U16, f"step {n}'s speed")[0] / _M_S_SCALE if has_speed else None
            step = Forward(distance, step_speed)
        elif kind == _TAG_TURN:
            step = Turn(math.radians(r.take(_I32, f"step {n}")[0] / _DEG_SCALE))
        elif kind == _TAG_WAIT:
            step = Wait(r.take(_U32, f"step {n}")[0] / _S_SCALE)
        else:
            gx, gy = r.take(_GOTO, f"step {n}")
            step_speed = r.take(_U16, f"step {n}'s speed")[0] / _M_S_SCALE if has_speed else None
            step = Goto(gx / _M_SCALE, gy / _M_SCALE, step_speed)
        steps.append(step)
    if r.pos != len(data):
        raise _bad(f"{len(data) - r.pos} unexpected bytes after the last step (at byte {r.pos})")
    mission = Mission(name, start, tuple(steps), "", _PLAN_FILE, speed)
    issues = check_mission(mission)
    if issues:
        raise MissionError(
            [
                Issue(f"bad plan bytes: {i.message}", i.file, i.line, i.column, i.step, i.field)
                for i in issues
            ]
        )
    return mission
