"""The operator's flows, end to end: the real app, the real link code, the real simulated
rover (``rover-runner --sim`` as a subprocess). Slow-ish (a few seconds each): the rover
runs in (accelerated) real time."""

from __future__ import annotations

from pathlib import Path

import pytest

from rover_tui.app import RoverApp
from rover_tui.host.view import AlarmKind, EstopStatus, UploadPhase
from rover_tui.nav.types import RunState
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import MissionScreen
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.file_dialogs import ConfirmDialog
from rover_tui.widgets.upload_status import UploadState, UploadStatusBar
from tests.host.fake_rover import WRONG_KEY, tamper_chunks
from tests.ui.snapshot_apps.app_support import PortControl, make_app, wait_until

pytestmark = pytest.mark.slow
SIZE = (120, 40)


def state(app: RoverApp) -> RunState | None:
    return app.view.state if app.view is not None else None


def banner_text(app: RoverApp) -> str:
    return "\n".join(str(b.render()) for b in app.screen.query(StatusBanner))


async def connected(pilot, app: RoverApp) -> None:  # type: ignore[no-untyped-def]
    await wait_until(pilot, lambda: app.view is not None and app.view.link.ready
                     and app.view.telemetry is not None, "the simulated rover")


async def answer(pilot, app: RoverApp, yes: bool) -> None:  # type: ignore[no-untyped-def]
    await wait_until(pilot, lambda: isinstance(app.screen, ConfirmDialog), "the confirmation")
    await pilot.click("#yes" if yes else "#no")
    await pilot.pause()


async def test_plan_fix_upload_start_pause_abort_estop_reset(tmp_path: Path) -> None:
    app = make_app(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        assert isinstance(app.screen, LiveScreen)
        await connected(pilot, app)
        assert state(app) is RunState.IDLE
        await pilot.press("1")
        mission = app.screen
        assert isinstance(mission, MissionScreen)
        assert mission.query(StatusBanner), "the app banner is on the Mission screen too"
        # A validation error (a 90000 degree turn) blocks the upload ...
        good = (tmp_path / "missions" / "square-1m.yaml").read_text()
        mission.set_yaml(good.rstrip("\n") + "000\n")
        await wait_until(pilot, lambda: mission.current_mission is None, "the issue")
        await pilot.press("f5")
        await pilot.pause(0.3)
        assert app.session.upload_view.phase is UploadPhase.NONE
        # ... until it is fixed by typing in the editor.
        editor = mission.query_one("#yaml")
        editor.focus()
        editor.move_cursor(editor.document.end)  # type: ignore[attr-defined]
        await pilot.press("backspace", "backspace", "backspace", "backspace")
        await pilot.press("enter")
        await wait_until(pilot, lambda: mission.current_mission is not None, "a valid mission")
        await pilot.press("f5")
        await wait_until(pilot, lambda: app.session.upload_view.phase is UploadPhase.ACCEPTED,
                         "the upload to be accepted")
        bar = mission.query_one("#upload-status", UploadStatusBar)
        await wait_until(pilot, lambda: bar.status.state is UploadState.ACCEPTED,
                         "the Mission screen to show the verdict")
        await pilot.press("tab")  # out of the editor: digits there are text, not screens
        await pilot.press("2")
        assert isinstance(app.screen, LiveScreen)
        await wait_until(pilot, lambda: state(app) is RunState.LOADED, "LOADED")
        await pilot.press("s")
        await wait_until(pilot, lambda: state(app) is RunState.RUNNING, "RUNNING")
        await pilot.press("p")
        await wait_until(pilot, lambda: state(app) is RunState.PAUSED, "PAUSED")
        await wait_until(pilot, lambda: "PAUSED" in banner_text(app), "the banner")
        await pilot.press("p")
        await wait_until(pilot, lambda: state(app) is RunState.RUNNING, "RUNNING again")
        await pilot.press("a")
        await answer(pilot, app, yes=False)
        assert state(app) is RunState.RUNNING
        await pilot.press("a")
        await answer(pilot, app, yes=True)
        await wait_until(pilot, lambda: state(app) is RunState.ABORTED, "ABORTED")
        # The e-stop works while typing in the YAML editor.
        await pilot.press("1")
        editor.focus()
        await pilot.press("f12")
        await wait_until(pilot, lambda: state(app) is RunState.ESTOPPED, "ESTOPPED")
        assert app.session.estop_status is EstopStatus.ACKED
        assert editor.has_focus
        await wait_until(pilot, lambda: "E-STOPPED" in banner_text(app), "the e-stop banner")
        assert app.screen.query_one(StatusBanner).has_class("-estop")
        await pilot.press("tab", "2")
        assert isinstance(app.screen, LiveScreen)
        await pilot.press("r")
        await answer(pilot, app, yes=True)
        await wait_until(pilot, lambda: state(app) not in (RunState.ESTOPPED, None),
                         "the reset")
        assert app.view is not None and app.view.alarm(AlarmKind.ESTOP) is None


async def test_autostart_runs_the_mission_to_completion_and_the_log_replays(
        tmp_path: Path) -> None:
    app = make_app(tmp_path, autostart=True, sim_args=("--speed", "5"))
    async with app.run_test(size=SIZE) as pilot:
        await wait_until(pilot, lambda: state(app) is RunState.RUNNING, "autostart", 25.0)
        await wait_until(pilot, lambda: state(app) is RunState.COMPLETED, "completion", 30.0)
        assert app.autostart is not None and app.autostart.text == "started"
        t = app.view.telemetry  # type: ignore[union-attr]
        assert t is not None and t.step_text == "step 8 of 8"
        assert len(app.view.track_m) > 50  # type: ignore[union-attr]
        await pilot.press("4")
        logs = app.screen
        assert isinstance(logs, LogsScreen) and len(logs.logs) == 1
        await pilot.press("x")
        csv = logs.logs[0].path.with_suffix(".csv")
        await wait_until(pilot, csv.exists, "the CSV export")
        assert csv.read_text().splitlines()[0].startswith("t_s,rover_time_ms,x_m,y_m")
        await pilot.press("enter")
        await wait_until(pilot, lambda: isinstance(app.screen, LiveScreen)
                         and app.player is not None, "the replay")
        live = app.screen
        assert isinstance(live, LiveScreen)
        await wait_until(pilot, lambda: live.replay is not None, "the replay bar")
        await pilot.press("space")
        assert app.player is not None and not app.player.playing
        await pilot.press("right")
        await wait_until(pilot, lambda: app.player.position_s >= 5.0, "the seek")  # type: ignore[union-attr]
        assert live.view is not None and live.view.read_only
        await pilot.press("escape")
        await wait_until(pilot, lambda: live.replay is None, "back to live")


async def test_wrong_key_is_shown_and_nothing_can_be_sent(tmp_path: Path) -> None:
    app = make_app(tmp_path, key=WRONG_KEY)
    async with app.run_test(size=SIZE) as pilot:
        await wait_until(pilot, lambda: app.view is not None
                         and app.view.alarm(AlarmKind.AUTH) is not None, "the auth alarm")
        assert "AUTHENTICATION FAILING" in banner_text(app)
        assert not app.view.link.ready  # type: ignore[union-attr]
        live = app.screen
        assert isinstance(live, LiveScreen)
        assert live.check_action("upload", ()) is None  # shown, disabled
        app.operate("upload")  # from the palette: refused with a sentence
        await pilot.pause()
        assert app.session.upload_view.phase is UploadPhase.NONE


async def test_a_tampered_upload_is_refused_by_the_rover_and_shown(tmp_path: Path) -> None:
    control = PortControl(tamper=tamper_chunks)
    app = make_app(tmp_path, link_factory=control.link_factory)
    async with app.run_test(size=SIZE) as pilot:
        await connected(pilot, app)
        await pilot.press("u")
        await wait_until(pilot, lambda: app.session.upload_view.phase is UploadPhase.FAILED,
                         "the upload to fail", 20.0)
        assert app.session.upload_view.reason.startswith("TIMEOUT")
        assert app.view is not None and app.view.link.rover_auth_failures > 0
        await wait_until(pilot, lambda: "ROVER REFUSED FRAMES" in banner_text(app),
                         "the banner")
        assert state(app) is RunState.IDLE  # the rover never took the plan


async def test_link_loss_is_shown_at_once_and_recovers(tmp_path: Path) -> None:
    control = PortControl()
    app = make_app(tmp_path, link_factory=control.link_factory)
    async with app.run_test(size=SIZE) as pilot:
        await connected(pilot, app)
        control.cut = True
        await wait_until(pilot, lambda: app.view is not None
                         and app.view.alarm(AlarmKind.LINK_LOST) is not None, "the alarm", 3.0)
        await wait_until(pilot, lambda: "LINK LOST" in banner_text(app), "the banner", 1.0)
        assert app.screen.query_one(StatusBanner).has_class("-alarm")
        control.cut = False
        await wait_until(pilot, lambda: app.view is not None and app.view.link.link_ok
                         and app.view.alarm(AlarmKind.LINK_LOST) is None, "recovery", 10.0)
        assert control.opens >= 2
        codes = [e.code for e in app.view.events]  # type: ignore[union-attr]
        assert "PORT.LOST" in codes and codes.count("PORT.OPEN") >= 2


async def test_the_simulated_rover_tells_the_app_its_on_link_lost(tmp_path: Path) -> None:
    """The real runner answers safety.link_lost_pause (sim config: continue, the default)."""
    app = make_app(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await connected(pilot, app)
        await wait_until(pilot, lambda: app.view is not None
                         and app.view.on_link_lost == "continue", "the rover's answer", 3.0)
        view = app.view
        assert view is not None and view.last_command is None  # not the operator's request
        assert [e.text for e in view.events if e.code == "ON_LINK_LOST"] == [
            "on link loss the rover continues its mission (safety.on_link_lost: continue)"]
        assert "is continue" in view.quit_warning
