"""Site screen with DEFAULT_SITE, cursor in the middle of the map."""

from __future__ import annotations

from tests.ui.snapshot_apps.site_common import SiteSnapshotApp


class SiteDefaultApp(SiteSnapshotApp):
    pass
