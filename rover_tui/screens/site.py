"""The Site screen: anchors, the rover's radio, the boundary, and the GDOP placement map.

Mounting (for the app)::

    screen = SiteScreen(site, sites_dir, site_path=path_or_None)
    # posts SiteScreen.SiteChanged(site, path) when the operator loads another site file
    #   -> the app passes it on, e.g. mission_screen.set_site(event.site)
    screen.set_site(site, path)    # show a site the app loaded itself (posts nothing)

The map (``widgets.gdop_map``) shows the horizontal GDOP at the rover's antenna height
(thesis 2.2.1); the cursor (arrow keys) reads out the GDOP and the predicted 1-σ position
error there. Loading a file that has errors lists every error with file, line and field
and keeps the current site.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import DataTable, Static

from rover_tui.errors import ConfigError, Issue
from rover_tui.host.drafts import YamlFolder
from rover_tui.host.formatting import MM_DIGITS, number
from rover_tui.nav.site import Site, load_site
from rover_tui.widgets.file_dialogs import OpenFileDialog
from rover_tui.widgets.footer import EstopFirst, OperatorFooter
from rover_tui.widgets.gdop_map import GdopGrade, GdopMap, legend_text
from rover_tui.widgets.issues_panel import IssuesPanel

__all__ = ["SiteScreen"]


def _mm(value_m: float) -> str:
    return number(value_m * 1000.0, MM_DIGITS)


class SiteScreen(EstopFirst[None]):
    """Show a site and its GDOP map; load another site file."""

    CSS_PATH = "site.tcss"
    # Textual declares it as an instance-level Optional, so ClassVar cannot be used here.
    HORIZONTAL_BREAKPOINTS = [  # noqa: RUF012
        (0, "-narrow"),
        (100, "-wide"),
    ]
    AUTO_FOCUS = "#gdop"

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("ctrl+o", "load", "Load site", id="site.load",
                tooltip="Load another site file from the sites folder (errors keep this site)."),
    ]

    @dataclass
    class SiteChanged(Message):
        """The operator loaded ``site`` from ``path``."""

        site: Site
        path: Path

    def __init__(
        self,
        site: Site,
        sites_dir: Path,
        *,
        site_path: Path | None = None,
        name: str | None = None,
        id: str | None = None,
        classes: str | None = None,
    ) -> None:
        """
        Args:
            site: the site to show first.
            sites_dir: the folder Load lists (``sites/*.yaml``).
            site_path: the file ``site`` came from, if any (shown in the title line).
        """
        super().__init__(name=name, id=id, classes=classes)
        self._site = site
        self._path = site_path
        self._folder = YamlFolder(sites_dir)
        self._load_issues: tuple[Issue, ...] = ()
        self._load_title = "Site file errors"

    def compose(self) -> ComposeResult:
        yield Static(id="site-status")
        with Horizontal(id="site-body"):
            with Vertical(id="site-info"):
                yield DataTable(id="anchors", cursor_type="none", zebra_stripes=True)
                yield Static(id="rover")
                yield Static(id="boundary")
            with Vertical(id="site-map-pane"):
                yield GdopMap(self._site, id="gdop")
                yield Static(id="gdop-readout")
                yield Static(id="gdop-legend")
        yield IssuesPanel(id="load-issues", with_file=True, title="Site file errors")
        yield OperatorFooter()

    def on_mount(self) -> None:
        table = self.query_one("#anchors", DataTable)
        table.can_focus = False  # arrow keys belong to the map
        table.add_column("id", key="id")
        table.add_column("x mm", key="x")
        table.add_column("y mm", key="y")
        table.add_column("z mm", key="z")
        self.query_one("#gdop", GdopMap).border_title = "GDOP at the rover antenna height"
        self._show_site()
        self._show_legend()
        self._render_load_issues()
        self.app.theme_changed_signal.subscribe(self, lambda _theme: self._show_legend())

    # ------------------------------------------------------------------ public API
    @property
    def site(self) -> Site:
        return self._site

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def load_issues(self) -> tuple[Issue, ...]:
        """Errors of the last failed load (empty after a successful one)."""
        return self._load_issues

    def set_site(self, site: Site, path: Path | None = None) -> None:
        """Show ``site`` (posts nothing: the caller already knows)."""
        self._site = site
        self._path = path
        if self.is_mounted:  # before that, compose and on_mount show it
            self.query_one("#gdop", GdopMap).set_site(site)
            self._show_site()

    def load_path(self, path: Path) -> bool:
        """Load a site file: show it and post ``SiteChanged``, or list its errors and keep
        the current site. Returns True when it loaded."""
        try:
            site = load_site(path)
        except ConfigError as exc:
            shown = self._display_name(Path(path))
            self._load_issues = tuple(
                dataclasses.replace(issue, file=shown) if issue.file else issue
                for issue in exc.issues
            )
            self._show_load_issues(f"{shown} not loaded, site {self._site.name} kept")
            return False
        self._load_issues = ()
        self._show_load_issues()
        self.set_site(site, Path(path))
        self.post_message(self.SiteChanged(site, Path(path)))
        return True

    def _display_name(self, path: Path) -> str:
        """``sites/lab.yaml`` for a file in the sites folder, else the file's name."""
        if path.parent.resolve() == self._folder.folder.resolve():
            return f"{self._folder.folder.name}/{path.name}"
        return path.name

    def action_load(self) -> None:
        def chosen(path: Path | None) -> None:
            if path is not None:
                self.load_path(path)

        self.app.push_screen(OpenFileDialog.of_folder(self._folder, title="Load site"), chosen)

    # ------------------------------------------------------------------ render
    def _show_site(self) -> None:
        site = self._site
        source = f" · {self._path.name}" if self._path is not None else ""
        self.query_one("#site-status", Static).update(
            f"Site {site.name}{source} · {len(site.anchors)} anchors · "
            f"rover radio {site.rover_radio_id}"
        )
        table = self.query_one("#anchors", DataTable)
        table.clear()
        for a in site.anchors:
            table.add_row(str(a.id), _mm(a.x_m), _mm(a.y_m), _mm(a.z_m), key=str(a.id))
        table.border_title = f"Anchors ({len(site.anchors)})"
        self.query_one("#rover", Static).update(
            f"Rover radio id {site.rover_radio_id}\n"
            f"Antenna height {_mm(site.rover_antenna_height_m)} mm"
        )
        vertices = "\n".join(f"({_mm(x)}, {_mm(y)})" for x, y in site.boundary_m)
        boundary = self.query_one("#boundary", Static)
        boundary.update(vertices)
        boundary.border_title = f"Boundary, mm ({len(site.boundary_m)})"

    def _show_legend(self) -> None:
        self.query_one("#gdop-legend", Static).update(legend_text(self.app.theme_variables))

    def _show_load_issues(self, title: str = "Site file errors") -> None:
        self._load_title = title
        if self.is_mounted:  # before that, on_mount shows it
            self._render_load_issues()

    def _render_load_issues(self) -> None:
        title = self._load_title
        panel = self.query_one("#load-issues", IssuesPanel)
        panel.show_issues(self._load_issues, title=title)
        panel.display = bool(self._load_issues)

    @on(GdopMap.CursorMoved, "#gdop")
    def _cursor_moved(self, event: GdopMap.CursorMoved) -> None:
        where = "inside" if event.inside else "outside the boundary"
        gdop = f"{event.gdop:.2f}" if event.gdop != float("inf") else "∞"
        grade = event.grade.label if event.grade is not GdopGrade.OUTSIDE else ""
        error = (
            f"{event.error_m * 100:.1f} cm" if event.error_m is not None else "unbounded"
        )
        sigma_mm = number(self.query_one("#gdop", GdopMap).sigma_m * 1000.0, 1)
        self.query_one("#gdop-readout", Static).update(
            f"+ ({event.x_m:.2f}, {event.y_m:.2f}) m, {where} · GDOP {gdop} {grade} · "
            f"1-σ {error} (CRLB, σ {sigma_mm} mm)"
        )
