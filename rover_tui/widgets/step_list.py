"""The mission's steps as a table, one row per step: number, kind, value, speed.

Attributes down, messages up: the screen gives it a mission with :meth:`StepList.show`
and marks it stale when the YAML no longer parses; the list never edits the mission
itself, it asks for edits with messages (``AddRequested``, ``EditRequested``,
``DeleteRequested``, ``MoveRequested``) that the screen validates and applies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from rich.text import Text
from textual.binding import Binding, BindingType
from textual.message import Message
from textual.reactive import reactive
from textual.widgets import DataTable

from rover_tui.host.formatting import step_kind, step_speed_text, step_value_text
from rover_tui.nav.mission import Mission

__all__ = ["StepList"]


class _StepListMessage(Message):
    """Base of the list's messages: ``control`` is the list (for ``@on(..., "#id")``)."""

    step_list: StepList

    @property
    def control(self) -> StepList:
        return self.step_list


class StepList(DataTable[Text]):
    """A row-cursor table of mission steps with add/edit/delete/move bindings."""

    DEFAULT_CSS = """
    StepList {
        &.-stale { opacity: 60%; }
    }
    """

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding(
            "a",
            "add",
            "Add",
            id="mission.steps.add",
            tooltip="Add a step after the selected one (choose forward, turn, wait or goto).",
        ),
        Binding(
            "e,enter",
            "edit",
            "Edit",
            key_display="e",
            id="mission.steps.edit",
            tooltip="Edit the selected step in a form that checks every field.",
        ),
        Binding(
            "d,delete",
            "delete",
            "Delete",
            key_display="d",
            id="mission.steps.delete",
            tooltip="Delete the selected step.",
        ),
        Binding(
            "shift+up",
            "move(-1)",
            "Move",
            key_display="⇧↑↓",  # one footer entry for both directions
            id="mission.steps.move_up",
            tooltip="Move the selected step one place earlier (shift+down: later).",
        ),
        Binding(
            "shift+down",
            "move(1)",
            "Move down",
            show=False,
            id="mission.steps.move_down",
            tooltip="Move the selected step one place later.",
        ),
    ]

    stale: reactive[bool] = reactive(False, init=False)
    """True while the YAML has errors: the rows are the last valid mission."""

    @dataclass
    class AddRequested(_StepListMessage):
        """Add a step before ``index`` (``index == len(steps)`` appends)."""

        step_list: StepList
        index: int

    @dataclass
    class EditRequested(_StepListMessage):
        step_list: StepList
        index: int

    @dataclass
    class DeleteRequested(_StepListMessage):
        step_list: StepList
        index: int

    @dataclass
    class MoveRequested(_StepListMessage):
        step_list: StepList
        index: int
        offset: int

    @dataclass
    class StepHighlighted(_StepListMessage):
        """The cursor is on step ``index`` (0-based), or None when there are no steps."""

        step_list: StepList
        index: int | None

    def __init__(self, *, name: str | None = None, id: str | None = None) -> None:
        super().__init__(name=name, id=id, cursor_type="row", zebra_stripes=True)
        self._mission: Mission | None = None

    def on_mount(self) -> None:
        self.add_column("#", key="n")
        self.add_column("Step", key="kind")
        self.add_column("Value", key="value")
        self.add_column("Speed", key="speed")
        self._update_titles()

    @property
    def mission(self) -> Mission | None:
        """The mission the rows show."""
        return self._mission

    @property
    def selected_index(self) -> int | None:
        """0-based index of the step under the cursor; None when the list is empty."""
        if self._mission is None or not self._mission.steps:
            return None
        return min(self.cursor_row, len(self._mission.steps) - 1)

    def show(self, mission: Mission | None, *, select: int | None = None) -> None:
        """Show ``mission``'s steps; keep the cursor's row, or move it to ``select``."""
        keep = self.cursor_row if select is None else select
        self._mission = mission
        self.clear()
        if mission is not None:
            for n, step in enumerate(mission.steps, start=1):
                speed, explicit = step_speed_text(step, mission)
                self.add_row(
                    Text(str(n), justify="right"),
                    Text(step_kind(step)),
                    Text(step_value_text(step)),
                    Text(speed if explicit else f"({speed})" if speed else "",
                         style="" if explicit else "dim"),
                    key=str(n),
                )
        if self.row_count:
            self.move_cursor(row=max(0, min(keep, self.row_count - 1)), animate=False)
        self._update_titles()
        self.post_message(self.StepHighlighted(self, self.selected_index))

    def watch_stale(self) -> None:
        self.set_class(self.stale, "-stale")
        self._update_titles()

    def _update_titles(self) -> None:
        count = 0 if self._mission is None else len(self._mission.steps)
        self.border_title = f"Steps ({count})"
        if self.stale:
            self.border_subtitle = "stale: fix the YAML"
        else:
            self.border_subtitle = "(speed): mission default" if count else ""

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        event.stop()
        self.post_message(self.StepHighlighted(self, self.selected_index))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()  # enter is our "edit" binding; the table's own select is not used

    def action_add(self) -> None:
        index = self.selected_index
        self.post_message(self.AddRequested(self, 0 if index is None else index + 1))

    def action_edit(self) -> None:
        if (index := self.selected_index) is not None:
            self.post_message(self.EditRequested(self, index))

    def action_delete(self) -> None:
        if (index := self.selected_index) is not None:
            self.post_message(self.DeleteRequested(self, index))

    def action_move(self, offset: int) -> None:
        if (index := self.selected_index) is not None:
            self.post_message(self.MoveRequested(self, index, offset))
