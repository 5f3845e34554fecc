"""Site screen (DEFAULT_SITE) with the map cursor moved next to anchor 106: GDOP and the
predicted error there."""

from __future__ import annotations

from tests.ui.snapshot_apps.site_common import SiteSnapshotApp

PRESS = ["up"] * 6 + ["right"] * 3


class SiteCursorApp(SiteSnapshotApp):
    pass
