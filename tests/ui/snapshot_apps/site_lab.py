"""Site screen with the five-anchor lab site (an L-shaped boundary, anchors outside it)."""

from __future__ import annotations

from rover_tui.nav.site import load_site
from tests.ui.snapshot_apps.site_common import SITES, SiteSnapshotApp

LAB = load_site(SITES / "lab-5-anchors.yaml")


class SiteLabApp(SiteSnapshotApp):
    def __init__(self, *, theme: str = "textual-dark") -> None:
        super().__init__(LAB, theme=theme)
