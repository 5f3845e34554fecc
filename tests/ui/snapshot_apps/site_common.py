"""Harness shared by the site_* snapshot apps: a bare app that pushes a SiteScreen."""

from __future__ import annotations

from pathlib import Path

from textual.pilot import Pilot

from rover_tui.nav.site import DEFAULT_SITE, Site
from rover_tui.screens.site import SiteScreen
from tests.ui.snapshot_apps.operator_keys import OperatorKeysApp

REPO = Path(__file__).resolve().parents[3]
SITES = REPO / "sites"
HERE = Path(__file__).resolve().parent


class SiteSnapshotApp(OperatorKeysApp):
    """Pushes ``SiteScreen(site, sites/)``."""

    TITLE = "rover-tui"

    def __init__(self, site: Site = DEFAULT_SITE, *, theme: str = "textual-dark") -> None:
        super().__init__()
        self._site = site
        self._theme_name = theme

    def on_mount(self) -> None:
        self.theme = self._theme_name
        self.push_screen(SiteScreen(self._site, SITES))


def site_screen(pilot: Pilot[None]) -> SiteScreen:
    for screen in reversed(pilot.app.screen_stack):
        if isinstance(screen, SiteScreen):
            return screen
    raise LookupError("no SiteScreen on the stack")
