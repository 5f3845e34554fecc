"""A list of the nav core's issues (mission or site file), each with where it is.

Selecting an issue posts :class:`IssuesPanel.IssueSelected`; the Mission screen moves the
YAML editor's cursor to the issue's line. The panel only shows what it is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rich.text import Text
from textual.message import Message
from textual.widgets import OptionList
from textual.widgets.option_list import Option

from rover_tui.errors import Issue
from rover_tui.host.formatting import issue_location

__all__ = ["IssuesPanel"]


class IssuesPanel(OptionList):
    """Issues, one option each: location (line, step; file and field if asked) and message."""

    DEFAULT_CSS = """
    IssuesPanel {
        &.-clean { color: $text-success; }
    }
    """

    @dataclass
    class IssueSelected(Message):
        issues_panel: IssuesPanel
        issue: Issue

        @property
        def control(self) -> IssuesPanel:
            return self.issues_panel

    def __init__(
        self,
        *,
        with_file: bool = False,
        clean_text: str = "✔ No issues",
        title: str = "Issues",
        name: str | None = None,
        id: str | None = None,
    ) -> None:
        super().__init__(name=name, id=id)
        self._with_file = with_file
        self._clean_text = clean_text
        self._title = title
        self._issues: tuple[Issue, ...] = ()

    def on_mount(self) -> None:
        self.show_issues(self._issues)

    @property
    def issues(self) -> tuple[Issue, ...]:
        return self._issues

    def show_issues(self, issues: Sequence[Issue], *, title: str | None = None) -> None:
        """Replace the list (and the title, if given); an empty list shows the clean text."""
        if title is not None:
            self._title = title
        self._issues = tuple(issues)
        self.clear_options()
        if not self._issues:
            self.add_option(Option(Text(self._clean_text), disabled=True))
        else:
            self.add_options(
                Option(self._prompt(issue), id=f"issue-{i}") for i, issue in enumerate(self._issues)
            )
        self.set_class(not self._issues, "-clean")
        self.set_class(bool(self._issues), "-has-issues")
        self.border_title = f"{self._title} ({len(self._issues)})" if self._issues else self._title

    def _prompt(self, issue: Issue) -> Text:
        text = Text()
        where = issue_location(issue, with_file=self._with_file)
        text.append("✖ ", style="bold red")
        if where:
            text.append(where, style="bold")
            text.append("  ")
        text.append(issue.message)
        return text

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        if self._issues and event.option_index < len(self._issues):
            self.post_message(self.IssueSelected(self, self._issues[event.option_index]))
