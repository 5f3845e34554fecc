"""Mission plans: decomposition into legs with absolute targets, and the path checks.

This module owns the thesis algorithm's ``decompose`` (section 5.2, lines 1-3):
``plan_path`` turns the steps into ``Leg``s with absolute site-frame targets, so errors do
not accumulate from step to step and the TUI can draw the path before it is run. The
checks of the planned path itself (a goto to where the rover already is, a path that
leaves the site boundary: ``path_issues``) walk the same decomposition, so they live here.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum

from rover_tui.errors import ConfigError, Issue, MissionError
from rover_tui.nav.geometry import angle_diff, point_in_polygon, wrap_angle
from rover_tui.nav.mission.model import (
    DEFAULT_SPEED_M_S,
    GOTO_MIN_TURN_RAD,
    MIN_FORWARD_CM,
    Forward,
    Goto,
    Mission,
    SiteLike,
    Step,
    Turn,
    Wait,
    _cm,
    _fmt,
)
from rover_tui.nav.types import Pose2D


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


# --- Path checks: the decomposition walked again, against the site -------------------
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


def bounds_text(polygon: tuple[tuple[float, float], ...]) -> str:
    """"the site spans x A..B cm, y C..D cm": where a position off the site could go."""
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
                f"outside the site; {bounds_text(polygon)}",
                file=file,
                line=None if start_given else mission.start_line,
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
                f"{_fmt(_cm(leg.end.y_m))}) cm; {bounds_text(polygon)}",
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
                    f"site; {bounds_text(tuple(site.boundary_m))}",
                    file=file,
                    line=step.line,
                    step=i + 1,
                    field="goto",
                )
            )
        last = (step.x_m, step.y_m)
    return issues
