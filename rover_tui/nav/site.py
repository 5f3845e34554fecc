"""The site: UWB anchors, the rover's radio, and the floor boundary the rover may drive in.

This module owns the one place where a person's site file (millimetres, YAML) becomes the
nav core's SI model (metres). Everything downstream (``ranging``, ``trilateration``, the
filters, the mission checker) sees only :class:`Site`, never the file.

Frame
-----
A right-handed site frame: x and y on the floor, z up, origin wherever the surveyor put it
(the thesis puts it at the midpoint of the two base anchors, 4.5.2). Anchor ``z`` is the
height of the anchor's antenna phase centre above the floor; the rover's antenna is at
``rover_antenna_height_m`` above the floor. A P410 range is the 3-D distance between antenna
phase centres (thesis 2.6.1 item 4), so the vertical offset

    dz_i = z_i - h_rover                                            (height_offsets_m)

turns a measured range r_i into a horizontal one sqrt(r_i^2 - dz_i^2)
(``ranging.horizontal_range_m``) when the rover is solved in 2-D.

Default site
------------
:data:`DEFAULT_SITE` is the thesis's best placement (2.2.1 Theorem 1: an equilateral
triangle minimises the error region; used in 4.5.2): anchors 101 (-2300, 0), 103 (2300, 0)
and 106 (0, 3984) mm, i.e. a 4.6 m equilateral triangle (2300 * sqrt(3) = 3983.7 mm). The
rover's radio is 102, as in the thesis (2.6.2). The thesis prints "anchor2 (0, 2300)" in
4.5.2; that is a typo for (2300, 0), since with it the triangle is not equilateral. Anchor
antennas at 1000 mm, the rover's at 250 mm, and the 6 x 6 m square x in [-3, 3] m,
y in [-1, 5] m as the boundary.

File format (mm)::

    name: default
    anchors:
      - {id: 101, x_mm: -2300, y_mm: 0, z_mm: 1000}    # z_mm optional, default 0
    rover: {radio_id: 102, antenna_height_mm: 250}
    boundary_mm: [[-3000, -1000], [3000, -1000], ...]  # optional

``boundary_mm`` defaults to the anchors' bounding box grown by 1 m on every side. A closing
vertex equal to the first is accepted and dropped. Every problem found is reported at once
as a :class:`ConfigError` whose issues carry file, line and field.

Validity rules (also enforced when a :class:`Site` is built in code): at least 3 anchors,
unique ids, ids and the rover's radio id in the P410 node-id range 1..2^32-2 (protocols
1.6; 0 and 0xFFFFFFFF are reserved), the rover's id distinct from every anchor's, anchors
not (nearly) collinear in plan view (a collinear layout cannot tell a point from its
mirror image across the line), and a simple (non-self-intersecting) boundary polygon with
at least 3 vertices and a non-zero area.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from rover_tui.errors import ConfigError, Issue, RoverError
from rover_tui.nav.geometry import point_in_polygon
from rover_tui.yaml_walk import Walker, kind_of, read_text

__all__ = [
    "DEFAULT_SITE",
    "NODE_ID_MAX",
    "NODE_ID_MIN",
    "Anchor",
    "Site",
    "UnknownAnchorError",
    "load_site",
    "parse_site",
    "site_problems",
]

NODE_ID_MIN = 1
NODE_ID_MAX = 2**32 - 2  # 0 and 0xFFFFFFFF are reserved (protocols 1.6)

# A layout is degenerate when every anchor lies within this fraction of the layout's size
# from one straight line. 2 % of a 4.6 m triangle is 9 cm: below that the position across
# the line is decided by noise, and its mirror image fits the ranges as well.
COLLINEAR_FRACTION = 0.02

_BOUNDARY_MARGIN_M = 1.0  # default boundary: anchors' bounding box grown by this much


class UnknownAnchorError(RoverError, LookupError):
    """An anchor id that is not on the site (a clear message instead of a bare KeyError)."""


@dataclass(frozen=True, slots=True)
class Anchor:
    """A fixed P410 radio; coordinates of its antenna phase centre in the site frame, m."""

    id: int
    x_m: float
    y_m: float
    z_m: float = 0.0


@dataclass(frozen=True, slots=True)
class Site:
    """Anchors, the rover's radio and the drivable boundary, in metres (validated)."""

    name: str
    anchors: tuple[Anchor, ...]
    rover_radio_id: int
    rover_antenna_height_m: float
    boundary_m: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        problems = site_problems(
            self.anchors, self.rover_radio_id, self.rover_antenna_height_m, self.boundary_m
        )
        if problems:
            raise ConfigError([Issue(msg, field=field) for field, msg in problems])

    @property
    def anchor_ids(self) -> tuple[int, ...]:
        """Anchor ids in file order (the order of ``positions_m`` rows)."""
        return tuple(a.id for a in self.anchors)

    def anchor(self, anchor_id: int) -> Anchor:
        """The anchor with this id; :class:`UnknownAnchorError` names the site's ids."""
        for a in self.anchors:
            if a.id == anchor_id:
                return a
        known = ", ".join(str(a.id) for a in self.anchors)
        raise UnknownAnchorError(
            f"anchor {anchor_id} is not on site '{self.name}' (anchors: {known})"
        )

    def index_of(self, anchor_id: int) -> int:
        """Row of this anchor in ``positions_m`` (raises :class:`UnknownAnchorError`)."""
        for i, a in enumerate(self.anchors):
            if a.id == anchor_id:
                return i
        self.anchor(anchor_id)  # raises with the full message
        raise AssertionError("unreachable")  # pragma: no cover

    def positions_m(self, dims: int = 2) -> NDArray[np.float64]:
        """Anchor positions as a new (N, 2) or (N, 3) array, metres."""
        if dims == 2:
            return np.array([(a.x_m, a.y_m) for a in self.anchors], dtype=np.float64)
        if dims == 3:
            return np.array([(a.x_m, a.y_m, a.z_m) for a in self.anchors], dtype=np.float64)
        raise ValueError(f"dims must be 2 or 3; got {dims}")

    def height_offsets_m(self) -> NDArray[np.float64]:
        """Per anchor: antenna height above the rover's antenna, dz_i = z_i - h_rover (m)."""
        return np.array(
            [a.z_m - self.rover_antenna_height_m for a in self.anchors], dtype=np.float64
        )

    def contains(self, x_m: float, y_m: float) -> bool:
        """True when (x, y) is inside the boundary or on its edge."""
        return point_in_polygon(x_m, y_m, self.boundary_m)


# ---------------------------------------------------------------------------- validation
MAX_ANTENNA_HEIGHT_M = 5.0  # a rover's antenna above the floor: a mast, not a ceiling


def _orient(
    a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]
) -> float:
    """Twice the signed area of triangle abc (> 0 counter-clockwise)."""
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(
    p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]
) -> bool:
    """r is within the bounding box of segment pq (used when p, q, r are collinear)."""
    return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(
        p[1], q[1]
    )


def _segments_cross(
    p1: tuple[float, float],
    p2: tuple[float, float],
    p3: tuple[float, float],
    p4: tuple[float, float],
) -> bool:
    """Closed segments p1p2 and p3p4 share a point (orientation test, touching counts)."""
    d1 = _orient(p3, p4, p1)
    d2 = _orient(p3, p4, p2)
    d3 = _orient(p1, p2, p3)
    d4 = _orient(p1, p2, p4)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return (
        (d1 == 0 and _on_segment(p3, p4, p1))
        or (d2 == 0 and _on_segment(p3, p4, p2))
        or (d3 == 0 and _on_segment(p1, p2, p3))
        or (d4 == 0 and _on_segment(p1, p2, p4))
    )


def boundary_problems(boundary: tuple[tuple[float, float], ...]) -> list[str]:
    """Why a polygon is not a usable boundary (empty list when it is)."""
    n = len(boundary)
    if n < 3:
        return [f"boundary needs at least 3 vertices; got {n}"]
    for x, y in boundary:
        if not (math.isfinite(x) and math.isfinite(y)):
            return [f"boundary vertex ({x}, {y}) is not finite"]
    problems: list[str] = []
    for i in range(n):
        if boundary[i] == boundary[(i + 1) % n]:
            problems.append(f"boundary vertex {i + 1} repeats the one before it")
    if problems:
        return problems
    area2 = sum(_orient((0.0, 0.0), boundary[i], boundary[(i + 1) % n]) for i in range(n))
    if abs(area2) < 1e-12 and _collinear(boundary):
        return ["boundary has zero area"]
    # Before the area: a symmetric bow tie's two lobes cancel to zero area, and "crosses
    # itself" is what is wrong with it.
    for i in range(n):
        a1, a2 = boundary[i], boundary[(i + 1) % n]
        for j in range(i + 1, n):
            if (j + 1) % n == i or j == (i + 1) % n:
                continue  # adjacent edges share a vertex by construction
            b1, b2 = boundary[j], boundary[(j + 1) % n]
            if _segments_cross(a1, a2, b1, b2):
                return [f"boundary is self-intersecting: edge {i + 1} crosses edge {j + 1}"]
    if abs(area2) < 1e-12:
        return ["boundary has zero area"]
    return problems


def _collinear(points: tuple[tuple[float, float], ...]) -> bool:
    """Every point is on the line through the first and the one farthest from it."""
    p0 = points[0]
    far = max(points, key=lambda p: (p[0] - p0[0]) ** 2 + (p[1] - p0[1]) ** 2)
    return all(abs(_orient(p0, far, p)) < 1e-12 for p in points)


def collinearity_problem(xy_m: NDArray[np.float64]) -> str | None:
    """A message when the anchors' plan view is (nearly) a straight line, else None."""
    centred = xy_m - xy_m.mean(axis=0)
    extent = float(np.max(np.linalg.norm(xy_m[:, None, :] - xy_m[None, :, :], axis=2)))
    if extent == 0.0:
        return "all anchors are at the same point"
    # Principal axis of the layout; distance of every anchor from the line along it.
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    normal = vt[-1]
    off_m = float(np.max(np.abs(centred @ normal)))
    if off_m < COLLINEAR_FRACTION * extent:
        return (
            f"anchors are (nearly) collinear in plan view: the farthest is {off_m * 1000:.0f}"
            f" mm off the line through them, under {COLLINEAR_FRACTION:.0%} of the"
            f" {extent * 1000:.0f} mm layout; a position and its mirror image across that"
            " line fit the ranges equally well"
        )
    return None


def site_problems(
    anchors: tuple[Anchor, ...],
    rover_radio_id: int,
    rover_antenna_height_m: float,
    boundary_m: tuple[tuple[float, float], ...],
) -> list[tuple[str, str]]:
    """Every semantic problem as (field path, message); shared by code and file paths."""
    problems: list[tuple[str, str]] = []
    if len(anchors) < 3:
        problems.append(("anchors", f"at least 3 anchors are needed; got {len(anchors)}"))
    seen: dict[int, int] = {}
    for i, a in enumerate(anchors):
        if not (NODE_ID_MIN <= a.id <= NODE_ID_MAX):
            problems.append(
                (f"anchors[{i}].id", f"id {a.id} is outside the P410 range 1..{NODE_ID_MAX}")
            )
        if a.id in seen:
            problems.append(
                (f"anchors[{i}].id", f"duplicate anchor id {a.id} (also anchors[{seen[a.id]}])")
            )
        else:
            seen[a.id] = i
        for name in ("x_m", "y_m", "z_m"):
            if not math.isfinite(getattr(a, name)):
                problems.append((f"anchors[{i}].{name}", f"{name} must be finite"))
    if not (NODE_ID_MIN <= rover_radio_id <= NODE_ID_MAX):
        problems.append(
            (
                "rover.radio_id",
                f"radio id {rover_radio_id} is outside the P410 range 1..{NODE_ID_MAX}",
            )
        )
    elif rover_radio_id in seen:
        problems.append(
            ("rover.radio_id", f"radio id {rover_radio_id} is also an anchor's id")
        )
    if not math.isfinite(rover_antenna_height_m):
        problems.append(("rover.antenna_height_mm", "antenna height must be finite"))
    elif not 0.0 <= rover_antenna_height_m <= MAX_ANTENNA_HEIGHT_M:
        limit_mm = MAX_ANTENNA_HEIGHT_M * 1000
        got_mm = rover_antenna_height_m * 1000
        problems.append(("rover.antenna_height_mm",
                         f"expected 0..{limit_mm:.0f} mm above the floor; got {got_mm:g}"))
    if len(anchors) >= 3 and all(
        math.isfinite(v) for a in anchors for v in (a.x_m, a.y_m)
    ):
        xy = np.array([(a.x_m, a.y_m) for a in anchors], dtype=np.float64)
        msg = collinearity_problem(xy)
        if msg:
            problems.append(("anchors", msg))
    for msg in boundary_problems(boundary_m):
        problems.append(("boundary_mm", msg))
    return problems


def default_boundary_m(anchors: tuple[Anchor, ...]) -> tuple[tuple[float, float], ...]:
    """The anchors' bounding box grown by 1 m, counter-clockwise from the lower left."""
    xs = [a.x_m for a in anchors]
    ys = [a.y_m for a in anchors]
    x0, x1 = min(xs) - _BOUNDARY_MARGIN_M, max(xs) + _BOUNDARY_MARGIN_M
    y0, y1 = min(ys) - _BOUNDARY_MARGIN_M, max(ys) + _BOUNDARY_MARGIN_M
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


# ---------------------------------------------------------------------------- YAML

_TOP_KEYS = ("name", "anchors", "rover", "boundary_mm")
_ANCHOR_KEYS = ("id", "x_mm", "y_mm", "z_mm")
_ROVER_KEYS = ("radio_id", "antenna_height_mm")


def _fields(r: Walker, node: yaml.Node, path: str, allowed: tuple[str, ...]
            ) -> dict[str, yaml.Node] | None:
    """{key: value node} of a mapping (unknown and duplicate keys reported); None, reported,
    for anything else."""
    got = r.mapping_or_none(node, path, allowed)
    return None if got is None else {k: v for k, (_, v) in got.items()}


def parse_site(text: str, filename: str = "<string>") -> Site:
    """Parse a site file's text (mm) into a validated :class:`Site` (m).

    Raises :class:`ConfigError` listing every problem, each with file, line and field.
    """
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(Issue(f"not valid YAML: {problem}", file=filename, line=line)) from exc
    r = Walker(filename)
    if root is None:
        raise ConfigError(Issue("the file is empty; expected a site mapping", file=filename))
    top = _fields(r, root, "", _TOP_KEYS)
    if top is None:
        raise ConfigError(r.issues)
    for key in ("name", "anchors", "rover"):
        if key not in top:
            r.issue(f"missing required key '{key}'", root, key)

    name = r.string(top["name"], "name") if "name" in top else None

    anchors: list[Anchor] = []
    anchor_nodes: list[yaml.Node] = []
    if "anchors" in top:
        seq = top["anchors"]
        if not isinstance(seq, yaml.SequenceNode):
            r.issue(f"expected a list of anchors; got {kind_of(seq, r.scalar(seq))}", seq,
                    "anchors")
        else:
            for i, item in enumerate(seq.value):
                path = f"anchors[{i}]"
                fields = _fields(r, item, path, _ANCHOR_KEYS)
                if fields is None:
                    continue
                ok = True
                for key in ("id", "x_mm", "y_mm"):
                    if key not in fields:
                        r.issue(f"missing required key '{key}'", item, f"{path}.{key}")
                        ok = False
                aid = r.integer(fields["id"], f"{path}.id") if "id" in fields else None
                xyz = [
                    r.number(fields[k], f"{path}.{k}", unit="mm") if k in fields else None
                    for k in ("x_mm", "y_mm", "z_mm")
                ]
                if not ok or aid is None or xyz[0] is None or xyz[1] is None:
                    continue
                if "z_mm" in fields and xyz[2] is None:
                    continue
                z_mm = xyz[2] if xyz[2] is not None else 0.0
                anchors.append(Anchor(aid, xyz[0] / 1000.0, xyz[1] / 1000.0, z_mm / 1000.0))
                anchor_nodes.append(item)

    radio_id: int | None = None
    antenna_m: float | None = None
    if "rover" in top:
        rover = _fields(r, top["rover"], "rover", _ROVER_KEYS)
        if rover is not None:
            for key in _ROVER_KEYS:
                if key not in rover:
                    r.issue(f"missing required key '{key}'", top["rover"], f"rover.{key}")
            if "radio_id" in rover:
                radio_id = r.integer(rover["radio_id"], "rover.radio_id")
            if "antenna_height_mm" in rover:
                h = r.number(rover["antenna_height_mm"], "rover.antenna_height_mm", unit="mm")
                antenna_m = None if h is None else h / 1000.0

    boundary: tuple[tuple[float, float], ...] | None = None
    if "boundary_mm" in top:
        boundary = _read_boundary(r, top["boundary_mm"])

    if r.issues:
        raise ConfigError(r.issues)
    assert name is not None and radio_id is not None and antenna_m is not None
    anchors_t = tuple(anchors)
    if boundary is None:
        boundary = default_boundary_m(anchors_t)
    problems = site_problems(anchors_t, radio_id, antenna_m, boundary)
    if problems:
        raise ConfigError(
            [
                Issue(msg, file=filename, line=_line_for(r, field, top, anchor_nodes), field=field)
                for field, msg in problems
            ]
        )
    return Site(name, anchors_t, radio_id, antenna_m, boundary)


def _read_boundary(r: Walker, node: yaml.Node) -> tuple[tuple[float, float], ...] | None:
    if not isinstance(node, yaml.SequenceNode):
        r.issue(f"expected a list of [x, y] points; got {kind_of(node, r.scalar(node))}",
                node, "boundary_mm")
        return None
    points: list[tuple[float, float]] = []
    ok = True
    for i, item in enumerate(node.value):
        path = f"boundary_mm[{i}]"
        if not isinstance(item, yaml.SequenceNode) or len(item.value) != 2:
            r.issue(f"expected a point [x_mm, y_mm]; got {kind_of(item, r.scalar(item))}",
                    item, path)
            ok = False
            continue
        x = r.number(item.value[0], path, unit="mm")
        y = r.number(item.value[1], path, unit="mm")
        if x is None or y is None:
            ok = False
            continue
        points.append((x / 1000.0, y / 1000.0))
    if not ok:
        return None
    if len(points) > 3 and points[0] == points[-1]:
        points.pop()  # a closed ring written out: drop the repeated first vertex
    return tuple(points)


def _line_for(
    r: Walker, field: str, top: dict[str, yaml.Node], anchor_nodes: list[yaml.Node]
) -> int | None:
    """Line of the node a semantic problem is about (the field itself or its parent)."""
    if field.startswith("anchors["):
        index = int(field[len("anchors["):field.index("]")])
        rest = field[field.index("]") + 1:]
        if index < len(anchor_nodes):
            node = anchor_nodes[index]
            if isinstance(node, yaml.MappingNode):
                for k, v in node.value:
                    if rest == f".{k.value}":
                        return int(v.start_mark.line) + 1
            return int(node.start_mark.line) + 1
    if field in r.lines:
        return r.lines[field]
    key = field.split(".")[0].split("[")[0]
    if key in top:
        return int(top[key].start_mark.line) + 1
    return None


def load_site(path: str | Path) -> Site:
    """Read and parse a site file; an unreadable or non-UTF-8 file is a :class:`ConfigError`
    too (the decode error names the byte offset), as for rover configs and missions."""
    return parse_site(read_text(path, "site file"), filename=str(path))


DEFAULT_SITE = Site(
    name="default",
    anchors=(
        Anchor(101, -2.300, 0.000, 1.000),
        Anchor(103, 2.300, 0.000, 1.000),
        Anchor(106, 0.000, 3.984, 1.000),
    ),
    rover_radio_id=102,
    rover_antenna_height_m=0.250,
    boundary_m=((-3.0, -1.0), (3.0, -1.0), (3.0, 5.0), (-3.0, 5.0)),
)
