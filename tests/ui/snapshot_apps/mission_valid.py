"""Mission screen with a valid mission (square-1m), steps list focused."""

from __future__ import annotations

from textual.pilot import Pilot

from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, settle


class MissionValidApp(MissionSnapshotApp):
    def __init__(self) -> None:
        super().__init__("square-1m.yaml")


async def run_before(pilot: Pilot[None]) -> None:
    await settle(pilot)
