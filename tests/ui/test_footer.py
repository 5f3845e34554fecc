"""The footer on every screen and dialog of the real app, at 80x24 and larger: f12 E-STOP
comes first and is shown whole, no key is cut off or hidden under the palette key, the
screen on show does not list its own key, and no key is left out where two rows hold
them all (at 80x24 the Mission screen's take two rows). (The app has no rover here:
``loop://``.)"""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path

import pytest
from textual.app import App
from textual.binding import ActiveBinding, Binding
from textual.pilot import Pilot
from textual.screen import Screen
from textual.widgets._footer import FooterKey

from rover_tui.app import RoverApp
from rover_tui.host.replay import LogPlayer, read_log
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import WIDE_COLS as MISSION_WIDE_COLS
from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen
from rover_tui.widgets.file_dialogs import ConfirmDialog, OpenFileDialog, SaveAsDialog
from rover_tui.widgets.footer import (
    ESTOP_KEY,
    PALETTE_COLS,
    FooterRow,
    OperatorFooter,
    estop_first,
    fits_one_row,
)
from rover_tui.widgets.replay_bar import ReplayStatus
from rover_tui.widgets.step_editor import StepEditor, StepKindPicker
from tests.host.fake_rover import KEY
from tests.ui.snapshot_apps.live_app import LiveApp
from tests.ui.snapshot_apps.logs_app import make_logs
from tests.ui.test_app_shell import shell

SIZES = [(80, 24), (120, 40), (200, 50)]
Step = Callable[[Pilot[None]], Awaitable[None]]


def shown_keys(app: App[None]) -> list[FooterKey]:
    """The footer keys the operator can see, left to right (palette key last)."""
    footer = app.screen.query_one(OperatorFooter)
    return [k for k in footer.query(FooterKey)
            if k.display and k.parent is not None and k.parent.display and k.region.width]


def check_footer(app: App[None], where: str) -> list[str]:
    """Assert the footer's shape (at the bottom, one row or more; starts with the e-stop
    key; no key cut off or under the palette key); returns the visible keys."""
    width, height = app.size
    footer = app.screen.query_one(OperatorFooter)
    assert footer.region.bottom == height, f"{where}: footer at {footer.region}"
    keys = shown_keys(app)
    assert keys, f"{where}: no footer keys"
    first = keys[0]
    assert first.key == ESTOP_KEY and first.description == "E-STOP", (
        f"{where}: the footer starts with {first.key!r}")
    assert first.has_class("-estop"), f"{where}: the e-stop key is not highlighted"
    assert first.region.y == footer.region.y, f"{where}: the e-stop key is not on top"
    palette = [k for k in keys if k.has_class("-command-palette")]
    for key in keys:
        if key.has_class("-command-palette"):
            assert key.region.right <= width, where
            continue
        on_its_row = [p for p in palette if p.region.y == key.region.y]
        right = on_its_row[0].region.x if on_its_row else width
        assert key.region.x >= 0 and key.region.right <= right, (
            f"{where}: {key.key!r} {key.description!r} at {key.region} is cut off "
            f"(keys end at {right})")
        assert footer.region.contains_region(key.region), (
            f"{where}: {key.key!r} at {key.region} is outside the footer {footer.region}")
    return [k.key for k in keys]


def _layout(app: App[None]) -> list[tuple[str, int, int]]:
    try:
        return [(k.key, k.region.x, k.region.right) for k in shown_keys(app)]
    except Exception:  # noqa: BLE001 - no footer yet (a screen or dialog is coming up)
        return []


async def _settle(pilot: Pilot[None]) -> None:
    """Until the footer stops changing: it recomposes when the bindings change (focus,
    screen) and fits itself one refresh later; a loaded machine takes longer."""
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


SCREEN_KEYS = {"1", "2", "3", "4"}
EVERY_KEY = [  # every key each screen binds, shown whenever two footer rows hold them
    ("1", MissionScreen, {"f5", "f3", "ctrl+o", "ctrl+s", "f2", "enter", "a", "d", "shift+up"}),
    ("2", LiveScreen, {"u", "s", "p", "a", "r"}),
    ("3", SiteScreen, {"ctrl+o"}),
    ("4", LogsScreen, {"enter", "x", "r"}),
]


async def every_screen(pilot: Pilot[None], app: App[None]
                       ) -> AsyncIterator[tuple[str, type[Screen[None]], set[str]]]:
    """Switch to each screen of ``EVERY_KEY`` in turn: (its key, its class, its keys)."""
    for own, kind, keys in EVERY_KEY:
        await _press(pilot, own)
        assert isinstance(app.screen, kind)
        yield own, kind, keys


@pytest.mark.parametrize("size", [(80, 24), (105, 30)], ids=lambda s: f"{s[0]}x{s[1]}")
async def test_every_screen_lists_the_estop_the_screen_keys_and_all_its_keys(
        tmp_path: Path, size: tuple[int, int]) -> None:
    """80x24, the most common terminal: the Mission screen's keys do not fit one row, so
    its footer takes two (and lists ctrl+q too); the others keep one row. At 105 columns
    the Mission keys fit one row but for the palette hint, which gives way to them."""
    app = shell(tmp_path)
    async with app.run_test(size=size) as pilot:
        async for own, kind, keys in every_screen(pilot, app):
            where = f"{kind.__name__} at {size}"
            shown = set(check_footer(app, where))
            if size[0] >= MISSION_WIDE_COLS:
                keys = keys - {"f3"}  # the panes side by side: no pane key
            missing = ({ESTOP_KEY} | (SCREEN_KEYS - {own}) | keys) - shown
            assert not missing, f"{where}: {sorted(missing)} not shown (shown: {shown})"
            rows = len(app.screen.query(FooterRow))
            two = kind is MissionScreen and size[0] == 80
            assert rows == (2 if two else 0), f"{where}: {rows} footer rows"
            assert ("ctrl+q" in shown) == two, where  # listed only when it costs no row
            hint = size[0] >= PALETTE_COLS and kind is not MissionScreen
            assert ("ctrl+p" in shown) == hint, where
            footer = app.screen.query_one(OperatorFooter)
            assert footer.region.height == (2 if two else 1), where


async def test_the_live_screen_replaying_a_log_lists_its_keys_at_80x24(
        tmp_path: Path) -> None:
    log = read_log(make_logs(tmp_path / "logs")[1])
    player = LogPlayer(log, KEY)
    status = ReplayStatus(log.path.stem, 0.0, player.duration_s, 1.0, False,
                          player.key_matches)
    app = LiveApp(player.view(), replay=status)
    async with app.run_test(size=(80, 24)) as pilot:
        await _settle(pilot)
        shown = set(check_footer(app, "replay at 80x24"))
        missing = {ESTOP_KEY, "space", "minus", "plus", "escape", "1", "3", "4"} - shown
        assert not missing, f"{sorted(missing)} not shown (shown: {shown})"
        assert len(app.screen.query(FooterRow)) == 2


def test_fits_one_row_lets_only_the_last_margin_fall_outside() -> None:
    assert fits_one_row([40, 41], 80)  # compact: the last key's 1-cell margin is outside
    assert not fits_one_row([40, 42], 80)
    assert not fits_one_row([40, 41], 80, compact=False)  # no margins: every cell counts
    assert fits_one_row([40, 40], 80, compact=False)
    assert fits_one_row([], 0)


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
