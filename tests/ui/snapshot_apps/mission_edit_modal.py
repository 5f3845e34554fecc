"""The edit-step form on step 1 of square-1m with a distance over the limit: the nav
core's message under the field, OK disabled."""

from __future__ import annotations

from textual.pilot import Pilot
from textual.widgets import Input

from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, settle


class MissionEditModalApp(MissionSnapshotApp):
    def __init__(self) -> None:
        super().__init__("square-1m.yaml")


async def run_before(pilot: Pilot[None]) -> None:
    await pilot.pause()
    await pilot.press("e")
    await pilot.pause()
    pilot.app.screen.query_one("#field-forward", Input).value = "2500"
    await settle(pilot)
