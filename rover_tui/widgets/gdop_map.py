"""The anchor-placement map: horizontal GDOP over the site, as coloured characters.

Thesis 2.2.1: how well a position can be fixed depends on where it is relative to the
anchors, by the geometric dilution of precision (GDOP). The map samples the nav core's
``gdop_grid`` at the rover's antenna height (each anchor's ``dz`` from
``Site.height_offsets_m``) on one point per character cell, over the boundary's bounding
box (grown to include the anchors, so they can be drawn), and grades each cell:

    GDOP < 1.5 good · < 3 fair · < 6 poor · otherwise (or singular) bad · outside the boundary

Each grade has a colour (from the app's theme) *and* a glyph, so the map also reads in a
monochrome terminal. Anchors, the boundary and a cursor are drawn on top; the cursor
(arrow keys) reports the GDOP and the predicted 1-σ position error there
(``nav.trilateration.predicted_error_m``, the Cramér-Rao bound at σ = 23 mm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from rich.style import Style
from rich.text import Text
from textual.app import RenderResult
from textual.binding import Binding, BindingType
from textual.color import Color, ColorParseError
from textual.message import Message
from textual.widget import Widget

from rover_tui.nav.site import Site
from rover_tui.nav.trilateration import DEFAULT_SIGMA_M, gdop_grid, predicted_error_m

__all__ = [
    "GdopField",
    "GdopGrade",
    "GdopMap",
    "compute_field",
    "grade_of",
    "legend_text",
    "predicted_error_m",
]

_CELL_ASPECT = 2.0  # a terminal cell is about twice as tall as it is wide
_SHIFT_STEP = 5  # cells per shift+arrow


class GdopGrade(Enum):
    """A GDOP class: (label, glyph, upper bound, theme colour variable)."""

    GOOD = ("good", "·", 1.5, "text-success")
    FAIR = ("fair", "░", 3.0, "text-warning")
    POOR = ("poor", "▒", 6.0, "warning")
    BAD = ("bad", "▓", math.inf, "text-error")
    OUTSIDE = ("outside", " ", math.inf, "foreground-muted")

    @property
    def label(self) -> str:
        return self.value[0]

    @property
    def glyph(self) -> str:
        return self.value[1]

    @property
    def limit(self) -> float:
        return self.value[2]

    @property
    def colour_variable(self) -> str:
        return self.value[3]


def grade_of(gdop: float) -> GdopGrade:
    """The grade of a GDOP value (inf or NaN: bad)."""
    if not math.isfinite(gdop):
        return GdopGrade.BAD
    for grade in (GdopGrade.GOOD, GdopGrade.FAIR, GdopGrade.POOR):
        if gdop < grade.limit:
            return grade
    return GdopGrade.BAD


@dataclass(frozen=True, slots=True)
class GdopField:
    """GDOP sampled at cell centres: row 0 is the top (largest y), column 0 the left."""

    x0_m: float
    y1_m: float
    cell_w_m: float
    cell_h_m: float
    xs_m: NDArray[np.float64]
    ys_m: NDArray[np.float64]
    gdop: NDArray[np.float64]
    """(rows, cols); inf where the geometry is singular."""
    inside: NDArray[np.bool_]
    """(rows, cols); True where the cell centre is inside the boundary."""

    @property
    def rows(self) -> int:
        return int(self.gdop.shape[0])

    @property
    def cols(self) -> int:
        return int(self.gdop.shape[1])

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(row, col) of the cell containing (x, y), clamped to the grid."""
        col = math.floor((x_m - self.x0_m) / self.cell_w_m)
        row = math.floor((self.y1_m - y_m) / self.cell_h_m)
        return max(0, min(self.rows - 1, row)), max(0, min(self.cols - 1, col))

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        return float(self.xs_m[col]), float(self.ys_m[row])

    def grade(self, row: int, col: int) -> GdopGrade:
        if not self.inside[row, col]:
            return GdopGrade.OUTSIDE
        return grade_of(float(self.gdop[row, col]))


def map_extent_m(site: Site) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1): the boundary's bounding box, grown to include every anchor."""
    pts = [*site.boundary_m, *((a.x_m, a.y_m) for a in site.anchors)]
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    return min(xs), max(xs), min(ys), max(ys)


def compute_field(site: Site, cols: int, rows: int) -> GdopField:
    """The GDOP field that fits ``cols`` x ``rows`` cells with equal metres on both axes."""
    cols, rows = max(2, cols), max(2, rows)
    x0, x1, y0, y1 = map_extent_m(site)
    width, height = max(x1 - x0, 1e-3), max(y1 - y0, 1e-3)
    cell_h = max(height / rows, width * _CELL_ASPECT / cols)
    cell_w = cell_h / _CELL_ASPECT
    n_cols = max(2, min(cols, math.ceil(width / cell_w - 1e-9) + 1))
    n_rows = max(2, min(rows, math.ceil(height / cell_h - 1e-9) + 1))
    # Centre the grid on the extent; cell centres sit half a cell in from the edges.
    gx0 = (x0 + x1) / 2.0 - n_cols * cell_w / 2.0
    gy1 = (y0 + y1) / 2.0 + n_rows * cell_h / 2.0
    xs = gx0 + (np.arange(n_cols, dtype=np.float64) + 0.5) * cell_w
    ys = gy1 - (np.arange(n_rows, dtype=np.float64) + 0.5) * cell_h
    gdop = gdop_grid(site.positions_m(2), xs, ys, site.height_offsets_m())
    inside = np.array(
        [[site.contains(float(x), float(y)) for x in xs] for y in ys], dtype=np.bool_
    )
    return GdopField(gx0, gy1, cell_w, cell_h, xs, ys, gdop, inside)


def _theme_colour(variables: dict[str, str], name: str, fallback: str) -> Color:
    """A theme colour made opaque over the theme's background (Rich has no alpha)."""
    try:
        background = Color.parse(variables.get("background", _FALLBACKS["background"]))
    except ColorParseError:
        background = Color.parse(_FALLBACKS["background"])
    try:
        colour = Color.parse(variables.get(name, fallback))
    except ColorParseError:
        colour = Color.parse(fallback)
    return background + colour


_FALLBACKS = {
    "text-success": "#4EBF71",
    "text-warning": "#FFC473",
    "warning": "#FFA62B",
    "text-error": "#FF7F7F",
    "foreground-muted": "#888888",
    "foreground": "#E0E0E0",
    "background": "#1E1E1E",
}


def grade_styles(variables: dict[str, str]) -> dict[GdopGrade, Style]:
    """Glyph colour on a tinted background per grade, from the theme's variables."""
    background = _theme_colour(variables, "background", _FALLBACKS["background"])
    styles: dict[GdopGrade, Style] = {}
    for grade in GdopGrade:
        fg = _theme_colour(
            variables, grade.colour_variable, _FALLBACKS[grade.colour_variable]
        )
        if grade is GdopGrade.OUTSIDE:
            styles[grade] = Style(color=fg.hex, bgcolor=background.hex)
        else:
            styles[grade] = Style(color=fg.hex, bgcolor=background.blend(fg, 0.35).hex)
    return styles


def legend_text(variables: dict[str, str]) -> Text:
    """The map's key: every grade's glyph and bound, and the overlay glyphs."""
    styles = grade_styles(variables)
    text = Text()
    bounds = {
        GdopGrade.GOOD: "good <1.5",
        GdopGrade.FAIR: "fair <3",
        GdopGrade.POOR: "poor <6",
        GdopGrade.BAD: "bad",
        GdopGrade.OUTSIDE: "outside",
    }
    for grade in GdopGrade:
        text.append(grade.glyph, style=styles[grade])
        text.append(f" {bounds[grade]}  ")
    text.rstrip()
    text.append("\n")  # grades on one line, overlays on the next
    text.append("#", style="bold")
    text.append(" boundary  ")
    text.append("▲", style="bold")
    text.append(" anchor  ")
    text.append("+", style="bold reverse")
    text.append(" cursor")
    return text


class GdopMap(Widget, can_focus=True):
    """The GDOP character map with a cursor; posts :class:`GdopMap.CursorMoved`."""

    DEFAULT_CSS = """
    GdopMap {
        width: 1fr;
        height: 1fr;
        min-height: 5;
    }
    """

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding(
            "left", "move(-1, 0)", "Cursor", id="site.map.left",
            tooltip="Move the map cursor west (shift: 5 cells).",
            group=Binding.Group("Move cursor", compact=True), key_display="←",
        ),
        Binding(
            "right", "move(1, 0)", "Cursor", id="site.map.right",
            tooltip="Move the map cursor east (shift: 5 cells).",
            group=Binding.Group("Move cursor", compact=True), key_display="→",
        ),
        Binding(
            "up", "move(0, -1)", "Cursor", id="site.map.up",
            tooltip="Move the map cursor north (shift: 5 cells).",
            group=Binding.Group("Move cursor", compact=True), key_display="↑",
        ),
        Binding(
            "down", "move(0, 1)", "Cursor", id="site.map.down",
            tooltip="Move the map cursor south (shift: 5 cells).",
            group=Binding.Group("Move cursor", compact=True), key_display="↓",
        ),
        Binding("shift+left", f"move(-{_SHIFT_STEP}, 0)", show=False, id="site.map.left5",
                tooltip="Move the map cursor 5 cells west."),
        Binding("shift+right", f"move({_SHIFT_STEP}, 0)", show=False, id="site.map.right5",
                tooltip="Move the map cursor 5 cells east."),
        Binding("shift+up", f"move(0, -{_SHIFT_STEP})", show=False, id="site.map.up5",
                tooltip="Move the map cursor 5 cells north."),
        Binding("shift+down", f"move(0, {_SHIFT_STEP})", show=False, id="site.map.down5",
                tooltip="Move the map cursor 5 cells south."),
    ]

    @dataclass
    class CursorMoved(Message):
        """The cursor is at (x, y) m; ``error_m`` is the 1-σ CRLB there (None: none)."""

        gdop_map: GdopMap
        x_m: float
        y_m: float
        gdop: float
        grade: GdopGrade
        inside: bool
        error_m: float | None

        @property
        def control(self) -> GdopMap:
            return self.gdop_map

    def __init__(
        self,
        site: Site,
        *,
        sigma_m: float = DEFAULT_SIGMA_M,
        name: str | None = None,
        id: str | None = None,
    ) -> None:
        super().__init__(name=name, id=id)
        self._site = site
        self._sigma_m = sigma_m
        self._field: GdopField | None = None
        self._field_size: tuple[int, int] | None = None
        x0, x1, y0, y1 = map_extent_m(site)
        self._cursor_m = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)

    @property
    def site(self) -> Site:
        return self._site

    @property
    def sigma_m(self) -> float:
        return self._sigma_m

    @property
    def cursor_m(self) -> tuple[float, float]:
        """The cursor's cell centre in site metres."""
        return self._cursor_m

    @property
    def field(self) -> GdopField | None:
        """The field last drawn (None before the first layout)."""
        return self._field

    def set_site(self, site: Site) -> None:
        """Show another site; the cursor goes to the middle of it."""
        self._site = site
        self._field = None
        self._field_size = None
        x0, x1, y0, y1 = map_extent_m(site)
        self._cursor_m = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        self._ensure_field()
        self.refresh()

    def set_cursor_m(self, x_m: float, y_m: float) -> None:
        """Put the cursor on the cell containing (x, y) (clamped to the map)."""
        self._cursor_m = (x_m, y_m)
        self._snap_cursor()
        self.refresh()

    def action_move(self, d_col: int, d_row: int) -> None:
        field = self._ensure_field()
        if field is None:
            return
        row, col = field.cell_of(*self._cursor_m)
        row = max(0, min(field.rows - 1, row + d_row))
        col = max(0, min(field.cols - 1, col + d_col))
        self._cursor_m = field.centre_of(row, col)
        self._report()
        self.refresh()

    def on_mount(self) -> None:
        self.app.theme_changed_signal.subscribe(self, lambda _theme: self.refresh())

    def on_resize(self) -> None:
        if self._ensure_field() is not None:
            self._snap_cursor()

    def _ensure_field(self) -> GdopField | None:
        size = (self.content_size.width, self.content_size.height)
        if size[0] < 2 or size[1] < 2:
            return self._field
        if self._field is None or self._field_size != size:
            self._field = compute_field(self._site, *size)
            self._field_size = size
            self._snap_cursor()
        return self._field

    def _snap_cursor(self) -> None:
        if self._field is None:
            return
        self._cursor_m = self._field.centre_of(*self._field.cell_of(*self._cursor_m))
        self._report()

    def _report(self) -> None:
        field = self._field
        if field is None:
            return
        row, col = field.cell_of(*self._cursor_m)
        x, y = self._cursor_m
        gdop = float(field.gdop[row, col])
        self.post_message(
            self.CursorMoved(
                self,
                x,
                y,
                gdop,
                grade_of(gdop),
                bool(field.inside[row, col]),
                predicted_error_m(self._site, x, y, self._sigma_m),
            )
        )

    def render(self) -> RenderResult:
        field = self._ensure_field()
        if field is None:
            return Text("")
        variables = self.app.theme_variables
        styles = grade_styles(variables)
        grades = [[field.grade(r, c) for c in range(field.cols)] for r in range(field.rows)]
        glyphs = [[grade.glyph for grade in row] for row in grades]
        cell_styles = [[styles[grade] for grade in row] for row in grades]
        overlay = Style(bold=True, color=_theme_colour(variables, "foreground", "#E0E0E0").hex)
        for r, c in _boundary_cells(field, self._site):
            glyphs[r][c] = "#"
            cell_styles[r][c] = cell_styles[r][c] + overlay
        anchor_style = Style(
            bold=True, color=_theme_colour(variables, "text-warning", "#FFC473").hex
        )
        for a in self._site.anchors:
            r, c = field.cell_of(a.x_m, a.y_m)
            label = f"▲{a.id}"
            start = c if c + len(label) <= field.cols else max(0, c - len(label) + 1)
            if start != c:
                label = f"{a.id}▲"
            for i, ch in enumerate(label[: field.cols - start]):
                glyphs[r][start + i] = ch
                cell_styles[r][start + i] = cell_styles[r][start + i] + anchor_style
        cr, cc = field.cell_of(*self._cursor_m)
        glyphs[cr][cc] = "+"
        cell_styles[cr][cc] = cell_styles[cr][cc] + Style(bold=True, reverse=True)
        pad = " " * max(0, (self.content_size.width - field.cols) // 2)
        text = Text(no_wrap=True, overflow="crop")
        for r in range(field.rows):
            if r:
                text.append("\n")
            text.append(pad)
            for c in range(field.cols):
                text.append(glyphs[r][c], style=cell_styles[r][c])
        return text


def _boundary_cells(field: GdopField, site: Site) -> set[tuple[int, int]]:
    """Cells the boundary's edges pass through (sampled at a quarter cell)."""
    cells: set[tuple[int, int]] = set()
    ring = site.boundary_m
    step = min(field.cell_w_m, field.cell_h_m) / 4.0
    for i, (ax, ay) in enumerate(ring):
        bx, by = ring[(i + 1) % len(ring)]
        n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / step))
        for k in range(n + 1):
            f = k / n
            cells.add(field.cell_of(ax + f * (bx - ax), ay + f * (by - ay)))
    return cells
