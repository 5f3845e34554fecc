"""Mission screen with a value over the nav core's limit: the issue names line and step."""

from __future__ import annotations

from textual.pilot import Pilot

from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, mission_screen, settle


class MissionInvalidValueApp(MissionSnapshotApp):
    def __init__(self) -> None:
        super().__init__("zigzag.yaml")


async def run_before(pilot: Pilot[None]) -> None:
    screen = mission_screen(pilot)
    screen.set_yaml(screen.yaml_text.replace("  - forward: 70\n", "  - forward: 2500\n", 1))
    await settle(pilot)
