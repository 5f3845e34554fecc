"""Mission YAML parser: the composed node tree to a ``Mission``, collecting every issue.

This module owns the walk over ``yaml.compose``'s node tree (so line numbers come from the
node marks and are exact): key tables, hints for words operators reach for, number and
text scalars, and one ``Issue`` per problem with file, line, column, step and field. It
keeps the valid steps before the first bad one (``_Parser.prefix``) so their path can
still be checked. The entry points (``parse_mission``, ``validate``) are ``mission.yaml_io``'s.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable
from functools import partial

import yaml
from yaml.constructor import SafeConstructor
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from rover_tui.errors import Issue
from rover_tui.nav.mission.checks import (
    _check_coord_cm,
    _check_description,
    _check_forward_cm,
    _check_heading_deg,
    _check_name,
    _check_speed_cm_s,
    _check_turn_deg,
    _check_wait_s,
)
from rover_tui.nav.mission.model import MAX_STEPS, Forward, Goto, Mission, Step, Turn, Wait
from rover_tui.nav.types import Pose2D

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
        start_line = keys["start"][0].start_mark.line + 1 if "start" in keys else None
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
            self.prefix = Mission(name or "?", start, _valid_prefix(steps), description, self.file,
                                  start_line=start_line)
            return None
        valid = tuple(s for s in steps if s is not None)
        return Mission(name, start, valid, description, self.file, _per_s(speed), start_line)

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
