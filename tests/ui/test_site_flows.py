"""Pilot tests of the Site screen: load errors keep the site, loading posts SiteChanged,
the map cursor reads out GDOP and the predicted error."""

from __future__ import annotations

from pathlib import Path

import pytest
from textual.widgets import DataTable, OptionList, Static

from rover_tui.nav.site import DEFAULT_SITE, load_site
from rover_tui.nav.trilateration import gdop_grid
from rover_tui.screens.site import SiteScreen
from rover_tui.widgets.file_dialogs import OpenFileDialog
from rover_tui.widgets.gdop_map import GdopGrade, GdopMap
from rover_tui.widgets.issues_panel import IssuesPanel
from tests.ui.snapshot_apps.mission_pilot_harness import SITES, Harness, find_screen

BAD = Path(__file__).parent / "snapshot_apps" / "site_bad.yaml"


def make_app(sites: Path = SITES) -> Harness:
    return Harness(lambda: SiteScreen(DEFAULT_SITE, sites))


def screen_of(pilot) -> SiteScreen:  # type: ignore[no-untyped-def]
    return find_screen(pilot, SiteScreen)


async def test_shows_the_site() -> None:
    app = make_app()
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        table = screen.query_one("#anchors", DataTable)
        assert [table.get_row_at(i) for i in range(table.row_count)] == [
            ["101", "-2300", "0", "1000"],
            ["103", "2300", "0", "1000"],
            ["106", "0", "3984", "1000"],
        ]
        rover = str(screen.query_one("#rover", Static).render())
        assert "102" in rover and "250 mm" in rover
        boundary = str(screen.query_one("#boundary", Static).render())
        assert "(-3000, -1000)" in boundary and "(3000, 5000)" in boundary
        assert not screen.query_one("#load-issues", IssuesPanel).display
        assert screen.query_one("#gdop", GdopMap).has_focus


async def test_load_error_keeps_the_old_site_and_lists_every_error() -> None:
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        assert not screen.load_path(BAD)
        await pilot.pause()
        assert screen.site is DEFAULT_SITE and app.site_changes == []
        panel = screen.query_one("#load-issues", IssuesPanel)
        assert panel.display
        found = {(i.line, i.field) for i in panel.issues}
        assert found == {(5, "anchors[1].y_mm"), (7, "rover.antenna_height_mm")}
        assert all(i.file == "site_bad.yaml" for i in panel.issues)
        assert screen.query_one("#gdop", GdopMap).site is DEFAULT_SITE
        assert panel.border_title == "site_bad.yaml not loaded, site default kept (2)"
        # A good file afterwards clears the errors.
        assert screen.load_path(SITES / "lab-5-anchors.yaml")
        await pilot.pause()
        assert not panel.display and screen.load_issues == ()


async def test_loading_a_site_from_the_dialog_posts_site_changed() -> None:
    app = make_app()
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("ctrl+o")
        await pilot.pause()
        dialog = app.screen
        assert isinstance(dialog, OpenFileDialog)
        names = [str(o.prompt) for o in dialog.query_one("#files", OptionList).options]
        assert names == sorted(p.name for p in SITES.glob("*.yaml"))
        index = names.index("lab-5-anchors.yaml")
        await pilot.press(*(["down"] * index), "enter")
        await pilot.pause()
        screen = screen_of(pilot)
        lab = load_site(SITES / "lab-5-anchors.yaml")
        assert screen.site == lab and screen.path == SITES / "lab-5-anchors.yaml"
        assert [(c.site, c.path) for c in app.site_changes] == [(lab, SITES / "lab-5-anchors.yaml")]
        assert screen.query_one("#anchors", DataTable).row_count == 5
        assert screen.query_one("#gdop", GdopMap).site == lab


async def test_cursor_reads_out_gdop_and_predicted_error() -> None:
    app = make_app()
    seen: list[GdopMap.CursorMoved] = []
    async with app.run_test(size=(120, 40), message_hook=lambda m: seen.append(m)
                            if isinstance(m, GdopMap.CursorMoved) else None) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        gmap = screen.query_one("#gdop", GdopMap)
        field = gmap.field
        assert field is not None
        start = gmap.cursor_m
        await pilot.press("right", "right", "up")
        await pilot.pause()
        x, y = gmap.cursor_m
        assert x == pytest.approx(start[0] + 2 * field.cell_w_m)
        assert y == pytest.approx(start[1] + field.cell_h_m)
        last = seen[-1]
        assert (last.x_m, last.y_m) == (x, y)
        expected = gdop_grid(
            DEFAULT_SITE.positions_m(2), [x], [y], DEFAULT_SITE.height_offsets_m()
        )[0, 0]
        assert last.gdop == pytest.approx(expected)
        assert last.error_m == pytest.approx(0.023 * expected)
        readout = str(screen.query_one("#gdop-readout", Static).render())
        assert f"GDOP {expected:.2f}" in readout
        assert f"1-σ {0.023 * expected * 100:.1f} cm" in readout
        # The cursor stops at the map's edge.
        await pilot.press(*(["shift+left"] * 40))
        await pilot.pause()
        assert gmap.cursor_m[0] == pytest.approx(float(field.xs_m[0]))


async def test_cursor_outside_the_boundary_says_so() -> None:
    app = make_app()
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        gmap = screen_of(pilot).query_one("#gdop", GdopMap)
        gmap.set_cursor_m(-10.0, -10.0)  # clamped to the bottom-left cell: on the boundary
        await pilot.press("left")
        await pilot.pause()
        field = gmap.field
        assert field is not None
        row, col = field.cell_of(*gmap.cursor_m)
        assert (row, col) == (field.rows - 1, 0)
        readout = str(screen_of(pilot).query_one("#gdop-readout", Static).render())
        assert ("outside the boundary" in readout) == (field.grade(row, col) is GdopGrade.OUTSIDE)


async def test_theme_change_redraws_the_legend() -> None:
    app = make_app()
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        legend = screen_of(pilot).query_one("#gdop-legend", Static)
        dark = legend.render()
        app.theme = "textual-light"
        await pilot.pause()
        light = legend.render()
        assert str(dark) == str(light)  # same words and glyphs...
        assert dark.spans != light.spans  # ...in the new theme's colours


def test_bindings_have_ids_and_tooltips() -> None:
    for owner in (SiteScreen, GdopMap):
        for binding in owner.BINDINGS:
            assert not isinstance(binding, tuple)
            assert binding.id and binding.tooltip, (owner.__name__, binding.key)


async def test_calls_before_the_screen_is_first_shown() -> None:
    screen = SiteScreen(DEFAULT_SITE, SITES)
    assert not screen.load_path(BAD)
    lab = load_site(SITES / "lab-5-anchors.yaml")
    screen.set_site(lab, SITES / "lab-5-anchors.yaml")
    app = Harness(lambda: screen)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        assert screen.query_one("#gdop", GdopMap).site is lab
        assert screen.query_one("#anchors", DataTable).row_count == 5
        assert screen.query_one("#load-issues", IssuesPanel).display  # the failed load
