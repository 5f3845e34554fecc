"""The real app's keys on the tiny snapshot apps, so a snapshot's footer is the one the
operator sees: f12 E-STOP first, the screen keys (less the screen on show), the theme."""

from __future__ import annotations

from typing import ClassVar

from textual.app import App
from textual.binding import BindingType
from textual.screen import Screen

from rover_tui.app import SCREENS_BY_KEY, RoverApp
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen

_KINDS: dict[str, type[Screen[None]]] = {
    "mission": MissionScreen, "live": LiveScreen, "site": SiteScreen, "logs": LogsScreen}
assert set(_KINDS) == set(SCREENS_BY_KEY.values())


class OperatorKeysApp(App[None]):
    """``RoverApp``'s bindings; its actions do nothing here (no link, no other screens)."""

    BINDINGS: ClassVar[list[BindingType]] = RoverApp.BINDINGS

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "show" and parameters and self.screen_stack:
            return not isinstance(self.screen, _KINDS[str(parameters[0])])
        return True

    def action_estop(self) -> None:
        self.notify("E-STOP (snapshot app: nothing sent)")

    def action_show(self, name: str) -> None:
        pass

    def action_toggle_theme(self) -> None:
        self.theme = "textual-light" if self.theme == "textual-dark" else "textual-dark"
