"""Site screen after loading a file with errors: listed with file, line and field; the
default site stays."""

from __future__ import annotations

from textual.pilot import Pilot

from tests.ui.snapshot_apps.site_common import HERE, SiteSnapshotApp, site_screen


class SiteLoadErrorApp(SiteSnapshotApp):
    pass


async def run_before(pilot: Pilot[None]) -> None:
    await pilot.pause()
    assert not site_screen(pilot).load_path(HERE / "site_bad.yaml")
    await pilot.pause()
