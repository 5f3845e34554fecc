"""The operator's screens on a small terminal (60x20, below the 80x24 they are laid out
for): the footer keeps every key on two rows (e-stop, run keys, upload, screen keys, quit),
the banner stays one line per alarm, cut with an ellipsis, and no Live-screen panel is cut
off at the bottom. Snapshots of the same: ``test_live_snapshots`` (``-60x20``) and
``test_mission_snapshots.test_small_terminal``."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from textual.app import App, ComposeResult
from textual.screen import Screen
from textual.widget import Widget

from rover_tui.app import RoverApp
from rover_tui.host.view import EventRow, EventSource
from rover_tui.link.hostlink import LogLevel
from rover_tui.screens.live import LiveScreen
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.event_log import EventLog
from rover_tui.widgets.footer import ESTOP_KEY, FooterRow, OperatorFooter, split_rows
from rover_tui.widgets.link_health import column_text
from rover_tui.widgets.state_panel import state_text
from tests.ui.snapshot_apps.live_app import LiveApp
from tests.ui.snapshot_apps.live_data import view_in
from tests.ui.test_app_shell import shell
from tests.ui.test_footer import _press, _settle, check_footer, every_screen, shown_keys

SIZE = (60, 20)
SCREEN_KEYS = {"1", "2", "3", "4"}


def check_two_rows(app: RoverApp, where: str) -> list[str]:
    """The footer is two rows at the bottom, starts with the highlighted e-stop key, and
    shows every key whole; returns the visible keys."""
    width, height = app.size
    footer = app.screen.query_one(OperatorFooter)
    assert footer.region.height == 2 and footer.region.bottom == height, (
        f"{where}: footer at {footer.region}")
    assert len(footer.query(FooterRow)) == 2, where
    keys = shown_keys(app)
    first = keys[0]
    assert first.key == ESTOP_KEY and first.has_class("-estop"), f"{where}: {first.key!r}"
    for key in keys:
        assert footer.region.contains_region(key.region), (
            f"{where}: {key.key!r} {key.description!r} at {key.region} is cut off")
        assert key.region.right <= width
    return [k.key for k in keys]


async def test_every_screen_keeps_all_its_keys_on_two_footer_rows(tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        async for own, kind, keys in every_screen(pilot, app):
            where = f"{kind.__name__} at 60x20"
            shown = set(check_two_rows(app, where))
            missing = ({ESTOP_KEY, "ctrl+q"} | keys | (SCREEN_KEYS - {own})) - shown
            assert not missing, f"{where}: {sorted(missing)} not shown (shown: {shown})"
            assert own not in shown and "ctrl+p" not in shown, where


async def test_the_footer_goes_back_to_one_row_when_the_terminal_grows(
        tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=(120, 40)) as pilot:
        await _press(pilot, "2")
        wide = check_footer(app, "Live at 120")
        assert "ctrl+q" not in wide  # Textual's default, unchanged from 80 columns on
        await pilot.resize_terminal(*SIZE)
        await _settle(pilot)
        assert "ctrl+q" in check_two_rows(app, "Live at 60")
        await pilot.resize_terminal(120, 40)
        await _settle(pilot)
        assert check_footer(app, "Live at 120 again") == wide
        assert not app.screen.query(FooterRow)


def banner_lines(banner: StatusBanner) -> list[str]:
    return [banner.render_line(y).text.rstrip() for y in range(banner.region.height)]


@pytest.mark.parametrize(("scenario", "alarm"), [("running", None),
                                                 ("link_lost", "⚠ LINK LOST")])
async def test_the_banner_keeps_one_line_cut_with_an_ellipsis(
        scenario: str, alarm: str | None) -> None:
    app = LiveApp(view_in(scenario))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.pause()
        banner = app.screen.query_one(StatusBanner)
        lines = banner_lines(banner)
        assert len(lines) == (1 if alarm is None else 2), lines
        assert lines[0].lstrip().startswith("f12 E-STOP") and "RUNNING" in lines[0], lines
        assert lines[0].endswith("…"), lines  # cut, not wrapped onto the next line
        if alarm is not None:
            assert lines[1].lstrip().startswith(alarm) and lines[1].endswith("…"), lines


def fully_shown(widget: Widget) -> bool:
    geometry = widget.screen.find_widget(widget)
    return bool(geometry.region) and geometry.clip.contains_region(geometry.region)


def check_panels_shown(screen: Screen[None], selectors: tuple[str, ...]) -> None:
    """The screen does not scroll and each panel is whole, above the footer."""
    assert screen.max_scroll_y == 0, "the screen scrolls: something does not fit"
    footer_top = screen.query_one(OperatorFooter).region.y
    for selector in selectors:
        panel = screen.query_one(selector)
        assert fully_shown(panel), f"{selector} at {panel.region} is cut off"
        assert panel.region.bottom <= footer_top, selector


@pytest.mark.parametrize("scenario", ["running", "link_lost", "link_lost_continue", "estopped"])
async def test_no_live_panel_is_cut_off(scenario: str) -> None:
    view = view_in(scenario)
    app = LiveApp(view)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, LiveScreen)
        check_panels_shown(screen, ("#state", "#link", "#ranges"))
        lines = {"#state": len(state_text(view, heading=True, compact=True).plain.split("\n")),
                 "#link": len(column_text(view.link).plain.split("\n"))}
        for selector, n in lines.items():  # every line of its text, under its title line
            assert screen.query_one(selector).region.height >= n + 1, selector
        state, link = screen.query_one("#state"), screen.query_one("#link")
        assert state.region.y == link.region.y and link.region.x >= state.region.right


def test_split_rows_keeps_the_order_and_puts_the_rest_on_the_last_row() -> None:
    assert split_rows([11, 9, 8], 60) == [3]
    assert split_rows([30, 32], 60) == [1, 1]
    assert split_rows([30, 32], 60, max_rows=1) == [2]
    assert split_rows([30, 30], 59) == [2]  # the last one's right margin may fall outside
    assert split_rows([30, 40, 10, 40, 40], 60, max_rows=3) == [1, 2, 2]
    assert split_rows([30, 40, 10, 40, 40], 60) == [1, 4]  # the rest overflows (hidden)
    assert split_rows([], 60) == [0]


async def test_a_one_row_event_log_shows_the_start_of_the_newest_event() -> None:
    """At 60x20 with the link lost the log has one row, and the newest event (LINK.LOST)
    wraps into two: its first row is shown (time, source, code), not its tail."""
    app = LiveApp(view_in("link_lost"))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.pause()
        log = app.screen.query_one(EventLog)
        assert log.scrollable_content_region.height == 1
        assert log.max_scroll_y > 0  # there is more above and below
        first = log.render_line(0).text
        assert re.match(r"\d\d:\d\d\.\d link  ERROR    LINK\.LOST ", first), first
        await pilot.resize_terminal(120, 40)  # room for all of it: the end, as before
        await pilot.pause()
        await pilot.pause()
        height = log.scrollable_content_region.height
        assert log.scroll_y == log.max_scroll_y and len(log.lines) > height > 2
        assert "LINK.LOST" in "".join(log.render_line(y).text for y in range(height))


async def test_a_long_event_wraps_under_its_text_not_under_its_time() -> None:
    """A hanging indent: the continuation rows leave the time and source column blank, so a
    row that is the top one in view is never read as an event of its own; the log's own
    count of an event's rows (which keeps the newest event's start in view) matches."""
    class OneLog(App[None]):
        def compose(self) -> ComposeResult:
            yield EventLog()

    long = EventRow(83.25, EventSource.ROVER, LogLevel.WARNING, "NAV.SLOW",
                    "the rover is slower than planned: " + "word " * 30)
    app = OneLog()
    async with app.run_test(size=(60, 12)) as pilot:
        log = app.query_one(EventLog)
        log.show((EventRow(1.0, EventSource.LINK, LogLevel.INFO, "LINK.OK", "heard"), long))
        await pilot.pause()
        await pilot.pause()
        rows = [strip.text.rstrip() for strip in log.lines]
        assert rows[0] == "00:01.0 link  INFO     LINK.OK heard"
        assert rows[1].startswith("01:23.2 rover WARNING  NAV.SLOW the rover is slower")
        assert len(rows) >= 4 and all(re.match(r" {14}\S", r) for r in rows[2:]), rows
        assert log._rows_of(long) == len(rows) - 1
