"""The rover config's readers on the shared YAML walker: paths and serial ports, sections.

``rover_tui.yaml_walk`` turns nodes into typed values with file and line; this module
adds what only the rover config has (paths relative to its file, ``url``/``baud`` ports,
flat sections of typed keys).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from rover_tui.yaml_walk import Walker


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
            out["url"] = None  # so the caller, which skips ports with a None, builds none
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
