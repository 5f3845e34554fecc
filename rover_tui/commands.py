"""Command palette: the operator actions, the screens and the theme, by name.

Every command calls the same app method its key does, so the palette and the keys cannot
disagree (abort and reset still ask first; the e-stop is sent at once).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

from textual.command import DiscoveryHit, Hit, Hits, Provider

if TYPE_CHECKING:
    from rover_tui.app import RoverApp

__all__ = ["OperatorCommands", "commands_for"]


def commands_for(app: RoverApp) -> list[tuple[str, str, Callable[[], object]]]:
    """(name, help, callback) for every palette command, in menu order."""
    out: list[tuple[str, str, Callable[[], object]]] = [
        ("E-STOP: emergency stop", "Send ESTOP until the rover acknowledges it (f12)",
         app.action_estop),
        ("Upload mission", "Upload the Mission screen's mission to the rover",
         partial(app.operate, "upload")),
        ("Start mission", "Start the uploaded plan", partial(app.operate, "start")),
        ("Pause mission", "Pause the running mission", partial(app.operate, "pause")),
        ("Resume mission", "Resume the paused mission", partial(app.operate, "resume")),
        ("Abort mission", "Stop and end the mission (asks first)",
         partial(app.operate, "abort")),
        ("Reset rover", "Clear a latched e-stop, fault, abort or completion (asks first)",
         partial(app.operate, "reset")),
        ("On link loss: pause", ("The rover pauses a running mission when it loses this "
                                 "link (safety.on_link_lost, until the runner restarts)"),
         partial(app.operate, "link_lost_pause")),
        ("On link loss: continue", ("The rover drives its mission on with no operator when "
                                    "it loses this link (safety.on_link_lost, until the "
                                    "runner restarts)"),
         partial(app.operate, "link_lost_continue")),
    ]
    for name in ("mission", "live", "site", "logs"):
        out.append((f"Show {name.capitalize()} screen", f"Switch to the {name} screen",
                    partial(app.run_action, f"show('{name}')")))
    out.append(("Toggle light/dark theme", "Switch the colour theme", app.action_toggle_theme))
    return out


class OperatorCommands(Provider):
    """The rover's operator actions for the command palette (ctrl+p)."""

    def _commands(self) -> list[tuple[str, str, Callable[[], object]]]:
        from rover_tui.app import RoverApp

        app = self.app
        return commands_for(app) if isinstance(app, RoverApp) else []

    async def discover(self) -> Hits:
        for name, help_text, callback in self._commands():
            yield DiscoveryHit(name, callback, help=help_text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for name, help_text, callback in self._commands():
            score = matcher.match(name)
            if score > 0:
                yield Hit(score, matcher.highlight(name), callback, help=help_text)
