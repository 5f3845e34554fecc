"""Modal dialogs for files: open (pick one of a folder's YAML files), save as, confirm.

Each returns its answer with ``dismiss`` (a ``ModalScreen[T]``), so the caller pushes it
with a callback. They show what they are given and do no file I/O beyond asking whether a
chosen name exists; reading and writing stay in ``host.drafts``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Input, Label, OptionList, Static
from textual.widgets.option_list import Option

from rover_tui.host.drafts import MissionFileError, YamlFolder
from rover_tui.widgets.footer import ESTOP_BINDING, EstopFirstModal, OperatorFooter

__all__ = ["ConfirmDialog", "OpenFileDialog", "SaveAsDialog", "SaveTarget"]

DIALOG_CSS = """
    align: center middle;
    & > Vertical {
        width: 64;
        max-width: 95%;
        height: auto;
        max-height: 100%;
        overflow-y: auto;
        border: thick $primary;
        background: $surface;
        padding: 0 1;
    }
    & .dialog-title { text-style: bold; width: 1fr; margin: 1 0; }
    & .dialog-detail { width: 1fr; margin-bottom: 1; }
    & .dialog-error { color: $text-error; width: 1fr; height: auto; }
    & .dialog-buttons { height: auto; align-horizontal: right; }
    & .dialog-buttons Button { margin-left: 2; }
"""

_CANCEL = Binding(
    "escape", "cancel", "Cancel", id="dialog.cancel", tooltip="Close the dialog without acting."
)


class OpenFileDialog(EstopFirstModal[Path | None]):
    """Pick one of ``files``; returns its path, or None when cancelled."""

    DEFAULT_CSS = (
        "OpenFileDialog {" + DIALOG_CSS + "& OptionList { height: auto; max-height: 14; } }"
    )
    BINDINGS: ClassVar[list[BindingType]] = [ESTOP_BINDING, _CANCEL]

    def __init__(self, files: Sequence[Path], *, title: str, folder_label: str) -> None:
        super().__init__()
        self._files = tuple(files)
        self._title = title
        self._folder_label = folder_label

    @classmethod
    def of_folder(cls, folder: YamlFolder, *, title: str) -> OpenFileDialog:
        """The dialog over a folder's YAML files, labelled with the folder's name."""
        return cls(folder.list(), title=title, folder_label=f"{folder.folder.name}/")

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self._title, classes="dialog-title")
            if self._files:
                yield Label(
                    f"{len(self._files)} files in {self._folder_label}; enter opens the selected",
                    classes="dialog-detail",
                )
                yield OptionList(*(Option(p.name, id=p.name) for p in self._files), id="files")
            else:
                yield Label(
                    f"No .yaml files in {self._folder_label}.", classes="dialog-error"
                )
            with Horizontal(classes="dialog-buttons"):
                yield Button(
                    "Open", variant="primary", id="open", disabled=not self._files, compact=True
                )
                yield Button("Cancel", id="cancel", compact=True)
        yield OperatorFooter()

    def on_mount(self) -> None:
        if self._files:
            self.query_one("#files", OptionList).highlighted = 0

    @on(OptionList.OptionSelected, "#files")
    def _selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(self._files[event.option_index])

    @on(Button.Pressed, "#open")
    def _open(self) -> None:
        index = self.query_one("#files", OptionList).highlighted
        if index is not None:
            self.dismiss(self._files[index])

    @on(Button.Pressed, "#cancel")
    def action_cancel(self) -> None:
        self.dismiss(None)


@dataclass(frozen=True, slots=True)
class SaveTarget:
    """Where to save, and whether the operator agreed to replace an existing file."""

    path: Path
    overwrite: bool


class SaveAsDialog(EstopFirstModal[SaveTarget | None]):
    """Ask for a file name in ``folder``; confirms before replacing an existing file."""

    DEFAULT_CSS = "SaveAsDialog {" + DIALOG_CSS + "}"
    BINDINGS: ClassVar[list[BindingType]] = [ESTOP_BINDING, _CANCEL]

    def __init__(self, folder: YamlFolder, *, initial_name: str, folder_label: str) -> None:
        super().__init__()
        self._folder = folder
        self._initial_name = initial_name
        self._folder_label = folder_label

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label("Save mission as", classes="dialog-title")
            yield Label(
                f"File name in {self._folder_label} (.yaml is added if missing)",
                classes="dialog-detail",
            )
            yield Input(self._initial_name, placeholder="my-mission.yaml", id="name")
            yield Static("", classes="dialog-error", id="error")
            with Horizontal(classes="dialog-buttons"):
                yield Button("Save", variant="primary", id="save", compact=True)
                yield Button("Cancel", id="cancel", compact=True)
        yield OperatorFooter()

    def on_mount(self) -> None:
        self._check(self._initial_name)

    @on(Input.Changed, "#name")
    def _changed(self, event: Input.Changed) -> None:
        self._check(event.value)

    def _check(self, name: str) -> bool:
        problem = self._folder.name_problem(name)
        self.query_one("#error", Static).update(problem or "")
        self.query_one("#name", Input).set_class(problem is not None, "-invalid")
        self.query_one("#save", Button).disabled = problem is not None
        return problem is None

    @on(Input.Submitted, "#name")
    @on(Button.Pressed, "#save")
    def _save(self) -> None:
        name = self.query_one("#name", Input).value
        if not self._check(name):
            return
        try:
            path = self._folder.path_for(name)
        except MissionFileError as exc:
            self.query_one("#error", Static).update(exc.issue.message)
            return
        if not path.exists():
            self.dismiss(SaveTarget(path, overwrite=False))
            return

        def confirmed(yes: bool | None) -> None:
            if yes:
                self.dismiss(SaveTarget(path, overwrite=True))
            else:
                self.query_one("#error", Static).update(
                    f"{path.name} exists and was not replaced; choose another name"
                )

        self.app.push_screen(
            ConfirmDialog(
                f"Replace {path.name}?",
                f"{path.name} already exists in {self._folder_label}. Replacing it loses "
                "its current content.",
                yes_label="Replace",
                no_label="Keep it",
            ),
            confirmed,
        )

    @on(Button.Pressed, "#cancel")
    def action_cancel(self) -> None:
        self.dismiss(None)


class ConfirmDialog(EstopFirstModal[bool]):
    """A yes/no question; returns True for yes. Escape answers no."""

    DEFAULT_CSS = "ConfirmDialog {" + DIALOG_CSS + "}"
    BINDINGS: ClassVar[list[BindingType]] = [
        ESTOP_BINDING,
        Binding("escape", "answer(False)", "No", id="dialog.no",
                tooltip="Answer no and close the dialog."),
    ]

    def __init__(
        self, question: str, detail: str = "", *, yes_label: str = "Yes", no_label: str = "No"
    ) -> None:
        super().__init__()
        self._question = question
        self._detail = detail
        self._yes = yes_label
        self._no = no_label

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(Text(self._question), classes="dialog-title")
            if self._detail:
                yield Label(Text(self._detail), classes="dialog-detail")
            with Horizontal(classes="dialog-buttons"):
                yield Button(self._yes, variant="warning", id="yes", compact=True)
                yield Button(self._no, variant="primary", id="no", compact=True)
        yield OperatorFooter()

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    @on(Button.Pressed, "#yes")
    def _yes_pressed(self) -> None:
        self.dismiss(True)

    @on(Button.Pressed, "#no")
    def _no_pressed(self) -> None:
        self.dismiss(False)

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)
