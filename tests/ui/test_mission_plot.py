"""SitePlot, the plan view the Mission screen draws and the Live screen will reuse:
its data-in API, equal metres on both axes, numbered targets, glyphs per layer."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from textual.app import App, ComposeResult

from rover_tui.nav.mission import load_mission, plan_path
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.widgets.site_plot import SitePlot, heading_glyph, targets

REPO = Path(__file__).resolve().parents[2]
SQUARE = plan_path(load_mission(REPO / "missions" / "square-1m.yaml", DEFAULT_SITE))
GOTO = plan_path(load_mission(REPO / "missions" / "goto-and-wait.yaml", DEFAULT_SITE))


class PlotApp(App[None]):
    def compose(self) -> ComposeResult:
        yield SitePlot(DEFAULT_SITE)


def plot_text(plot: SitePlot) -> str:
    return "\n".join(strip.text for strip in plot.render_lines(plot.region.reset_offset))


@pytest.mark.parametrize(
    ("deg", "glyph"), [(0, "→"), (44, "↗"), (90, "↑"), (180, "←"), (-90, "↓"), (-135, "↙"),
                       (359, "→")],
)
def test_heading_glyph(deg: float, glyph: str) -> None:
    assert heading_glyph(math.radians(deg)) == glyph


def test_targets_number_the_driving_steps_and_merge_shared_points() -> None:
    labels = [label for label, _ in targets(SQUARE)]
    # Steps 1, 3, 5 and 7 drive; step 7 ends back on the start.
    assert labels == ["1", "3", "5", "7"]
    # goto-and-wait: forward (1), goto (3), goto (5), goto (6) -> four distinct points.
    assert [label for label, _ in targets(GOTO)] == ["1", "3", "5", "6"]
    point = dict(targets(GOTO))["3"]
    assert point == pytest.approx((1.0, 2.5))


async def test_layers_and_legend() -> None:
    app = PlotApp()
    async with app.run_test(size=(80, 30)) as pilot:
        plot = app.query_one(SitePlot)
        await pilot.pause()
        text = plot_text(plot)
        assert "▲" in text and "101" in text and "106" in text
        assert plot.legend() == "▲ anchor  ┈ boundary"
        plot.set_plan(SQUARE)
        plot.set_track([(0.0, 0.0), (0.5, 0.02), (1.0, 0.1)])
        plot.set_fixes([(-1.5, 2.0), (1.8, 3.5)])  # away from the other layers
        plot.set_rover(1.0, 0.1, math.radians(90))
        await pilot.pause()
        text = plot_text(plot)
        for glyph in ("◉", "●", "↑", "·", "3", "5"):
            assert glyph in text, glyph
        assert plot.legend() == (
            "▲ anchor  ┈ boundary  ◉ start  ━ plan  n target  • track  · fix  ● rover"
        )
        assert plot.border_subtitle == plot.legend()
        # Narrow: whole entries only, the least important left out, drawing order kept.
        assert plot.legend(44) == "▲ anchor  ━ plan  • track  · fix  ● rover"
        assert plot.legend(20) == "• track  ● rover"
        assert plot.legend(6) == "━ plan" and plot.legend(4) == ""
        assert plot.legend_entries()[0] == "▲ anchor" and len(plot.legend_entries()) == 8
        plot.set_plan(SQUARE, stale=True)
        assert plot.stale and "(stale)" in plot.legend()
        plot.clear_rover()
        plot.set_track([])
        plot.set_fixes([])
        await pilot.pause()
        assert "●" not in plot_text(plot) and "rover" not in plot.legend()


async def test_equal_metres_per_cell_on_both_axes() -> None:
    app = PlotApp()
    async with app.run_test(size=(100, 30)) as pilot:
        plot = app.query_one(SitePlot)
        await pilot.pause()
        limits = plot.view_limits()
        assert limits is not None
        x0, x1, y0, y1 = limits
        cols = plot.content_size.width - 7
        rows = plot.content_size.height - 3
        # A cell is twice as tall as wide: metres per row = 2 x metres per column.
        assert (y1 - y0) / rows == pytest.approx(2 * (x1 - x0) / cols)
        # Everything drawn is inside the view.
        for x, y in DEFAULT_SITE.boundary_m:
            assert x0 < x < x1 and y0 < y < y1


async def test_highlight_and_track_limit() -> None:
    app = PlotApp()
    async with app.run_test(size=(80, 30)) as pilot:
        plot = app.query_one(SitePlot)
        plot.set_plan(SQUARE)
        plot.set_highlight(0)
        await pilot.pause()
        assert "█" in plot_text(plot)  # the highlighted leg
        plot.set_highlight(None)
        await pilot.pause()
        assert "█" not in plot_text(plot)
        small = SitePlot(max_track_points=3)
        small.set_track([(float(i), 0.0) for i in range(10)])
        small.set_fixes([(float(i), 1.0) for i in range(10)])
        assert small.site is None and small.legend() == "• track  · fix"
