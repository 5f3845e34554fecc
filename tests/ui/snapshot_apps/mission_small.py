"""The Mission screen as the app shows it on a small terminal: with the status banner the
app mounts on every screen that has none of its own (``RoverApp.action_show``), showing a
rover on the fixed Live-screen data (``live_data``): running, or with its link lost (a
second banner line)."""

from __future__ import annotations

from textual.pilot import Pilot

from rover_tui.widgets.banner import StatusBanner
from tests.ui.snapshot_apps import mission_yaml_error
from tests.ui.snapshot_apps.live_data import view_in
from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, mission_screen, settle


class MissionSmallApp(MissionSnapshotApp):
    """``case``: ``valid`` (square-1m, a running rover) or ``yaml_error`` (the YAML error
    case of ``mission_yaml_error``, the link lost)."""

    def __init__(self, case: str) -> None:
        super().__init__("square-1m.yaml")
        self.case = case
        self.view = view_in("running" if case == "valid" else "link_lost")


async def run_before(pilot: Pilot[None]) -> None:
    app = pilot.app
    assert isinstance(app, MissionSmallApp)
    if app.case == "yaml_error":
        await mission_yaml_error.run_before(pilot)
    banner = StatusBanner(classes="app-banner")
    await mission_screen(pilot).mount(banner)
    banner.show(app.view)
    await settle(pilot)
