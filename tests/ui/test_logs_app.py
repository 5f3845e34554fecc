"""Replay and export through the whole app (a silent loop:// link, logs made by the
scripted rover)."""

from __future__ import annotations

from pathlib import Path

from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from tests.ui.snapshot_apps.app_support import wait_until
from tests.ui.snapshot_apps.logs_app import make_logs
from tests.ui.test_app_shell import SIZE, shell


async def test_replay_and_export_from_the_logs_screen(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    make_logs(logs)
    (logs / "broken.jsonl").write_text("nope\n")
    app = shell(tmp_path, record=False)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("4")
        screen = app.screen
        assert isinstance(screen, LogsScreen)
        assert [i.name for i in screen.logs] == ["session-20261215-140240",
                                                 "session-20261214-093005"]
        await pilot.press("down", "x")
        csv = logs / "session-20261214-093005.csv"
        await wait_until(pilot, csv.exists, "the export")
        await pilot.press("enter")
        await wait_until(pilot, lambda: isinstance(app.screen, LiveScreen)
                         and app.screen.replay is not None, "the replay")
        live = app.screen
        assert isinstance(live, LiveScreen) and app.player is not None
        assert app.player.log.path.name == "session-20261214-093005.jsonl"
        await wait_until(pilot, lambda: live.view is not None and live.view.telemetry
                         is not None, "replayed telemetry")
        assert live.view is not None and live.view.read_only
        await pilot.press("plus")
        assert app.player.speed == 2.0
        await pilot.press("escape")  # a message to the app, then a redraw: wait for both
        await wait_until(pilot, lambda: app.player is None and live.replay is None,
                         "back to live")
        app.replay(logs / "broken.jsonl")  # a damaged file: a notification, no replay
        await pilot.pause()
        assert app.player is None


