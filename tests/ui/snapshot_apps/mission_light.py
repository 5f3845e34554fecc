"""Mission screen with a valid mission in the light theme (zigzag: explicit default speed)."""

from __future__ import annotations

from textual.pilot import Pilot

from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, settle


class MissionLightApp(MissionSnapshotApp):
    def __init__(self) -> None:
        super().__init__("zigzag.yaml", theme="textual-light")


async def run_before(pilot: Pilot[None]) -> None:
    await settle(pilot)
