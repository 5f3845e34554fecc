"""The Live screen: watch and control a mission (or a replayed log) as it happens.

Mounting (for the app)::

    screen = LiveScreen(site)
    screen.show(view, replay=None)      # at a fixed rate (10 Hz), from the latest RoverView
    screen.set_site(site)               # after SiteScreen.SiteChanged
    # messages it posts (they bubble to the app):
    #   LiveScreen.ActionRequested("upload" | "start" | "pause" | "resume" | "abort" | "reset")
    #   (abort and reset: the app confirms with a ConfirmDialog before acting)
    #   LiveScreen.ReplayControl("toggle" | "seek" | "speed" | "exit", value)

What it shows: the status banner; mission progress and the estimate with standard
deviations; link health; the trajectory plot (``widgets.site_plot.SitePlot``: planned
path, estimated track, raw fixes, anchors, the rover and its heading); the yaw gauge; the
range table; the event log. Abort and reset are posted as requests; the app asks for
confirmation before it acts. The e-stop is the app's priority binding, so it is in this
screen's footer too.

Rendering stays cheap whatever the telemetry rate: the app calls ``show`` at a fixed rate
with the newest view, and each widget redraws only when its text changed. The operator
actions are enabled only when the rover can take them (``check_action``), and disabled
throughout a replay, whose own keys appear instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.message import Message

from rover_tui.host.view import RoverView
from rover_tui.nav.site import Site
from rover_tui.nav.types import RunState
from rover_tui.widgets.banner import StatusBanner
from rover_tui.widgets.compass import Compass
from rover_tui.widgets.event_log import EventLog
from rover_tui.widgets.footer import EstopFirst, OperatorFooter
from rover_tui.widgets.link_health import LinkHealth
from rover_tui.widgets.range_table import WIDE_COLS, RangeTable
from rover_tui.widgets.replay_bar import ReplayBar, ReplayStatus
from rover_tui.widgets.site_plot import SitePlot
from rover_tui.widgets.state_panel import StatePanel

__all__ = ["LiveScreen"]

_OPERATOR = frozenset({"upload", "start", "pause", "resume", "abort", "reset"})
_REPLAY = frozenset({"replay_toggle", "replay_seek", "replay_speed", "replay_exit"})
PLOT_MAX_POINTS = 600
"""The plot draws at most about this many track points and as many fixes."""
PLOT_INTERVAL_S = 0.5
"""The trajectory plot is redrawn at most this often (2 Hz: a rover moves ~4 cm)."""
SMALL_COLS = 80
"""Below this width (a terminal smaller than the 80×24 the screen is laid out for) the
mission and link panels sit side by side, the link panel in its narrow form, above the
plot, which is left out below ``TALL_ROWS``."""
SHORT_ROWS = 24
"""Below this height the top panels take the rows their text needs, the event log the
rest (what does not fit is the event log's, not the link panel's). From it to
``XTALL_ROWS`` the top row takes at least about half the screen (the plot beside the
panels), and more when the panels need it (a link-lost note, a two-row footer)."""
TALL_ROWS = 32
"""From this height every panel has a border and the link panel its long form."""
XTALL_ROWS = 44
"""From this height the side panels show more detail (the speed, the frame counts) and the
event log and range table get more rows."""
XWIDE_COLS = 140
"""From this width (and ``XTALL_ROWS``) the yaw gauge is drawn larger (the plot, bound by
its height there, has columns to spare)."""


def _thin(points: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
    """At most about ``PLOT_MAX_POINTS``, evenly, always with the newest (a terminal plot
    has far fewer cells than a long history has points)."""
    stride = -(-len(points) // PLOT_MAX_POINTS)
    if stride <= 1:
        return points
    return (*points[-1 - ((len(points) - 1) // stride) * stride::stride],)


class LiveScreen(EstopFirst[None]):
    """See the module docstring."""

    CSS_PATH = "live.tcss"
    HORIZONTAL_BREAKPOINTS = [  # noqa: RUF012
        (0, "-xnarrow"), (SMALL_COLS, "-narrow"), (WIDE_COLS, "-wide"), (XWIDE_COLS, "-xwide")]
    VERTICAL_BREAKPOINTS = [  # noqa: RUF012
        (0, "-xshort"), (SHORT_ROWS, "-short"), (TALL_ROWS, "-tall"), (XTALL_ROWS, "-xtall")]

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("u", "upload", "Upload", id="live.upload",
                tooltip="Upload the Mission screen's mission to the rover."),
        Binding("s", "start", "Start", id="live.start",
                tooltip="Start the uploaded plan (the rover checks its plan id)."),
        Binding("p", "pause", "Pause", id="live.pause", tooltip="Pause the running mission."),
        Binding("p", "resume", "Resume", id="live.resume",
                tooltip="Resume the paused mission."),
        Binding("a", "abort", "Abort", id="live.abort",
                tooltip="Abort the mission (asks first)."),
        Binding("r", "reset", "Reset", id="live.reset",
                tooltip="Clear a latched e-stop, fault, abort or completion (asks first)."),
        Binding("space", "replay_toggle", "Play/Pause", id="live.replay_toggle",
                tooltip="Play or pause the replayed log."),
        # priority: the focused range table binds ←/→ to scrolling, which hid these from
        # the footer; while not replaying check_action refuses them and the table scrolls.
        Binding("left", "replay_seek(-5)", "-5 s", id="live.replay_back", priority=True,
                tooltip="Seek the replay 5 s back."),
        Binding("right", "replay_seek(5)", "+5 s", id="live.replay_forward", priority=True,
                tooltip="Seek the replay 5 s forward."),
        Binding("minus", "replay_speed(-1)", "Slower", id="live.replay_slower",
                tooltip="Halve the replay speed."),
        Binding("plus,equals_sign", "replay_speed(1)", "Faster", id="live.replay_faster",
                tooltip="Double the replay speed."),
        Binding("escape", "replay_exit", "Back to live", id="live.replay_exit",
                tooltip="Stop the replay and show the live rover again."),
    ]

    @dataclass
    class ActionRequested(Message):
        """The operator asked for ``action`` (the app confirms abort and reset)."""

        action: str

    @dataclass
    class ReplayControl(Message):
        """A replay key: ``toggle``, ``seek`` (by ``value`` s), ``speed`` (``value`` +-1:
        faster or slower) or ``exit``."""

        command: str
        value: float = 0.0

    def __init__(self, site: Site, *, name: str | None = None, id: str | None = None,
                 classes: str | None = None) -> None:
        super().__init__(name=name, id=id, classes=classes)
        self._site = site
        self._view: RoverView | None = None
        self._replay: ReplayStatus | None = None
        self._gates: tuple[object, ...] = ()
        self._plan_shown: object = None
        self._plot_key: object = None
        self._plot_s = -1e9
        self._composed = False

    def compose(self) -> ComposeResult:
        yield StatusBanner(id="banner")
        yield ReplayBar(id="replay")
        with Horizontal(id="live-top"):
            with Vertical(id="live-left"):
                yield StatePanel(id="state")
                yield LinkHealth(id="link")
            yield SitePlot(self._site, id="track")
            yield Compass(id="compass")
        yield RangeTable(id="ranges")
        yield EventLog(id="events")
        yield OperatorFooter()

    def on_mount(self) -> None:
        self.query_one("#state", StatePanel).border_title = "Mission"
        self.query_one("#link", LinkHealth).border_title = "Link"
        self.query_one("#track", SitePlot).border_title = "Trajectory"
        self.query_one("#compass", Compass).border_title = "Yaw"
        self.query_one("#ranges", RangeTable).border_title = "Ranges"
        self.query_one("#events", EventLog).border_title = "Events"
        self._composed = True

    # ------------------------------------------------------------------ data in
    @property
    def view(self) -> RoverView | None:
        return self._view

    @property
    def replay(self) -> ReplayStatus | None:
        return self._replay

    @property
    def ready(self) -> bool:
        """Composed and showing what ``show`` gives it."""
        return self._composed

    def set_site(self, site: Site) -> None:
        self._site = site
        self.query_one("#track", SitePlot).set_site(site)

    def show(self, view: RoverView, replay: ReplayStatus | None = None, *,
             live: RoverView | None = None) -> None:
        """Render ``view``: the live rover, or a replay's view with its ``replay`` status
        (then ``live`` is the live rover's view, which the banner keeps showing)."""
        self._view = view
        self._replay = replay
        if not self._composed:
            return  # a switch makes a screen current before it is mounted; next frame
        self.query_one("#banner", StatusBanner).show(live if live is not None else view)
        self.set_class(view.stale, "-stale")  # the last known, not live: dims the yaw gauge
        self.query_one("#replay", ReplayBar).show(replay)
        narrow = self.size.width < WIDE_COLS
        short = self.size.height < TALL_ROWS
        detail = self.size.height >= XTALL_ROWS
        self.query_one("#state", StatePanel).show(view, heading=narrow, detail=detail,
                                                  compact=self.size.height < SHORT_ROWS)
        self.query_one("#link", LinkHealth).show(view.link, compact=short, detail=detail,
                                                 column=self.size.width < SMALL_COLS)
        large = detail and self.size.width >= XWIDE_COLS
        self.query_one("#compass", Compass).show(view.telemetry, large=large)
        self.query_one("#ranges", RangeTable).show(view.anchors, compact=narrow)
        self.query_one("#events", EventLog).show(view.events)
        self._show_plot(view)
        gates = (view.can_command, view.state, replay is not None, view.uploaded_plan_id)
        if gates != self._gates:
            self._gates = gates
            self.refresh_bindings()

    def _show_plot(self, view: RoverView) -> None:
        """The plot is the one expensive widget (plotext draws the whole figure): redraw it
        at most every ``PLOT_INTERVAL_S`` of session time, and only when its data moved."""
        plot = self.query_one("#track", SitePlot)
        t = view.telemetry
        key = (id(view.plan), len(view.track_m), view.track_m[-1:], len(view.fixes_m),
               view.fixes_m[-1:], None if t is None else (t.x_m, t.y_m, t.heading_deg),
               None if t is None else t.step_index)
        due = not (0.0 <= view.now_s - self._plot_s < PLOT_INTERVAL_S)
        if key == self._plot_key or not (due or view.plan is not self._plan_shown):
            return
        self._plot_key = key
        self._plot_s = view.now_s
        if view.plan is not self._plan_shown:
            self._plan_shown = view.plan
            plot.set_plan(view.plan)
        plot.set_highlight(t.step_index if t is not None and view.plan is not None else None)
        plot.set_track(_thin(view.track_m))
        plot.set_fixes(_thin(view.fixes_m))
        if t is None:
            plot.clear_rover()
        else:
            heading = math.radians(t.heading_deg) if t.heading_deg is not None else None
            plot.set_rover(t.x_m, t.y_m, heading)

    # ------------------------------------------------------------------ actions
    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in _REPLAY:
            return self._replay is not None
        if action not in _OPERATOR:
            return True
        if self._replay is not None:
            return False  # hidden: a replay cannot command
        v = self._view
        state = v.state if v is not None else None
        # One "p" key: Pause while not paused, Resume while paused (the other is hidden).
        if action == "resume" and state is not RunState.PAUSED:
            return False
        if action == "pause" and state is RunState.PAUSED:
            return False
        if v is None or not v.can_command:
            return None  # shown, disabled: no rover heard yet
        return True if v.allows(action) else None

    def action_upload(self) -> None:
        self.post_message(self.ActionRequested("upload"))

    def action_start(self) -> None:
        self.post_message(self.ActionRequested("start"))

    def action_pause(self) -> None:
        self.post_message(self.ActionRequested("pause"))

    def action_resume(self) -> None:
        self.post_message(self.ActionRequested("resume"))

    def action_abort(self) -> None:
        self.post_message(self.ActionRequested("abort"))  # the app asks before it acts

    def action_reset(self) -> None:
        self.post_message(self.ActionRequested("reset"))

    def action_replay_toggle(self) -> None:
        self.post_message(self.ReplayControl("toggle"))

    def action_replay_seek(self, seconds: float) -> None:
        self.post_message(self.ReplayControl("seek", float(seconds)))

    def action_replay_speed(self, direction: float) -> None:
        self.post_message(self.ReplayControl("speed", float(direction)))

    def action_replay_exit(self) -> None:
        self.post_message(self.ReplayControl("exit"))
