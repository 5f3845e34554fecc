"""Yaw as a number and a compass-style gauge.

The gauge is a ring of dots with a needle from the centre towards the site-frame heading
(counter-clockwise from +x, as the nav core and the MTi measure it), the axes labelled
``+x`` and ``+y``; below it the heading with its standard deviation, the IMU yaw and the
yaw offset between them (site heading = IMU yaw + offset). Unknown heading: no needle,
``heading unknown``. ``show(t, large=True)`` draws a bigger ring (for tall terminals).
``gauge_lines`` is pure, for the tests.
"""

from __future__ import annotations

import math

from rich.text import Text

from rover_tui.host.view import TelemetryView
from rover_tui.widgets.live_text import LiveText

__all__ = ["Compass", "gauge_cells", "gauge_lines"]

_ROWS = 7  # odd: a centre row
_COLS = 15  # odd: a centre column; a cell is ~2x taller than wide, so the ring is 2x wider
LARGE = (11, 23)
"""(rows, columns) of the large gauge; it needs 26 columns of content with its labels."""
_NEEDLE = {0: "─", 1: "╱", 2: "│", 3: "╲"}
_ARROWS = "→↗↑↖←↙↓↘"
_ROLE_STYLE = {"ring": "dim", "needle": "bold red", "tip": "bold red", "centre": "bold"}


def gauge_cells(heading_deg: float | None, rows: int = _ROWS,
                cols: int = _COLS) -> list[list[tuple[str, str]]]:
    """The ring and needle as rows of (glyph, role); role is ring, needle, tip or centre.
    ``rows`` and ``cols`` are odd (a centre cell), ``cols`` about ``2 * rows``."""
    grid = [[(" ", "ring")] * cols for _ in range(rows)]
    cy, cx = rows // 2, cols // 2
    ry, rx = cy, cx
    dots = 16 if rows <= _ROWS else 32
    for k in range(dots):
        a = 2 * math.pi * k / dots
        grid[cy - round(ry * math.sin(a))][cx + round(rx * math.cos(a))] = ("·", "ring")
    if heading_deg is not None:
        a = math.radians(heading_deg)
        octant = round(a / (math.pi / 4)) % 8
        reach = 0.8
        steps = 8 * cx // (_COLS // 2)
        for i in range(1, steps + 1):
            f = reach * i / steps
            grid[cy - round(ry * f * math.sin(a))][cx + round(rx * f * math.cos(a))] = (
                _NEEDLE[octant % 4], "needle")
        tip = (cy - round(ry * reach * math.sin(a)), cx + round(rx * reach * math.cos(a)))
        grid[tip[0]][tip[1]] = (_ARROWS[octant], "tip")
    grid[cy][cx] = ("●", "centre")
    return grid


def gauge_lines(heading_deg: float | None, rows: int = _ROWS, cols: int = _COLS) -> list[str]:
    """The gauge as plain text rows (``rows`` x ``cols``)."""
    return ["".join(ch for ch, _ in row) for row in gauge_cells(heading_deg, rows, cols)]


def _deg(v: float | None, std: float | None = None) -> str:
    if v is None:
        return "unknown"
    return f"{v:.2f}°" + (f" ±{std:.2f}°" if std is not None else "")


class Compass(LiveText):
    """See the module docstring; ``show(telemetry)`` sets it."""

    DEFAULT_CSS = """
    Compass {
        width: 28;
        height: auto;
        padding: 0 1;
    }
    """

    def show(self, t: TelemetryView | None, *, large: bool = False) -> None:
        heading = t.heading_deg if t is not None else None
        rows, cols = LARGE if large else (_ROWS, _COLS)
        text = Text(" " * (cols // 2) + "+y\n", style="dim")
        for i, row in enumerate(gauge_cells(heading, rows, cols)):
            for ch, role in row:
                text.append(ch, style=_ROLE_STYLE[role])
            text.append(" +x\n" if i == rows // 2 else "\n", style="dim")
        if t is None:
            text.append("heading  no data")
        else:
            text.append("heading ", style="bold")
            text.append(_deg(t.heading_deg, t.heading_std_deg), style="bold")
            text.append(f"\nIMU yaw {_deg(t.imu_yaw_deg)}")
            text.append(f"\noffset  {_deg(t.yaw_offset_deg)}")
        self.show_text(text)
