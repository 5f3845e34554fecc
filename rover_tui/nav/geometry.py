"""Wrap-safe angle arithmetic and small plane-geometry helpers.

Every heading in the nav core is in radians, counter-clockwise from the site's +x axis,
wrapped to (-pi, pi]. Subtracting two headings directly is the classic bug near +-180
degrees (179 deg - (-179 deg) = 358 deg instead of -2 deg); use ``angle_diff``.
"""

from __future__ import annotations

import math

TAU = 2.0 * math.pi


def wrap_angle(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    wrapped = math.fmod(angle_rad + math.pi, TAU)
    if wrapped <= 0.0:
        wrapped += TAU
    return wrapped - math.pi


def angle_diff(a_rad: float, b_rad: float) -> float:
    """Shortest signed rotation from ``b`` to ``a`` (a - b), in (-pi, pi]."""
    return wrap_angle(a_rad - b_rad)


def wrap_deg(angle_deg: float) -> float:
    """Wrap degrees to (-180, 180]."""
    return math.degrees(wrap_angle(math.radians(angle_deg)))


def point_in_polygon(x: float, y: float, polygon: tuple[tuple[float, float], ...]) -> bool:
    """Even-odd rule; points on an edge count as inside (an operator's boundary is inclusive)."""
    n = len(polygon)
    inside = False
    for i in range(n):
        x1, y1 = polygon[i]
        x2, y2 = polygon[(i + 1) % n]
        # On-edge test: collinear and within the segment's bounding box.
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        if abs(cross) <= 1e-12 * max(1.0, abs(x2 - x1) + abs(y2 - y1)) and (
            min(x1, x2) - 1e-12 <= x <= max(x1, x2) + 1e-12
            and min(y1, y2) - 1e-12 <= y <= max(y1, y2) + 1e-12
        ):
            return True
        if (y1 > y) != (y2 > y):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_cross:
                inside = not inside
    return inside


def segment_in_polygon(
    p0: tuple[float, float], p1: tuple[float, float], polygon: tuple[tuple[float, float], ...]
) -> bool:
    """True when the straight segment p0-p1 stays inside the polygon (sampled every ~1 cm).

    Sampling is exact enough for a floor boundary drawn in millimetres and keeps this free
    of a computational-geometry dependency.
    """
    length = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
    n = max(1, int(length / 0.01))
    for i in range(n + 1):
        f = i / n
        if not point_in_polygon(p0[0] + f * (p1[0] - p0[0]), p0[1] + f * (p1[1] - p0[1]), polygon):
            return False
    return True
