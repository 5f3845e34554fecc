"""A small YAML node walker for the rover config: typed values with file and line.

It owns the step from ``yaml.compose`` nodes to Python values for ``rover.config``, so
that every problem in a hand-written config can name its file, line and dotted field
(``devices.rcm.baud``) and all problems are reported at once (``errors.Issue``). It knows
nothing about what the fields mean; ``rover.config`` does.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

import yaml

from rover_tui.errors import Issue


def kind_of(node: yaml.Node, value: Any = None) -> str:
    """How a node looks to a person ("a mapping", "str 'abc'")."""
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    return "nothing (null)" if value is None else f"{type(value).__name__} {value!r}"


class Walker:
    """Collects ``Issue``s while reading typed values out of a node tree."""

    def __init__(self, filename: str) -> None:
        self.filename = filename
        self.issues: list[Issue] = []
        self._ctor = yaml.constructor.SafeConstructor()

    def issue(self, message: str, node: yaml.Node | None, field: str | None) -> None:
        line = node.start_mark.line + 1 if node is not None else None
        self.issues.append(Issue(message, file=self.filename, line=line, field=field))

    def scalar(self, node: yaml.Node) -> Any:
        return self._ctor.construct_object(node) if isinstance(node, yaml.ScalarNode) else node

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
            out[key] = (k, v)
        return out

    def number(
        self, node: yaml.Node, path: str, lo: float = -math.inf, hi: float = math.inf
    ) -> float | None:
        v = self.scalar(node)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.issue(f"expected a finite number; got {kind_of(node, v)}", node, path)
            return None
        if not lo <= v <= hi:
            self.issue(f"expected {lo:g}..{hi:g}; got {v!r}", node, path)
            return None
        return float(v)

    def integer(
        self, node: yaml.Node, path: str, lo: int | None = None, hi: int | None = None
    ) -> int | None:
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
        if not isinstance(v, str) or not v:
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


class Reader:
    """Paths (relative to the file's folder) and serial ports (url, baud) on a Walker."""

    def __init__(self, w: Walker, base: Path, bauds: tuple[int, ...]) -> None:
        self.w = w
        self.base = base
        self.bauds = bauds

    def path(self, node: yaml.Node, where: str) -> Path | None:
        text = self.w.string(node, where)
        if text is None:
            return None
        p = Path(text).expanduser()
        return p if p.is_absolute() else (self.base / p)

    def port(self, node: yaml.Node, where: str, extra: tuple[str, ...] = ()) -> dict[str, Any]:
        w = self.w
        m = w.mapping(node, where, ("url", "baud", *extra))
        out: dict[str, Any] = {}
        if "url" not in m:
            w.issue("missing required key 'url'", node, f"{where}.url")
        else:
            out["url"] = w.string(m["url"][1], f"{where}.url")
        if "baud" in m:
            baud = w.integer(m["baud"][1], f"{where}.baud")
            if baud is not None and baud not in self.bauds:
                w.issue(f"expected one of {', '.join(map(str, self.bauds))}; got {baud}",
                        m["baud"][1], f"{where}.baud")
            out["baud"] = baud
        out["_m"] = m
        return out


def section(r: Reader, m: dict[str, tuple[yaml.Node, yaml.Node]], key: str,
             spec: dict[str, tuple[str, Any]]) -> dict[str, Any]:
    """Read a flat section ``key`` of ``m`` whose keys map to (kind, arg): "num" (lo, hi),
    "int" (lo, hi), "choice" (choices), "bool", "optnum" (lo, hi; null allowed), "path"."""
    w = r.w
    out: dict[str, Any] = {}
    if key not in m:
        return out
    sub = w.mapping(m[key][1], key, tuple(spec))
    for name, (k, v) in sub.items():
        what, arg = spec[name]
        where = f"{key}.{name}"
        if what == "num":
            value: Any = w.number(v, where, *arg)
        elif what == "int":
            value = w.integer(v, where, *arg)
        elif what == "choice":
            value = w.string(v, where, arg)
        elif what == "bool":
            value = w.boolean(v, where)
        elif what == "optnum":
            value = None if w.scalar(v) is None else w.number(v, where, *arg)
            if value is None and w.scalar(v) is not None:
                continue
            out[name] = value
            continue
        else:  # path
            value = None if w.scalar(v) is None else r.path(v, where)
            out[name] = value
            continue
        if value is not None:
            out[name] = value
    return out
