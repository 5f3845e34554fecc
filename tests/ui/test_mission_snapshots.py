"""Snapshots of the Mission screen in its typical states (tiny apps in snapshot_apps/).

Create or update with ``pytest --snapshot-update tests/ui``; review the SVGs under
``tests/ui/__snapshots__/test_mission_snapshots/``.
"""

from __future__ import annotations

import pytest

from tests.ui.snapshot_apps import (
    mission_edit_modal,
    mission_invalid_value,
    mission_light,
    mission_open_dialog,
    mission_small,
    mission_upload,
    mission_valid,
    mission_yaml_error,
)


@pytest.mark.parametrize("size", [(80, 24), (120, 40), (160, 50)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_valid_mission(snap_compare, size: tuple[int, int]) -> None:
    assert snap_compare(
        mission_valid.MissionValidApp(), terminal_size=size, run_before=mission_valid.run_before
    )


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_yaml_error(snap_compare, size: tuple[int, int]) -> None:
    assert snap_compare(
        mission_yaml_error.MissionYamlErrorApp(),
        terminal_size=size,
        run_before=mission_yaml_error.run_before,
    )


@pytest.mark.parametrize("case", ["valid", "yaml_error"])
def test_small_terminal(snap_compare, case: str) -> None:
    """60x20, with the app's status banner (one line, cut with an ellipsis; a second for
    the link lost) and the two-row footer."""
    assert snap_compare(
        mission_small.MissionSmallApp(case),
        terminal_size=(60, 20),
        run_before=mission_small.run_before,
    )


def test_invalid_value_names_the_step(snap_compare) -> None:
    assert snap_compare(
        mission_invalid_value.MissionInvalidValueApp(),
        terminal_size=(120, 40),
        run_before=mission_invalid_value.run_before,
    )


def test_edit_step_modal(snap_compare) -> None:
    assert snap_compare(
        mission_edit_modal.MissionEditModalApp(),
        terminal_size=(120, 40),
        run_before=mission_edit_modal.run_before,
    )


def test_open_dialog(snap_compare) -> None:
    assert snap_compare(
        mission_open_dialog.MissionOpenDialogApp(),
        terminal_size=(80, 24),
        run_before=mission_open_dialog.run_before,
    )


@pytest.mark.parametrize(
    ("state", "size"),
    [
        ("uploading", (80, 24)),
        ("accepted", (120, 40)),
        ("refused", (120, 40)),
        ("failed", (80, 24)),
    ],
    ids=["uploading-80x24", "accepted-120x40", "refused-120x40", "failed-80x24"],
)
def test_upload_status(snap_compare, state: str, size: tuple[int, int]) -> None:
    assert snap_compare(
        mission_upload.MissionUploadApp(state),
        terminal_size=size,
        run_before=mission_upload.run_before,
    )


def test_light_theme(snap_compare) -> None:
    assert snap_compare(
        mission_light.MissionLightApp(),
        terminal_size=(120, 40),
        run_before=mission_light.run_before,
    )
