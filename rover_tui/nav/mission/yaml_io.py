"""Mission YAML in and out: ``validate``, ``parse_mission``, ``load_mission``, ``dump_mission``.

This module owns the text boundary of a mission: YAML (cm, degrees, seconds) to a frozen
``Mission`` (SI inside), reporting *every* problem with file, line, step and field (syntax
errors with yaml's own marks, the rest from ``mission.yaml_parser``, then the path checks),
and the model back to YAML for the TUI's structured editor. It is the only place that
reads a file (``load_mission``).
"""

from __future__ import annotations

from pathlib import Path

import yaml
from yaml.nodes import Node

from rover_tui.errors import Issue, MissionError
from rover_tui.nav.mission.model import (
    Forward,
    Mission,
    SiteLike,
    Step,
    Turn,
    Wait,
    _cm,
    _deg,
    _fmt,
    _q,
)
from rover_tui.nav.mission.plan import path_issues
from rover_tui.nav.mission.yaml_parser import _Parser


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
