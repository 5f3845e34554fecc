"""The GDOP placement map's UI-free parts: grades, the field, the predicted error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_tui.nav.site import DEFAULT_SITE, Anchor, Site
from rover_tui.nav.trilateration import crlb_rmse, gdop_grid
from rover_tui.widgets.gdop_map import (
    GdopGrade,
    compute_field,
    grade_of,
    grade_styles,
    legend_text,
    map_extent_m,
    predicted_error_m,
)


@pytest.mark.parametrize(
    ("gdop", "grade"),
    [(1.0, GdopGrade.GOOD), (1.4999, GdopGrade.GOOD), (1.5, GdopGrade.FAIR),
     (2.99, GdopGrade.FAIR), (3.0, GdopGrade.POOR), (5.99, GdopGrade.POOR), (6.0, GdopGrade.BAD),
     (math.inf, GdopGrade.BAD), (math.nan, GdopGrade.BAD)],
)
def test_grades(gdop: float, grade: GdopGrade) -> None:
    assert grade_of(gdop) is grade


def test_every_grade_has_its_own_glyph() -> None:
    glyphs = [g.glyph for g in GdopGrade]
    assert len(set(glyphs)) == len(glyphs)
    assert not {"#", "▲", "+"} & set(glyphs)  # the overlays stay distinguishable


def test_field_matches_the_nav_core_and_keeps_the_aspect() -> None:
    field = compute_field(DEFAULT_SITE, 60, 20)
    assert field.cols <= 60 and field.rows <= 20
    assert field.cell_h_m == pytest.approx(2 * field.cell_w_m)
    expected = gdop_grid(
        DEFAULT_SITE.positions_m(2), field.xs_m, field.ys_m, DEFAULT_SITE.height_offsets_m()
    )
    np.testing.assert_array_equal(field.gdop, expected)
    x0, x1, y0, y1 = map_extent_m(DEFAULT_SITE)
    assert field.xs_m[0] < x0 + field.cell_w_m and field.xs_m[-1] > x1 - field.cell_w_m
    assert field.ys_m[0] > y1 - field.cell_h_m and field.ys_m[-1] < y0 + field.cell_h_m
    for r in range(field.rows):
        for c in range(field.cols):
            x, y = field.centre_of(r, c)
            assert field.inside[r, c] == DEFAULT_SITE.contains(x, y)
            assert field.cell_of(x, y) == (r, c)


def test_extent_includes_anchors_outside_the_boundary() -> None:
    site = Site(
        "wide",
        (Anchor(1, -5.0, 0.0, 1.0), Anchor(2, 5.0, 0.0, 1.0), Anchor(3, 0.0, 6.0, 1.0)),
        9,
        0.25,
        ((-1.0, 1.0), (1.0, 1.0), (1.0, 3.0), (-1.0, 3.0)),
    )
    assert map_extent_m(site) == (-5.0, 5.0, 0.0, 6.0)
    field = compute_field(site, 40, 20)
    assert field.grade(0, 0) is GdopGrade.OUTSIDE


@pytest.mark.parametrize(("x", "y"), [(0.0, 1.0), (-2.0, 0.5), (2.9, 4.9), (0.3, 3.0)])
def test_predicted_error_is_sigma_times_the_map_gdop(x: float, y: float) -> None:
    gdop = gdop_grid(DEFAULT_SITE.positions_m(2), [x], [y], DEFAULT_SITE.height_offsets_m())[0, 0]
    error = predicted_error_m(DEFAULT_SITE, x, y, 0.023)
    assert error == pytest.approx(0.023 * gdop, rel=1e-9)
    # Heights make it a little worse than the plan-view bound that ignores them.
    flat = crlb_rmse(DEFAULT_SITE.positions_m(2), [x, y], 0.023)
    assert error >= flat


def test_predicted_error_right_below_an_anchor() -> None:
    # Anchor 106 straight overhead gives no horizontal direction; the other two still fix
    # the position, and the bound is the same as the map's GDOP there.
    error = predicted_error_m(DEFAULT_SITE, 0.0, 3.984)
    gdop = gdop_grid(DEFAULT_SITE.positions_m(2), [0.0], [3.984], DEFAULT_SITE.height_offsets_m())
    assert error is not None and error == pytest.approx(0.023 * gdop[0, 0], rel=1e-9)


def test_legend_and_styles_cover_every_grade() -> None:
    variables = {"background": "#000000", "text-success": "#00ff00", "text-warning": "#ffff00",
                 "warning": "#ff8800", "text-error": "#ff0000", "foreground-muted": "#88888880",
                 "foreground": "#ffffff"}
    styles = grade_styles(variables)
    assert set(styles) == set(GdopGrade)
    assert len({str(s) for s in styles.values()}) == len(GdopGrade)
    legend = legend_text(variables).plain
    for grade in GdopGrade:
        assert f"{grade.glyph} {grade.label}" in legend
    for overlay in ("# boundary", "▲ anchor", "+ cursor"):
        assert overlay in legend
    # A theme variable that is not a colour falls back instead of failing.
    assert set(grade_styles({"text-success": "auto 87%"})) == set(GdopGrade)
