"""The Logs screen: past session logs; replay one on the Live screen, export its track.

Mounting (for the app)::

    screen = LogsScreen(logs_dir)
    # messages it posts (they bubble to the app, which holds the key and the player):
    #   LogsScreen.ReplayRequested(path)   replay this log on the Live screen
    #   LogsScreen.ExportRequested(path)   write its trajectory as CSV next to it
    screen.refresh_logs()                  # re-read the folder (also on every show)

The list is newest first: name, start time, duration, size and the link URL. Files in the
folder that are not readable logs are listed below the table with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.message import Message
from textual.widgets import DataTable, Static

from rover_tui.host.replay import LogInfo, list_logs
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.footer import EstopFirst, OperatorFooter

__all__ = ["LogsScreen"]


def _duration(t_s: float) -> str:
    m, s = divmod(t_s, 60.0)
    return f"{int(m)}:{s:04.1f}"


def _size(n: int) -> str:
    return f"{n / 1024:.1f} KiB" if n >= 1024 else f"{n} B"


class LogsScreen(EstopFirst[None]):
    """See the module docstring."""

    CSS_PATH = "logs.tcss"
    AUTO_FOCUS = "#logs"

    BINDINGS: ClassVar[list[BindingType]] = [
        # priority: the table's own (hidden) enter binding would hide it from the footer
        Binding("enter", "replay", "Replay", id="logs.replay", priority=True,
                tooltip="Replay the selected log on the Live screen."),
        Binding("x", "export", "Export CSV", id="logs.export",
                tooltip="Write the selected log's trajectory as CSV next to the log."),
        Binding("r", "refresh", "Refresh", id="logs.refresh",
                tooltip="Read the logs folder again."),
    ]

    @dataclass
    class ReplayRequested(Message):
        path: Path

    @dataclass
    class ExportRequested(Message):
        path: Path

    def __init__(self, logs_dir: Path, *, name: str | None = None, id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(name=name, id=id, classes=classes)
        self._dir = logs_dir
        self._infos: list[LogInfo] = []

    def compose(self) -> ComposeResult:
        yield StatusBanner(id="banner")
        yield Static(id="logs-title")
        yield DataTable(id="logs", cursor_type="row", zebra_stripes=True)
        yield Static(id="logs-problems")
        yield OperatorFooter()

    def on_mount(self) -> None:
        table = self.query_one("#logs", DataTable)
        for key, label in (("name", "log"), ("started", "started (UTC)"),
                           ("duration", "duration"), ("size", "size"), ("url", "link")):
            table.add_column(label, key=key)
        self.refresh_logs()

    def on_screen_resume(self) -> None:
        self.refresh_logs()

    @property
    def logs(self) -> list[LogInfo]:
        return list(self._infos)

    def refresh_logs(self) -> None:
        infos, problems = list_logs(self._dir)
        self._infos = infos
        table = self.query_one("#logs", DataTable)
        selected = table.cursor_row
        table.clear()
        for info in infos:
            table.add_row(info.name, info.started_utc.replace("T", " "),
                          _duration(info.duration_s), _size(info.size_bytes), info.url,
                          key=str(info.path))
        if infos:
            table.move_cursor(row=min(max(selected, 0), len(infos) - 1))
        count = f"{len(infos)} session log{'s' if len(infos) != 1 else ''}"
        title = Text(f"{count} in {self._dir}", style="bold")
        if infos:
            title.append("   enter: replay on the Live screen · x: export the track as CSV")
        else:
            title.append("  - every session is recorded here; run one and come back")
        self.query_one("#logs-title", Static).update(title)
        self.query_one("#logs-problems", Static).update(
            Text("\n".join(f"✖ {p}" for p in problems), style="red"))

    def _selected(self) -> Path | None:
        if not self._infos:
            self.notify("No session log to use yet.", severity="warning")
            return None
        row = self.query_one("#logs", DataTable).cursor_row
        return self._infos[min(max(row, 0), len(self._infos) - 1)].path

    def action_replay(self) -> None:
        path = self._selected()
        if path is not None:
            self.post_message(self.ReplayRequested(path))

    def action_export(self) -> None:
        path = self._selected()
        if path is not None:
            self.post_message(self.ExportRequested(path))

    def action_refresh(self) -> None:
        self.refresh_logs()

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        self.action_replay()
