"""The sim config file behind ``config.parse_sim_config``: its fields on the shared walker.

``rover_tui.yaml_walk`` reads ``yaml.compose`` nodes (not ``safe_load``) so that every issue
can name the line of the key or value it is about, and remembers each field's line. Type
errors are found here; range checks are ``config.config_problems``, re-raised with the
line of the field they name.
"""

from __future__ import annotations

import math
from typing import Any

import yaml

from rover_tui.errors import ConfigError, Issue
from rover_tui.nav.site import Site
from rover_tui.nav.types import Pose2D
from rover_tui.sim.config import (
    FIELD_NAMES,
    Fault,
    NlosEpisode,
    SimConfig,
    site_problems,
)
from rover_tui.yaml_walk import Walker, kind_of

_INT_FIELDS = ("seed", "pii", "rcm_baud", "imu_rate_hz", "imu_baud")
_NLOS_KEYS = ("anchor", "bias_mm", "from_s", "to_s", "sigma_mm")
_FAULT_KEYS = ("device", "unplug_at_s", "replug_at_s")
_START_KEYS = ("x_cm", "y_cm", "heading_deg")


def _field(w: Walker, name: str, node: yaml.Node) -> Any:
    """The typed value of one top-level key, or None after reporting an issue."""
    if name in _INT_FIELDS:
        return w.integer(node, name)
    if name == "range_bias_mm":
        items = w.mapping_or_none(node, name, None)
        if items is None:
            return None
        pairs: list[tuple[int, float]] = []
        for k, v in items.values():
            aid = w.integer(k, f"{name}.{w.scalar(k)}")
            bias = w.number(v, f"{name}.{w.scalar(k)}")
            if aid is not None and bias is not None:
                pairs.append((aid, bias))
        return tuple(pairs)
    if name == "nlos":
        return _list_of(w, node, name, _NLOS_KEYS, _NLOS_KEYS[:4], _nlos)
    if name == "faults":
        return _list_of(w, node, name, _FAULT_KEYS, _FAULT_KEYS[:2], _fault)
    if name == "anchors_in_range":
        if w.scalar(node) is None:
            return ()  # sentinel for "None", see parse()
        seq = w.sequence(node, name)
        if seq is None:
            return None
        if not seq:  # would say "no anchor answers", the opposite of null: ask what is meant
            w.issue("expected at least one anchor id; got an empty list (leave the key out, "
                    "or null, for every anchor of the site)", node, name)
            return None
        ids = [w.integer(n, f"{name}[{i}]") for i, n in enumerate(seq)]
        return None if any(i is None for i in ids) else tuple(ids)
    if name == "motor_gain":
        seq = w.sequence(node, name)
        if seq is None:
            return None
        if len(seq) != 4:
            w.issue(f"expected 4 gains (motor1..motor4, mm/s per %); got {len(seq)}", node, name)
            return None
        gains = [w.number(n, f"{name}[{i}]") for i, n in enumerate(seq)]
        return None if any(g is None for g in gains) else tuple(gains)
    if name == "start":
        items = w.mapping_or_none(node, name, _START_KEYS)
        if items is None or not w.required(node, items, name, _START_KEYS):
            return None
        vals = {key: w.number(v, f"{name}.{key}") for key, (_, v) in items.items()}
        if any(v is None for v in vals.values()):
            return None
        return Pose2D(vals["x_cm"] / 100.0, vals["y_cm"] / 100.0,  # type: ignore[operator]
                      math.radians(vals["heading_deg"]))  # type: ignore[arg-type]
    return w.number(node, name)


def _list_of(w: Walker, node: yaml.Node, name: str, keys: tuple[str, ...],
             required: tuple[str, ...], build: Any) -> tuple[Any, ...] | None:
    seq = w.sequence(node, name)
    if seq is None:
        return None
    out: list[Any] = []
    ok = True
    for i, item in enumerate(seq):
        path = f"{name}[{i}]"
        w.note(path, item)
        items = w.mapping_or_none(item, path, keys)
        if items is None or not w.required(item, items, path, required):
            ok = False
            continue
        value = build(w, path, {key: v for key, (_, v) in items.items()})
        ok = ok and value is not None
        out.append(value)
    return tuple(out) if ok else None


def _nlos(w: Walker, path: str, n: dict[str, yaml.Node]) -> NlosEpisode | None:
    anchor = w.integer(n["anchor"], f"{path}.anchor")
    nums = {k: w.number(n[k], f"{path}.{k}") for k in ("bias_mm", "from_s", "to_s", "sigma_mm")
            if k in n}
    if anchor is None or any(v is None for v in nums.values()):
        return None
    return NlosEpisode(anchor, **nums)  # type: ignore[arg-type]


def _fault(w: Walker, path: str, n: dict[str, yaml.Node]) -> Fault | None:
    device = w.scalar(n["device"])
    if device not in ("rcm", "imu"):
        w.issue(f"expected rcm or imu; got {kind_of(n['device'], device)}", n["device"],
                f"{path}.device")
        return None
    unplug = w.number(n["unplug_at_s"], f"{path}.unplug_at_s")
    replug: float | None = None
    if "replug_at_s" in n and w.scalar(n["replug_at_s"]) is not None:
        replug = w.number(n["replug_at_s"], f"{path}.replug_at_s")
        if replug is None:
            return None
    return None if unplug is None else Fault(device, unplug, replug)


def _line_of(w: Walker, field: str | None) -> int | None:
    path = field or ""
    while path:
        if path in w.lines:
            return w.lines[path]
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return None


def parse(text: str, filename: str, site: Site | None) -> SimConfig:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(Issue(f"not valid YAML: {problem}", file=filename, line=line)) from exc
    w = Walker(filename)
    values: dict[str, Any] = {}
    if root is not None:
        for key, (_, node) in w.mapping(root, "", FIELD_NAMES).items():
            value = _field(w, key, node)
            if value is not None:
                values[key] = None if key == "anchors_in_range" and value == () else value
    if w.issues:
        raise ConfigError(w.issues)
    try:
        config = SimConfig(**values)
    except ConfigError as exc:
        raise ConfigError([
            Issue(i.message, file=filename, line=_line_of(w, i.field), field=i.field)
            for i in exc.issues
        ]) from None
    if site is not None:
        problems = site_problems(config, site)
        if problems:
            raise ConfigError([
                Issue(msg, file=filename, line=_line_of(w, name), field=name)
                for name, msg in problems
            ])
    return config
