"""A tiny app showing the Live screen with a fixed RoverView (snapshot tests)."""

from __future__ import annotations

from rover_tui.host.view import RoverView
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.screens.live import LiveScreen
from rover_tui.widgets.replay_bar import ReplayStatus
from tests.ui.snapshot_apps.operator_keys import OperatorKeysApp


class LiveApp(OperatorKeysApp):
    def __init__(self, view: RoverView, *, theme: str = "textual-dark",
                 replay: ReplayStatus | None = None) -> None:
        super().__init__()
        self._v = view
        self._replay = replay
        self.theme = theme

    def on_mount(self) -> None:
        screen = LiveScreen(DEFAULT_SITE)
        self.push_screen(screen)
        self.call_after_refresh(lambda: screen.show(self._v, self._replay))


if __name__ == "__main__":
    import sys

    from tests.ui.snapshot_apps.live_data import view_in

    LiveApp(view_in(sys.argv[1] if len(sys.argv) > 1 else "running")).run()
