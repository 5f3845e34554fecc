"""A small YAML node walker: typed values out of ``yaml.compose`` nodes, with file and line.

It owns the step from nodes to Python values for the hand-written configs (the rover
config, ``rover.config``; the simulator's, ``sim.config_yaml``), so that every problem can
name its file, line and dotted field (``devices.rcm.baud``) and all problems are reported
at once (``errors.Issue``). It also remembers the line of every field it read
(``lines``), for problems found later from the values alone (range checks). It knows
nothing about what the fields mean. ``read_text`` reads such a file first.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from rover_tui.errors import ConfigError, Issue


def read_text(path: str | Path, what: str) -> str:
    """A file a person wrote, as UTF-8 text; unreadable or not UTF-8 is a ``ConfigError``
    naming the file ("cannot read <what>: ..."; a decode error gives the byte offset)."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(Issue(f"cannot read {what}: {reason}", file=str(path))) from None


class UnsupportedTag:
    """The value of a scalar whose tag safe YAML cannot build (``!foo``,
    ``!!python/object``): no typed reader accepts it, and ``kind_of`` names the tag."""

    def __init__(self, tag: str) -> None:
        self.tag = tag

    def __str__(self) -> str:  # as a key in a message: the tag the person wrote
        return self.tag


def construct_scalar(ctor: yaml.constructor.SafeConstructor, node: yaml.ScalarNode) -> Any:
    """A scalar's value as safe YAML reads it, or ``UnsupportedTag`` (never an exception)."""
    try:
        return ctor.construct_object(node)
    except yaml.constructor.ConstructorError:
        return UnsupportedTag(node.tag)


def plain_float(node: yaml.Node, value: Any) -> Any:
    """``value``, or the float a plain (unquoted) scalar spells when YAML 1.1 read it as
    text: ``1e3`` and ``-2.3e3`` need a dot and a signed exponent to be numbers there,
    and people write them without (as missions accept them)."""
    if isinstance(value, str) and isinstance(node, yaml.ScalarNode) and node.style is None:
        try:
            return float(value)
        except ValueError:
            return value
    return value


def kind_of(node: yaml.Node, value: Any = None) -> str:
    """How a node looks to a person ("a mapping", "str 'abc'")."""
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    if isinstance(value, UnsupportedTag):
        return f"a value with the unsupported YAML tag {value.tag!r} (write the value alone)"
    return "nothing (null)" if value is None else f"{type(value).__name__} {value!r}"


class Walker:
    """Collects ``Issue``s while reading typed values out of a node tree."""

    def __init__(self, filename: str) -> None:
        self.filename = filename
        self.issues: list[Issue] = []
        self.lines: dict[str, int] = {}  # dotted field -> line, for every field read
        self._ctor = yaml.constructor.SafeConstructor()

    def issue(self, message: str, node: yaml.Node | None, field: str | None) -> None:
        line = node.start_mark.line + 1 if node is not None else None
        self.issues.append(Issue(message, file=self.filename, line=line, field=field))

    def note(self, path: str, node: yaml.Node) -> None:
        """Remember where ``path`` is (its first occurrence)."""
        self.lines.setdefault(path, node.start_mark.line + 1)

    def scalar(self, node: yaml.Node) -> Any:
        return construct_scalar(self._ctor, node) if isinstance(node, yaml.ScalarNode) else node

    def mapping(
        self, node: yaml.Node, path: str, allowed: tuple[str, ...] | None
    ) -> dict[str, tuple[yaml.Node, yaml.Node]]:
        """{key: (key node, value node)}; unknown and duplicate keys are reported."""
        if not isinstance(node, yaml.MappingNode):
            self.issue(f"expected a mapping; got {kind_of(node, self.scalar(node))}", node, path)
            return {}
        out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
        for k, v in node.value:
            key = str(self.scalar(k)) if isinstance(k, yaml.ScalarNode) else "?"
            sub = f"{path}.{key}" if path else key
            if allowed is not None and key not in allowed:
                near = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                self.issue(
                    f"unknown key {key!r}{hint}; expected one of: {', '.join(allowed)}", k, sub
                )
                continue
            if key in out:
                self.issue(f"duplicate key {key!r}", k, sub)
                continue
            self.note(sub, k)
            out[key] = (k, v)
        return out

    def mapping_or_none(
        self, node: yaml.Node, path: str, allowed: tuple[str, ...] | None
    ) -> dict[str, tuple[yaml.Node, yaml.Node]] | None:
        """``mapping``, or None when ``node`` is no mapping at all (reported by it), so a
        caller can tell "not a mapping" from "an empty one"."""
        items = self.mapping(node, path, allowed)
        return items if isinstance(node, yaml.MappingNode) else None

    def sequence(self, node: yaml.Node, path: str) -> list[yaml.Node] | None:
        self.note(path, node)
        if not isinstance(node, yaml.SequenceNode):
            self.issue(f"expected a list; got {kind_of(node, self.scalar(node))}", node, path)
            return None
        return list(node.value)

    def required(self, node: yaml.Node, present: Iterable[str], path: str,
                 keys: tuple[str, ...]) -> bool:
        """Report each of ``keys`` not in ``present`` as missing; True when none is."""
        have = set(present)
        missing = [k for k in keys if k not in have]
        for k in missing:
            self.issue(f"missing required key '{k}'", node, f"{path}.{k}")
        return not missing

    def number(
        self, node: yaml.Node, path: str, lo: float = -math.inf, hi: float = math.inf,
        *, unit: str = ""
    ) -> float | None:
        """``unit`` goes into the message ("expected a number (mm)")."""
        self.note(path, node)
        v = plain_float(node, self.scalar(node))
        numeric = isinstance(v, (int, float)) and not isinstance(v, bool)
        if not numeric or not math.isfinite(v):
            what = "a finite number" if numeric else "a number"
            self.issue(f"expected {what}{f' ({unit})' if unit else ''}; got {kind_of(node, v)}",
                       node, path)
            return None
        if not lo <= v <= hi:
            self.issue(f"expected {lo:g}..{hi:g}; got {v!r}", node, path)
            return None
        return float(v)

    def integer(
        self, node: yaml.Node, path: str, lo: int | None = None, hi: int | None = None
    ) -> int | None:
        self.note(path, node)
        v = self.scalar(node)
        if isinstance(v, bool) or not isinstance(v, int):
            self.issue(f"expected an integer; got {kind_of(node, v)}", node, path)
            return None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.issue(f"expected {lo}..{hi}; got {v}", node, path)
            return None
        return v

    def string(self, node: yaml.Node, path: str, choices: tuple[str, ...] = ()) -> str | None:
        v = self.scalar(node)
        if not isinstance(v, str) or not v.strip():
            self.issue(f"expected a non-empty string; got {kind_of(node, v)}", node, path)
            return None
        if choices and v not in choices:
            self.issue(f"expected one of {', '.join(choices)}; got {v!r}", node, path)
            return None
        return v

    def boolean(self, node: yaml.Node, path: str) -> bool | None:
        v = self.scalar(node)
        if not isinstance(v, bool):
            self.issue(f"expected true or false; got {kind_of(node, v)}", node, path)
            return None
        return v

    def optional_string(self, node: yaml.Node, path: str) -> str | None:
        """A string, or None for a YAML null (no issue)."""
        if isinstance(node, yaml.ScalarNode) and self.scalar(node) is None:
            return None
        return self.string(node, path)

    def overrides(self, node: yaml.Node, path: str, fields: tuple[str, ...]
                  ) -> tuple[tuple[str, float, int], ...]:
        """A mapping of numeric parameter overrides: ((name, value, line), ...)."""
        out: list[tuple[str, float, int]] = []
        for key, (k, v) in self.mapping(node, path, fields).items():
            value = self.scalar(v)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.issue(f"expected a number; got {kind_of(v, value)}", v, f"{path}.{key}")
                continue
            out.append((key, value, k.start_mark.line + 1))
        return tuple(out)
