"""The range table: one row per anchor, its P410 report and the filter's view of it.

Columns: anchor id; PRM, CRE and FRE in mm with their 1-σ error estimates; the requester
and responder LED flags in words; the filter's accept/reject verdict, innovation and
predicted range; the update rate and the age of the report; the range status in words.
NLOS, saturation and low SNR are highlighted by colour *and* by an upper-case word (and
a ``!`` after the id), so they read in a monochrome terminal too. The most important
columns come first; a terminal too narrow for all of them scrolls the rest sideways.

``compact`` (the Live screen below ``WIDE_COLS``) keeps every anchor row on an 80-column
terminal: one LED column for both sides ("LOS SAT": "SAT" for saturated), then the
verdict, innovation, prediction, rate, age and status; CRE and FRE are left out (the
filter uses PRM), so nothing important has to be scrolled to.

It is drawn as one block of text rather than a ``DataTable``: at 10 Hz a DataTable
re-renders every cell of every row whenever an age changes, which cost more than the
rest of the Live screen together; one ``Text`` costs one render. ``table_text`` is pure,
for the tests. Data in with ``show(rows)``.
"""

from __future__ import annotations

from collections.abc import Sequence

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import HorizontalScroll

from rover_tui.host.view import AnchorRow, led_short, verdict_short
from rover_tui.widgets.live_text import LiveText

__all__ = ["COMPACT_HEADERS", "HEADERS", "WIDE_COLS", "RangeTable", "table_text"]

WIDE_COLS = 110
"""From this terminal width the Live screen puts the yaw gauge beside the plot."""

HEADERS = ("id", "PRM mm", "LED req", "LED resp", "verdict", "innov", "pred", "Hz", "age s",
           "CRE mm", "FRE mm", "status")
COMPACT_HEADERS = ("id", "PRM mm", "LED", "verdict", "innov", "pred", "Hz", "age s", "status")
"""The columns of the compact form: both sides' LED flags in one, no CRE or FRE."""
_ALERT = {"NLOS": "bold white on dark_red", "SATURATED": "bold black on yellow",
          "SAT": "bold black on yellow", "LOW-SNR": "bold black on dark_orange"}
_GAP = "  "


def _leds(flags: int, *, compact: bool = False) -> Text:
    text = Text()
    for i, w in enumerate(led_short(flags, compact=compact) or ("-",)):
        if i:
            text.append(" ")
        text.append(w, style=_ALERT.get(w, ""))
    return text


def _cells(r: AnchorRow, *, compact: bool = False) -> list[Text]:
    flagged = bool(r.warnings)
    ident = Text(f"{r.anchor_id}{'!' if flagged else ''}", style="bold red" if flagged else "bold")
    prm = Text(f"{r.prm_mm} ±{r.prm_err_mm}")
    leds = [_leds(r.leds, compact=True)] if compact else [_leds(r.requester_led),
                                                          _leds(r.responder_led)]
    filtered = [
        Text(("✔ " if r.accepted else "✖ ") + verdict_short(r.verdict),
             style="green" if r.accepted else "bold red"),
        Text("-" if r.innovation_mm is None else f"{r.innovation_mm:+d}"),
        Text("-" if r.predicted_mm is None else str(r.predicted_mm)),
        Text("-" if r.rate_hz is None else f"{r.rate_hz:.1f}"),
        Text(f"{r.age_s:.1f}", style="bold red" if r.age_s > 2.0 else ""),
    ]
    coarse = [] if compact else [Text(f"{r.cre_mm} ±{r.cre_err_mm}"),
                                 Text(f"{r.fre_mm} ±{r.fre_err_mm}")]
    status = Text("ok" if r.status_ok else r.status_text, style="" if r.status_ok else "bold red")
    return [ident, prm, *leds, *filtered, *coarse, status]


def table_text(rows: Sequence[AnchorRow], *, compact: bool = False) -> Text:
    """The header and one line per anchor, columns padded to their widest cell;
    ``compact``: the narrow form (``COMPACT_HEADERS``, see the module docstring)."""
    headers = COMPACT_HEADERS if compact else HEADERS
    body = [_cells(r, compact=compact) for r in rows]
    widths = [max([len(h), *(len(cells[i].plain) for cells in body)])
              for i, h in enumerate(headers)]
    text = Text()
    for i, h in enumerate(headers):
        text.append(h.ljust(widths[i]) + (_GAP if i < len(headers) - 1 else ""), style="bold")
    if not body:
        text.append("\nno range reports yet", style="italic")
    for cells in body:
        text.append("\n")
        line = Text()
        for i, cell in enumerate(cells):
            line.append_text(cell)
            line.append(" " * (widths[i] - len(cell.plain)) + (_GAP if i < len(cells) - 1
                                                                else ""))
        text.append_text(line)
    return text


class RangeTable(HorizontalScroll):
    """See the module docstring."""

    DEFAULT_CSS = """
    RangeTable {
        height: auto;
        max-height: 9;
        scrollbar-size-horizontal: 1;
        & > LiveText { width: auto; height: auto; padding: 0 1; }
    }
    """

    def compose(self) -> ComposeResult:
        yield LiveText(table_text(()), id="range-text")

    def show(self, rows: Sequence[AnchorRow], *, compact: bool = False) -> None:
        self.query_one("#range-text", LiveText).show_text(table_text(rows, compact=compact))
