"""Snapshots of the Live screen in its typical states, on deterministic data (a scripted
rover on a virtual clock; a replay of a log it recorded)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rover_tui.host.replay import LogPlayer, read_log
from rover_tui.widgets.replay_bar import ReplayStatus
from tests.host.fake_rover import KEY
from tests.ui.snapshot_apps.live_app import LiveApp
from tests.ui.snapshot_apps.live_data import view_in
from tests.ui.snapshot_apps.logs_app import make_logs

WIDE = (120, 40)
SMALL = (80, 24)
TALL = (200, 50)
TINY = (60, 20)


async def settle(pilot) -> None:  # type: ignore[no-untyped-def]
    await pilot.pause()
    await pilot.pause()


CASES = [("running", WIDE), ("running", SMALL), ("link_lost", WIDE), ("link_lost", SMALL),
         ("estopped", WIDE), ("fault", SMALL), ("paused", WIDE), ("idle", SMALL),
         ("running", TALL), ("link_lost", TALL), ("saturated", SMALL), ("running", TINY),
         ("link_lost", TINY), ("link_lost_continue", SMALL), ("link_lost_continue", WIDE)]
"""``saturated``: the LED flags the simulated P410 reports (LOS and SATURATED within 4.9 m,
NLOS on one anchor), the widest range table a small site produces. ``TINY``: a terminal
smaller than 80x24 (the mission and link panels side by side, no plot, a two-row footer).
``link_lost_continue``: the rover told us its on_link_lost, so the last-known note has a
second line; the link panel keeps its last line (the event log gives up a row)."""


@pytest.mark.parametrize(("scenario", "size"), CASES,
                         ids=[f"{c}-{w}x{h}" for c, (w, h) in CASES])
def test_live_screen(snap_compare, scenario: str, size: tuple[int, int]) -> None:  # type: ignore[no-untyped-def]
    assert snap_compare(LiveApp(view_in(scenario)), terminal_size=size, run_before=settle)


def test_live_screen_light_theme(snap_compare) -> None:  # type: ignore[no-untyped-def]
    app = LiveApp(view_in("running"), theme="textual-light")
    assert snap_compare(app, terminal_size=WIDE, run_before=settle)


def test_live_screen_replaying_a_log(snap_compare, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log = read_log(make_logs(tmp_path / "logs")[1])
    player = LogPlayer(log, KEY)
    player.seek(9.0)
    status = ReplayStatus(log.path.stem, player.position_s, player.duration_s, 2.0, False,
                          player.key_matches)
    app = LiveApp(player.view(), replay=status)
    assert snap_compare(app, terminal_size=WIDE, run_before=settle)
