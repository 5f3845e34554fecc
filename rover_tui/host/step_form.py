"""The structured mission editor's model: step forms and step-list edits, UI-free.

The Mission screen edits a mission in two ways: as YAML text, and as a list of steps
(add, edit, delete, move). This module is the second way without any widget, so every
rule is tested directly:

- :data:`FIELDS` says which fields each step kind has, in file units, with the nav core's
  limits as hints;
- :func:`check_step` turns the text of those fields into a step and checks it *in place*
  (inside the mission, at its index) with the nav core's own ``check_mission``, so the form
  shows exactly the messages the YAML validator would, under the field they are about;
- :func:`insert_step` / :func:`replace_step` / :func:`delete_step` / :func:`move_step`
  build the edited mission; :func:`edit_problems` says why an edit would make the mission
  invalid (the screen refuses such edits, so structured edits always keep a valid mission).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

from rover_tui.errors import Issue
from rover_tui.host.formatting import (
    CM_DIGITS,
    DEG_DIGITS,
    S_DIGITS,
    SPEED_DIGITS,
    StepKind,
    number,
)
from rover_tui.nav.mission import (
    MAX_FORWARD_CM,
    MAX_SPEED_CM_S,
    MAX_TURN_DEG,
    MAX_WAIT_S,
    MIN_FORWARD_CM,
    MIN_SPEED_CM_S,
    MIN_TURN_DEG,
    Forward,
    Goto,
    Mission,
    SiteLike,
    Step,
    Turn,
    Wait,
    check_mission,
)

__all__ = [
    "FIELDS",
    "KINDS",
    "FieldSpec",
    "StepCheck",
    "StepKind",
    "check_step",
    "delete_step",
    "edit_problems",
    "initial_values",
    "insert_step",
    "move_step",
    "replace_step",
]

KINDS: tuple[StepKind, ...] = ("forward", "turn", "wait", "goto")


@dataclass(frozen=True, slots=True)
class FieldSpec:
    """One input of the step form; ``name`` is the YAML key (and ``Issue.field``)."""

    name: str
    label: str
    unit: str
    hint: str
    required: bool = True


_SPEED = FieldSpec(
    "speed_cm_s",
    "Speed",
    "cm/s",
    f"{number(MIN_SPEED_CM_S, 2)}..{number(MAX_SPEED_CM_S, 2)} cm/s; empty: the mission's speed",
    required=False,
)
_COORD_HINT = "site frame; the path to it must stay on the site's floor"

FIELDS: Mapping[StepKind, tuple[FieldSpec, ...]] = {
    "forward": (
        FieldSpec(
            "forward",
            "Distance",
            "cm",
            f"{number(MIN_FORWARD_CM, 2)}..{number(MAX_FORWARD_CM, 2)} cm along the heading",
        ),
        _SPEED,
    ),
    "turn": (
        FieldSpec(
            "turn",
            "Angle",
            "°",
            f"{number(MIN_TURN_DEG, 3)}..{number(MAX_TURN_DEG, 3)}° either way; "
            "positive turns left (counter-clockwise)",
        ),
    ),
    "wait": (FieldSpec("wait", "Duration", "s", f"up to {number(MAX_WAIT_S, 0)} s"),),
    "goto": (
        FieldSpec("x_cm", "x", "cm", _COORD_HINT),
        FieldSpec("y_cm", "y", "cm", _COORD_HINT),
        _SPEED,
    ),
}

DEFAULTS: Mapping[StepKind, Mapping[str, str]] = {
    "forward": {"forward": "100"},
    "turn": {"turn": "90"},
    "wait": {"wait": "1"},
    "goto": {},  # no sensible default point: the operator types it
}


def initial_values(kind: StepKind, step: Step | None = None) -> dict[str, str]:
    """The form's starting text: the step's values in file units, or a new step's defaults."""
    if step is None:
        return dict(DEFAULTS[kind])
    values: dict[str, str] = {}
    if isinstance(step, Forward):
        values["forward"] = number(step.distance_m * 100.0, CM_DIGITS)
    elif isinstance(step, Turn):
        values["turn"] = number(math.degrees(step.angle_rad), DEG_DIGITS)
    elif isinstance(step, Wait):
        values["wait"] = number(step.duration_s, S_DIGITS)
    else:
        values["x_cm"] = number(step.x_m * 100.0, CM_DIGITS)
        values["y_cm"] = number(step.y_m * 100.0, CM_DIGITS)
    speed = getattr(step, "speed_m_s", None)
    if speed is not None:
        values["speed_cm_s"] = number(speed * 100.0, SPEED_DIGITS)
    return values


@dataclass(frozen=True, slots=True)
class StepCheck:
    """The outcome of checking a step form."""

    step: Step | None
    """The step built from the fields (None when a field is empty or not a number)."""
    field_errors: Mapping[str, str]
    """Message per field name, as the nav core words it."""
    other_errors: tuple[str, ...] = ()
    """Problems not about one field of this step (the path, later steps, the step count)."""
    missing: frozenset[str] = frozenset()
    """Names of the required fields left empty (each also has a message in field_errors)."""

    @property
    def ok(self) -> bool:
        return self.step is not None and not self.field_errors and not self.other_errors

    def shown_field_errors(self, touched: Collection[str], *, submitted: bool) -> dict[str, str]:
        """The field messages a form shows: an empty required field the operator has not
        typed in (``touched``) is not an error yet, until an attempt to submit."""
        return {
            name: message
            for name, message in self.field_errors.items()
            if submitted or name in touched or name not in self.missing
        }


def _read_numbers(
    kind: StepKind, values: Mapping[str, str]
) -> tuple[dict[str, float | None], dict[str, str], frozenset[str]]:
    """The fields' numbers, messages keyed by field name, and the empty required fields.

    These messages are the form's own (the YAML validator never sees an empty field), so
    they name the field by the label the form shows, not by its YAML key.
    """
    numbers: dict[str, float | None] = {}
    errors: dict[str, str] = {}
    missing: set[str] = set()
    for spec in FIELDS[kind]:
        text = values.get(spec.name, "").strip()
        if not text:
            if spec.required:
                errors[spec.name] = f"{spec.label}: enter a value in {spec.unit}"
                missing.add(spec.name)
            numbers[spec.name] = None
            continue
        try:
            numbers[spec.name] = float(text)
        except ValueError:
            errors[spec.name] = f"{spec.label}: expected a number of {spec.unit}, got {text!r}"
    return numbers, errors, frozenset(missing)


def _build(kind: StepKind, n: Mapping[str, float | None]) -> Step:
    speed_cm_s = n.get("speed_cm_s")
    speed_m_s = None if speed_cm_s is None else speed_cm_s / 100.0
    if kind == "forward":
        return Forward(_req(n, "forward") / 100.0, speed_m_s)
    if kind == "turn":
        return Turn(math.radians(_req(n, "turn")))
    if kind == "wait":
        return Wait(_req(n, "wait"))
    return Goto(_req(n, "x_cm") / 100.0, _req(n, "y_cm") / 100.0, speed_m_s)


def _req(n: Mapping[str, float | None], name: str) -> float:
    value = n[name]
    assert value is not None  # _read_numbers reported the empty required field
    return value


def check_step(
    kind: StepKind,
    values: Mapping[str, str],
    mission: Mission,
    index: int,
    *,
    insert: bool,
    site: SiteLike | None = None,
) -> StepCheck:
    """Build the step from the form's text and check it at ``index`` of ``mission``.

    ``insert`` True: the step is inserted before ``index`` (``index == len(steps)``
    appends); False: it replaces step ``index``. Limits come from the nav core's
    ``check_mission``; with a ``site`` the path is checked against the boundary too.
    """
    numbers, errors, missing = _read_numbers(kind, values)
    if errors:
        return StepCheck(None, errors, missing=missing)
    step = _build(kind, numbers)
    candidate = insert_step(mission, index, step) if insert else replace_step(mission, index, step)
    field_errors: dict[str, str] = {}
    other: list[str] = []
    names = {spec.name for spec in FIELDS[kind]}
    for issue in check_mission(candidate, site):
        if issue.step == index + 1 and issue.field in names and issue.field not in field_errors:
            field_errors[issue.field] = issue.message
        elif issue.step == index + 1:
            other.append(issue.message)
        else:
            other.append(_with_step(issue))
    return StepCheck(step, field_errors, tuple(other))


def _with_step(issue: Issue) -> str:
    return f"step {issue.step}: {issue.message}" if issue.step is not None else issue.message


def _steps(mission: Mission, steps: Sequence[Step]) -> Mission:
    return dataclasses.replace(mission, steps=tuple(steps))


def insert_step(mission: Mission, index: int, step: Step) -> Mission:
    """``mission`` with ``step`` inserted before ``index`` (0 <= index <= len(steps))."""
    if not 0 <= index <= len(mission.steps):
        raise IndexError(f"insert index {index} outside 0..{len(mission.steps)}")
    steps = list(mission.steps)
    steps.insert(index, step)
    return _steps(mission, steps)


def replace_step(mission: Mission, index: int, step: Step) -> Mission:
    """``mission`` with step ``index`` replaced by ``step``."""
    _check_index(mission, index)
    steps = list(mission.steps)
    steps[index] = step
    return _steps(mission, steps)


def delete_step(mission: Mission, index: int) -> Mission:
    """``mission`` without step ``index``."""
    _check_index(mission, index)
    steps = list(mission.steps)
    del steps[index]
    return _steps(mission, steps)


def move_step(mission: Mission, index: int, offset: int) -> Mission:
    """``mission`` with step ``index`` moved by ``offset`` places (clamped to the ends)."""
    _check_index(mission, index)
    target = max(0, min(len(mission.steps) - 1, index + offset))
    steps = list(mission.steps)
    steps.insert(target, steps.pop(index))
    return _steps(mission, steps)


def _check_index(mission: Mission, index: int) -> None:
    if not 0 <= index < len(mission.steps):
        raise IndexError(f"step index {index} outside 0..{len(mission.steps) - 1}")


def edit_problems(mission: Mission, site: SiteLike | None = None) -> list[str]:
    """Why an edited mission is not valid (empty when it is), one line per problem."""
    return [_with_step(issue) for issue in check_mission(mission, site)]
