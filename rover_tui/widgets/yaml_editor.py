"""The mission YAML editor: a TextArea that marks the lines the validator complains about.

Plain text (no syntax highlighting): YAML highlighting in Textual needs the optional
tree-sitter packages, which the operator's install does not have; the issue-line marks and
the issues panel carry the information that matters.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import ClassVar

from rich.text import Text
from textual.widgets import TextArea

__all__ = ["YamlEditor"]


class YamlEditor(TextArea):
    """TextArea with line numbers, issue-line marks and whole-buffer replace with undo."""

    COMPONENT_CLASSES: ClassVar[set[str]] = TextArea.COMPONENT_CLASSES | {
        "yaml-editor--issue-line"
    }
    DEFAULT_CSS = """
    YamlEditor {
        & > .yaml-editor--issue-line {
            background: $error 30%;
            text-style: underline;
        }
    }
    """

    def __init__(self, text: str = "", *, name: str | None = None, id: str | None = None) -> None:
        super().__init__(
            text,
            name=name,
            id=id,
            soft_wrap=True,
            show_line_numbers=True,
            tab_behavior="focus",
        )
        self._issue_lines: frozenset[int] = frozenset()

    @property
    def issue_lines(self) -> frozenset[int]:
        """1-based line numbers currently marked."""
        return self._issue_lines

    def set_issue_lines(self, lines: Iterable[int]) -> None:
        """Mark these 1-based lines (an empty iterable clears the marks)."""
        new = frozenset(lines)
        if new != self._issue_lines:
            self._issue_lines = new
            self.notify_style_update()  # the line cache does not know about our marks
            self.refresh()

    def get_line(self, line_index: int) -> Text:
        line = super().get_line(line_index)
        if line_index + 1 in self._issue_lines:
            line.stylize(self.get_component_rich_style("yaml-editor--issue-line"))
        return line

    def replace_all(self, text: str) -> None:
        """Replace the whole buffer as one edit, so ctrl+z brings the old text back."""
        if text != self.text:
            self.replace(text, (0, 0), self.document.end, maintain_selection_offset=False)

    def go_to_line(self, line: int, column: int | None = None) -> None:
        """Put the cursor on a 1-based line (and column), scrolled into view."""
        row = max(0, min(line - 1, self.document.line_count - 1))
        col = 0 if column is None else max(0, column - 1)
        self.move_cursor((row, col), center=True)
