"""Modal forms of the structured mission editor: choose a step kind, edit one step.

The :class:`StepEditor` shows one input per field of the step kind (``step_form.FIELDS``),
checks every keystroke with ``step_form.check_step`` (the nav core's limits and messages,
the step checked in place in the mission, the path against the site) and shows each
message under its field; an empty required field waits to be called an error until the
operator types in it or tries to submit (``StepCheck.shown_field_errors``). It returns the
new step only when it is valid.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, Input, Label, OptionList, Static
from textual.widgets.option_list import Option

from rover_tui.host.step_form import (
    FIELDS,
    KINDS,
    StepCheck,
    StepKind,
    check_step,
    initial_values,
)
from rover_tui.nav.mission import Mission, SiteLike, Step
from rover_tui.widgets.file_dialogs import DIALOG_CSS
from rover_tui.widgets.footer import ESTOP_BINDING, EstopFirstModal, OperatorFooter

__all__ = ["StepEditor", "StepKindPicker"]

_KIND_HELP: Mapping[StepKind, str] = {
    "forward": "drive straight along the current heading (cm)",
    "turn": "turn on the spot (degrees, positive = left)",
    "wait": "hold still (seconds)",
    "goto": "turn towards a site point, then drive to it (cm)",
}


class StepKindPicker(EstopFirstModal[StepKind | None]):
    """Which kind of step to add; returns the kind, or None when cancelled."""

    DEFAULT_CSS = (  # wide enough for the longest help line at 80 columns
        "StepKindPicker {" + DIALOG_CSS
        + "& > Vertical { width: 72; } & OptionList { height: auto; } }"
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        ESTOP_BINDING,
        Binding("f", "pick('forward')", "Forward", id="mission.kind.forward",
                tooltip="Add a forward step."),
        Binding("t", "pick('turn')", "Turn", id="mission.kind.turn", tooltip="Add a turn step."),
        Binding("w", "pick('wait')", "Wait", id="mission.kind.wait", tooltip="Add a wait step."),
        Binding("g", "pick('goto')", "Goto", id="mission.kind.goto", tooltip="Add a goto step."),
        Binding("escape", "cancel", "Cancel", id="dialog.cancel",
                tooltip="Close without adding a step."),
    ]

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label("Add a step", classes="dialog-title")
            yield OptionList(
                *(
                    Option(f"[b]{kind[0]}[/b]  {kind:<8} {_KIND_HELP[kind]}", id=kind)
                    for kind in KINDS
                ),
                id="kinds",
            )
        yield OperatorFooter()

    def on_mount(self) -> None:
        self.query_one("#kinds", OptionList).highlighted = 0

    @on(OptionList.OptionSelected, "#kinds")
    def _selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(KINDS[event.option_index])

    def action_pick(self, kind: StepKind) -> None:
        self.dismiss(kind)

    def action_cancel(self) -> None:
        self.dismiss(None)


class StepEditor(EstopFirstModal[Step | None]):
    """Edit (or create) step ``index`` of ``mission``; returns the valid step or None."""

    DEFAULT_CSS = (
        "StepEditor {"
        + DIALOG_CSS
        + """
        & .field { height: auto; margin-bottom: 1; }
        & .field-row { height: 1; }
        & .field-row Label { width: 16; padding: 0 1 0 0; }
        & .field-row Input { width: 1fr; }
        & .field-row Input.-invalid { background: $error 20%; }
        & .field-hint { color: $text-muted; padding-left: 16; height: auto; }
        & .field-error { color: $text-error; padding-left: 16; height: auto; }
        & #other-errors { color: $text-error; height: auto; }
        & .dialog-buttons { dock: bottom; }  /* never scrolled away when the fields overflow */
        &.-short .dialog-title { margin: 0 0 1 0; }  /* a goto form fits 60 x 20 */
        }"""
    )
    # Below 30 rows the title drops its top margin, so a goto form's fields fit 60 x 20.
    VERTICAL_BREAKPOINTS = [(0, "-short"), (30, "-tall")]  # noqa: RUF012
    BINDINGS: ClassVar[list[BindingType]] = [
        ESTOP_BINDING,
        Binding("escape", "cancel", "Cancel", id="dialog.cancel",
                tooltip="Close the form without changing the mission."),
    ]

    def __init__(
        self,
        kind: StepKind,
        mission: Mission,
        index: int,
        *,
        insert: bool,
        site: SiteLike | None = None,
        step: Step | None = None,
    ) -> None:
        super().__init__()
        self._kind = kind
        self._mission = mission
        self._index = index
        self._insert = insert
        self._site = site
        self._values = initial_values(kind, step)
        self._check: StepCheck | None = None
        self._touched: set[str] = set()  # fields the operator has typed in
        self._submitted = False  # an attempt to submit shows every error

    @property
    def check(self) -> StepCheck | None:
        """The last check of the form's fields."""
        return self._check

    def compose(self) -> ComposeResult:
        verb = "New" if self._insert else "Edit"
        with Vertical():
            yield Label(f"{verb} step {self._index + 1}: {self._kind}", classes="dialog-title")
            for spec in FIELDS[self._kind]:
                with Vertical(classes="field"):
                    with Horizontal(classes="field-row"):
                        yield Label(f"{spec.label} ({spec.unit})")
                        yield Input(
                            self._values.get(spec.name, ""),
                            type="number",
                            valid_empty=True,
                            placeholder="" if spec.required else "mission default",
                            compact=True,  # one row per field: a goto form fits 80 x 24
                            id=f"field-{spec.name}",
                        )
                    yield Static(spec.hint, classes="field-hint")
                    yield Static("", classes="field-error", id=f"error-{spec.name}")
            yield Static("", id="other-errors")
            with Horizontal(classes="dialog-buttons"):
                yield Button("OK", variant="primary", id="ok", compact=True)
                yield Button("Cancel", id="cancel", compact=True)
        yield OperatorFooter()

    def on_mount(self) -> None:
        self._recheck()

    def _field_values(self) -> dict[str, str]:
        return {
            spec.name: self.query_one(f"#field-{spec.name}", Input).value
            for spec in FIELDS[self._kind]
        }

    def _recheck(self) -> StepCheck:
        check = check_step(
            self._kind,
            self._field_values(),
            self._mission,
            self._index,
            insert=self._insert,
            site=self._site,
        )
        self._check = check
        shown = check.shown_field_errors(self._touched, submitted=self._submitted)
        for spec in FIELDS[self._kind]:
            message = shown.get(spec.name, "")
            error = self.query_one(f"#error-{spec.name}", Static)
            error.update(message)
            error.display = bool(message)
            self.query_one(f"#field-{spec.name}", Input).set_class(bool(message), "-invalid")
        other = self.query_one("#other-errors", Static)
        other.update("\n".join(check.other_errors))
        other.display = bool(check.other_errors)
        # OK stays enabled while the only problems are not shown yet: pressing it is an
        # attempt to submit, which shows them.
        self.query_one("#ok", Button).disabled = bool(shown or check.other_errors)
        return check

    @on(Input.Changed)
    def _changed(self, event: Input.Changed) -> None:
        if event.input.id is not None:
            self._touched.add(event.input.id.removeprefix("field-"))
        self._recheck()

    @on(Input.Submitted)
    @on(Button.Pressed, "#ok")
    def _submit(self) -> None:
        self._submitted = True
        check = self._recheck()
        if check.ok:
            self.dismiss(check.step)

    @on(Button.Pressed, "#cancel")
    def action_cancel(self) -> None:
        self.dismiss(None)
