"""The footer on every screen and dialog of the real app, at 80x24 and larger: f12 E-STOP
comes first and is shown whole, no key is cut off or hidden under the palette key, the
screen on show does not list its own key. (The app has no rover here: ``loop://``.)"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
from textual.binding import ActiveBinding, Binding
from textual.pilot import Pilot
from textual.widgets._footer import FooterKey

from rover_tui.app import RoverApp
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen
from rover_tui.widgets.file_dialogs import ConfirmDialog, OpenFileDialog, SaveAsDialog
from rover_tui.widgets.footer import ESTOP_KEY, OperatorFooter, estop_first
from rover_tui.widgets.step_editor import StepEditor, StepKindPicker
from tests.ui.test_app_shell import shell

SIZES = [(80, 24), (120, 40), (200, 50)]
Step = Callable[[Pilot[None]], Awaitable[None]]


def shown_keys(app: RoverApp) -> list[FooterKey]:
    """The footer keys the operator can see, left to right (palette key last)."""
    footer = app.screen.query_one(OperatorFooter)
    return [k for k in footer.query(FooterKey)
            if k.display and k.parent is not None and k.parent.display and k.region.width]


def check_footer(app: RoverApp, where: str) -> list[str]:
    """Assert the footer's shape; returns the visible keys."""
    width = app.size.width
    keys = shown_keys(app)
    assert keys, f"{where}: no footer keys"
    first = keys[0]
    assert first.key == ESTOP_KEY and first.description == "E-STOP", (
        f"{where}: the footer starts with {first.key!r}")
    assert first.has_class("-estop"), f"{where}: the e-stop key is not highlighted"
    palette = [k for k in keys if k.has_class("-command-palette")]
    right = palette[0].region.x if palette else width
    for key in keys:
        if key.has_class("-command-palette"):
            assert key.region.right <= width, where
            continue
        assert key.region.x >= 0 and key.region.right <= right, (
            f"{where}: {key.key!r} {key.description!r} at {key.region} is cut off "
            f"(keys end at {right})")
        assert key.region.y == app.size.height - 1, f"{where}: footer not on the last row"
    return [k.key for k in keys]


def _layout(app: RoverApp) -> list[tuple[str, int, int]]:
    try:
        return [(k.key, k.region.x, k.region.right) for k in shown_keys(app)]
    except Exception:  # noqa: BLE001 - no footer yet (a screen or dialog is coming up)
        return []


async def _settle(pilot: Pilot[None]) -> None:
    """Until the footer stops changing: it recomposes when the bindings change (focus,
    screen) and fits itself one refresh later; a loaded machine takes longer."""
    assert isinstance(pilot.app, RoverApp)
    last: list[tuple[str, int, int]] = []
    for _ in range(60):
        await pilot.pause(0.1)
        now = _layout(pilot.app)
        if now and now == last:
            return
        last = now


async def _press(pilot: Pilot[None], *keys: str) -> None:
    for key in keys:
        await pilot.press(key)
        await _settle(pilot)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
async def test_estop_first_and_no_key_cut_off_on_every_screen(
        tmp_path: Path, size: tuple[int, int]) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=size) as pilot:
        for key, kind, own in (("1", MissionScreen, "1"), ("2", LiveScreen, "2"),
                               ("3", SiteScreen, "3"), ("4", LogsScreen, "4")):
            await _press(pilot, key)
            assert isinstance(app.screen, kind)
            shown = check_footer(app, f"{kind.__name__} at {size}")
            assert own not in shown, f"{kind.__name__} lists its own key"
            if size[0] >= 120:  # room for every screen key and the palette key
                assert {"1", "2", "3", "4"} - {own} <= set(shown), shown
                assert "ctrl+p" in shown
        # The Mission screen with the YAML editor focused (its keys instead of the list's).
        await _press(pilot, "1")
        app.screen.query_one("#yaml").focus()
        await _settle(pilot)
        check_footer(app, f"Mission, YAML focused, at {size}")


async def _abort(pilot: Pilot[None]) -> None:
    await _press(pilot, "2")
    assert isinstance(pilot.app, RoverApp)
    pilot.app.operate("abort")


async def _open(pilot: Pilot[None]) -> None:
    await _press(pilot, "1", "ctrl+o")


async def _save_as(pilot: Pilot[None]) -> None:
    await _press(pilot, "1", "f2")


async def _add_step(pilot: Pilot[None]) -> None:
    await _press(pilot, "1", "a")


async def _edit_step(pilot: Pilot[None]) -> None:
    await _press(pilot, "1", "e")


DIALOGS: list[tuple[str, Step, type]] = [
    ("abort", _abort, ConfirmDialog), ("open", _open, OpenFileDialog),
    ("save_as", _save_as, SaveAsDialog), ("add_step", _add_step, StepKindPicker),
    ("edit_step", _edit_step, StepEditor)]


@pytest.mark.parametrize(("name", "step", "kind"), DIALOGS, ids=[d[0] for d in DIALOGS])
async def test_dialogs_show_the_estop_key_first_and_it_works_there(
        tmp_path: Path, name: str, step: Step, kind: type) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=(80, 24)) as pilot:
        await step(pilot)
        await _settle(pilot)
        assert isinstance(app.screen, kind), name
        shown = check_footer(app, f"{name} dialog")
        assert "escape" in shown, f"{name}: how to close it is not shown"
        sent: list[bool] = []
        app.action_estop = lambda: sent.append(True)  # type: ignore[method-assign]
        await _press(pilot, ESTOP_KEY)
        assert sent == [True] and isinstance(app.screen, kind), name


async def test_logs_footer_lists_replay(tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=(80, 24)) as pilot:
        await _press(pilot, "4")
        assert "enter" in check_footer(app, "Logs")


async def test_the_footer_refits_when_the_terminal_is_resized(tmp_path: Path) -> None:
    app = shell(tmp_path)
    async with app.run_test(size=(200, 50)) as pilot:
        await _press(pilot, "1")
        wide = check_footer(app, "Mission at 200")
        await pilot.resize_terminal(80, 24)
        await _settle(pilot)
        narrow = check_footer(app, "Mission at 80")
        assert "ctrl+p" in wide and "ctrl+p" not in narrow  # ctrl+p still works
        await pilot.resize_terminal(200, 50)
        await _settle(pilot)
        assert check_footer(app, "Mission at 200 again") == wide


def test_estop_first_moves_only_the_named_keys_to_the_front() -> None:
    def active(key: str) -> ActiveBinding:
        return ActiveBinding(None, Binding(key, "noop", key), True)  # type: ignore[arg-type]

    bindings = {k: active(k) for k in ("e", "a", "f5", "1", ESTOP_KEY, "f3")}
    assert list(estop_first(bindings)) == [ESTOP_KEY, "e", "a", "f5", "1", "f3"]
    assert list(estop_first(bindings, ("f5", "f3", "x"))) == [
        ESTOP_KEY, "f5", "f3", "e", "a", "1"]
    assert estop_first({}) == {}
