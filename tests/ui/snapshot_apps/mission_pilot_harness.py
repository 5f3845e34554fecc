"""A bare app for the Pilot (flow) tests of the Mission and Site screens.

It pushes one screen, records the messages the screens post to the app (the app's
handlers are the contract) and every notification, so tests can assert on both.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from textual.app import App
from textual.pilot import Pilot
from textual.screen import Screen

from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen

REPO = Path(__file__).resolve().parents[3]
MISSIONS = REPO / "missions"
SITES = REPO / "sites"
PAUSE_S = 0.25  # longer than the harness's typing pauses (validate / autosave 0.05 s)


class Harness(App[None]):
    def __init__(self, make_screen: Callable[[], Screen[Any]]) -> None:
        super().__init__()
        self._make_screen = make_screen
        self.uploads: list[MissionScreen.UploadRequested] = []
        self.changes: list[MissionScreen.MissionChanged] = []
        self.site_changes: list[SiteScreen.SiteChanged] = []
        self.notes: list[tuple[str, str, str]] = []  # (severity, title, message)

    def on_mount(self) -> None:
        self.push_screen(self._make_screen())

    def notify(self, message: str, **kwargs: Any) -> None:  # type: ignore[override]
        self.notes.append(
            (str(kwargs.get("severity", "information")), str(kwargs.get("title", "")), message)
        )
        super().notify(message, **kwargs)

    def on_mission_screen_upload_requested(self, event: MissionScreen.UploadRequested) -> None:
        self.uploads.append(event)

    def on_mission_screen_mission_changed(self, event: MissionScreen.MissionChanged) -> None:
        self.changes.append(event)

    def on_site_screen_site_changed(self, event: SiteScreen.SiteChanged) -> None:
        self.site_changes.append(event)


def copy_missions(tmp_path: Path) -> Path:
    """A private copy of missions/ (tests write into it)."""
    folder = tmp_path / "missions"
    shutil.copytree(MISSIONS, folder)
    return folder


T = TypeVar("T")


def find_screen(pilot: Pilot[None], kind: type[T]) -> T:
    """The topmost screen of type ``kind`` (under any modal)."""
    for screen in reversed(pilot.app.screen_stack):
        if isinstance(screen, kind):
            return screen
    raise LookupError(f"no {kind.__name__} on the stack")
