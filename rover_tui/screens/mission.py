"""The Mission screen: plan a mission as a step list and as YAML, see its path, upload it.

Mounting (for the app)::

    screen = MissionScreen(site, missions_dir, DraftStore(state_dir), initial_path=None)
    app.push_screen(screen)        # or install it as a named / mode screen

    # messages it posts (they bubble to the app):
    #   MissionScreen.MissionChanged(mission | None, issues)   the valid mission changed
    #   MissionScreen.UploadRequested(mission, yaml_text)  operator asked to upload
    # what the app calls:
    screen.show_upload_status(UploadStatus.uploading(3, 8))   # ... accepted / refused / failed
    screen.set_site(site)           # after SiteScreen.SiteChanged

How it works. The YAML editor's text is the document: it is what Save writes, byte for
byte, and what the draft store autosaves. Typing re-validates after ``validate_delay_s``
with the nav core's ``validate``; when the text is valid the step list, the plot and
``mission`` follow it, otherwise the list keeps the last valid mission and is marked
stale and the issues panel lists every problem (selecting one moves the cursor to its
line). Structured edits (add, edit, delete, move a step) are checked by
``host.step_form`` before they are applied, then rewrite the YAML with
``dump_mission`` as one undoable edit. The screen never touches the link: an upload is a
message, its progress comes back through :meth:`MissionScreen.show_upload_status`.

Open, save, save as and the draft's autosave and restore are in ``screens.mission_files``
(mixed in); what the screen decides about the text (validity, the plan drawn, the status
verdict, an outdated upload) is UI-free in ``host.mission_check``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal
from textual.message import Message
from textual.timer import Timer
from textual.widgets import Static, Tab, Tabs

from rover_tui.errors import Issue
from rover_tui.host.drafts import DraftStore, MissionFileError, YamlFolder
from rover_tui.host.formatting import step_kind
from rover_tui.host.mission_check import (
    check_mission_text,
    new_mission_text,
    not_uploadable,
    plan_differs,
    plan_for,
    verdict_text,
)
from rover_tui.host.step_form import (
    StepKind,
    delete_step,
    edit_problems,
    insert_step,
    move_step,
    replace_step,
)
from rover_tui.nav.mission import Mission, Plan, Step, dump_mission
from rover_tui.nav.site import Site
from rover_tui.screens.mission_files import MissionFileActions
from rover_tui.widgets.footer import EstopFirst, OperatorFooter
from rover_tui.widgets.issues_panel import IssuesPanel
from rover_tui.widgets.site_plot import SitePlot
from rover_tui.widgets.step_editor import StepEditor, StepKindPicker
from rover_tui.widgets.step_list import StepList
from rover_tui.widgets.upload_status import UploadState, UploadStatus, UploadStatusBar
from rover_tui.widgets.yaml_editor import YamlEditor

__all__ = ["MissionScreen"]

WIDE_COLS = 100
"""From this terminal width the list, the YAML and the plot sit side by side."""
XWIDE_COLS = 140
"""From this width the plot gets the larger share."""

_PANES = ("steps", "yaml", "plot")


class MissionScreen(MissionFileActions, EstopFirst[None]):
    """Plan, check, save and upload a mission (see the module docstring)."""

    CSS_PATH = "mission.tcss"
    # Textual declares it as an instance-level Optional, so ClassVar cannot be used here.
    HORIZONTAL_BREAKPOINTS = [  # noqa: RUF012
        (0, "-narrow"),
        (WIDE_COLS, "-wide"),
        (XWIDE_COLS, "-xwide"),
    ]
    AUTO_FOCUS = "#steps"
    # After f12: upload, and (narrow) the pane switch, before the step list's keys.
    FOOTER_FIRST = ("f5", "f3")

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("ctrl+o", "open", "Open", id="mission.open",
                tooltip="Open a mission from the missions folder."),
        Binding("ctrl+s", "save", "Save", id="mission.save",
                tooltip="Save the YAML exactly as shown to its file (asks for a name if new)."),
        Binding("f2", "save_as", "Save as", id="mission.save_as",
                tooltip="Save the YAML under a new name (asks before replacing a file)."),
        Binding("f5", "upload", "Upload", id="mission.upload",
                tooltip="Upload the mission to the rover (only when it has no issues)."),
        Binding("f3", "next_pane", "Pane", id="mission.next_pane",
                tooltip="Show the next of steps / YAML / plot (narrow terminals)."),
    ]

    @dataclass
    class UploadRequested(Message):
        """The operator asked to upload ``mission``; posted only for a valid mission.

        ``yaml_text`` is the editor's text it was parsed from (for the log / the rover's
        copy); ``mission`` is what to encode (``nav.mission.encode_plan``).
        """

        mission: Mission
        yaml_text: str

    @dataclass
    class MissionChanged(Message):
        """The valid mission changed: the mission Upload would send now, or None while
        the YAML has issues (then ``issues`` lists them). Posted once after mounting,
        then whenever the mission or its issues change."""

        mission: Mission | None
        issues: tuple[Issue, ...] = ()

    def __init__(
        self,
        site: Site,
        missions_dir: Path,
        drafts: DraftStore | None = None,
        initial_path: Path | None = None,
        *,
        validate_delay_s: float = 0.2,
        autosave_delay_s: float = 0.5,
        name: str | None = None,
        id: str | None = None,
        classes: str | None = None,
    ) -> None:
        """
        Args:
            site: anchors and boundary the mission is checked against and drawn over.
            missions_dir: the folder Open lists and Save as writes to.
            drafts: where the editor buffer is autosaved (None: no autosave, no restore).
            initial_path: a mission file to open; None starts a new mission.
            validate_delay_s: pause after the last keystroke before re-validating.
            autosave_delay_s: pause after the last keystroke before autosaving the draft.
        """
        super().__init__(name=name, id=id, classes=classes)
        self._site = site
        self._folder = YamlFolder(missions_dir)
        self._drafts = drafts
        self._validate_delay_s = validate_delay_s
        self._autosave_delay_s = autosave_delay_s
        self._path: Path | None = None
        self._open_error: MissionFileError | None = None
        text = new_mission_text()
        if initial_path is not None:
            try:
                text = self._folder.read(initial_path)
                self._path = Path(initial_path)
            except MissionFileError as exc:
                self._open_error = exc  # shown once mounted; a new mission meanwhile
        self._initial_text = text
        self._clean_text = text
        self._validated_text: str | None = None
        self._mission: Mission | None = None  # the last valid mission
        self._current: Mission | None = None  # valid now (None while the YAML has issues)
        self._plan: Plan | None = None
        self._issues: tuple[Issue, ...] = ()
        # The last MissionChanged payload: (mission, issues).
        self._posted: tuple[Mission | None, tuple[Issue, ...]] | None = None
        self._upload_status = UploadStatus.idle()
        self._validate_timer: Timer | None = None
        self._autosave_timer: Timer | None = None
        self._draft_decided = drafts is None
        self._draft_written = False
        self._yaml: YamlEditor | None = None  # kept: the buffer outlives the DOM at unmount

    # ------------------------------------------------------------------ compose
    def compose(self) -> ComposeResult:
        yield Static(id="mission-status")
        yield UploadStatusBar(id="upload-status")
        yield Tabs(
            Tab("Steps", id="tab-steps"),
            Tab("YAML", id="tab-yaml"),
            Tab("Plot", id="tab-plot"),
            id="mission-tabs",
        )
        with Horizontal(id="mission-body", classes="-pane-steps"):
            yield StepList(id="steps")
            self._yaml = YamlEditor(self._initial_text, id="yaml")
            yield self._yaml
            yield SitePlot(self._site, id="plot")
        yield IssuesPanel(id="issues", clean_text="✔ No issues: the mission can be uploaded")
        yield OperatorFooter()

    def on_mount(self) -> None:
        self.query_one("#plot", SitePlot).border_title = "Plan"
        self.query_one("#upload-status", UploadStatusBar).status = self._upload_status
        self._revalidate(force=True)
        if self._open_error is not None:
            self.notify(str(self._open_error), title="Cannot open the mission", severity="error")
        self.call_after_refresh(self._offer_draft)

    def on_screen_suspend(self) -> None:
        # Leaving the screen: what was typed within the validation pause is checked now,
        # so an upload from another screen never sends a mission the editor has left.
        self._revalidate()

    def on_unmount(self) -> None:
        if self._autosave_timer is not None:
            self._autosave_timer.stop()
            self._autosave()

    # ------------------------------------------------------------------ public API
    # Every method may be called before the screen is first shown (an installed screen is
    # not mounted yet): the values are kept and shown when it mounts.
    @property
    def site(self) -> Site:
        return self._site

    @property
    def path(self) -> Path | None:
        """The mission file the editor belongs to (None: never saved)."""
        return self._path

    @property
    def yaml_text(self) -> str:
        """The editor's text, exactly."""
        return self._yaml.text if self._yaml is not None else self._initial_text

    @property
    def mission(self) -> Mission | None:
        """The last valid mission (what the step list shows, stale or not)."""
        return self._mission

    @property
    def current_mission(self) -> Mission | None:
        """The mission the editor's text is now; None while it has issues."""
        return self._current

    @property
    def issues(self) -> tuple[Issue, ...]:
        return self._issues

    @property
    def stale(self) -> bool:
        """True while the YAML has issues (the list and plot show the last valid mission)."""
        return self._current is None

    @property
    def dirty(self) -> bool:
        """True when the editor differs from the file on disk (or the new-mission text)."""
        return self.yaml_text != self._clean_text

    @property
    def upload_status(self) -> UploadStatus:
        return self._upload_status

    def show_upload_status(self, status: UploadStatus) -> None:
        """Show how the app's upload is going (idle, uploading k/N, accepted, ...)."""
        self._upload_status = status
        if self.is_mounted:
            bar = self.query_one("#upload-status", UploadStatusBar)
            bar.status = status
            bar.outdated = self._upload_outdated()

    def set_site(self, site: Site) -> None:
        """Check and draw the mission against another site."""
        self._site = site
        if self.is_mounted:
            self.query_one("#plot", SitePlot).set_site(site)
            self._revalidate(force=True)

    def set_yaml(self, text: str) -> None:
        """Replace the editor's text (one undoable edit) and validate it now."""
        if not self.is_mounted:
            self._initial_text = text
            return
        self._editor.replace_all(text)
        self._revalidate()

    def revalidate(self) -> None:
        """Validate the editor's text now instead of after the typing pause."""
        if self.is_mounted:
            self._revalidate()

    # ------------------------------------------------------------------ validation
    @property
    def _editor(self) -> YamlEditor:
        assert self._yaml is not None, "the editor exists once the screen is composed"
        return self._yaml

    def _filename(self) -> str:
        return self._path.name if self._path is not None else "new mission"

    def _revalidate(self, *, force: bool = False, select: int | None = None) -> None:
        if self._validate_timer is not None:
            self._validate_timer.stop()
            self._validate_timer = None
        text = self._editor.text
        if text == self._validated_text and not force:
            return
        self._validated_text = text
        self._issues, current = check_mission_text(text, self._filename(), self._site)
        self._current = current
        if current is not None:
            self._mission = current
            self._plan = plan_for(current)
        self._render_state(select)
        if self._posted is None or self._posted != (current, self._issues):
            self._posted = (current, self._issues)
            self.post_message(self.MissionChanged(current, self._issues))

    def _render_state(self, select: int | None = None) -> None:
        steps = self.query_one("#steps", StepList)
        steps.show(self._mission, select=select)
        steps.stale = self.stale
        plot = self.query_one("#plot", SitePlot)
        plot.set_plan(self._plan if self._mission is not None else None, stale=self.stale)
        plot.border_subtitle = plot.legend()
        if self._mission is not None and self._mission.start is None:
            plot.border_title = "Plan (no start: drawn from the origin facing +x)"
        else:
            plot.border_title = "Plan"
        self.query_one("#issues", IssuesPanel).show_issues(self._issues)
        self._editor.set_issue_lines(i.line for i in self._issues if i.line is not None)
        self._editor.border_title = self._editor_title()
        self._show_status()
        self.query_one("#upload-status", UploadStatusBar).outdated = self._upload_outdated()

    def _where(self) -> str:
        return self._filename() + (" ● modified" if self.dirty else "")

    def _editor_title(self) -> str:
        return f"YAML · {self._where()}"

    def _show_status(self) -> None:
        status = self.query_one("#mission-status", Static)
        where = self._where()
        verdict = verdict_text(self._current, self._plan, self._issues)
        status.update(f"{where}  │  {verdict}  │  site {self._site.name}")
        status.set_class(self._current is None, "-invalid")

    def _upload_outdated(self) -> bool:
        status = self._upload_status
        return status.state is UploadState.ACCEPTED and plan_differs(status.plan_id,
                                                                      self._current)

    # ------------------------------------------------------------------ editor events
    @on(YamlEditor.Changed, "#yaml")
    def _text_changed(self) -> None:
        if self._validate_timer is not None:
            self._validate_timer.stop()
        self._validate_timer = self.set_timer(self._validate_delay_s, self._revalidate)
        if self._drafts is not None and self._draft_decided:
            if self._autosave_timer is not None:
                self._autosave_timer.stop()
            self._autosave_timer = self.set_timer(self._autosave_delay_s, self._autosave)
        self._editor.border_title = self._editor_title()

    # ------------------------------------------------------------------ issues
    @on(IssuesPanel.IssueSelected, "#issues")
    def _issue_selected(self, event: IssuesPanel.IssueSelected) -> None:
        issue = event.issue
        if issue.line is None:
            what = f"'{issue.field}'" if issue.field else "the whole mission"
            self.notify(f"This issue is about {what}, not one line.", title="Issue")
            return
        self._show_pane("yaml")
        self._editor.go_to_line(issue.line, issue.column)
        self._editor.focus()

    # ------------------------------------------------------------------ structured edits
    def _editable(self) -> Mission | None:
        if self._current is None:
            self.notify(
                "The YAML has issues: fix them (or undo with ctrl+z in the editor) before "
                "editing the step list.",
                title="Steps are stale",
                severity="warning",
            )
            return None
        return self._current

    def _apply(self, mission: Mission, select: int) -> None:
        """Rewrite the YAML from ``mission`` (one undoable edit) and validate it now."""
        self._editor.replace_all(dump_mission(mission))
        self._revalidate(select=select)

    def _refuse(self, what: str, problems: list[str]) -> None:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        self.notify(f"{problems[0]}{more}", title=f"Cannot {what}", severity="warning")

    @on(StepList.StepHighlighted, "#steps")
    def _step_highlighted(self, event: StepList.StepHighlighted) -> None:
        self.query_one("#plot", SitePlot).set_highlight(event.index)

    @on(StepList.AddRequested, "#steps")
    def _add_requested(self, event: StepList.AddRequested) -> None:
        mission = self._editable()
        if mission is None:
            return
        index = event.index

        def picked(kind: StepKind | None) -> None:
            if kind is not None:
                self._edit_step(mission, kind, index, insert=True)

        self.app.push_screen(StepKindPicker(), picked)

    @on(StepList.EditRequested, "#steps")
    def _edit_requested(self, event: StepList.EditRequested) -> None:
        mission = self._editable()
        if mission is None:
            return
        step = mission.steps[event.index]
        self._edit_step(mission, step_kind(step), event.index, insert=False, step=step)

    def _edit_step(
        self,
        mission: Mission,
        kind: StepKind,
        index: int,
        *,
        insert: bool,
        step: Step | None = None,
    ) -> None:
        def done(new: Step | None) -> None:
            if new is None:
                return
            if insert:
                self._apply(insert_step(mission, index, new), index)
            else:
                self._apply(replace_step(mission, index, new), index)

        self.app.push_screen(
            StepEditor(kind, mission, index, insert=insert, site=self._site, step=step), done
        )

    @on(StepList.DeleteRequested, "#steps")
    def _delete_requested(self, event: StepList.DeleteRequested) -> None:
        mission = self._editable()
        if mission is None:
            return
        edited = delete_step(mission, event.index)
        problems = edit_problems(edited, self._site)
        if problems:
            self._refuse(f"delete step {event.index + 1}", problems)
            return
        self._apply(edited, min(event.index, len(edited.steps) - 1))

    @on(StepList.MoveRequested, "#steps")
    def _move_requested(self, event: StepList.MoveRequested) -> None:
        mission = self._editable()
        if mission is None:
            return
        target = event.index + event.offset
        if not 0 <= target < len(mission.steps):
            return  # already first / last
        edited = move_step(mission, event.index, event.offset)
        problems = edit_problems(edited, self._site)
        if problems:
            self._refuse(f"move step {event.index + 1}", problems)
            return
        self._apply(edited, target)

    # ------------------------------------------------------------------ panes
    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "next_pane":
            return self.has_class("-narrow")
        return True

    def on_resize(self) -> None:
        self.refresh_bindings()  # "Next pane" only exists in the narrow layout

    def action_next_pane(self) -> None:
        self.query_one("#mission-tabs", Tabs).action_next_tab()

    def _show_pane(self, pane: str) -> None:
        self.query_one("#mission-tabs", Tabs).active = f"tab-{pane}"

    @on(Tabs.TabActivated, "#mission-tabs")
    def _tab_activated(self, event: Tabs.TabActivated) -> None:
        pane = (event.tab.id or "tab-steps").removeprefix("tab-")
        body = self.query_one("#mission-body")
        for name in _PANES:
            body.set_class(name == pane, f"-pane-{name}")
        if self.has_class("-narrow"):
            if pane == "steps":
                self.query_one("#steps").focus()
            elif pane == "yaml":
                self._editor.focus()

    # ------------------------------------------------------------------ upload
    def action_upload(self) -> None:
        self._revalidate()  # never upload what the typing pause has not checked yet
        mission = self._current
        if mission is None:
            reason = not_uploadable(self._issues)
            self.notify(f"Not uploaded: {reason}", title="Upload", severity="error")
            # Also on the bar, where a refused upload is shown (the toast goes away).
            self.show_upload_status(UploadStatus.failed(reason))
            return
        if self._upload_status.busy:
            self.notify("An upload is already in progress.", title="Upload", severity="warning")
            return
        self.post_message(self.UploadRequested(mission, self._editor.text))
