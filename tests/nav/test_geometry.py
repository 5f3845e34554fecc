from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from rover_tui.nav.geometry import (
    angle_diff,
    point_in_polygon,
    segment_in_polygon,
    wrap_angle,
    wrap_deg,
)

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))


@given(st.floats(-1e4, 1e4))
def test_wrap_angle_range_and_equivalence(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


def test_angle_diff_across_the_seam() -> None:
    assert math.isclose(angle_diff(math.radians(-179), math.radians(179)), math.radians(2))
    assert math.isclose(wrap_deg(358.0), -2.0)
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi


def test_point_and_segment_in_polygon() -> None:
    assert point_in_polygon(0.5, 0.5, SQUARE)
    assert point_in_polygon(1.0, 0.5, SQUARE)  # on an edge counts as inside
    assert not point_in_polygon(1.5, 0.5, SQUARE)
    assert segment_in_polygon((0.1, 0.1), (0.9, 0.9), SQUARE)
    assert not segment_in_polygon((0.5, 0.5), (1.5, 0.5), SQUARE)
