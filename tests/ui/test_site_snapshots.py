"""Snapshots of the Site screen: default site, cursor moved, load error, the lab site.

Create or update with ``pytest --snapshot-update tests/ui``; review the SVGs under
``tests/ui/__snapshots__/test_site_snapshots/``.
"""

from __future__ import annotations

import pytest

from tests.ui.snapshot_apps import site_cursor, site_default, site_lab, site_load_error


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_default_site(snap_compare, size: tuple[int, int]) -> None:
    assert snap_compare(site_default.SiteDefaultApp(), terminal_size=size)


def test_cursor_moved(snap_compare) -> None:
    assert snap_compare(
        site_cursor.SiteCursorApp(), terminal_size=(120, 40), press=site_cursor.PRESS
    )


def test_load_error_keeps_the_site(snap_compare) -> None:
    assert snap_compare(
        site_load_error.SiteLoadErrorApp(),
        terminal_size=(80, 24),
        run_before=site_load_error.run_before,
    )


def test_lab_site_light_theme(snap_compare) -> None:
    assert snap_compare(site_lab.SiteLabApp(theme="textual-light"), terminal_size=(120, 40))
