"""Harness shared by the mission_* snapshot apps: a bare app that pushes a MissionScreen.

The real app does not exist yet (and should not be needed to test a screen): each case
module subclasses :class:`MissionSnapshotApp` and adds a ``run_before`` that drives the
screen into its state. Data is fixed: DEFAULT_SITE and the repository's missions/.
"""

from __future__ import annotations

from pathlib import Path

from textual.pilot import Pilot
from textual.widgets import Input, TextArea

from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.screens.mission import MissionScreen
from tests.ui.snapshot_apps.operator_keys import OperatorKeysApp

REPO = Path(__file__).resolve().parents[3]
MISSIONS = REPO / "missions"


class MissionSnapshotApp(OperatorKeysApp):
    """Pushes ``MissionScreen(DEFAULT_SITE, missions/, no drafts, missions/<mission>)``."""

    TITLE = "rover-tui"

    def __init__(self, mission: str | None = "square-1m.yaml", *, theme: str = "textual-dark"):
        super().__init__()
        self._mission = mission
        self._theme_name = theme

    def on_mount(self) -> None:
        self.theme = self._theme_name
        path = MISSIONS / self._mission if self._mission is not None else None
        self.push_screen(MissionScreen(DEFAULT_SITE, MISSIONS, None, path))


def mission_screen(pilot: Pilot[None]) -> MissionScreen:
    """The MissionScreen under any modal on top of it."""
    for screen in reversed(pilot.app.screen_stack):
        if isinstance(screen, MissionScreen):
            return screen
    raise LookupError("no MissionScreen on the stack")


async def settle(pilot: Pilot[None]) -> None:
    """Stop every text cursor blinking (a blink mid-screenshot flips a cell) and wait."""
    await pilot.pause()
    for widget in pilot.app.screen.query("Input, TextArea"):
        assert isinstance(widget, Input | TextArea)
        widget.cursor_blink = False
    await pilot.pause()
