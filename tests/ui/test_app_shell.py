"""The app's wiring without a rover: screens and their keys, the banner on every screen,
the theme, the palette, the e-stop before any rover is heard. The link is ``loop://``
(a port that is open and silent). Replay and export through the app: test_logs_app.py."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from textual.command import CommandPalette
from textual.pilot import Pilot
from textual.widgets import Label

from rover_tui.app import RoverApp
from rover_tui.commands import OperatorCommands, commands_for
from rover_tui.host.connection import Connection
from rover_tui.host.operator import OperatorLink
from rover_tui.host.session import HostSession
from rover_tui.host.view import AlarmKind, EstopStatus, LinkLostAction, RoverView
from rover_tui.link.transport import LinkState
from rover_tui.messages import LinkData, PortState
from rover_tui.nav.mission import Mission
from rover_tui.nav.types import RunState
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.file_dialogs import ConfirmDialog
from rover_tui.widgets.upload_status import UploadState, UploadStatus, UploadStatusBar
from rover_tui.widgets.yaml_editor import YamlEditor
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


# ---------------------------------------------------------------------------- upload gate

class RecordingSession(HostSession):
    """A silent session that records what each operator action was asked to send."""

    def __init__(self) -> None:
        super().__init__(KEY, start_s=time.monotonic(), url="loop://")
        self.performed: list[tuple[str, Mission | None]] = []

    def perform(self, action: str, now_s: float, *, mission: Mission | None = None) -> None:
        self.performed.append((action, mission))
        super().perform(action, now_s, mission=mission)  # refused: no rover really heard


class ScriptedLink(OperatorLink):
    """A silent link whose view says a rover is heard (the Live keys are enabled) and
    reports ``state`` (and the rover's ``on_link_lost``): the view is what the screens and
    the app decide on."""

    state: RunState | None = RunState.IDLE
    on_link_lost: LinkLostAction | None = None

    def view(self, now_s: float) -> RoverView:
        view = super().view(now_s)
        return dataclasses.replace(view, state=self.state, on_link_lost=self.on_link_lost,
                                   link=dataclasses.replace(view.link, ready=True))


def scripted(state: RunState | None = RunState.IDLE,
             on_link_lost: LinkLostAction | None = None) -> Callable[[RoverApp], OperatorLink]:
    def factory(app: RoverApp) -> OperatorLink:
        link = ScriptedLink(RecordingSession(), lambda url: Connection(
            url, on_bytes=lambda d, t: app.post_message(LinkData(d, t)),
            on_state=lambda s, det, t: app.post_message(PortState(s, det, t))), url="loop://")
        link.state = state
        link.on_link_lost = on_link_lost
        return link
    return factory


def performed(app: RoverApp) -> list[tuple[str, str | None]]:
    session = app.session
    assert isinstance(session, RecordingSession)
    return [(action, m.name if m is not None else None) for action, m in session.performed]


BAD_FIELD = ("name: badf\nsteps:\n  - forward: 100\n  - turn: 90\n  - forwrd: 50\n"
             "  - forward: -20\n")


async def _editor_with_issues(pilot: Pilot[None], app: RoverApp) -> MissionScreen:
    """The Mission screen, its editor holding ``BAD_FIELD`` (two issues, checked)."""
    await pilot.press("1")
    mission = app.screen
    assert isinstance(mission, MissionScreen)
    mission.set_yaml(BAD_FIELD)
    await wait_until(pilot, lambda: mission.current_mission is None, "the issues")
    return mission


async def test_live_upload_refuses_the_editors_invalid_mission(tmp_path: Path) -> None:
    """QA: square-1m loaded, then a file with errors in the editor: Live's u (and the
    palette) sent the old square-1m. Now every upload key refuses, with f5's reason."""
    app = make_app(tmp_path, key=KEY, link_factory=scripted())
    async with app.run_test(size=SIZE) as pilot:
        mission = await _editor_with_issues(pilot, app)
        await pilot.press("f5")
        await pilot.pause()
        f5_reason = mission.upload_status.reason
        assert f5_reason.startswith("the mission has 2 issues: ")
        await pilot.press("2")
        await wait_until(pilot, lambda: isinstance(app.screen, LiveScreen), "the Live screen")
        await pilot.pause(0.2)  # a rendered view enables the keys
        for press in (lambda: pilot.press("u"), lambda: pilot.press("ctrl+p", *"upload",
                                                                      "enter")):
            app.clear_notifications()
            await press()
            await wait_until(pilot, lambda: len(app._notifications) > 0, "the refusal")
            assert performed(app) == [], "nothing is sent for an editor with issues"
            assert [n.message for n in app._notifications] == [f"upload: {f5_reason}"]
        assert app.mission is None
        assert mission.upload_status == UploadStatus.failed(f"upload: {f5_reason}")


async def test_an_error_typed_just_before_leaving_the_editor_blocks_live_upload(
        tmp_path: Path) -> None:
    """Leaving the Mission screen validates at once: no typing pause in which Live's u
    would still send the mission the editor had before."""
    app = make_app(tmp_path, key=KEY, link_factory=scripted())
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("1")
        mission = app.screen
        assert isinstance(mission, MissionScreen)
        await pilot.pause(0.2)
        mission._validate_delay_s = 60.0  # the typing pause now outlasts the test
        editor = mission.query_one("#yaml", YamlEditor)
        editor.focus()
        editor.move_cursor((0, 0))
        await pilot.press("-", "tab", "2")  # a stray "-": the document is a list now
        await pilot.pause(0.2)
        assert mission.current_mission is None, "validated on leaving, not after the pause"
        await pilot.press("u")
        await pilot.pause()
        assert performed(app) == []
        assert any("upload: the mission has" in n.message for n in app._notifications)


async def test_live_upload_sends_the_editors_valid_mission(tmp_path: Path) -> None:
    app = make_app(tmp_path, key=KEY, link_factory=scripted())
    async with app.run_test(size=SIZE) as pilot:
        mission = await _editor_with_issues(pilot, app)
        mission.set_yaml(BAD_FIELD.replace("forwrd", "forward").replace("-20", "20"))
        await wait_until(pilot, lambda: mission.current_mission is not None, "a fix")
        await pilot.press("2")
        await pilot.pause(0.2)
        await pilot.press("u")
        await wait_until(pilot, lambda: performed(app) != [], "the upload")
        assert performed(app) == [("upload", "badf")]


# ---------------------------------------------------------------------------- quitting

async def _quit_dialog(app: RoverApp, pilot: Pilot[None]) -> tuple[ConfirmDialog, str]:
    """ctrl+q: the confirmation that must come up (the app still running), and its text."""
    await pilot.pause()
    await pilot.press("ctrl+q")
    await pilot.pause()
    dialog = app.screen
    assert isinstance(dialog, ConfirmDialog) and app.is_running
    return dialog, " ".join(" ".join(str(label.render()).split())
                            for label in dialog.query(Label))


@pytest.mark.parametrize("state", [RunState.RUNNING, RunState.PAUSED])
async def test_quit_while_a_mission_is_under_way_asks_first(tmp_path: Path,
                                                          state: RunState) -> None:
    app = make_app(tmp_path, key=KEY, link_factory=scripted(state))
    async with app.run_test(size=SIZE) as pilot:
        dialog, text = await _quit_dialog(app, pilot)
        assert "mission is running" in text and "safety.on_link_lost" in text
        assert "continue" in text and "pause" in text
        assert app.focused is dialog.query_one("#no"), "the safe answer has the focus"
        depth = len(app.screen_stack)
        await pilot.press("ctrl+q")  # a second ctrl+q is no answer: still one dialog
        await pilot.pause()
        assert app.screen is dialog and len(app.screen_stack) == depth
        await pilot.press("enter")  # the focused button: stay
        await pilot.pause()
        assert isinstance(app.screen, LiveScreen) and app.is_running
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmDialog)
        await pilot.click("#yes")
        await pilot.pause()
        assert not app.is_running


@pytest.mark.parametrize(("on_link_lost", "says", "not_said"), [
    ("continue", "its safety.on_link_lost is continue, so a running mission keeps driving",
     "or pause"),
    ("pause", "its safety.on_link_lost is pause, so it then pauses a running mission",
     "continue"),
])
async def test_quit_dialog_names_what_the_rover_does_when_it_told_us(
        tmp_path: Path, on_link_lost: LinkLostAction, says: str, not_said: str) -> None:
    app = make_app(tmp_path, key=KEY, link_factory=scripted(RunState.RUNNING, on_link_lost))
    async with app.run_test(size=SIZE) as pilot:
        _, text = await _quit_dialog(app, pilot)
        assert "mission is running" in text and says in text and not_said not in text
        await pilot.press("enter")  # the focused button: stay
        await pilot.pause()
        assert isinstance(app.screen, LiveScreen) and app.is_running


@pytest.mark.parametrize("state", [None, RunState.IDLE, RunState.LOADED, RunState.COMPLETED,
                                   RunState.ESTOPPED])
async def test_quit_without_a_mission_under_way_is_immediate(tmp_path: Path,
                                                            state: RunState | None) -> None:
    app = make_app(tmp_path, key=KEY, link_factory=scripted(state))
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert not app.is_running


@pytest.mark.parametrize(("command", "action"), [
    ("On link loss: pause", "link_lost_pause"),
    ("On link loss: continue", "link_lost_continue"),
])
async def test_palette_sets_what_the_rover_does_on_link_loss(
        tmp_path: Path, command: str, action: str) -> None:
    app = make_app(tmp_path, key=KEY, link_factory=scripted())
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*command.lower())
        await pilot.pause(0.3)
        await pilot.press("enter")
        await wait_until(pilot, lambda: performed(app) != [], "the parameter write")
        assert performed(app) == [(action, "square-1m")]
