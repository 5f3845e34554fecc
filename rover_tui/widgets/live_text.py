"""A Static for text that changes at a fixed rate (10 Hz) without costing a layout.

``Static.update`` re-lays out the whole screen by default, which at 10 Hz re-renders every
widget (the plot included). ``LiveText.show_text`` skips unchanged text and asks for a
layout only when the text's size changed: its number of lines (the height of every
``height: auto`` widget) or its widest line (the width of a ``width: auto`` one, such as
the range table's text; without it a wider row wraps inside the old width and the last
rows fall off the bottom).
"""

from __future__ import annotations

from rich.cells import cell_len
from rich.text import Text
from textual.widgets import Static

__all__ = ["LiveText"]


class LiveText(Static):
    def __init__(self, content: Text | str = "", *, id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(content, id=id, classes=classes)
        self._shown: str | None = None
        self._text_size = (-1, -1)

    def show_text(self, text: Text) -> None:
        plain = text.plain
        if plain == self._shown:
            return
        lines = plain.split("\n")
        size = (len(lines), max(cell_len(line) for line in lines))
        self.update(text, layout=size != self._text_size)
        self._shown = plain
        self._text_size = size
