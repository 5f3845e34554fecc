"""The operator footer: the e-stop key first, on every screen and dialog, at any width.

Textual's ``Footer`` lists ``screen.active_bindings`` in binding-chain order (the focused
widget's keys, then the screen's, then the app's), so on a busy screen the app's f12
binding came last and fell off the right edge of an 80-column terminal. Here:

- :class:`EstopFirst` (a screen base class) puts the e-stop key at the front of the
  screen's active bindings, so every footer (and the keys panel) shows it first;
- :class:`OperatorFooter` shows the e-stop key in the error colour, goes compact below
  :data:`COMPACT_COLS` columns, drops the command-palette hint below :data:`PALETTE_COLS`
  (ctrl+p still works), and hides the keys that no longer fit whole instead of cutting
  one in half (they all still work; the footer lists the most important first);
- below :data:`WRAP_COLS` (a terminal smaller than the 80 columns the screens are laid
  out for) a footer whose keys do not fit one row takes :data:`MAX_ROWS` rows instead,
  the keys flowing on in the same order, so the run keys, the upload and the screen keys
  stay visible; it then also lists the quit key (Textual hides it, and the palette that
  would show it has no room either), if that costs no extra row.

A modal screen's footer does not see the app's bindings, so a dialog lists
:data:`ESTOP_BINDING` itself (the app's priority binding does the work).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import ClassVar, TypeVar

from rich.cells import cell_len
from textual import events
from textual.app import ComposeResult
from textual.binding import ActiveBinding, Binding
from textual.compose import compose
from textual.containers import HorizontalGroup
from textual.screen import ModalScreen, Screen
from textual.widget import Widget
from textual.widgets import Footer
from textual.widgets._footer import FooterKey, FooterLabel, KeyGroup  # pinned textual

__all__ = [
    "COMPACT_COLS",
    "ESTOP_BINDING",
    "ESTOP_KEY",
    "MAX_ROWS",
    "PALETTE_COLS",
    "WRAP_COLS",
    "EstopFirst",
    "EstopFirstModal",
    "FooterRow",
    "OperatorFooter",
    "estop_first",
    "split_rows",
]

_R = TypeVar("_R")

ESTOP_KEY = "f12"
COMPACT_COLS = 140
"""Below this width the footer keys lose their padding."""
PALETTE_COLS = 100
"""Below this width the footer does not show the command-palette key."""
WRAP_COLS = 80
"""Below this width a footer whose keys do not fit one row takes more rows."""
MAX_ROWS = 2
"""The most rows a footer takes (what does not fit them is hidden, least important first)."""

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


def split_rows(widths: list[int], width: int, max_rows: int = MAX_ROWS) -> list[int]:
    """How many of the items (cells each, with their one-cell right margin) go on each
    row of ``width`` cells, in order: a row takes items while they end inside it (the
    margin may fall outside); the last of ``max_rows`` rows takes all the rest (they
    overflow, and the footer hides them)."""
    counts = [0]
    used = 0
    for w in widths:
        if counts[-1] and used + w - 1 > width and len(counts) < max_rows:
            counts.append(0)
            used = 0
        counts[-1] += 1
        used += w
    return counts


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


class FooterRow(HorizontalGroup):
    """One row of a footer that takes more than one (below ``WRAP_COLS``)."""

    DEFAULT_CSS = """
    FooterRow {
        height: 1;
    }
    """


def _item_width(items: list[Widget]) -> int:
    """Cells a footer item takes in the compact style (every footer below ``COMPACT_COLS``
    is compact), with its right margin: a key, or a key group with its label."""
    key = items[0]
    if isinstance(key, KeyGroup):  # padding-left 1, the keys, margin 1; the label, margin 1
        # (pinned textual: a group's keys wait in _pending_children until it is mounted)
        keys = [k for k in key._pending_children if isinstance(k, FooterKey)]
        label = items[1] if len(items) > 1 else None
        text = str(label.content) if isinstance(label, FooterLabel) else ""
        return 2 + sum(cell_len(k.key_display) for k in keys) + cell_len(text) + 1
    assert isinstance(key, FooterKey)
    description = f" {key.description}" if key.description else ""
    return cell_len(key.key_display) + cell_len(description) + 1


def _units(widgets: list[Widget]) -> list[list[Widget]]:
    """The items a row break may not split: a key group stays with its label."""
    units: list[list[Widget]] = []
    for widget in widgets:
        if isinstance(widget, FooterLabel) and units and isinstance(units[-1][-1], KeyGroup):
            units[-1].append(widget)
        else:
            units.append([widget])
    return units


class OperatorFooter(Footer):
    """A ``Footer`` that fits its width (see the module docstring)."""

    DEFAULT_CSS = """
    OperatorFooter.-no-palette FooterKey.-command-palette {
        display: none;
    }
    OperatorFooter.-compact FooterLabel {
        margin: 0 1 0 0;  /* Footer's compact style runs a group's label into the next key */
    }
    OperatorFooter .-overflow {
        display: none;
    }
    OperatorFooter.-rows {
        layout: vertical;
        height: auto;
        max-height: 2;  /* MAX_ROWS */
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

    def __init__(self, *children: Widget, name: str | None = None, id: str | None = None,
                 classes: str | None = None, disabled: bool = False,
                 show_command_palette: bool = True, compact: bool = False) -> None:
        super().__init__(*children, name=name, id=id, classes=classes, disabled=disabled,
                         show_command_palette=show_command_palette, compact=compact)
        self._rows_width: int | None = None  # the width the rows were made for (if any)

    def _keys(self) -> Iterator[Widget]:
        for widget in super().compose():  # as Footer composes them, the e-stop marked
            if isinstance(widget, FooterKey) and widget.key == ESTOP_KEY:
                widget.add_class("-estop")
            yield widget

    def _quit_key(self) -> FooterKey | None:
        """The app's quit key (``show=False`` in Textual), as a footer key."""
        for _node, binding, enabled, tooltip in self.screen.active_bindings.values():
            if binding.action in ("quit", "app.quit"):
                return FooterKey(
                    binding.key, self.app.get_key_display(binding), binding.description,
                    binding.action, disabled=not enabled,
                    tooltip=tooltip or binding.tooltip or binding.description,
                ).data_bind(compact=Footer.compact)
        return None

    def compose(self) -> ComposeResult:
        width = self.size.width or self.screen.size.width
        if width >= WRAP_COLS:
            self._rows_width = None
            self.remove_class("-rows")
            yield from self._keys()
            return
        widgets = [w for w in compose(self, self._keys())
                   if not w.has_class("-command-palette")]  # no room for it here
        units = _units(widgets)
        widths = [_item_width(u) for u in units]
        rows = split_rows(widths, width)
        quit_key = self._quit_key() if len(rows) > 1 else None
        if quit_key is not None:  # only if it costs no row and hides no other key
            more = split_rows([*widths, _item_width([quit_key])], width)
            if len(more) == len(rows) and sum(widths[sum(more[:-1]):]) + _item_width(
                    [quit_key]) - 1 <= width:
                units.append([quit_key])
                rows = more
        self._rows_width = width
        self.set_class(len(rows) > 1, "-rows")
        if len(rows) == 1:
            yield from widgets
            return
        start = 0
        for count in rows:
            with FooterRow():
                for unit in units[start:start + count]:
                    yield from unit
            start += count

    def on_resize(self, event: events.Resize) -> None:
        width = event.size.width
        self.compact = width < COMPACT_COLS
        self.set_class(width < PALETTE_COLS, "-no-palette")
        if self._bindings_ready and (width < WRAP_COLS or self._rows_width is not None) and (
                width != self._rows_width):
            self.call_after_refresh(self.recompose)  # its rows were made for another width
            return
        for child in self.query(".-overflow"):
            child.remove_class("-overflow")
        self.call_after_refresh(self._hide_overflow)

    async def recompose(self) -> None:
        await super().recompose()
        self.call_after_refresh(self._hide_overflow)

    def _hide_overflow(self, attempts: int = 20) -> None:
        """Hide the first key (or key group) that does not end inside its row, and every
        one after it, so no key is shown cut in half."""
        if not self.is_attached:
            return
        rows: list[Widget] = [c for c in self.children if isinstance(c, FooterRow)] or [self]
        placed: list[tuple[Widget, int]] = []  # (item, where its row ends)
        for row in rows:
            right = row.region.right
            for child in row.children:
                if child.has_class("-command-palette") and child.display and (
                        child.region.width):
                    right = min(right, child.region.x)
            for child in row.children:
                if (child.display and not child.has_class("-overflow")
                        and not child.has_class("-command-palette")):
                    placed.append((child, right))
        if attempts and any(not child.region.width for child, _ in placed):  # not laid out
            self.call_after_refresh(self._hide_overflow, attempts - 1)
            return
        overflowing = False
        for child, right in placed:
            overflowing = overflowing or child.region.right > right
            if overflowing:
                child.add_class("-overflow")
