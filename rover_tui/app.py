"""The operator TUI: wiring only. Screens render, ``host`` owns the rover session.

``RoverApp(settings, key=..., site=...)`` installs the Mission, Live, Site and Logs
screens, builds the live link (``host.operator``) whose reader thread posts
``messages.LinkData`` / ``PortState``, polls the session at 20 Hz and pushes the newest
``RoverView`` down to the visible screen at 10 Hz (attributes down); screens post what the
operator asked for (messages up) and this module turns it into session actions. The
e-stop is a priority binding, so it works on every screen, in dialogs and while typing.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import ClassVar

from textual.app import App
from textual.binding import Binding, BindingType
from textual.screen import ModalScreen

from rover_tui.commands import OperatorCommands
from rover_tui.config import THEMES, Settings
from rover_tui.errors import ConfigError
from rover_tui.host.autostart import AutoStart
from rover_tui.host.drafts import DraftStore
from rover_tui.host.mission_check import not_uploadable
from rover_tui.host.operator import OperatorLink, build_operator_link
from rover_tui.host.replay import LogFormatError, LogPlayer, export_csv, read_log
from rover_tui.host.session import ActionRefused, HostSession
from rover_tui.host.view import RoverView
from rover_tui.messages import LinkData, PortState
from rover_tui.nav.mission import Mission, load_mission
from rover_tui.nav.site import Site
from rover_tui.screens.live import LiveScreen
from rover_tui.screens.logs import LogsScreen
from rover_tui.screens.mission import MissionScreen
from rover_tui.screens.site import SiteScreen
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.file_dialogs import ConfirmDialog
from rover_tui.widgets.replay_bar import ReplayStatus
from rover_tui.widgets.upload_status import UploadStatus

__all__ = ["SCREENS_BY_KEY", "RoverApp"]

POLL_HZ = 20.0  # link protocol §11: poll at >= 10 Hz
RENDER_HZ = 10.0  # screens are redrawn from the newest view at this fixed rate
SCREENS_BY_KEY = {"1": "mission", "2": "live", "3": "site", "4": "logs"}
_CONFIRM = {
    "abort": ("Abort the mission?", ("The rover stops and the mission ends; it cannot be "
                                     "resumed, only started again."), "Abort"),
    "reset": ("Reset the rover?", ("This clears a latched e-stop or fault. Make sure the "
                                   "rover and the people around it are safe."), "Reset"),
}
_QUIT = ("Quit while a mission is running?", "Quit anyway")  # the text: view.quit_warning
LinkFactory = Callable[["RoverApp"], OperatorLink]


class RoverApp(App[None]):
    """See the module docstring."""

    CSS_PATH = "app.tcss"
    TITLE = "rover-tui"
    COMMANDS = App.COMMANDS | {OperatorCommands}
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("f12", "estop", "E-STOP", priority=True, id="app.estop",
                tooltip="Emergency stop: ESTOP is sent, and re-sent until the rover "
                        "acknowledges it. Works on every screen, also while typing."),
        *(Binding(k, f"show('{name}')", name.capitalize(), id=f"app.show_{name}",
                  tooltip=f"Show the {name.capitalize()} screen.")
          for k, name in SCREENS_BY_KEY.items()),
        Binding("ctrl+t", "toggle_theme", "Theme", id="app.theme", show=False,
                tooltip="Switch between the light and the dark theme."),
    ]

    def __init__(self, settings: Settings, *, key: bytes, site: Site,
                 link_factory: LinkFactory | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__()
        self.settings = settings
        self._key = key
        self._site = site
        self._clock = clock
        self._link_factory = link_factory
        self.link: OperatorLink | None = None
        self.player: LogPlayer | None = None
        self.mission: Mission | None = None
        self._not_uploadable: str | None = None  # why the editor's mission is not uploaded
        self._asking_quit = False
        self.autostart: AutoStart | None = None
        self.view: RoverView | None = None
        self.first_live_frame_s: float | None = None
        self._shown: dict[str, object] = {}  # what each screen was last given
        self.theme = settings.textual_theme
        mission_path = settings.mission_file
        if mission_path is not None:
            try:
                self.mission = load_mission(mission_path, site)
            except (ConfigError, OSError):
                self.mission = None  # the Mission screen shows the file and its issues
        if settings.autostart and self.mission is not None:
            self.autostart = AutoStart(self.mission)

    # --- Setup -------------------------------------------------------------------------
    def _default_link(self) -> OperatorLink:
        return build_operator_link(
            self.settings, self._key, clock=self._clock,
            on_bytes=lambda data, t: self.post_message(LinkData(data, t)),
            on_state=lambda state, detail, t: self.post_message(PortState(state, detail, t)),
            started=datetime.now(UTC),
            sim_start=self.mission.start if self.mission is not None else None)

    def on_mount(self) -> None:
        s = self.settings
        self.install_screen(MissionScreen(self._site, s.missions_dir, DraftStore(s.state_dir),
                                          initial_path=s.mission_file), "mission")
        self.install_screen(LiveScreen(self._site), "live")
        self.install_screen(SiteScreen(self._site, s.sites_dir, site_path=s.site_file), "site")
        self.install_screen(LogsScreen(s.logs_dir), "logs")
        self.push_screen("live")
        self.link = (self._link_factory or RoverApp._default_link)(self)
        self.link.start(self._clock())
        self.set_interval(1.0 / POLL_HZ, self._tick)
        self.set_interval(1.0 / RENDER_HZ, self._render)

    def on_unmount(self) -> None:
        if self.link is not None:
            self.link.close()

    @property
    def session(self) -> HostSession:
        assert self.link is not None
        return self.link.session

    # --- Link messages (posted by the reader thread) ---------------------------------
    def on_link_data(self, message: LinkData) -> None:
        if self.link is not None:
            for data, t_s in message.chunks:
                self.link.received(data, t_s)

    def on_port_state(self, message: PortState) -> None:
        if self.link is not None:
            self.link.port_state(message.state, message.detail, message.t_s)

    # --- The loop ----------------------------------------------------------------------
    def _tick(self) -> None:
        if self.link is None or not self.is_running:  # shutting down: screens are going
            return
        now = self._clock()
        self.link.tick(now)
        if self.autostart is not None and not self.autostart.done:
            self.autostart.step(self.link.session, now)
            self.link.flush(now)

    def _render(self) -> None:
        if self.link is None or not self.is_running or not self.screen_stack:
            return
        now = self._clock()
        view = self.view = self.link.view(now)
        screen = self.screen
        if isinstance(screen, LiveScreen):
            if self.player is not None:
                self.player.update(now)
                screen.show(self.player.view(), self._replay_status(), live=view)
            else:
                screen.show(view)
            if screen.ready and view.telemetry is not None and self.first_live_frame_s is None:
                self.first_live_frame_s = now
        else:
            for banner in screen.query(StatusBanner):
                banner.show(view)
        self._sync_screens(view)

    def _sync_screens(self, view: RoverView) -> None:
        """Screens mounted late (or long ago) catch up with the site and the upload."""
        mission = self.get_screen("mission")
        status = UploadStatus.of_upload(view.upload)
        if isinstance(mission, MissionScreen) and mission.is_mounted and (
                self._shown.get("upload") != status):
            self._shown["upload"] = status
            mission.show_upload_status(status)
        for name in ("mission", "live"):
            target = self.get_screen(name)
            if target.is_mounted and self._shown.get(name) is not self._site:
                self._shown[name] = self._site
                target.set_site(self._site)  # type: ignore[attr-defined]

    def _replay_status(self) -> ReplayStatus | None:
        p = self.player
        if p is None:
            return None
        return ReplayStatus(p.log.path.stem, p.position_s, p.duration_s, p.speed, p.playing,
                            p.key_matches)

    # --- Screens ----------------------------------------------------------------------
    async def action_show(self, name: str) -> None:
        if isinstance(self.screen, ModalScreen) or self.get_screen(name) is self.screen:
            return
        await self.switch_screen(name)
        screen = self.get_screen(name)
        if not screen.query(StatusBanner):
            await screen.mount(StatusBanner(classes="app-banner"))
        if self.view is not None:
            for banner in screen.query(StatusBanner):
                banner.show(self.view)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """The key of the screen on show is hidden from its footer (it would do nothing)."""
        if action == "show" and parameters and self.screen_stack:
            try:
                return self.get_screen(str(parameters[0])) is not self.screen
            except KeyError:
                return True
        return True

    async def action_quit(self) -> None:
        """ctrl+q: at once, unless the rover is running a mission (then confirmed)."""
        view = self.link.view(self._clock()) if self.link is not None else None
        if view is not None and view.mission_under_way:
            if not self._asking_quit:
                self._asking_quit = True
                question, yes = _QUIT
                self.push_screen(ConfirmDialog(question, view.quit_warning, yes_label=yes),
                                 self._quit)
            return
        self.exit()

    def _quit(self, ok: bool | None) -> None:
        self._asking_quit = False
        if ok:
            self.exit()

    def action_toggle_theme(self) -> None:
        self.theme = THEMES["light"] if self.theme == THEMES["dark"] else THEMES["dark"]

    def on_mission_screen_mission_changed(self, message: MissionScreen.MissionChanged) -> None:
        # Every upload key sends the editor's mission, so an invalid editor blocks them all.
        self.mission = message.mission
        self._not_uploadable = (None if message.mission is not None
                                else not_uploadable(message.issues))

    def on_mission_screen_upload_requested(self, message: MissionScreen.UploadRequested,
                                           ) -> None:
        self.mission, self._not_uploadable = message.mission, None
        self.operate("upload")

    def on_site_screen_site_changed(self, message: SiteScreen.SiteChanged) -> None:
        self._site = message.site

    # --- Operator actions -------------------------------------------------------------
    def action_estop(self) -> None:
        if self.link is None:
            return
        self.link.act(lambda s: s.estop(self._clock()), self._clock())
        self.notify("E-STOP sent: re-sent until the rover acknowledges it.",
                    title="EMERGENCY STOP", severity="error")

    def on_live_screen_action_requested(self, message: LiveScreen.ActionRequested) -> None:
        self.operate(message.action)

    def operate(self, action: str, *, confirmed: bool = False) -> None:
        """Run an operator action on the live session (abort and reset ask first)."""
        if action in _CONFIRM and not confirmed:
            question, detail, yes = _CONFIRM[action]
            self.push_screen(ConfirmDialog(question, detail, yes_label=yes),
                             lambda ok: self.operate(action, confirmed=True) if ok else None)
            return
        if self.link is None:
            return
        now = self._clock()
        try:
            if action == "upload" and self._not_uploadable is not None:
                raise ActionRefused(f"upload: {self._not_uploadable}")
            self.link.act(lambda s: s.perform(action, now, mission=self.mission), now)
        except ActionRefused as exc:
            self.notify(str(exc), title=action.replace("_", " ").capitalize(),
                        severity="warning")
            if action == "upload":
                mission = self.get_screen("mission")
                if isinstance(mission, MissionScreen) and mission.is_mounted:
                    mission.show_upload_status(UploadStatus.failed(str(exc)))

    # --- Replay -----------------------------------------------------------------------
    def on_logs_screen_replay_requested(self, message: LogsScreen.ReplayRequested) -> None:
        self.replay(message.path)

    def replay(self, path: Path) -> None:
        try:
            log = read_log(path)
        except LogFormatError as exc:
            self.notify(str(exc), title="Replay", severity="error")
            return
        self.player = LogPlayer(log, self._key)
        self.player.play(self._clock())
        if not self.player.key_matches:
            self.notify("This log was recorded with another key: its frames will not verify.",
                        title="Replay", severity="warning")
        self.call_later(self.action_show, "live")

    def on_live_screen_replay_control(self, message: LiveScreen.ReplayControl) -> None:
        if message.command == "exit":
            self.player = None
        elif self.player is not None:
            self.player.control(message.command, message.value, self._clock())

    def on_logs_screen_export_requested(self, message: LogsScreen.ExportRequested) -> None:
        out = message.path.with_suffix(".csv")
        try:
            rows = export_csv(read_log(message.path), self._key, out)
        except LogFormatError as exc:
            self.notify(str(exc), title="Export", severity="error")
            return
        self.notify(f"{rows} rows written to {out}", title="Export")
