"""The operator footer: the e-stop key first, on every screen and dialog, at any width.

Textual's ``Footer`` lists ``screen.active_bindings`` in binding-chain order (the focused
widget's keys, then the screen's, then the app's), so on a busy screen the app's f12
binding came last and fell off the right edge of an 80-column terminal. Here:

- :class:`EstopFirst` (a screen base class) puts the e-stop key at the front of the
  screen's active bindings, so every footer (and the keys panel) shows it first;
- :class:`OperatorFooter` shows the e-stop key in the error colour, goes compact below :data:`COMPACT_COLS` columns, drops the
  command-palette hint below :data:`PALETTE_COLS` (ctrl+p still works), and hides the
  keys that no longer fit whole instead of cutting one in half (they all still work;
  the footer lists the most important first).

A modal screen's footer does not see the app's bindings, so a dialog lists
:data:`ESTOP_BINDING` itself (the app's priority binding does the work).
"""

from __future__ import annotations

from typing import ClassVar, TypeVar

from textual import events
from textual.app import ComposeResult
from textual.binding import ActiveBinding, Binding
from textual.screen import ModalScreen, Screen
from textual.widgets import Footer

__all__ = [
    "COMPACT_COLS",
    "ESTOP_BINDING",
    "ESTOP_KEY",
    "PALETTE_COLS",
    "EstopFirst",
    "EstopFirstModal",
    "OperatorFooter",
    "estop_first",
]

_R = TypeVar("_R")

ESTOP_KEY = "f12"
COMPACT_COLS = 140
"""Below this width the footer keys lose their padding."""
PALETTE_COLS = 100
"""Below this width the footer does not show the command-palette key."""

ESTOP_BINDING = Binding(
    ESTOP_KEY, "app.estop", "E-STOP", id="dialog.estop",
    tooltip="Emergency stop (the app's priority key: works on every screen and dialog).")


def estop_first(bindings: dict[str, ActiveBinding],
                first: tuple[str, ...] = (ESTOP_KEY,)) -> dict[str, ActiveBinding]:
    """``bindings`` with the keys in ``first`` (those bound) moved to the front, in that
    order; the e-stop key always leads. Same entries otherwise."""
    lead = (ESTOP_KEY, *(k for k in first if k != ESTOP_KEY))
    front = {k: bindings[k] for k in lead if k in bindings}
    return {**front, **{k: v for k, v in bindings.items() if k not in front}}


class EstopFirst(Screen[_R]):
    """A screen whose footer shows the e-stop key first, then the keys in
    ``FOOTER_FIRST`` (its most important ones), then the rest in Textual's order."""

    FOOTER_FIRST: ClassVar[tuple[str, ...]] = ()

    @property
    def active_bindings(self) -> dict[str, ActiveBinding]:
        return estop_first(super().active_bindings, self.FOOTER_FIRST)


class EstopFirstModal(ModalScreen[_R]):
    """A modal screen whose footer shows the e-stop key first (list ESTOP_BINDING)."""

    @property
    def active_bindings(self) -> dict[str, ActiveBinding]:
        return estop_first(super().active_bindings)


class OperatorFooter(Footer):
    """A ``Footer`` that fits its width (see the module docstring)."""

    DEFAULT_CSS = """
    OperatorFooter.-no-palette FooterKey.-command-palette {
        display: none;
    }
    OperatorFooter.-compact FooterLabel {
        margin: 0 1 0 0;  /* Footer's compact style runs a group's label into the next key */
    }
    OperatorFooter > .-overflow {
        display: none;
    }
    OperatorFooter FooterKey.-estop {
        background: $error;
        .footer-key--key, .footer-key--description {
            background: $error;
            color: $text;
            text-style: bold;
        }
    }
    """

    def compose(self) -> ComposeResult:
        for widget in super().compose():  # as Footer composes them, the e-stop marked
            # a FooterKey, by what it shows (Textual does not export the class)
            if getattr(widget, "key", None) == ESTOP_KEY:
                widget.add_class("-estop")
            yield widget

    def on_resize(self, event: events.Resize) -> None:
        width = event.size.width
        self.compact = width < COMPACT_COLS
        self.set_class(width < PALETTE_COLS, "-no-palette")
        for child in self.children:
            child.remove_class("-overflow")
        self.call_after_refresh(self._hide_overflow)

    async def recompose(self) -> None:
        await super().recompose()
        self.call_after_refresh(self._hide_overflow)

    def _hide_overflow(self, attempts: int = 20) -> None:
        """Hide the first key (or key group) that does not end inside the footer, and
        every one after it, so no key is shown cut in half."""
        if not self.is_attached:
            return
        right = self.region.right
        keys = []
        for child in self.children:
            if child.has_class("-command-palette"):
                if child.display and child.region.width:
                    right = min(right, child.region.x)
            elif child.display and not child.has_class("-overflow"):
                keys.append(child)
        if attempts and any(not child.region.width for child in keys):  # not laid out yet
            self.call_after_refresh(self._hide_overflow, attempts - 1)
            return
        overflowing = False
        for child in keys:
            overflowing = overflowing or child.region.right > right
            if overflowing:
                child.add_class("-overflow")
