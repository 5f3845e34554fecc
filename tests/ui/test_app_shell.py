"""The app's wiring without a rover: screens and their keys, the banner on every screen,
the theme, the palette, the e-stop before any rover is heard. The link is ``loop://``
(a port that is open and silent). Replay and export through the app: test_logs_app.py."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from textual.command import CommandPalette

from rover_tui.app import RoverApp
from rover_tui.commands import OperatorCommands, commands_for
from rover_tui.host.connection import Connection
from rover_tui.host.operator import OperatorLink
from rover_tui.host.session import HostSession
from rover_tui.host.view import AlarmKind, EstopStatus
from rover_tui.link.transport import LinkState
from rover_tui.messages import LinkData, PortState
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.file_dialogs import ConfirmDialog
from rover_tui.widgets.upload_status import UploadState, UploadStatusBar
from tests.host.fake_rover import KEY
from tests.ui.snapshot_apps.app_support import make_app, wait_until

SIZE = (120, 40)


def silent(app: RoverApp) -> OperatorLink:
    session = HostSession(KEY, start_s=time.monotonic(), url="loop://")
    return OperatorLink(session, lambda url: Connection(
        url, on_bytes=lambda d, t: app.post_message(LinkData(d, t)),
        on_state=lambda s, det, t: app.post_message(PortState(s, det, t))), url="loop://")


def shell(tmp: Path, **changes: object) -> RoverApp:
    return make_app(tmp, key=KEY, link_factory=silent, **changes)


def banner_text(app: RoverApp) -> str:
    return "\n".join(str(b.render()) for b in app.screen.query(StatusBanner))


async def test_screens_by_key_each_with_the_banner(tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        assert isinstance(app.screen, LiveScreen)
        await wait_until(pilot, lambda: app.view is not None
                         and app.view.link.transport is LinkState.OPEN, "the port")
        for key, kind in (("1", MissionScreen), ("3", SiteScreen), ("4", LogsScreen),
                          ("2", LiveScreen)):
            await pilot.press(key)  # the Mission screen starts in its step list, not the editor
            await pilot.pause()
            assert isinstance(app.screen, kind), key
            assert len(app.screen.query(StatusBanner)) == 1
        await pilot.press("3")
        await pilot.pause(0.25)
        assert "link open" in banner_text(app) and "f12 E-STOP" in banner_text(app)
        await pilot.press("2")
        await wait_until(pilot, lambda: app.view is not None
                         and app.view.alarm(AlarmKind.LINK_LOST) is not None, "NO ROVER", 6.0)
        await wait_until(pilot, lambda: "NO ROVER" in banner_text(app), "the banner")


async def test_estop_before_any_rover_is_latched_and_shown_on_every_screen(
        tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("1")
        mission = app.screen
        assert isinstance(mission, MissionScreen)
        mission.query_one("#yaml").focus()
        await pilot.press("f12")  # while typing in the editor
        await pilot.pause()
        assert app.session.estop_status is EstopStatus.REQUESTED
        await wait_until(pilot, lambda: "E-STOP SENT" in banner_text(app), "the banner")
        assert mission.query_one(StatusBanner).has_class("-estop")
        await pilot.press("tab", "3")
        await wait_until(pilot, lambda: "E-STOP SENT" in banner_text(app), "the Site banner")


async def test_actions_without_a_rover_are_refused_with_a_reason(tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("1")
        await pilot.pause()
        app.operate("upload")
        await pilot.pause()
        bar = app.screen.query_one("#upload-status", UploadStatusBar)
        assert bar.status.state is UploadState.FAILED
        assert "no rover heard yet" in bar.status.reason
        app.operate("abort")  # asks first, even when it will be refused
        await pilot.pause()
        assert isinstance(app.screen, ConfirmDialog)
        await pilot.press("escape")
        await pilot.pause()
        assert isinstance(app.screen, MissionScreen)


async def test_theme_toggle_and_palette_commands(tmp_path: Path) -> None:
    app = shell(tmp_path, theme="light")
    async with app.run_test(size=SIZE) as pilot:
        assert app.theme == "textual-light"
        await pilot.press("ctrl+t")
        assert app.theme == "textual-dark"
        names = [name for name, _, _ in commands_for(app)]
        assert names[0].startswith("E-STOP") and "Abort mission" in names
        assert "Show Logs screen" in names and "Toggle light/dark theme" in names
        await pilot.press("ctrl+p")
        await pilot.pause()
        assert isinstance(app.screen, CommandPalette)
        await pilot.press(*"show site")
        await pilot.pause(0.3)
        await pilot.press("enter")
        await wait_until(pilot, lambda: isinstance(app.screen, SiteScreen), "the Site screen")
        provider = OperatorCommands(app.screen)
        hits = [hit async for hit in provider.search("estop")]
        assert hits and "E-STOP" in str(hits[0].match_display)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
async def test_mission_from_the_settings_is_the_one_live_uploads(
        tmp_path: Path, size: tuple[int, int]) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        assert app.mission is not None and app.mission.name == "square-1m"
        assert app.first_live_frame_s is None  # no telemetry: no live frame yet
