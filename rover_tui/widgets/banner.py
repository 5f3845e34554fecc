"""The status banner on every screen: the rover's state colour and anything alarming.

Normally one line, coloured by the rover's RunState (``-state-running`` ...): the e-stop
key (first, so that no footer, however long, can hide it), the state word, the step, the
plan and the link's pulse. With an alarm (link lost, e-stop,
fault, authentication) it grows to one line per alarm on an error background, each line
starting with a glyph and an upper-case title, so it is impossible to miss and also reads
in a monochrome terminal. While the link is lost the state reads ``last known: RUNNING
(3.2 s ago)`` in italics (``RoverView.state_label``), so a frozen state is not taken for a
live one, and the link's pulse is left out (the alarm line says what happened). A line
never wraps: on a narrow terminal it is cut at the end with an ellipsis, so the e-stop
key, the state and each alarm's title stay in view. The app sets it with ``show(view)``
(attributes down).
"""

from __future__ import annotations

from rich.text import Text

from rover_tui.host.view import AlarmKind, RoverView
from rover_tui.widgets.live_text import LiveText

__all__ = ["StatusBanner", "banner_text"]

_GLYPH = {
    AlarmKind.LINK_LOST: "⚠",
    AlarmKind.ESTOP: "■",
    AlarmKind.FAULT: "✖",
    AlarmKind.AUTH: "⚠",
    AlarmKind.PROTOCOL: "⚠",
}
_STATE_GLYPH = {"RUNNING": "▶", "PAUSED": "⏸", "COMPLETED": "✔", "ABORTED": "✖",
                "E-STOPPED": "■", "FAULT": "✖", "LOADED": "●", "IDLE": "○"}


ESTOP_HINT = "f12 E-STOP"
"""Shown first on every banner: the e-stop key, even where a long footer hides it."""


def _summary(view: RoverView, prefix: str) -> Text:
    state = view.state_text
    stale = view.stale  # the link is lost: what follows is the last known, not live
    text = Text(f" {ESTOP_HINT} ", style="bold reverse")
    text.append(f" {prefix}{_STATE_GLYPH.get(state, '·')} {view.state_label}",
                style="bold italic" if stale else "bold")
    t = view.telemetry
    if t is not None:
        text.append(f"  {t.step_text}", style="italic" if stale else "")
    if view.plan_id is not None:
        text.append(f"  plan 0x{view.plan_id:08X}", style="italic" if stale else "")
    if stale:
        return text  # no pulse to show; the LINK LOST line below says why (and it fits 80)
    link = view.link
    text.append("  │  ")
    if link.ready and link.link_ok:
        age = link.heartbeat_age_s
        text.append(f"hb {age:.1f} s" if age is not None else "link ok")
        text.append(f"  loss {100 * link.loss_ratio:.1f} %")
    elif link.transport is not None:
        text.append(f"link {link.transport.value}")
    else:
        text.append("no link")
    return text


def banner_text(view: RoverView | None, *, prefix: str = "") -> Text:
    """The banner's content (one line, plus one per alarm). The most important comes
    first on each line, as a narrow terminal cuts the end off (the widget's CSS: a
    ``rich`` Text's ``no_wrap`` is not used by a Textual ``Static``)."""
    if view is None:
        text = Text(f" {ESTOP_HINT} ", style="bold reverse")
        text.append(f" {prefix}○ starting", style="bold")
        return text
    text = _summary(view, prefix)
    for alarm in view.alarms:
        text.append("\n")
        text.append(f"{_GLYPH[alarm.kind]} {alarm.title}", style="bold reverse")
        text.append(f"  {alarm.detail}")
    return text


class StatusBanner(LiveText):
    """See the module docstring; classes ``-alarm``, ``-estop``, ``-state-<state>``."""

    DEFAULT_CSS = """
    StatusBanner {
        dock: top;
        width: 1fr;
        height: auto;
        max-height: 6;
        padding: 0 1;
        text-wrap: nowrap;  /* each line stays one line: cut at the end, with an ellipsis */
        text-overflow: ellipsis;
        background: $panel;
        color: $text;
        &.-state-running { background: $success-darken-2; }
        &.-state-paused { background: $warning-darken-2; }
        &.-state-completed { background: $primary-darken-2; }
        &.-state-aborted { background: $warning-darken-3; }
        &.-state-estopped { background: $error-darken-1; }
        &.-state-fault { background: $error-darken-1; }
        &.-alarm { background: $error; color: $text; }
        &.-estop { background: $error-darken-1; text-style: bold; }
    }
    """

    def __init__(self, *, prefix: str = "", id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(banner_text(None, prefix=prefix), id=id, classes=classes)
        self._prefix = prefix
        self._state_class = ""

    def show(self, view: RoverView | None) -> None:
        text = banner_text(view, prefix=self._prefix)
        state_class = "" if view is None or view.state is None else (
            "-state-" + view.state.name.lower())
        if state_class != self._state_class:
            if self._state_class:
                self.remove_class(self._state_class)
            if state_class:
                self.add_class(state_class)
            self._state_class = state_class
        alarms = view.alarms if view is not None else ()
        self.set_class(bool(alarms), "-alarm")
        self.set_class(any(a.kind is AlarmKind.ESTOP for a in alarms), "-estop")
        self.show_text(text)
