"""Mission screen with a YAML error: the issue is listed, selected, and its line is marked
and holds the editor's cursor; the step list is stale (last valid mission)."""

from __future__ import annotations

from textual.pilot import Pilot

from rover_tui.widgets.issues_panel import IssuesPanel
from tests.ui.snapshot_apps.mission_common import MissionSnapshotApp, mission_screen, settle

BROKEN = ("  - turn: 90\n  - forward: 100\n", "  - turn: 90\n  - forward 100\n")


class MissionYamlErrorApp(MissionSnapshotApp):
    def __init__(self) -> None:
        super().__init__("square-1m.yaml")


async def run_before(pilot: Pilot[None]) -> None:
    screen = mission_screen(pilot)
    screen.set_yaml(screen.yaml_text.replace(*BROKEN, 1))
    await pilot.pause()
    panel = screen.query_one("#issues", IssuesPanel)
    panel.focus()
    panel.highlighted = 0
    await pilot.press("enter")
    await settle(pilot)
