"""A Static for text that changes at a fixed rate (10 Hz) without costing a layout.

``Static.update`` re-lays out the whole screen by default, which at 10 Hz re-renders every
widget (the plot included). ``LiveText.show_text`` skips unchanged text and asks for a
layout only when the number of lines changed (the only way these widgets change size).
"""

from __future__ import annotations

from rich.text import Text
from textual.widgets import Static

__all__ = ["LiveText"]


class LiveText(Static):
    def __init__(self, content: Text | str = "", *, id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(content, id=id, classes=classes)
        self._shown: str | None = None
        self._lines = -1

    def show_text(self, text: Text) -> None:
        plain = text.plain
        if plain == self._shown:
            return
        lines = plain.count("\n") + 1
        self.update(text, layout=lines != self._lines)
        self._shown = plain
        self._lines = lines
