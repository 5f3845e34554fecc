"""What the Mission screen decides about its YAML text, without a UI.

The Mission screen's editor text is the document (``host.drafts`` reads and writes it).
This module owns the decisions the screen makes about that text: the text a new mission
starts from, whether the text is a valid mission (every issue, or the parsed mission),
the plan drawn for it, the verdict the status line shows, and whether the plan the rover
accepted is still the one in the editor. The screen only renders the answers, so they are
tested here without Textual and the screen holds no mission logic.
"""

from __future__ import annotations

from rover_tui.errors import ConfigError, Issue, MissionError
from rover_tui.nav.mission import (
    Forward,
    Mission,
    Plan,
    dump_mission,
    parse_mission,
    plan_id,
    plan_path,
    validate,
)
from rover_tui.nav.site import Site
from rover_tui.nav.types import Pose2D

__all__ = ["ORIGIN", "check_mission_text", "new_mission_text", "not_uploadable", "plan_differs",
           "plan_for", "verdict_text"]

ORIGIN = Pose2D(0.0, 0.0, 0.0)
"""Where a mission without a start is drawn from: the site origin, facing +x."""


def new_mission_text() -> str:
    """The editor's text for a new mission: one step, from the site origin facing +x."""
    return dump_mission(Mission("new-mission", ORIGIN, (Forward(1.0),), "A new mission."))


def check_mission_text(text: str, filename: str, site: Site,
                       ) -> tuple[tuple[Issue, ...], Mission | None]:
    """Every issue of ``text`` against ``site``, and the mission it is when it has none."""
    issues = validate(text, filename, site)
    current: Mission | None = None
    if not issues:
        try:
            current = parse_mission(text, filename, site)
        except MissionError as exc:
            issues = exc.issues
    return tuple(issues), current


def plan_for(mission: Mission) -> Plan | None:
    """The path to draw: from the mission's start, else from ``ORIGIN`` (None: no plan)."""
    try:
        return plan_path(mission, mission.start if mission.start is not None else ORIGIN)
    except ConfigError:
        return None


def plan_differs(accepted_plan_id: int | None, current: Mission | None) -> bool:
    """True when the editor's mission (``current``, None while invalid) is not the plan
    the rover accepted: uploading again would send something else."""
    if current is None:
        return True
    try:
        return plan_id(current) != accepted_plan_id
    except ConfigError:
        return True


def verdict_text(current: Mission | None, plan: Plan | None, issues: tuple[Issue, ...]) -> str:
    """The status line's verdict: the valid mission's size, else how many issues block it."""
    if current is not None and plan is not None:
        m = current
        return f"✔ valid: {m.name} · {len(m.steps)} steps · {plan.total_distance_m:.2f} m"
    n = len(issues)
    return f"✖ {n} issue{'s' if n != 1 else ''}: not uploadable"


def not_uploadable(issues: tuple[Issue, ...]) -> str:
    """Why the editor's mission is not uploaded, for every upload key (f5, Live's u, the
    palette): how many issues block it, and the first one."""
    n = len(issues)
    first = f": {issues[0]}" if issues else ""
    return f"the mission has {n} issue{'s' if n != 1 else ''}{first}"
