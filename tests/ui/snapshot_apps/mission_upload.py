"""Upload states fed in by the app: uploading k/N, accepted (plan id), refused, failed."""

from __future__ import annotations

from textual.pilot import Pilot

from rover_tui.nav.mission import load_mission, plan_id
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.widgets.upload_status import UploadStatus
from tests.ui.snapshot_apps.mission_common import (
    MISSIONS,
    MissionSnapshotApp,
    mission_screen,
    settle,
)

SQUARE_PLAN_ID = plan_id(load_mission(MISSIONS / "square-1m.yaml", DEFAULT_SITE))

STATES = {
    "uploading": UploadStatus.uploading(3, 8, SQUARE_PLAN_ID),
    "accepted": UploadStatus.accepted(SQUARE_PLAN_ID),
    "refused": UploadStatus.refused("the rover is running a mission: stop it first"),
    "failed": UploadStatus.failed("no answer from the rover in 5 s (link lost)"),
}


class MissionUploadApp(MissionSnapshotApp):
    def __init__(self, state: str) -> None:
        super().__init__("square-1m.yaml")
        self.status = STATES[state]


async def run_before(pilot: Pilot[None]) -> None:
    await pilot.pause()
    app = pilot.app
    assert isinstance(app, MissionUploadApp)
    mission_screen(pilot).show_upload_status(app.status)
    await settle(pilot)
