"""The event log: rover log lines, operator actions and link changes, newest last.

Rows are appended incrementally (only rows not shown yet are written), so a 10 Hz update
costs nothing when nothing happened; if the history no longer continues what is shown (a
replay seeked backwards, a new session), the log is rewritten. Each row shows the session
time, who (``rover``/``you``/``link``), the level as a word and its code and text, and
warnings and errors are coloured. A long event wraps under its level, not under its time
(a hanging indent), so the time column stays clean and a continuation row is never read
as an event of its own, even when it is the top row in view. The newest event stays in
view: whole when it fits, else its first rows (its time, code and first words), never
only the tail of its last wrapped row (a small terminal leaves the log one or two rows).
"""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.events import Resize
from textual.widgets import RichLog

from rover_tui.host.view import EventRow, EventSource
from rover_tui.link.hostlink import LogLevel

__all__ = ["EventLog", "event_line"]

_WHO = {EventSource.ROVER: "rover", EventSource.OPERATOR: "you", EventSource.LINK: "link"}
_LEVEL_STYLE = {LogLevel.WARNING: "yellow", LogLevel.ERROR: "bold red",
                LogLevel.CRITICAL: "bold white on red"}


def _cells(row: EventRow) -> tuple[Text, Text]:
    """(time and who, the rest): the two columns of an event."""
    m, s = divmod(row.t_s, 60.0)
    when = Text(f"{int(m):02d}:{s:04.1f} ", style="dim")
    when.append(f"{_WHO[row.source]:5} ")
    level = row.level.name
    rest = Text(f"{level:<8} ", style=_LEVEL_STYLE.get(row.level, ""))
    rest.append(f"{row.code} ", style="bold")
    rest.append(row.text, style=_LEVEL_STYLE.get(row.level, ""))
    return when, rest


def event_line(row: EventRow) -> Text:
    """The event as one line of text (what ``EventLog`` shows, before wrapping)."""
    when, rest = _cells(row)
    return Text.assemble(when, rest)


def _event_grid(row: EventRow) -> tuple[Table, int]:
    """The event as ``EventLog`` writes it: its time and who in a column of their own, the
    rest wrapped beside them; and its width on one line."""
    when, rest = _cells(row)
    grid = Table.grid()
    grid.add_column(width=when.cell_len, no_wrap=True)
    grid.add_column()
    grid.add_row(when, rest)
    return grid, when.cell_len + rest.cell_len


class EventLog(RichLog):
    """See the module docstring; ``show(rows)`` sets it."""

    DEFAULT_CSS = """
    EventLog {
        height: 1fr;
        min-height: 3;
        overflow-x: hidden;
    }
    """

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes, max_lines=500, wrap=True, markup=False,
                         highlight=False, min_width=40, auto_scroll=True)
        self._last: EventRow | None = None
        self._first: EventRow | None = None
        self._newest_rows: int | None = None  # the rows the newest event was wrapped into

    def on_resize(self, event: Resize) -> None:
        # The newest row stays in view when the log gets fewer rows (a small terminal),
        # as it does on every write. Textual calls RichLog's handler too (each class's
        # in turn): it writes what was deferred, so scroll once that is laid out.
        if self.auto_scroll:
            self.call_after_refresh(self._follow)

    def show(self, rows: tuple[EventRow, ...]) -> None:
        if not rows:
            if self._last is not None:
                self.clear()
                self._last = self._first = None
            return
        if rows[-1] is self._last:
            return
        start = 0
        if self._last is not None:
            for i in range(len(rows) - 1, -1, -1):
                if rows[i] is self._last:
                    start = i + 1
                    break
            else:
                self.clear()
        for row in rows[start:]:
            self.write(_event_grid(row)[0], scroll_end=False)
        self._last = rows[-1]
        self._first = rows[0]
        self._newest_rows = None  # measured once laid out, at the width it was written at
        self.call_after_refresh(self._follow)

    def _rows_of(self, row: EventRow) -> int:
        """The rows ``write`` wrapped ``row`` into at the present width (its own rule:
        the text's width, at most the content's, at least ``min_width``)."""
        grid, cells = _event_grid(row)
        width = max(min(cells, self.scrollable_content_region.width), self.min_width)
        console = self.app.console
        return len(console.render_lines(grid, console.options.update_width(width), pad=False))

    def _follow(self) -> None:
        """Scroll to the end, or to the newest event's first row when it is taller than
        the log."""
        if self._last is None:
            return
        if self._newest_rows is None:
            self._newest_rows = self._rows_of(self._last)
        rows = self._newest_rows
        if rows > self.scrollable_content_region.height:
            self.scroll_to(y=max(0, len(self.lines) - rows), animate=False)
        else:
            self.scroll_end(animate=False)
