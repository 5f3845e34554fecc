"""The Live screen and its widgets on fixed views (no rover): what they show, which keys
are enabled when, what they post, and that rendering is cheap (coalesced, throttled)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
from textual.app import App
from textual.geometry import Region
from textual.widget import Widget

from rover_tui.host.replay import LogPlayer, read_log
from rover_tui.host.view import AnchorRow, RoverView
from rover_tui.link.rcm import LedFlags
from rover_tui.link.transport import LinkState
from rover_tui.messages import LinkData, PortState
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import RunState
from rover_tui.screens.live import PLOT_INTERVAL_S, TALL_ROWS, LiveScreen
from rover_tui.widgets.banner import StatusBanner, banner_text
from rover_tui.widgets.compass import LARGE, gauge_lines
from rover_tui.widgets.event_log import EventLog, event_line
from rover_tui.widgets.link_health import compact_text, health_text
from rover_tui.widgets.live_text import LiveText
from rover_tui.widgets.range_table import COMPACT_HEADERS, HEADERS, RangeTable, table_text
from rover_tui.widgets.replay_bar import ReplayStatus, replay_text
from rover_tui.widgets.site_plot import SitePlot
from rover_tui.widgets.state_panel import StatePanel, state_text
from tests.host.fake_rover import KEY
from tests.ui.snapshot_apps.live_app import LiveApp
from tests.ui.snapshot_apps.live_data import SCENARIOS, view_in, wire_in
from tests.ui.snapshot_apps.logs_app import make_logs
from tests.ui.test_footer import shown_keys
from tests.ui.test_small_terminal import check_panels_shown


class Host(App[None]):
    """Mounts a LiveScreen and records what it posts."""

    def __init__(self) -> None:
        super().__init__()
        self.posted: list[Any] = []
        self.live = LiveScreen(DEFAULT_SITE)

    def on_mount(self) -> None:
        self.push_screen(self.live)

    def on_live_screen_action_requested(self, m: LiveScreen.ActionRequested) -> None:
        self.posted.append(("action", m.action))

    def on_live_screen_replay_control(self, m: LiveScreen.ReplayControl) -> None:
        self.posted.append(("replay", m.command, m.value))


@pytest.fixture(scope="module")
def views() -> dict[str, RoverView]:
    return {s: view_in(s) for s in SCENARIOS}


@pytest.mark.parametrize("size", [(80, 24), (120, 40), (200, 60)])
async def test_every_scenario_renders_without_errors(views: dict[str, RoverView],
                                                      size: tuple[int, int]) -> None:
    app = Host()
    async with app.run_test(size=size) as pilot:
        for v in views.values():
            app.live.show(v)
            await pilot.pause()
        assert app.live.view is views["idle"]


def test_banner_text_for_each_alarm(views: dict[str, RoverView]) -> None:
    assert banner_text(None).plain == " f12 E-STOP  ○ starting"
    running = banner_text(views["running"]).plain
    assert running.startswith(" f12 E-STOP  ▶ RUNNING  step 3 of 8  plan 0x")
    assert "hb 0.3 s  loss 0.0 %" in running
    assert "⚠ LINK LOST  port lost: read failed" in banner_text(views["link_lost"]).plain
    estop = banner_text(views["estopped"]).plain
    assert estop.startswith(" f12 E-STOP  ■ E-STOPPED")
    assert "\n■ E-STOPPED  latched on the rover" in estop
    assert "✖ ROVER FAULT  FAULT: position lost" in banner_text(views["fault"]).plain


async def test_banner_classes_follow_state_and_alarms(views: dict[str, RoverView]) -> None:
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        banner = app.live.query_one("#banner", StatusBanner)
        app.live.show(views["running"])
        await pilot.pause()
        assert banner.has_class("-state-running") and not banner.has_class("-alarm")
        app.live.show(views["estopped"])
        await pilot.pause()
        assert banner.has_class("-state-estopped") and banner.has_class("-estop")
        assert not banner.has_class("-state-running")
        app.live.show(views["link_lost"])
        await pilot.pause()
        assert banner.has_class("-alarm") and not banner.has_class("-estop")


def test_range_table_text_flags_nlos_by_word_and_colour(views: dict[str, RoverView]) -> None:
    text = table_text(views["running"].anchors)
    lines = text.plain.splitlines()
    assert lines[0].split() == [w for h in HEADERS for w in h.split()]
    assert lines[3].startswith("106!") and "NLOS LOW-SNR" in lines[3] and "rej gate" in lines[3]
    styles = {str(s.style) for s in text.spans if "NLOS" in text.plain[s.start:s.end]}
    assert any("red" in st for st in styles)
    assert "no range reports yet" in table_text(()).plain


def test_compact_range_table_keeps_the_flags_in_80_columns(views: dict[str, RoverView]) -> None:
    text = table_text(views["saturated"].anchors, compact=True)
    lines = text.plain.splitlines()
    assert lines[0].split() == [w for h in COMPACT_HEADERS for w in h.split()]
    assert [line.split()[:4] for line in lines[1:]] == [
        ["101!", "3309", "±25", "LOS"], ["103!", "1323", "±25", "LOS"],
        ["106!", "4180", "±90", "NLOS"]]
    assert "LOS SAT " in lines[1] and "NLOS LOW-SNR" in lines[3] and "rej gate" in lines[3]
    assert max(len(line) for line in lines) <= 78  # 80 columns less the padding
    styles = {text.plain[s.start:s.end]: str(s.style) for s in text.spans}
    assert "yellow" in styles["SAT"] and "red" in styles["NLOS"]
    wide = table_text(views["saturated"].anchors).plain.splitlines()
    assert "LOS SATURATED  LOS SATURATED" in wide[1]  # the full form is unchanged


async def test_after_the_link_is_lost_state_and_telemetry_read_as_last_known(
        views: dict[str, RoverView]) -> None:
    lost = views["link_lost"]
    age = f"{lost.data_age_s:.1f} s ago"
    banner = banner_text(lost).plain.splitlines()
    assert banner[0] == (f" f12 E-STOP  ▶ last known: RUNNING ({age})  step 3 of 8  "
                         f"plan 0x{lost.plan_id:08X}")
    assert banner[1].startswith("⚠ LINK LOST")  # the pulse ("hb 4.6 s") is not shown as live
    panel = state_text(lost, heading=True)
    lines = panel.plain.splitlines()
    assert lines[0] == f"⚠ LAST KNOWN {age} · link lost"
    assert lines[1].startswith("RUNNING  step 3 of 8") and "PWM +42/+40 %" in panel.plain
    body = panel.plain.index(lines[1])
    assert any(s.start <= body and s.end == len(panel.plain) and "dim" in str(s.style)
               for s in panel.spans)  # everything below the note is dimmed
    # Below 24 rows the fix line gives its row to the note; live, it stays.
    short = state_text(lost, heading=True, compact=True).plain.splitlines()
    assert short[0] == lines[0] and len(short) == len(lines) - 1
    assert [x for x in lines if not x.startswith("fix ")] == short
    live = views["running"]
    assert "fix (" in state_text(live, heading=True, compact=True).plain
    assert "last known" not in banner_text(live).plain.lower()
    assert "LAST KNOWN" not in state_text(live).plain and not any(
        "dim" in str(s.style) for s in state_text(live).spans)
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        app.live.show(lost)
        await pilot.pause()
        assert app.live.has_class("-stale")
        shown = app.live.query_one("#state", StatePanel).render_lines(Region(0, 0, 44, 2))
        assert "LAST KNOWN" in shown[1].text  # under the top border
        app.live.show(live)
        await pilot.pause()
        assert not app.live.has_class("-stale")


def _drawn(widget: Widget) -> str:
    """The widget's lines as it draws them (its border and title included)."""
    return "\n".join(strip.text for strip in widget.render_lines(Region(0, 0, *widget.outer_size)))


def _flat(text: str) -> str:
    """``text`` without spaces, line breaks and side borders: a line that wraps in a
    narrow panel is still found whole."""
    return "".join(text.replace("│", " ").split())


PANEL_SIZES = [(80, 24), (120, 40), (80, 32), (100, 28)]


@pytest.mark.parametrize("size", PANEL_SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("scenario", ["link_lost_continue", "link_lost", "running"])
async def test_the_mission_and_link_panels_show_every_line(
        views: dict[str, RoverView], scenario: str, size: tuple[int, int]) -> None:
    """While the link is lost during a running mission, from a rover that told us its
    on_link_lost, the mission panel's note has a second line (what the rover does
    meanwhile): the link panel under it still shows its last line (the rover, the error
    counters), the range table every anchor, at 80x24 too; the event log gives up rows."""
    view = views[scenario]
    app = LiveApp(view)  # the real footer keys
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, LiveScreen)
        check_panels_shown(screen, ("#banner", "#state", "#link", "#ranges"))
        state, link = _drawn(screen.query_one("#state")), _drawn(screen.query_one("#link"))
        for line in view.stale_note.splitlines():
            assert line in state, f"note line {line!r} not shown"
        if scenario == "link_lost_continue":
            assert "rover drives on (on_link_lost: continue)" in state
        text = compact_text(view.link) if size[1] < TALL_ROWS else health_text(view.link)
        for line in text.plain.splitlines():  # (80-109 columns: the errors line wraps)
            assert _flat(line) in _flat(link), f"link line {line!r} not shown"
        ranges = _drawn(screen.query_one("#range-text"))
        assert [r.split()[0] for r in ranges.splitlines()[1:]] == ["101", "103", "106!"]


def _calm(view: RoverView) -> RoverView:
    """``view`` with plain LOS on every anchor: the narrowest LED words."""
    los = int(LedFlags.LOS)
    rows = tuple(dataclasses.replace(a, requester_led=los, responder_led=los)
                 for a in view.anchors)
    return dataclasses.replace(view, revision=view.revision - 1, anchors=rows)


@pytest.mark.parametrize("size", [(80, 24), (60, 20), (120, 40)])
async def test_every_anchor_row_is_on_screen_when_the_led_words_grow(
        views: dict[str, RoverView], size: tuple[int, int]) -> None:
    """The simulated P410 flags LOS and SATURATED on every anchor within 4.9 m: the rows
    grow wider with no more lines, and must neither wrap nor push the last anchor off."""
    app = Host()
    async with app.run_test(size=size) as pilot:
        view = views["saturated"]
        app.live.show(_calm(view))
        await pilot.pause()
        app.live.show(view)
        await pilot.pause()
        await pilot.pause()
        table = app.live.query_one("#ranges", RangeTable)
        body = table.query_one("#range-text", LiveText)
        rows: tuple[AnchorRow, ...] = view.anchors
        assert len(rows) == 3
        assert body.size.height == 1 + len(rows)  # the header on one line, a line per anchor
        assert table.scrollable_content_region.contains_region(
            Region(table.scrollable_content_region.x, body.region.y,
                   1, body.size.height))  # none cut off at the bottom
        shown = [strip.text for strip in body.render_lines(Region(0, 0, *body.outer_size))]
        assert shown[0].split()[0] == "id" and shown[0].rstrip().endswith("status")
        assert [line.split()[0] for line in shown[1:]] == [f"{r.anchor_id}!" for r in rows]
        if size[0] >= 80:
            assert table.max_scroll_x == 0  # every column fits: nothing to scroll to


def test_panels_text(views: dict[str, RoverView]) -> None:
    s = state_text(views["running"], heading=True).plain
    assert "RUNNING  step 3 of 8  plan 0x" in s and "±21.5 mm" in s and "heading 90.00°" in s
    assert "fix (1.012, 0.236) m  40 ms old" in s and "last START: accepted" in s
    assert "no telemetry yet" in state_text(dataclasses.replace(views["idle"],
                                                                telemetry=None)).plain
    h = health_text(views["running"].link).plain
    assert "port OPEN socket://127.0.0.1:54321" in h and "rover 3 · fake-1.0 · protocol 1.0" in h
    assert "loss 0.0 %" in h and "retries 0" in h
    c = compact_text(views["link_lost"].link).plain
    assert c.startswith("hb 4.") and "retries" in c
    assert any("↑" in line for line in gauge_lines(90.0))
    assert all("↑" not in line for line in gauge_lines(None))
    big = gauge_lines(90.0, *LARGE)
    assert len(big) == LARGE[0] and {len(line) for line in big} == {LARGE[1]}
    assert any("↑" in line for line in big)


def test_detail_lines_for_tall_terminals(views: dict[str, RoverView]) -> None:
    s = state_text(views["running"], detail=True).plain
    assert "speed 0.100 m/s" in s and "rover clock" in s and "telemetry 0.1 s old" in s
    assert "speed" not in state_text(views["running"]).plain
    lost = views["link_lost"].link
    h = health_text(lost, detail=True).plain
    assert f"frames rx {lost.frames_received} tx {lost.frames_sent}" in h and "boot " in h
    assert h.splitlines()[-1].startswith("read failed")  # what the transport said
    assert max(len(line) for line in h.splitlines()) <= 42  # one line each in the panel
    opened = health_text(views["running"].link, detail=True).plain
    assert opened.splitlines()[-1].startswith("boot ")  # the detail is the URL: not repeated
    row = views["estopped"].events[-1]
    assert event_line(row).plain.split()[1:3] == ["link", "INFO"]
    bar = replay_text(ReplayStatus("session-x", 30.0, 60.0, 2.0, True, False)).plain
    assert bar.startswith("▶ PLAYING replay session-x  00:30.0 / 01:00.0  ×2")
    assert "another key" in bar


async def test_keys_are_enabled_only_when_the_rover_can_take_them(
        views: dict[str, RoverView]) -> None:
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        live = app.live
        live.show(views["idle"])
        await pilot.pause()
        assert live.check_action("upload", ()) is True
        assert live.check_action("start", ()) is None  # nothing uploaded
        assert live.check_action("resume", ()) is False  # hidden: pause shows
        live.show(views["running"])
        await pilot.pause()
        assert live.check_action("pause", ()) and live.check_action("abort", ())
        assert live.check_action("start", ()) is None and live.check_action("reset", ()) is None
        live.show(views["paused"])
        await pilot.pause()
        assert live.check_action("pause", ()) is False and live.check_action("resume", ())
        live.show(views["estopped"])
        await pilot.pause()
        assert live.check_action("reset", ()) and live.check_action("pause", ()) is None
        for key, action in (("u", "upload"), ("r", "reset")):
            await pilot.press(key)
            await pilot.pause()
            assert app.posted[-1] == ("action", action)
        assert live.check_action("replay_toggle", ()) is False
        n = len(app.posted)
        await pilot.press("space")
        assert len(app.posted) == n  # no replay: the key does nothing


async def test_replay_keys_post_controls_and_operator_keys_are_hidden(tmp_path: Path) -> None:
    log = read_log(make_logs(tmp_path)[0])
    player = LogPlayer(log, KEY)
    player.seek(5.0)
    status = ReplayStatus(log.path.stem, 5.0, log.duration_s, 1.0, False, True)
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        app.live.show(player.view(), status, live=view_in("estopped"))
        await pilot.pause()
        assert app.live.check_action("upload", ()) is False
        assert "E-STOPPED" in str(app.live.query_one("#banner", StatusBanner).render())
        await pilot.press("space", "right", "left", "plus", "minus", "escape")
        await pilot.pause()
        assert app.posted == [("replay", "toggle", 0.0), ("replay", "seek", 5.0),
                              ("replay", "seek", -5.0), ("replay", "speed", 1.0),
                              ("replay", "speed", -1.0), ("replay", "exit", 0.0)]


async def test_seek_keys_beat_the_focused_range_table_and_are_listed(tmp_path: Path) -> None:
    """The range table binds the arrows to scrolling: while replaying, ←/→ seek (and the
    footer lists them) even with the table focused; live, the table keeps them."""
    log = read_log(make_logs(tmp_path)[0])
    player = LogPlayer(log, KEY)
    status = ReplayStatus(log.path.stem, 5.0, log.duration_s, 1.0, False, True)
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        table = app.live.query_one("#ranges")
        app.live.show(view_in("running"))
        table.focus()
        await pilot.pause()
        await pilot.press("right", "left")
        await pilot.pause()
        assert app.posted == []  # live: the arrows are the table's
        app.live.show(player.view(), status, live=view_in("running"))
        table.focus()
        await pilot.pause()
        assert app.focused is table
        await pilot.press("right", "left")
        await pilot.pause()
        assert app.posted == [("replay", "seek", 5.0), ("replay", "seek", -5.0)]
        shown = {k.key for k in shown_keys(app)}
        assert {"left", "right", "space", "escape"} <= shown, shown


async def test_plot_is_redrawn_at_most_twice_a_second_and_only_on_change() -> None:
    w = wire_in("running")
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        plot = app.live.query_one("#track", SitePlot)
        calls: list[float] = []
        original = plot.set_track
        plot.set_track = lambda pts: (calls.append(w.now_s), original(pts))  # type: ignore[method-assign]
        for _ in range(20):  # 2 s at 10 Hz, the rover moving
            w.run(0.1)
            app.live.show(w.host.view(w.now_s))
            await pilot.pause()
        assert 3 <= len(calls) <= 2.0 / PLOT_INTERVAL_S + 1
        w.rover.state = RunState.PAUSED
        w.rover._set(RunState.PAUSED)
        w.run(0.5)
        before = len(calls)
        v = w.host.view(w.now_s)
        for _ in range(10):  # the same view again and again: no redraw
            app.live.show(v)
            await pilot.pause()
        assert len(calls) <= before + 1


async def test_event_log_appends_only_new_rows_and_rewrites_after_a_rewind(
        views: dict[str, RoverView]) -> None:
    app = Host()
    async with app.run_test(size=(120, 40)) as pilot:
        log = app.live.query_one("#events", EventLog)
        app.live.show(views["running"])
        await pilot.pause()
        n = len(log.lines)
        assert n == len(views["running"].events)
        app.live.show(views["running"])
        await pilot.pause()
        assert len(log.lines) == n
        app.live.show(views["idle"])  # another history: rewritten
        await pilot.pause()
        assert len(log.lines) == len(views["idle"].events)


def test_link_data_messages_coalesce_without_losing_bytes() -> None:
    a, b, c = LinkData(b"ab", 1.0), LinkData(b"cd", 2.0), LinkData(b"e", 3.0)
    assert a.can_replace(b) and b.can_replace(c)
    assert c.chunks == [(b"ab", 1.0), (b"cd", 2.0), (b"e", 3.0)] and c.total_bytes == 5
    assert not c.can_replace(PortState(LinkState.OPEN, "x", 4.0))
    assert c.chunks and c.total_bytes == 5
