"""The Mission screen's file handling: open, save, save as, and the autosaved draft.

``MissionFileActions`` is mixed into :class:`~rover_tui.screens.mission.MissionScreen` and
holds its ``action_open`` / ``action_save`` / ``action_save_as`` and the draft autosave and
restore offer. They are the screen's dialogs around ``host.drafts`` (which does every byte
of file I/O): which dialog to show, what to ask before text is lost, what to tell the
operator when a write fails. They live apart from the screen's rendering and step editing
because they share nothing with them but the editor's text and the file it belongs to.
The bindings stay on the screen, so the footer is unchanged.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from rover_tui.host.drafts import Draft, DraftStore, MissionFileError, YamlFolder
from rover_tui.widgets.file_dialogs import ConfirmDialog, OpenFileDialog, SaveAsDialog, SaveTarget

if TYPE_CHECKING:
    from textual.timer import Timer

    from rover_tui.errors import Issue
    from rover_tui.widgets.footer import EstopFirst
    from rover_tui.widgets.yaml_editor import YamlEditor

    _ScreenBase = EstopFirst[None]
else:
    _ScreenBase = object  # a plain mixin at run time: the screen's bases stay as they were

__all__ = ["MissionFileActions"]


class MissionFileActions(_ScreenBase):
    """Open / save / save as and the draft, for ``MissionScreen`` (see the module docstring)."""

    if TYPE_CHECKING:
        # Owned and set by MissionScreen.__init__; used here.
        _folder: YamlFolder
        _drafts: DraftStore | None
        _path: Path | None
        _clean_text: str
        _initial_text: str
        _issues: tuple[Issue, ...]
        _autosave_timer: Timer | None
        _draft_decided: bool
        _draft_written: bool

        @property
        def _editor(self) -> YamlEditor: ...
        @property
        def yaml_text(self) -> str: ...
        @property
        def dirty(self) -> bool: ...
        def _filename(self) -> str: ...
        def _editor_title(self) -> str: ...
        def _show_status(self) -> None: ...
        def _revalidate(self, *, force: bool = False, select: int | None = None) -> None: ...

    # ------------------------------------------------------------------ draft
    def _autosave(self) -> None:
        self._autosave_timer = None
        if self._drafts is None or not self._draft_decided:
            return
        text = self.yaml_text
        try:
            if text != self._clean_text:
                self._drafts.save(text, self._path)
                self._draft_written = True
            elif self._draft_written:
                self._drafts.clear()  # back to the saved text: nothing to restore
                self._draft_written = False
        except MissionFileError as exc:
            self.notify(str(exc), title="Autosave failed", severity="error")

    def _offer_draft(self) -> None:
        if self._drafts is None:
            return
        draft = self._drafts.load_draft()
        if draft is None or draft.text == self._editor.text or not draft.newer_than_source():
            self._draft_decided = True
            return
        source = draft.source.name if draft.source is not None else "a new mission"
        lines = draft.text.count("\n") + (0 if draft.text.endswith("\n") else 1)
        self.app.push_screen(
            ConfirmDialog(
                "Restore the unsaved mission draft?",
                f"The editor was not saved last time: an autosaved draft of {source} "
                f"({lines} lines) is newer than the file. Restore it into the editor "
                "(ctrl+z undoes), or discard it?",
                yes_label="Restore",
                no_label="Discard",
            ),
            partial(self._draft_answered, draft),
        )

    def _draft_answered(self, draft: Draft, restore: bool | None) -> None:
        self._draft_decided = True
        assert self._drafts is not None
        if not restore:
            try:
                self._drafts.clear()
            except MissionFileError as exc:
                self.notify(str(exc), title="Cannot discard the draft", severity="error")
            return
        if draft.source != self._path:
            self._path = draft.source
            try:
                self._clean_text = self._folder.read(draft.source) if draft.source else ""
            except MissionFileError:
                self._clean_text = ""  # the file is gone: everything is unsaved
        self._draft_written = True
        self._editor.replace_all(draft.text)
        self._revalidate(force=True)
        self.notify("Draft restored: save it to keep it.", title="Mission draft")

    # ------------------------------------------------------------------ files
    def open_path(self, path: Path) -> bool:
        """Load a mission file into the editor (its edit history starts afresh)."""
        try:
            text = self._folder.read(path)
        except MissionFileError as exc:
            self.notify(str(exc), title="Cannot open the mission", severity="error")
            return False
        self._path = Path(path)
        self._clean_text = text
        if not self.is_mounted:
            self._initial_text = text
            return True
        self._editor.load_text(text)
        self._revalidate(force=True)
        self._editor.border_title = self._editor_title()
        return True

    def action_open(self) -> None:
        def chosen(path: Path | None) -> None:
            if path is not None:
                self.open_path(path)

        def open_dialog(go: bool | None = True) -> None:
            if go:
                self.app.push_screen(
                    OpenFileDialog.of_folder(self._folder, title="Open mission"), chosen
                )

        if self.dirty:
            self.app.push_screen(
                ConfirmDialog(
                    "Discard the unsaved changes?",
                    f"{self._filename()} has changes that are not saved. Opening another "
                    "mission replaces the editor's text.",
                    yes_label="Discard",
                    no_label="Keep editing",
                ),
                open_dialog,
            )
        else:
            open_dialog()

    def action_save(self) -> None:
        if self._path is None:
            self.action_save_as()
            return
        self._write(self._path, overwrite=True)

    def action_save_as(self) -> None:
        def chosen(target: SaveTarget | None) -> None:
            if target is not None:
                self._write(target.path, overwrite=target.overwrite)

        initial = self._path.name if self._path is not None else "new-mission.yaml"
        self.app.push_screen(
            SaveAsDialog(
                self._folder, initial_name=initial, folder_label=f"{self._folder.folder.name}/"
            ),
            chosen,
        )

    def _write(self, path: Path, *, overwrite: bool) -> None:
        text = self._editor.text
        try:
            self._folder.write(path, text, overwrite=overwrite)
        except MissionFileError as exc:
            self.notify(str(exc), title="Not saved", severity="error")
            return
        renamed = path != self._path
        self._path = path
        self._clean_text = text
        if self._drafts is not None:
            try:
                self._drafts.clear()
                self._draft_written = False
            except MissionFileError as exc:
                self.notify(str(exc), title="Cannot remove the draft", severity="error")
        self._revalidate(force=renamed)
        self._editor.border_title = self._editor_title()
        self._show_status()
        if self._issues:
            self.notify(
                f"Saved {path.name} with {len(self._issues)} issue(s): fix them to upload.",
                title="Saved",
                severity="warning",
            )
        else:
            self.notify(f"Saved {path.name}.", title="Saved")
