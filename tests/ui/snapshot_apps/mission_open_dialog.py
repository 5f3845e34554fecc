"""The Open dialog listing missions/*.yaml."""

from __future__ import annotations

from textual.pilot import Pilot

from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, settle


class MissionOpenDialogApp(MissionSnapshotApp):
    def __init__(self) -> None:
        super().__init__("square-1m.yaml")


async def run_before(pilot: Pilot[None]) -> None:
    await pilot.pause()
    await pilot.press("ctrl+o")
    await settle(pilot)
