"""Pilot tests of the Mission screen's flows: open, structured edits, live validation,
issues, save, upload, drafts, panes. Data: DEFAULT_SITE and copies of missions/."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
from textual.widgets import Button, Input, OptionList, Static, Tabs

from rover_tui.host.drafts import DraftStore
from rover_tui.nav.mission import (
    Forward,
    Turn,
    Wait,
    load_mission,
    parse_mission,
    plan_id,
)
from rover_tui.nav.site import DEFAULT_SITE, Anchor, Site
from rover_tui.screens.mission import MissionScreen, new_mission_text
from rover_tui.widgets.file_dialogs import ConfirmDialog, OpenFileDialog, SaveAsDialog
from rover_tui.widgets.issues_panel import IssuesPanel
from rover_tui.widgets.site_plot import SitePlot
from rover_tui.widgets.step_editor import StepEditor, StepKindPicker
from rover_tui.widgets.step_list import StepList
from rover_tui.widgets.upload_status import UploadStatus, UploadStatusBar
from rover_tui.widgets.yaml_editor import YamlEditor
from tests.ui.snapshot_apps.mission_pilot_harness import (
    MISSIONS,
    PAUSE_S,
    Harness,
    copy_missions,
    find_screen,
)


def make_app(
    missions: Path,
    initial: str | None = "square-1m.yaml",
    *,
    drafts: DraftStore | None = None,
    site: Site = DEFAULT_SITE,
) -> Harness:
    path = missions / initial if initial is not None else None
    return Harness(
        lambda: MissionScreen(
            site, missions, drafts, path, validate_delay_s=0.05, autosave_delay_s=0.05
        )
    )


def screen_of(pilot) -> MissionScreen:  # type: ignore[no-untyped-def]
    return find_screen(pilot, MissionScreen)


@pytest.fixture
def missions(tmp_path: Path) -> Path:
    return copy_missions(tmp_path)


# ---------------------------------------------------------------------------- start


async def test_starts_with_the_initial_mission_and_posts_it(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        expected = load_mission(missions / "square-1m.yaml", DEFAULT_SITE)
        assert screen.yaml_text == (missions / "square-1m.yaml").read_text()
        assert screen.mission == expected and screen.current_mission == expected
        assert not screen.stale and not screen.dirty and screen.issues == ()
        assert [c.mission for c in app.changes] == [expected]
        steps = screen.query_one("#steps", StepList)
        assert steps.row_count == 8 and steps.mission == expected
        plot = screen.query_one("#plot", SitePlot)
        assert plot.plan is not None and plot.plan.mission == expected and not plot.stale


async def test_new_mission_without_a_file(missions: Path) -> None:
    app = make_app(missions, None)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.path is None and screen.yaml_text == new_mission_text()
        assert screen.current_mission is not None
        assert screen.current_mission.steps == (Forward(1.0),)


async def test_unreadable_initial_file_starts_a_new_mission_and_says_why(missions: Path) -> None:
    app = make_app(missions, "missing.yaml")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.path is None and screen.yaml_text == new_mission_text()
        assert any(sev == "error" and "missing.yaml" in msg for sev, _, msg in app.notes)


# ---------------------------------------------------------------------------- open


async def test_open_dialog_opens_the_chosen_mission(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("ctrl+o")
        await pilot.pause()
        dialog = app.screen
        assert isinstance(dialog, OpenFileDialog)
        names = [str(o.prompt) for o in dialog.query_one("#files", OptionList).options]
        assert names == sorted(p.name for p in missions.glob("*.yaml"))
        await pilot.press("down", "enter")  # the second file: l-shape.yaml
        await pilot.pause()
        screen = screen_of(pilot)
        assert app.screen is screen
        assert screen.path == missions / "l-shape.yaml"
        assert screen.yaml_text == (missions / "l-shape.yaml").read_text()
        expected = load_mission(missions / "l-shape.yaml", DEFAULT_SITE)
        assert screen.current_mission == expected
        assert app.changes[-1].mission == expected
        assert screen.query_one("#steps", StepList).row_count == 3


async def test_open_with_unsaved_changes_asks_first(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        screen.set_yaml(screen.yaml_text + "# edited\n")
        await pilot.press("ctrl+o")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmDialog)
        await pilot.press("escape")  # keep editing
        await pilot.pause()
        assert app.screen is screen and screen.yaml_text.endswith("# edited\n")
        await pilot.press("ctrl+o")
        await pilot.pause()
        app.screen.query_one("#yes", Button).press()  # discard
        await pilot.pause()
        assert isinstance(app.screen, OpenFileDialog)
        await pilot.press("escape")
        await pilot.pause()
        assert screen.yaml_text.endswith("# edited\n")  # cancelled the open: nothing lost


# ---------------------------------------------------------------------------- structured edits


async def test_add_a_wait_step_after_the_selected_one(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        steps = screen.query_one("#steps", StepList)
        steps.focus()
        steps.move_cursor(row=1)  # step 2 (turn)
        await pilot.press("a")
        await pilot.pause()
        assert isinstance(app.screen, StepKindPicker)
        await pilot.press("w")
        await pilot.pause()
        editor = app.screen
        assert isinstance(editor, StepEditor)
        editor.query_one("#field-wait", Input).value = "2.5"
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        mission = screen.current_mission
        assert mission is not None and len(mission.steps) == 9
        assert mission.steps[2] == Wait(2.5)
        lines = screen.yaml_text.splitlines()
        assert lines[lines.index("steps:") + 3] == "  - wait: 2.5"
        assert parse_mission(screen.yaml_text, site=DEFAULT_SITE) == mission
        assert steps.selected_index == 2 and steps.row_count == 9
        assert screen.dirty


async def test_edit_a_step_with_field_validation(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        screen.query_one("#steps", StepList).focus()
        await pilot.press("e")
        await pilot.pause()
        editor = app.screen
        assert isinstance(editor, StepEditor)
        field = editor.query_one("#field-forward", Input)
        assert field.value == "100"
        field.value = "0"
        await pilot.pause()
        assert editor.check is not None and not editor.check.ok
        assert editor.check.field_errors["forward"] == (
            "forward: 0 cm does nothing; remove the step"
        )
        assert editor.query_one("#ok", Button).disabled
        await pilot.press("enter")  # refused while invalid
        await pilot.pause()
        assert app.screen is editor
        field.value = "150"
        editor.query_one("#field-speed_cm_s", Input).value = "5"
        await pilot.pause()
        assert editor.check is not None and editor.check.ok
        editor.query_one("#ok", Button).press()
        await pilot.pause()
        assert app.screen is screen
        mission = screen.current_mission
        assert mission is not None and mission.steps[0] == Forward(1.5, 0.05)
        assert "  - {forward: 150, speed_cm_s: 5}" in screen.yaml_text.splitlines()


async def _open_new_goto(pilot, app: Harness) -> StepEditor:  # type: ignore[no-untyped-def]
    await pilot.pause()
    screen_of(pilot).query_one("#steps", StepList).focus()
    await pilot.press("a")
    await pilot.pause()
    await pilot.press("g")
    await pilot.pause()
    editor = app.screen
    assert isinstance(editor, StepEditor)
    return editor


def _shown_errors(editor: StepEditor) -> list[str]:
    return [
        str(error.render()) for error in editor.query(".field-error").results(Static)
        if error.display and str(error.render())
    ]


async def test_a_fresh_goto_form_shows_no_error_until_typed_in_or_submitted(
    missions: Path,
) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        editor = await _open_new_goto(pilot, app)
        screen = find_screen(pilot, MissionScreen)
        assert editor.check is not None and not editor.check.ok  # goto has no default point
        assert _shown_errors(editor) == []
        assert not editor.query(".-invalid")
        assert not editor.query_one("#ok", Button).disabled  # pressing it is an attempt
        # Typing in x and leaving it empty makes x an error; y is still untouched.
        x = editor.query_one("#field-x_cm", Input)
        x.focus()
        await pilot.press("5", "backspace")
        await pilot.pause()
        assert _shown_errors(editor) == ["x: enter a value in cm"]
        # Submitting shows every error and keeps the form open.
        await pilot.press("enter")
        await pilot.pause()
        assert app.screen is editor
        assert _shown_errors(editor) == ["x: enter a value in cm", "y: enter a value in cm"]
        assert editor.query_one("#ok", Button).disabled
        mission = screen.current_mission
        assert mission is not None and len(mission.steps) == 8


async def test_ok_on_a_fresh_goto_form_is_refused_with_the_errors(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        editor = await _open_new_goto(pilot, app)
        editor.query_one("#ok", Button).press()
        await pilot.pause()
        assert app.screen is editor
        assert _shown_errors(editor) == ["x: enter a value in cm", "y: enter a value in cm"]


# 60 x 16: the fields overflow the dialog and scroll; the buttons stay in view.
@pytest.mark.parametrize("size", [(60, 20), (80, 24), (60, 16)])
async def test_the_goto_form_buttons_are_visible_on_a_small_terminal(
    missions: Path, size: tuple[int, int]
) -> None:
    app = make_app(missions)
    async with app.run_test(size=size) as pilot:
        editor = await _open_new_goto(pilot, app)
        await pilot.press("enter")  # with both errors shown: the form at its tallest
        await pilot.pause()
        assert app.screen is editor and len(_shown_errors(editor)) == 2
        dialog = editor.query_one("StepEditor > Vertical")
        for button_id in ("#ok", "#cancel"):
            button = editor.query_one(button_id, Button)
            region = button.region  # where the compositor put it, scrolled or not
            assert region.height == 1, button_id
            assert editor.region.contains_region(region), (button_id, region)
            assert dialog.content_region.contains_region(region), (
                button_id, region, dialog.content_region
            )


async def test_edit_refuses_a_step_that_leaves_the_site(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        screen.query_one("#steps", StepList).focus()
        await pilot.press("e")
        await pilot.pause()
        editor = app.screen
        assert isinstance(editor, StepEditor)
        editor.query_one("#field-forward", Input).value = "500"  # from x=0 past x=3 m
        await pilot.pause()
        assert editor.check is not None and not editor.check.ok
        assert "leaves the site" in editor.check.field_errors["forward"]
        await pilot.press("escape")
        await pilot.pause()
        assert screen.current_mission == load_mission(missions / "square-1m.yaml", DEFAULT_SITE)


async def test_delete_and_reorder_rewrite_the_yaml(missions: Path) -> None:
    app = make_app(missions, "l-shape.yaml")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        steps = screen.query_one("#steps", StepList)
        steps.focus()
        await pilot.press("shift+down")  # forward 200 after the turn
        await pilot.pause()
        m = screen.current_mission
        assert m is not None
        assert m.steps == (Turn(math.radians(-90)), Forward(2.0), Forward(1.5))
        assert steps.selected_index == 1
        assert screen.yaml_text.splitlines()[-3:] == [
            "  - turn: -90",
            "  - forward: 200",
            "  - forward: 150",
        ]
        await pilot.press("shift+up")  # and back
        await pilot.pause()
        m = screen.current_mission
        assert m is not None
        assert m.steps == (Forward(2.0), Turn(math.radians(-90)), Forward(1.5))
        assert steps.selected_index == 0
        await pilot.press("d")
        await pilot.pause()
        m = screen.current_mission
        assert m is not None and m.steps == (Turn(math.radians(-90)), Forward(1.5))
        assert screen.yaml_text.splitlines()[-2:] == ["  - turn: -90", "  - forward: 150"]
        assert steps.row_count == 2 and steps.selected_index == 0


async def test_structured_edit_undoes_in_the_editor(missions: Path) -> None:
    app = make_app(missions, "l-shape.yaml")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        original = screen.yaml_text
        screen.query_one("#steps", StepList).focus()
        await pilot.press("d")
        await pilot.pause()
        assert screen.yaml_text != original
        screen.query_one("#yaml", YamlEditor).focus()
        await pilot.press("ctrl+z")
        await pilot.pause(PAUSE_S)
        assert screen.yaml_text == original  # comments and all
        assert not screen.dirty


async def test_edits_that_break_the_mission_are_refused(tmp_path: Path) -> None:
    missions = tmp_path / "missions"
    missions.mkdir()
    (missions / "edge.yaml").write_text(
        "name: edge\nstart: {x_cm: 250, y_cm: 0, heading_deg: 0}\n"
        "steps:\n  - turn: 90\n  - forward: 100\n"
    )
    (missions / "one.yaml").write_text("name: one\nsteps:\n  - forward: 100\n")
    app = make_app(missions, "edge.yaml")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        before = screen.yaml_text
        screen.query_one("#steps", StepList).focus()
        await pilot.press("shift+down")  # forward first would drive out at x = 3 m
        await pilot.pause()
        assert screen.yaml_text == before
        assert any(
            sev == "warning" and title == "Cannot move step 1" and "leaves the site" in msg
            for sev, title, msg in app.notes
        )
        assert screen.open_path(missions / "one.yaml")
        await pilot.press("d")  # deleting the only step leaves an empty mission
        await pilot.pause()
        assert screen.current_mission is not None and len(screen.current_mission.steps) == 1
        assert any("mission is empty" in msg for _, _, msg in app.notes)


async def test_structured_edits_wait_while_the_yaml_is_invalid(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        broken = screen.yaml_text.replace("  - turn: 90\n", "  - turn 90\n", 1)
        screen.set_yaml(broken)
        screen.query_one("#steps", StepList).focus()
        for key in ("a", "e", "d", "shift+down"):
            await pilot.press(key)
            await pilot.pause()
            assert app.screen is screen and screen.yaml_text == broken
        assert sum(title == "Steps are stale" for _, title, _ in app.notes) == 4


# ---------------------------------------------------------------------------- live validation


async def test_typing_an_error_and_fixing_it(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        valid = screen.current_mission
        editor = screen.query_one("#yaml", YamlEditor)
        steps = screen.query_one("#steps", StepList)
        issues = screen.query_one("#issues", IssuesPanel)
        line = screen.yaml_text.splitlines().index("  - forward: 100")  # 0-based row
        editor.focus()
        editor.move_cursor((line, len("  - forward: 100")))
        await pilot.press("x")
        await pilot.pause(PAUSE_S)
        assert screen.stale and screen.current_mission is None
        assert screen.mission == valid  # the list keeps the last valid mission
        assert steps.stale and steps.row_count == 8 and steps.has_class("-stale")
        assert screen.query_one("#plot", SitePlot).stale
        assert len(issues.issues) == 1
        issue = issues.issues[0]
        assert issue.line == line + 1 and issue.step == 1 and issue.field == "forward"
        assert editor.issue_lines == {line + 1}
        assert app.changes[-1].mission is None
        await pilot.press("backspace")
        await pilot.pause(PAUSE_S)
        assert not screen.stale and screen.current_mission == valid
        assert issues.issues == () and editor.issue_lines == frozenset()
        assert not steps.stale and not steps.has_class("-stale")
        assert [c.mission for c in app.changes] == [valid, None, valid]
        assert not screen.dirty


async def test_selecting_an_issue_moves_the_cursor_to_its_line(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(80, 24)) as pilot:  # narrow: also switches to the YAML pane
        await pilot.pause()
        screen = screen_of(pilot)
        screen.set_yaml(screen.yaml_text.replace("  - turn: 90\n", "  - turn: 0\n", 3))
        await pilot.pause()
        issues = screen.query_one("#issues", IssuesPanel)
        assert [i.step for i in issues.issues] == [2, 4, 6]
        issues.focus()
        issues.highlighted = 2
        await pilot.press("enter")
        await pilot.pause()
        editor = screen.query_one("#yaml", YamlEditor)
        assert editor.has_focus and editor.display
        target = issues.issues[2]
        assert target.line is not None and target.column is not None
        assert editor.cursor_location == (target.line - 1, target.column - 1)
        assert screen.query_one("#mission-tabs", Tabs).active == "tab-yaml"


async def test_site_change_revalidates(missions: Path) -> None:
    small = Site(
        "small",
        (Anchor(1, -1.0, 0.0), Anchor(2, 1.0, 0.0), Anchor(3, 0.0, 1.5)),
        9,
        0.25,
        ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)),
    )
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        screen.set_site(small)
        await pilot.pause()
        assert screen.stale and any("leaves the site" in i.message for i in screen.issues)
        assert screen.query_one("#plot", SitePlot).site == small
        assert app.changes[-1].mission is None
        screen.set_site(DEFAULT_SITE)
        await pilot.pause()
        assert not screen.stale


# ---------------------------------------------------------------------------- save


async def test_save_writes_exactly_the_shown_text(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        text = screen.yaml_text.replace("  - turn: 90\n", "  - turn: 90   # left\r\n", 1)
        screen.set_yaml(text)
        assert screen.dirty
        await pilot.press("ctrl+s")
        await pilot.pause()
        assert (missions / "square-1m.yaml").read_bytes() == screen.yaml_text.encode()
        assert not screen.dirty


async def test_save_as_refuses_to_overwrite_without_confirmation(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        screen.set_yaml(screen.yaml_text.replace("name: square-1m", "name: square-copy"))
        original_l_shape = (missions / "l-shape.yaml").read_bytes()
        await pilot.press("f2")
        await pilot.pause()
        dialog = app.screen
        assert isinstance(dialog, SaveAsDialog)
        name = dialog.query_one("#name", Input)
        name.value = "l-shape"  # exists (.yaml is added)
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        confirm = app.screen
        assert isinstance(confirm, ConfirmDialog)
        confirm.query_one("#no", Button).press()
        await pilot.pause()
        assert app.screen is dialog
        assert (missions / "l-shape.yaml").read_bytes() == original_l_shape
        name.value = "copy.yaml"
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        assert app.screen is screen
        assert (missions / "copy.yaml").read_bytes() == screen.yaml_text.encode()
        assert screen.path == missions / "copy.yaml" and not screen.dirty
        # And with confirmation it replaces the file.
        await pilot.press("f2")
        await pilot.pause()
        app.screen.query_one("#name", Input).value = "l-shape.yaml"
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        app.screen.query_one("#yes", Button).press()
        await pilot.pause()
        assert (missions / "l-shape.yaml").read_bytes() == screen.yaml_text.encode()
        assert screen.path == missions / "l-shape.yaml"


async def test_save_as_checks_the_name(missions: Path) -> None:
    app = make_app(missions, None)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("ctrl+s")  # a new mission: Save asks for a name
        await pilot.pause()
        dialog = app.screen
        assert isinstance(dialog, SaveAsDialog)
        dialog.query_one("#name", Input).value = "../escape"
        await pilot.pause()
        assert dialog.query_one("#save", Button).disabled
        await pilot.press("enter")
        await pilot.pause()
        assert app.screen is dialog and not (missions.parent / "escape.yaml").exists()


# ---------------------------------------------------------------------------- upload


async def test_upload_posts_the_valid_mission_only(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        await pilot.press("f5")
        await pilot.pause()
        assert len(app.uploads) == 1
        request = app.uploads[0]
        assert request.mission == load_mission(missions / "square-1m.yaml", DEFAULT_SITE)
        assert request.yaml_text == screen.yaml_text
        # Invalid YAML typed a moment ago: not uploaded, and the notification says why.
        editor = screen.query_one("#yaml", YamlEditor)
        editor.focus()
        editor.move_cursor((0, 0))
        await pilot.press("-")  # a stray "-" turns the document into a list item
        await pilot.press("f5")  # before the typing pause: the screen validates first
        await pilot.pause()
        assert len(app.uploads) == 1
        assert any(
            sev == "error" and msg.startswith("Not uploaded: the mission has")
            for sev, _, msg in app.notes
        )


async def test_upload_of_an_invalid_mission_says_why_on_the_status_bar(missions: Path) -> None:
    """QA: f5 on a mission with issues showed nothing that stays (the toast goes away, and
    there is none in a headless run): the upload bar says it was not uploaded, and why."""
    (missions / "bad.yaml").write_text("name: b\nsteps:\n  - forwrd: 50\n  - forward: -20\n")
    app = make_app(missions, "bad.yaml")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        bar = screen.query_one("#upload-status", UploadStatusBar)
        assert screen.current_mission is None and bar.has_class("-idle")
        await pilot.press("f5")
        await pilot.pause()
        assert app.uploads == []
        reason = screen.upload_status.reason
        assert reason.startswith("the mission has 2 issues: bad.yaml, line 3")
        assert bar.has_class("-failed") and reason[:40] in str(bar.render())
        assert ("error", "Upload", f"Not uploaded: {reason}") in app.notes


async def test_upload_status_is_shown_and_a_second_upload_waits(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        bar = screen.query_one("#upload-status", UploadStatusBar)
        assert bar.has_class("-idle")
        screen.show_upload_status(UploadStatus.uploading(3, 8))
        await pilot.pause()
        assert bar.has_class("-uploading") and "3/8 chunks" in str(bar.render())
        await pilot.press("f5")
        await pilot.pause()
        assert app.uploads == []
        assert ("warning", "Upload", "An upload is already in progress.") in app.notes
        mission = screen.current_mission
        assert mission is not None
        screen.show_upload_status(UploadStatus.accepted(plan_id(mission)))
        await pilot.pause()
        assert bar.has_class("-accepted") and not bar.outdated
        assert f"0x{plan_id(mission):08X}" in str(bar.render())
        screen.set_yaml(screen.yaml_text.replace("forward: 100", "forward: 90", 1))
        await pilot.pause()
        assert bar.outdated and "changed since" in str(bar.render())
        screen.show_upload_status(UploadStatus.refused("rover busy"))
        await pilot.pause()
        assert bar.has_class("-refused") and "REFUSED" in str(bar.render())
        screen.show_upload_status(UploadStatus.failed("link lost"))
        await pilot.pause()
        assert bar.has_class("-failed") and "link lost" in str(bar.render())
        assert screen.upload_status == UploadStatus.failed("link lost")


# ---------------------------------------------------------------------------- drafts


async def test_draft_is_restored_after_a_crash(missions: Path, tmp_path: Path) -> None:
    store = DraftStore(tmp_path / "drafts")
    app = make_app(missions, drafts=store)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        editor = screen.query_one("#yaml", YamlEditor)
        editor.focus()
        editor.move_cursor(editor.document.end)
        await pilot.press(*"# typed")
        await pilot.pause(PAUSE_S)
        typed = screen.yaml_text
        assert typed.endswith("# typed")
        # The autosave already happened while the app ran: a crash now loses nothing.
        assert store.load() == typed
    assert (missions / "square-1m.yaml").read_text() != typed  # never saved

    app2 = make_app(missions, drafts=store)
    async with app2.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        dialog = app2.screen
        assert isinstance(dialog, ConfirmDialog)
        dialog.query_one("#yes", Button).press()  # Restore
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.yaml_text == typed
        assert screen.path == missions / "square-1m.yaml" and screen.dirty
        await pilot.press("ctrl+s")
        await pilot.pause()
        assert store.load() is None  # saved: nothing left to restore
        assert (missions / "square-1m.yaml").read_text() == typed


async def test_draft_can_be_discarded(missions: Path, tmp_path: Path) -> None:
    store = DraftStore(tmp_path / "drafts")
    store.save("name: draft\nsteps:\n  - wait: 1\n", None)
    app = make_app(missions, drafts=store)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        assert isinstance(app.screen, ConfirmDialog)
        await pilot.press("escape")  # Discard
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.yaml_text == (missions / "square-1m.yaml").read_text()
        assert store.load() is None


async def test_draft_older_than_the_file_is_not_offered(missions: Path, tmp_path: Path) -> None:
    store = DraftStore(tmp_path / "drafts")
    source = missions / "square-1m.yaml"
    store.save("name: old\nsteps:\n  - wait: 1\n", source)
    later = store.path.stat().st_mtime + 60
    os.utime(source, (later, later))
    app = make_app(missions, drafts=store)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        assert isinstance(app.screen, MissionScreen)
        assert store.load() == "name: old\nsteps:\n  - wait: 1\n"  # kept, just not offered


async def test_draft_of_a_new_mission_is_restored_without_a_path(
    missions: Path, tmp_path: Path
) -> None:
    store = DraftStore(tmp_path / "drafts")
    text = "name: unsaved\nsteps:\n  - wait: 1\n"
    store.save(text, None)
    app = make_app(missions, drafts=store)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        app.screen.query_one("#yes", Button).press()
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.yaml_text == text and screen.path is None and screen.dirty


# ---------------------------------------------------------------------------- layout


async def test_narrow_layout_shows_one_pane_at_a_time(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.has_class("-narrow")
        panes = {name: screen.query_one(f"#{name}") for name in ("steps", "yaml", "plot")}

        def shown() -> list[str]:
            return [name for name, w in panes.items() if w.region.width > 0]

        assert shown() == ["steps"]
        await pilot.press("f3")
        await pilot.pause()
        assert shown() == ["yaml"] and panes["yaml"].has_focus
        await pilot.press("f3")
        await pilot.pause()
        assert shown() == ["plot"]


async def test_wide_layout_shows_all_panes(missions: Path) -> None:
    app = make_app(missions)
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        assert screen.has_class("-xwide") and not screen.has_class("-narrow")
        for name in ("steps", "yaml", "plot"):
            assert screen.query_one(f"#{name}").region.width > 30
        assert not screen.query_one("#mission-tabs").region.height
        assert screen.check_action("next_pane", ()) is False


def test_every_binding_has_an_id_and_a_tooltip() -> None:
    from rover_tui.widgets.file_dialogs import ConfirmDialog as Confirm
    from rover_tui.widgets.file_dialogs import OpenFileDialog as Open
    from rover_tui.widgets.file_dialogs import SaveAsDialog as SaveAs

    for owner in (MissionScreen, StepList, StepKindPicker, StepEditor, Open, SaveAs, Confirm):
        for binding in owner.BINDINGS:
            assert not isinstance(binding, tuple)
            assert binding.id and binding.tooltip, (owner.__name__, binding.key)


def test_missions_folder_is_the_repository_one() -> None:
    assert (MISSIONS / "square-1m.yaml").is_file()


# ---------------------------------------------------------------------------- app contract


async def test_calls_before_the_screen_is_first_shown(missions: Path) -> None:
    """The app installs screens up front; feeding one before it mounts must not fail."""
    screen = MissionScreen(DEFAULT_SITE, missions, None, missions / "square-1m.yaml")
    mission = load_mission(missions / "l-shape.yaml", DEFAULT_SITE)
    screen.show_upload_status(UploadStatus.accepted(plan_id(mission)))
    screen.set_site(DEFAULT_SITE)
    assert screen.open_path(missions / "l-shape.yaml")
    screen.revalidate()
    assert screen.yaml_text == (missions / "l-shape.yaml").read_text() and not screen.dirty
    app = Harness(lambda: screen)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        assert screen.current_mission == mission
        bar = screen.query_one("#upload-status", UploadStatusBar)
        assert bar.has_class("-accepted") and not bar.outdated
        assert [c.mission for c in app.changes] == [mission]


async def test_quitting_right_after_typing_still_saves_the_draft(
    missions: Path, tmp_path: Path
) -> None:
    store = DraftStore(tmp_path / "drafts")
    app = Harness(
        lambda: MissionScreen(
            DEFAULT_SITE, missions, store, missions / "square-1m.yaml", autosave_delay_s=30.0
        )
    )
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        screen = screen_of(pilot)
        editor = screen.query_one("#yaml", YamlEditor)
        editor.focus()
        editor.move_cursor(editor.document.end)
        await pilot.press(*"# last words")
        await pilot.pause()
        assert store.load() is None  # the 30 s autosave pause has not passed
        typed = screen.yaml_text
    assert store.load() == typed  # flushed when the screen went away


async def test_mission_without_a_start_is_drawn_from_the_origin(missions: Path) -> None:
    (missions / "nostart.yaml").write_text("name: nostart\nsteps:\n  - forward: 100\n")
    app = make_app(missions, "nostart.yaml")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        plot = screen_of(pilot).query_one("#plot", SitePlot)
        assert plot.plan is not None
        assert (plot.plan.start.x_m, plot.plan.start.y_m) == (0.0, 0.0)
        assert "no start" in str(plot.border_title)
