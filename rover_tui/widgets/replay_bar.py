"""The replay bar: which log, where in it, how fast, and the keys (Live screen, replay).

``ReplayStatus`` is what the app passes down (no player object reaches the widget).
"""

from __future__ import annotations

from dataclasses import dataclass

from rich.text import Text

from rover_tui.widgets.live_text import LiveText

__all__ = ["ReplayBar", "ReplayStatus", "replay_text"]

_CELLS = 20


@dataclass(frozen=True, slots=True)
class ReplayStatus:
    name: str
    position_s: float
    duration_s: float
    speed: float
    playing: bool
    key_matches: bool


def _clock(t_s: float) -> str:
    m, s = divmod(max(0.0, t_s), 60.0)
    return f"{int(m):02d}:{s:04.1f}"


def replay_text(st: ReplayStatus) -> Text:
    frac = st.position_s / st.duration_s if st.duration_s > 0 else 1.0
    filled = round(_CELLS * min(1.0, frac))
    text = Text("▶ PLAYING " if st.playing else "⏸ PAUSED  ", style="bold")
    text.append(f"replay {st.name}  {_clock(st.position_s)} / {_clock(st.duration_s)}  "
                f"×{st.speed:g}  ")
    text.append("█" * filled + "░" * (_CELLS - filled))
    if not st.key_matches:
        text.append("  recorded with another key: frames will not verify", style="bold red")
    return text


class ReplayBar(LiveText):
    DEFAULT_CSS = """
    ReplayBar {
        height: 1;
        padding: 0 1;
        background: $secondary-darken-2;
        color: $text;
        display: none;
        &.-shown { display: block; }
    }
    """

    def show(self, status: ReplayStatus | None) -> None:
        self.set_class(status is not None, "-shown")
        if status is not None:
            self.show_text(replay_text(status))
