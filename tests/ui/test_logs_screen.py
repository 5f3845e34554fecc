"""The Logs screen: the list of session logs, what it posts, and its snapshot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from textual.app import App
from textual.widgets import DataTable, Static

from rover_tui.screens.logs import LogsScreen
from tests.ui.snapshot_apps.logs_app import LogsApp, make_logs


class Host(App[None]):
    def __init__(self, folder: Path) -> None:
        super().__init__()
        self.screen_ = LogsScreen(folder)
        self.posted: list[Any] = []

    def on_mount(self) -> None:
        self.push_screen(self.screen_)

    def on_logs_screen_replay_requested(self, m: LogsScreen.ReplayRequested) -> None:
        self.posted.append(("replay", m.path.name))

    def on_logs_screen_export_requested(self, m: LogsScreen.ExportRequested) -> None:
        self.posted.append(("export", m.path.name))


async def test_lists_newest_first_and_posts_replay_and_export(tmp_path: Path) -> None:
    make_logs(tmp_path)
    app = Host(tmp_path)
    async with app.run_test(size=(120, 30)) as pilot:
        screen = app.screen_
        assert [i.name for i in screen.logs] == ["session-20261215-140240",
                                                 "session-20261214-093005"]
        table = screen.query_one("#logs", DataTable)
        assert table.row_count == 2
        assert table.get_row_at(0)[2] == "0:14.4"  # duration
        await pilot.press("x")
        await pilot.press("down", "enter")
        await pilot.pause()
        assert app.posted == [("export", "session-20261215-140240.jsonl"),
                              ("replay", "session-20261214-093005.jsonl")]
        (tmp_path / "session-20261216-000000.jsonl").write_text(
            (tmp_path / "session-20261214-093005.jsonl").read_text())
        await pilot.press("r")
        await pilot.pause()
        assert len(screen.logs) == 3 and screen.logs[0].name == "session-20261216-000000"
        assert table.cursor_row == 1  # the selection stays where it was


async def test_an_empty_folder_says_what_will_appear_there(tmp_path: Path) -> None:
    app = Host(tmp_path / "none-yet")
    async with app.run_test(size=(100, 20)) as pilot:
        title = str(app.screen_.query_one("#logs-title", Static).render())
        assert "0 session logs" in title and "every session is recorded here" in title
        await pilot.press("x", "enter")
        await pilot.pause()
        assert app.posted == []


def test_logs_screen_snapshot(snap_compare, tmp_path: Path,  # type: ignore[no-untyped-def]
                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    make_logs(Path("logs"))
    (Path("logs") / "broken.jsonl").write_text("this is not a log\n")
    assert snap_compare(LogsApp(Path("logs")), terminal_size=(120, 40))
