"""The operator footer: the e-stop key first, on every screen and dialog, at any width.

Textual's ``Footer`` lists ``screen.active_bindings`` in binding-chain order (the focused
widget's keys, then the screen's, then the app's), so on a busy screen the app's f12
binding came last and fell off the right edge of an 80-column terminal. Here:

- :class:`EstopFirst` (a screen base class) puts the e-stop key at the front of the
  screen's active bindings, so every footer (and the keys panel) shows it first;
- :class:`OperatorFooter` shows the e-stop key in the error colour, goes compact below
  :data:`COMPACT_COLS` columns and drops the command-palette hint below
  :data:`PALETTE_COLS` (ctrl+p still works);
- a footer whose keys do not fit one row, at any width (the Mission screen's do not at
  80 columns), takes :data:`MAX_ROWS` rows instead, the keys flowing on in the same order,
  so the run keys, the upload and the screen keys stay visible; it then also lists the
  quit key (Textual hides it, and the palette that would show it has no room either), if
  that costs no extra row. Keys that fit one row but for the palette hint keep one row
  and drop the hint: a key is worth more than the hint, the hint less than a row of the
  screen. Keys that do not fit even two rows are hidden whole, not cut in half (they all
  still work; the footer lists the most important first).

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
    "EstopFirst",
    "EstopFirstModal",
    "FooterRow",
    "OperatorFooter",
    "estop_first",
    "fits_one_row",
    "split_rows",
]

_R = TypeVar("_R")

ESTOP_KEY = "f12"
COMPACT_COLS = 140
"""Below this width the footer keys lose their padding."""
PALETTE_COLS = 100
"""Below this width the footer does not show the command-palette key."""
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
    """One row of a footer that takes more than one (its keys do not fit one row)."""

    DEFAULT_CSS = """
    FooterRow {
        height: 1;
    }
    """


def _item_width(items: list[Widget], *, compact: bool = True) -> int:
    """Cells a footer item takes in the compact style (or Textual's roomier one), with its
    right margin if it has one: a key, or a key group with its label (the same in both
    styles), or the palette key (always drawn compact, docked right)."""
    key = items[0]
    if isinstance(key, KeyGroup):  # padding-left 1, the keys, margin 1; the label, margin 1
        # (pinned textual: a group's keys wait in _pending_children until it is mounted)
        keys = [k for k in key._pending_children if isinstance(k, FooterKey)]
        label = items[1] if len(items) > 1 else None
        text = str(label.content) if isinstance(label, FooterLabel) else ""
        return 2 + sum(cell_len(k.key_display) for k in keys) + cell_len(text) + 1
    assert isinstance(key, FooterKey)
    shown = cell_len(key.key_display)
    if key.has_class("-command-palette"):  # "^p palette", its border and a margin or pad
        return shown + 1 + cell_len(key.description) + 2
    if not key.description:
        return shown + 1 if compact else shown
    if compact:  # "^o Open", margin 1
        return shown + 1 + cell_len(key.description) + 1
    return shown + 2 + cell_len(key.description) + 1  # " ^o Open ", no margin


def fits_one_row(widths: list[int], width: int, *, compact: bool = True) -> bool:
    """Whether items of these ``widths`` (``_item_width``) end inside one row of ``width``
    cells: the last one's right margin (compact style) may fall outside."""
    return sum(widths) - (1 if compact and widths else 0) <= width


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
        self._composed_width: int | None = None  # the width the keys were laid out for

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
        if not self._bindings_ready:
            return  # (Footer shows nothing until then)
        width = self.size.width or self.screen.size.width
        self._composed_width = width
        widgets = list(compose(self, self._keys()))
        palette = [w for w in widgets if w.has_class("-command-palette")]
        keys = [w for w in widgets if not w.has_class("-command-palette")]
        units = _units(keys)
        compact = width < COMPACT_COLS
        one_row = [_item_width(u, compact=compact) for u in units]
        if palette and width >= PALETTE_COLS and fits_one_row(
                [*one_row, _item_width(palette)], width, compact=compact):
            self._one_row(compact)
            yield from widgets  # Textual's footer: the keys, the palette key on the right
            return
        if fits_one_row(one_row, width, compact=compact):
            self._one_row(compact)
            yield from keys  # the palette hint gives way to the keys (ctrl+p still works)
            return
        # More than one row: compact (the rows are counted so), no palette hint.
        self.compact = True
        self.add_class("-rows")
        widths = [_item_width(u) for u in units]
        rows = split_rows(widths, width)
        quit_key = self._quit_key() if len(rows) > 1 else None
        if quit_key is not None:  # only if it costs no row and hides no other key
            with_quit = [*widths, _item_width([quit_key])]
            more = split_rows(with_quit, width)
            if len(more) == len(rows) and fits_one_row(with_quit[sum(more[:-1]):], width):
                units.append([quit_key])
                rows = more
        start = 0
        for count in rows:
            with FooterRow():
                for unit in units[start:start + count]:
                    yield from unit
            start += count

    def _one_row(self, compact: bool) -> None:
        self.compact = compact
        self.remove_class("-rows")

    def on_resize(self, event: events.Resize) -> None:
        width = event.size.width
        self.set_class(width < PALETTE_COLS, "-no-palette")
        if self._bindings_ready and width != self._composed_width:
            # Laid out for another width: whether the keys fit one row may have changed.
            self.compact = width < COMPACT_COLS
            self.call_after_refresh(self.recompose)
            return
        self.compact = width < COMPACT_COLS or self.has_class("-rows")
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
