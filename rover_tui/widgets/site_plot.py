"""A plan view of the site: boundary, anchors, the planned path, and (for the Live screen)
the estimated track, the raw fixes and the rover.

Data in, picture out. The owner feeds layers with ``set_site``, ``set_plan``,
``set_highlight``, ``set_track``, ``set_fixes`` and ``set_rover``; each call only stores
the data and schedules a redraw, so a 10 Hz caller costs one render per frame. The
plot keeps metres equal on both axes (a terminal cell is about twice as tall as wide),
so a square mission looks square. Colours come from the app's theme (``text-*``
variables, readable on the theme's background), and every layer also has its own marker
glyph, so the plot reads in a monochrome terminal too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Literal

from rich.cells import cell_len
from rich.text import Text
from textual.app import RenderResult
from textual.color import Color, ColorParseError
from textual_plotext import PlotextPlot

from rover_tui.nav.mission import LegKind, Plan
from rover_tui.nav.site import Site

__all__ = ["SitePlot", "heading_glyph", "targets"]

Point = tuple[float, float]
RGB = tuple[int, int, int]

# Arrow glyphs by heading octant, counter-clockwise from +x.
_ARROWS = "→↗↑↖←↙↓↘"
_CELL_ASPECT = 2.0  # a terminal cell is about twice as tall as it is wide
_MARGIN = 0.08  # of the data span, around everything drawn
_AXIS_COLS = 7  # columns plotext uses for the y tick labels and the frame
_AXIS_ROWS = 3  # rows for the x tick labels and the frame
_SEP = "  "  # between legend entries


def heading_glyph(heading_rad: float) -> str:
    """The arrow closest to a heading (counter-clockwise from +x)."""
    octant = round(heading_rad / (math.pi / 4.0)) % 8
    return _ARROWS[octant]


class SitePlot(PlotextPlot):
    """Plan view in site metres; see the module docstring for the data-in API."""

    DEFAULT_CSS = """
    SitePlot {
        width: 1fr;
        height: 1fr;
        min-height: 6;
    }
    """

    def __init__(
        self,
        site: Site | None = None,
        *,
        max_track_points: int = 5000,
        name: str | None = None,
        id: str | None = None,
        classes: str | None = None,
    ) -> None:
        super().__init__(name=name, id=id, classes=classes)
        self._site = site
        self._plan: Plan | None = None
        self._stale = False
        self._highlight: int | None = None
        self._track: tuple[Point, ...] = ()
        self._fixes: tuple[Point, ...] = ()
        self._rover: tuple[float, float, float | None] | None = None
        self._max_track_points = max_track_points
        self._cell_m = (1.0, 1.0)
        self._canvas: RGB = (30, 30, 30)

    # ---------------------------------------------------------------- data in
    @property
    def site(self) -> Site | None:
        return self._site

    @property
    def plan(self) -> Plan | None:
        return self._plan

    @property
    def stale(self) -> bool:
        return self._stale

    def set_site(self, site: Site | None) -> None:
        """Boundary and anchors (with ids)."""
        self._site = site
        self._changed()

    def set_plan(self, plan: Plan | None, *, stale: bool = False) -> None:
        """The planned path: start pose and heading, legs, numbered step targets.

        ``stale`` draws it muted (the Mission screen's YAML no longer matches it).
        """
        self._plan = plan
        self._stale = stale
        self._changed()

    def set_highlight(self, step_index: int | None) -> None:
        """Emphasise the legs of mission step ``step_index`` (0-based), or none."""
        self._highlight = step_index
        self._changed()

    def set_track(self, points_m: Iterable[Point]) -> None:
        """The estimated path so far, oldest first (only the newest points are kept)."""
        self._track = tuple(points_m)[-self._max_track_points :]
        self._changed()

    def set_fixes(self, points_m: Iterable[Point]) -> None:
        """Raw position fixes (drawn as dots)."""
        self._fixes = tuple(points_m)[-self._max_track_points :]
        self._changed()

    def set_rover(self, x_m: float, y_m: float, heading_rad: float | None = None) -> None:
        """The rover's current position and heading (None: heading unknown)."""
        self._rover = (x_m, y_m, heading_rad)
        self._changed()

    def clear_rover(self) -> None:
        self._rover = None
        self._changed()

    def _changed(self) -> None:
        self.border_subtitle = self.legend()
        self.refresh()

    def on_resize(self) -> None:
        self.border_subtitle = self.legend()  # the legend fits the new width

    def legend_entries(self) -> list[str]:
        """What the glyphs mean, for the layers that are present, in drawing order."""
        return [entry for entry, _ in self._legend()]

    def legend(self, width: int | None = None) -> str:
        """The legend entries that fit in ``width`` cells (default: the bottom border's
        room, or everything before the first layout). Whole entries only: when they do
        not all fit, the least important are left out (the boundary and the step numbers
        read without a key; the rover, the track and the plan least of all)."""
        entries = self._legend()
        if width is None:
            edge = self.outer_size.width
            width = edge - 6 if edge else 1 << 30  # the edge's ends, corners and blanks
        chosen: set[int] = set()
        used = -len(_SEP)
        for index, (entry, _rank) in sorted(enumerate(entries), key=lambda e: e[1][1]):
            cost = len(_SEP) + cell_len(entry)
            if used + cost <= width:
                chosen.add(index)
                used += cost
        return _SEP.join(entries[i][0] for i in sorted(chosen))

    def _legend(self) -> list[tuple[str, int]]:
        """(entry, rank: 0 the most important) for the layers that are present."""
        parts: list[tuple[str, int]] = []
        if self._site is not None:
            parts += [("▲ anchor", 4), ("┈ boundary", 7)]
        if self._plan is not None:
            parts += [("◉ start", 5), ("━ plan" + (" (stale)" if self._stale else ""), 2),
                      ("n target", 6)]
        if self._track:
            parts.append(("• track", 1))
        if self._fixes:
            parts.append(("· fix", 3))
        if self._rover is not None:
            parts.append(("● rover", 0))
        return parts

    # ---------------------------------------------------------------- drawing
    def _rgb(self, variable: str, fallback: RGB) -> RGB:
        """A theme colour, made opaque over the plot's canvas (the theme's surface)."""
        variables = self.app.theme_variables
        try:
            canvas = Color.parse(variables.get("surface", "#1E1E1E"))
            value = variables.get(variable)
            if value is None:
                return fallback
            return (canvas + Color.parse(value)).rgb
        except ColorParseError:  # e.g. "auto 87%": not a plain colour
            return fallback

    def _points(self) -> list[Point]:
        pts: list[Point] = []
        if self._site is not None:
            pts.extend(self._site.boundary_m)
            pts.extend((a.x_m, a.y_m) for a in self._site.anchors)
        if self._plan is not None:
            pts.extend(self._plan.waypoints_m())
        pts.extend(self._track)
        pts.extend(self._fixes)
        if self._rover is not None:
            pts.append((self._rover[0], self._rover[1]))
        return pts

    def view_limits(self) -> tuple[float, float, float, float] | None:
        """(x0, x1, y0, y1) in metres: everything drawn, equal metres per column and row."""
        pts = self._points()
        if not pts:
            return None
        xs = [p[0] for p in pts]
        ys = [p[1] for p in pts]
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
        span = max(x1 - x0, y1 - y0, 0.5)
        x0, x1 = x0 - _MARGIN * span, x1 + _MARGIN * span
        y0, y1 = y0 - _MARGIN * span, y1 + _MARGIN * span
        cols = max(8, self.content_size.width - _AXIS_COLS)
        rows = max(3, self.content_size.height - _AXIS_ROWS)
        m_per_col = max((x1 - x0) / cols, (y1 - y0) / (rows * _CELL_ASPECT))
        cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        half_w = m_per_col * cols / 2.0
        half_h = m_per_col * _CELL_ASPECT * rows / 2.0
        return cx - half_w, cx + half_w, cy - half_h, cy + half_h

    def render(self) -> RenderResult:
        plt = self.plt
        plt.clear_figure()
        limits = self.view_limits()
        if limits is not None:
            self._draw(limits)
        # PlotextPlot.render sizes the figure to the widget's *outer* size, which crops it
        # under a border or padding; size it to the content region instead.
        width, height = self.content_size
        plt.plotsize(width, height)
        plt._set_size(width, height)  # textual-plotext's own belt-and-braces resize
        plt.theme(self._get_plotext_theme_name(self.app.theme))
        return Text.from_ansi(plt.build())

    def _draw(self, limits: tuple[float, float, float, float]) -> None:
        plt = self.plt
        x0, x1, y0, y1 = limits
        plt.xlim(x0, x1)
        plt.ylim(y0, y1)
        plt.frame(True)
        muted = self._rgb("foreground-muted", (128, 128, 128))
        self._canvas = self._rgb("surface", (30, 30, 30))  # text cells keep the canvas colour
        arrow_len = 0.06 * max(x1 - x0, y1 - y0)
        # One text cell in metres, to put labels next to (not on) what they name. plotext
        # maps the limits to the centres of the first and last cells, so n cells span n - 1.
        self._cell_m = (
            (x1 - x0) / max(7, self.content_size.width - _AXIS_COLS - 1),
            (y1 - y0) / max(2, self.content_size.height - _AXIS_ROWS - 1),
        )

        if self._site is not None:
            ring = [*self._site.boundary_m, self._site.boundary_m[0]]
            plt.plot([p[0] for p in ring], [p[1] for p in ring], marker="braille", color=muted)

        if self._fixes:
            plt.scatter(
                [p[0] for p in self._fixes],
                [p[1] for p in self._fixes],
                marker="·",
                color=self._rgb("text-secondary", (160, 100, 220)),
            )
        if self._track:
            plt.plot(
                [p[0] for p in self._track],
                [p[1] for p in self._track],
                marker="•" if len(self._track) == 1 else "braille",
                color=self._rgb("text-accent", (255, 160, 60)),
            )
        if self._plan is not None:
            self._draw_plan(self._plan, muted, arrow_len)
        if self._site is not None:
            warn = self._rgb("text-warning", (230, 180, 40))
            xs = [a.x_m for a in self._site.anchors]
            ys = [a.y_m for a in self._site.anchors]
            plt.scatter(xs, ys, marker="▲", color=warn)
            dy = self._cell_m[1]
            for a in self._site.anchors:
                below = a.y_m - dy if a.y_m - 2 * dy > y0 else a.y_m + dy
                self._text(str(a.id), a.x_m, below, warn)
        if self._rover is not None:
            x, y, heading = self._rover
            red = self._rgb("text-error", (230, 60, 60))
            if heading is not None:
                hx, hy = x + arrow_len * math.cos(heading), y + arrow_len * math.sin(heading)
                plt.plot([x, hx], [y, hy], marker="braille", color=red)
                self._text(heading_glyph(heading), hx, hy, red)
            plt.scatter([x], [y], marker="●", color=red)

    def _text(
        self,
        label: str,
        x: float,
        y: float,
        colour: RGB,
        alignment: Literal["left", "center"] = "center",
    ) -> None:
        self.plt.text(label, x, y, color=colour, background=self._canvas, alignment=alignment)

    def _draw_plan(self, plan: Plan, muted: RGB, arrow_len: float) -> None:
        plt = self.plt
        path = muted if self._stale else self._rgb("text-primary", (80, 160, 255))
        pts = plan.waypoints_m()
        if len(pts) > 1:
            plt.plot([p[0] for p in pts], [p[1] for p in pts], marker="braille", color=path)
        if self._highlight is not None and not self._stale:
            hl = self._rgb("text-accent", (255, 160, 60))
            for leg in plan.legs:
                if leg.step_index != self._highlight:
                    continue
                if leg.kind is LegKind.FORWARD:
                    plt.plot(
                        [leg.start.x_m, leg.end.x_m],
                        [leg.start.y_m, leg.end.y_m],
                        marker="█",
                        color=hl,
                    )
                else:
                    plt.scatter([leg.end.x_m], [leg.end.y_m], marker="◎", color=hl)
        start = plan.start
        green = muted if self._stale else self._rgb("text-success", (60, 200, 90))
        hx = start.x_m + arrow_len * math.cos(start.heading_rad)
        hy = start.y_m + arrow_len * math.sin(start.heading_rad)
        plt.plot([start.x_m, hx], [start.y_m, hy], marker="braille", color=green)
        self._text(heading_glyph(start.heading_rad), hx, hy, green)
        plt.scatter([start.x_m], [start.y_m], marker="◉", color=green)
        dx = self._cell_m[0]
        for label, (tx, ty) in targets(plan):
            self._text(label, tx + dx, ty, path, alignment="left")


def targets(plan: Plan) -> Sequence[tuple[str, Point]]:
    """(label, position) of the steps that drive somewhere: step numbers, 1-based.

    Steps that end on the same point (to the centimetre) share one label ("1,5") instead
    of overprinting each other.
    """
    ends: dict[int, Point] = {}
    for leg in plan.legs:
        if leg.kind is LegKind.FORWARD:
            ends[leg.step_index] = (leg.end.x_m, leg.end.y_m)
    groups: dict[tuple[int, int], tuple[list[int], Point]] = {}
    for index, point in sorted(ends.items()):
        key = (round(point[0] * 100), round(point[1] * 100))
        groups.setdefault(key, ([], point))[0].append(index + 1)
    return [(",".join(map(str, numbers)), point) for numbers, point in groups.values()]
