"""The Mission screen's UI-free parts: drafts and mission files on disk, the step form
model, display formatting and the upload status value."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from rover_tui.errors import Issue
from rover_tui.host.drafts import DRAFT_NAME, DraftStore, MissionFileError, YamlFolder
from rover_tui.host.formatting import (
    issue_location,
    number,
    step_kind,
    step_speed_text,
    step_value_text,
)
from rover_tui.host.step_form import (
    FIELDS,
    KINDS,
    check_step,
    delete_step,
    edit_problems,
    initial_values,
    insert_step,
    move_step,
    replace_step,
)
from rover_tui.nav.mission import (
    DEFAULT_SPEED_M_S,
    Forward,
    Goto,
    Mission,
    Turn,
    Wait,
    load_mission,
)
from rover_tui.nav.site import DEFAULT_SITE
from rover_tui.nav.types import Pose2D
from rover_tui.widgets.upload_status import (
    UploadState,
    UploadStatus,
    UploadStatusError,
    status_text,
)

REPO = Path(__file__).resolve().parents[2]
SQUARE = load_mission(REPO / "missions" / "square-1m.yaml", DEFAULT_SITE)
SHORT = Mission("short", Pose2D(0.0, 0.0, 0.0), (Forward(1.0), Turn(math.pi / 2), Wait(2.0)))


# ---------------------------------------------------------------------------- drafts


def test_draft_round_trip_is_exact(tmp_path: Path) -> None:
    store = DraftStore(tmp_path / "state")
    assert store.load() is None and store.load_draft() is None
    text = "name: x\r\nsteps:\n  - forward: 1  # ünïcode\n\tbroken: [\n"
    store.save(text, tmp_path / "x.yaml")
    assert store.load() == text
    draft = store.load_draft()
    assert draft is not None and draft.text == text and draft.source == tmp_path / "x.yaml"
    assert store.path.read_bytes() == text.encode("utf-8")
    store.save("second", None)
    draft = store.load_draft()
    assert draft is not None and draft.text == "second" and draft.source is None
    store.clear()
    assert store.load() is None
    store.clear()  # clearing nothing is fine


def test_draft_newer_than_source(tmp_path: Path) -> None:
    source = tmp_path / "m.yaml"
    source.write_text("name: m\n")
    store = DraftStore(tmp_path / "state")
    store.save("draft", source)
    draft = store.load_draft()
    assert draft is not None
    os.utime(source, (draft.saved_at_s - 10, draft.saved_at_s - 10))
    assert draft.newer_than_source()
    os.utime(source, (draft.saved_at_s + 10, draft.saved_at_s + 10))
    assert not draft.newer_than_source()
    source.unlink()
    assert draft.newer_than_source()  # the file is gone: the draft is all there is


def test_draft_save_leaves_no_temporary_files(tmp_path: Path) -> None:
    store = DraftStore(tmp_path)
    for i in range(3):
        store.save(f"v{i}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission-draft.source", DRAFT_NAME]


def test_draft_that_is_not_text_is_ignored(tmp_path: Path) -> None:
    store = DraftStore(tmp_path)
    store.path.write_bytes(b"\xff\xfe\x00")
    assert store.load() is None


def test_draft_save_failure_is_a_mission_file_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(MissionFileError) as info:
        DraftStore(blocker / "sub").save("text")
    assert "cannot autosave" in info.value.issue.message


# ---------------------------------------------------------------------------- folder


def test_folder_lists_yaml_files_by_name(tmp_path: Path) -> None:
    for name in ("b.yaml", "a.yml", "c.txt", ".hidden.yaml.tmp"):
        (tmp_path / name).write_text("")
    (tmp_path / "dir.yaml").mkdir()
    assert [p.name for p in YamlFolder(tmp_path).list()] == ["a.yml", "b.yaml"]
    assert YamlFolder(tmp_path / "missing").list() == []


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("", "enter a file name"),
        ("  ", "enter a file name"),
        ("../x", "a file name only"),
        ("a\\b", "a file name only"),
        (".x.yaml", "must not start with '.'"),
        ("x" * 101, "more than the 100 allowed"),
        ("a\tb", "printable"),
    ],
)
def test_folder_name_problems(name: str, problem: str) -> None:
    found = YamlFolder.name_problem(name)
    assert found is not None and problem in found
    with pytest.raises(MissionFileError):
        YamlFolder(Path("/missions")).path_for(name)


def test_folder_path_for_adds_the_suffix() -> None:
    folder = YamlFolder(Path("/m"))
    assert folder.path_for("run") == Path("/m/run.yaml")
    assert folder.path_for(" run.yml ") == Path("/m/run.yml")
    assert YamlFolder.name_problem("run") is None


def test_folder_write_is_exact_and_refuses_to_overwrite(tmp_path: Path) -> None:
    folder = YamlFolder(tmp_path)
    path = tmp_path / "m.yaml"
    text = "name: m\r\n# ünïcode\n"
    folder.write(path, text, overwrite=False)
    assert path.read_bytes() == text.encode("utf-8")
    with pytest.raises(MissionFileError) as info:
        folder.write(path, "other", overwrite=False)
    assert "already exists" in info.value.issue.message
    assert path.read_bytes() == text.encode("utf-8")
    folder.write(path, "other", overwrite=True)
    assert folder.read(path) == "other"


def test_folder_read_errors(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError) as info:
        YamlFolder.read(tmp_path / "nope.yaml")
    assert info.value.issue.file == str(tmp_path / "nope.yaml")
    (tmp_path / "bin.yaml").write_bytes(b"\xff")
    with pytest.raises(MissionFileError) as info:
        YamlFolder.read(tmp_path / "bin.yaml")
    assert "not UTF-8" in info.value.issue.message


# ---------------------------------------------------------------------------- formatting


@pytest.mark.parametrize(
    ("value", "digits", "text"),
    [(100.0, 2, "100"), (7.000000000000001, 2, "7"), (-0.0001, 2, "0"), (1234.56, 2, "1234.56"),
     (0.5, 3, "0.5"), (math.inf, 2, "inf"), (99999.99, 2, "99999.99")],
)
def test_number(value: float, digits: int, text: str) -> None:
    assert number(value, digits) == text


def test_step_texts() -> None:
    assert step_value_text(Forward(1.0)) == "100 cm"
    assert step_value_text(Turn(math.radians(90))) == "90° left"
    assert step_value_text(Turn(math.radians(-45))) == "-45° right"
    assert step_value_text(Wait(2.5)) == "2.5 s"
    assert step_value_text(Goto(1.0, -2.5)) == "(100, -250) cm"
    assert [step_kind(s) for s in (Forward(1), Turn(1), Wait(1), Goto(1, 1))] == list(KINDS)
    m = Mission("m", None, (Forward(1.0),), speed_m_s=0.06)
    assert step_speed_text(Forward(1.0, 0.05), m) == ("5 cm/s", True)
    assert step_speed_text(Forward(1.0), m) == ("6 cm/s", False)
    assert step_speed_text(Forward(1.0), SHORT) == (f"{DEFAULT_SPEED_M_S * 100:g} cm/s", False)
    assert step_speed_text(Wait(1.0), m) == ("", False)


def test_issue_location() -> None:
    issue = Issue("m", file="sites/x.yaml", line=4, step=2, field="anchors[0].x_mm")
    assert issue_location(issue) == "line 4 · step 2"
    assert issue_location(issue, with_file=True) == (
        "sites/x.yaml · line 4 · step 2 · field anchors[0].x_mm"
    )
    assert issue_location(Issue("m")) == ""


# ---------------------------------------------------------------------------- step form


def test_initial_values_round_trip_every_kind() -> None:
    steps = [Forward(1.234, 0.0555), Turn(math.radians(-12.345)), Wait(0.25), Goto(-1.5, 2.25, 0.1)]
    for step in steps:
        kind = step_kind(step)
        values = initial_values(kind, step)
        assert set(values) <= {spec.name for spec in FIELDS[kind]}
        check = check_step(kind, values, Mission("m", None, (step,)), 0, insert=False)
        assert check.ok and check.step == step, (kind, values, check)


def test_new_step_defaults() -> None:
    assert initial_values("forward") == {"forward": "100"}
    assert initial_values("goto") == {}


def test_check_step_uses_the_nav_core_messages() -> None:
    check = check_step("forward", {"forward": "2500"}, SQUARE, 0, insert=False)
    assert not check.ok
    assert check.field_errors == {
        "forward": "forward: 2500 cm is more than the 2000 cm (20 m) limit; split it into "
        "several steps"
    }
    check = check_step("turn", {"turn": "0.1"}, SQUARE, 1, insert=False)
    assert check.field_errors["turn"].startswith("turn: 0.1 degrees is below")
    check = check_step("forward", {"forward": "100", "speed_cm_s": "40"}, SQUARE, 0, insert=False)
    assert "speed_cm_s" in check.field_errors and "forward" not in check.field_errors


def test_check_step_empty_and_non_numbers() -> None:
    check = check_step("goto", {"x_cm": "", "y_cm": "abc"}, SQUARE, 0, insert=True)
    assert check.step is None and not check.ok
    # The form's own messages use the label it shows; the keys stay the YAML keys.
    assert check.field_errors["x_cm"] == "x: enter a value in cm"
    assert check.field_errors["y_cm"] == "y: expected a number of cm, got 'abc'"
    assert check.missing == {"x_cm"}
    # An optional empty speed is the mission's default, not an error.
    check = check_step("forward", {"forward": "50", "speed_cm_s": " "}, SQUARE, 0, insert=True)
    assert check.ok and check.step == Forward(0.5)


def test_an_untouched_empty_field_is_not_shown_as_an_error_until_submit() -> None:
    check = check_step("goto", {}, SQUARE, 1, insert=True)  # a fresh goto form
    assert not check.ok and check.missing == {"x_cm", "y_cm"}
    assert check.shown_field_errors((), submitted=False) == {}
    assert check.shown_field_errors({"x_cm"}, submitted=False) == {
        "x_cm": "x: enter a value in cm"
    }
    assert check.shown_field_errors((), submitted=True) == check.field_errors
    # A bad number is shown whether or not the field was typed in (an edited step).
    bad = check_step("goto", {"x_cm": "-", "y_cm": ""}, SQUARE, 1, insert=True)
    assert bad.shown_field_errors((), submitted=False) == {
        "x_cm": "x: expected a number of cm, got '-'"
    }


def test_check_step_reports_the_path_and_other_steps() -> None:
    # Forward 500 cm from the origin leaves the 6 x 6 m site at x = 3 m.
    check = check_step("forward", {"forward": "500"}, SQUARE, 0, insert=False, site=DEFAULT_SITE)
    assert "leaves the site" in check.field_errors["forward"]
    # Turning the other way at step 2 makes step 3 (forward) leave the site (y < -1 m).
    low = Mission("low", Pose2D(0.0, -0.5, 0.0), (Forward(1.0), Turn(math.pi / 2), Forward(1.0)))
    check = check_step("turn", {"turn": "-90"}, low, 1, insert=False, site=DEFAULT_SITE)
    assert not check.ok and check.field_errors == {}
    leaves = "step 3: forward: the path leaves the site"
    assert any(e.startswith(leaves) for e in check.other_errors)
    # A goto to where the rover already is names the step, not a field.
    goto_here = check_step("goto", {"x_cm": "100", "y_cm": "0"}, SQUARE, 1, insert=True)
    assert not goto_here.ok and goto_here.field_errors == {}
    assert any("already is" in e for e in goto_here.other_errors)


def test_list_edits() -> None:
    assert insert_step(SHORT, 0, Wait(1.0)).steps[0] == Wait(1.0)
    assert insert_step(SHORT, 3, Wait(1.0)).steps[-1] == Wait(1.0)
    assert replace_step(SHORT, 1, Turn(1.0)).steps == (Forward(1.0), Turn(1.0), Wait(2.0))
    assert delete_step(SHORT, 0).steps == (Turn(math.pi / 2), Wait(2.0))
    assert move_step(SHORT, 0, 1).steps == (Turn(math.pi / 2), Forward(1.0), Wait(2.0))
    assert move_step(SHORT, 2, -5).steps == (Wait(2.0), Forward(1.0), Turn(math.pi / 2))
    assert move_step(SHORT, 2, 1) == SHORT  # clamped at the end
    edited = delete_step(SHORT, 0)
    assert edited.name == SHORT.name and edited.start == SHORT.start
    for bad in (lambda: delete_step(SHORT, 3), lambda: replace_step(SHORT, -1, Wait(1)),
                lambda: insert_step(SHORT, 4, Wait(1)), lambda: move_step(SHORT, 5, 1)):
        with pytest.raises(IndexError):
            bad()


def test_edit_problems() -> None:
    assert edit_problems(SQUARE, DEFAULT_SITE) == []
    empty = Mission("m", None, ())
    assert edit_problems(empty) == ["steps: the mission is empty; add at least one step"]


# ---------------------------------------------------------------------------- upload status


def test_upload_status_constructors() -> None:
    assert UploadStatus.idle().state is UploadState.IDLE
    up = UploadStatus.uploading(0, 4, 7)
    assert up.busy and (up.chunks_acked, up.chunk_count, up.plan_id) == (0, 4, 7)
    assert UploadStatus.accepted(0x1234).plan_id == 0x1234
    assert UploadStatus.refused("busy").reason == "busy"
    assert UploadStatus.failed("lost").state is UploadState.FAILED
    assert not UploadStatus.accepted(1).busy


@pytest.mark.parametrize(
    "make",
    [
        lambda: UploadStatus.uploading(5, 4),
        lambda: UploadStatus.uploading(0, 0),
        lambda: UploadStatus(UploadState.ACCEPTED),
        lambda: UploadStatus.refused("  "),
        lambda: UploadStatus.failed(""),
    ],
)
def test_upload_status_rejects_contradictions(make) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(UploadStatusError):
        make()


def test_upload_status_text_reads_without_colour() -> None:
    assert status_text(UploadStatus.idle()).plain.startswith("○ NOT UPLOADED")
    assert status_text(UploadStatus.uploading(4, 8)).plain == (
        "⇪ UPLOADING  █████░░░░░ 4/8 chunks"
    )
    assert status_text(UploadStatus.uploading(8, 8, 0xA)).plain == (
        "⇪ UPLOADING  ██████████ 8/8 chunks · plan 0x0000000A"
    )
    assert status_text(UploadStatus.accepted(0xABC)).plain == (
        "✔ ACCEPTED by the rover: plan 0x00000ABC"
    )
    assert "changed since" in status_text(UploadStatus.accepted(1), outdated=True).plain
    assert status_text(UploadStatus.refused("busy", 2)).plain == (
        "✖ REFUSED by the rover (plan 0x00000002): busy"
    )
    assert status_text(UploadStatus.failed("lost")).plain == "⚠ UPLOAD FAILED: lost"
