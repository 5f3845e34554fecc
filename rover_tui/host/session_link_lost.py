"""What the rover does with a running mission when it loses the host link, as it told us.

The rover's ``safety.on_link_lost`` (``continue`` or ``pause``) is the link parameter
``safety.link_lost_pause`` (1 pause, 0 continue; ``rover.host_session``). The operator needs
it at two moments when the link cannot be asked any more: quitting during a mission, and
while the link is lost. So ``HostSession`` asks for it once per rover boot, as soon as a
heartbeat of a boot not yet asked is verified (a rebooted rover may run another config),
and ``LinkLostSetting`` keeps the answer; a successful write of the parameter from this
session updates it. It lives apart from the session because it is bookkeeping over one
request and its answer, which stay out of the operator's own "last command" line: the
operator did not ask.

``value`` is None until the rover answers, and for the rest of the boot when it refused
(an older runner without the parameter) or never answered; the operator is then told
both possible behaviours (``view.quit_warning``).
"""

from __future__ import annotations

from rover_tui.host.session_auth import LogFn
from rover_tui.host.view import EventSource, LinkLostAction
from rover_tui.link.hostlink import LogLevel
from rover_tui.link.hostlink_session import (
    CommandFailed,
    HostEndpoint,
    ParamAcked,
    ParamValueReceived,
)

__all__ = ["LINK_LOST_PARAM", "LinkLostSetting", "link_lost_action"]

LINK_LOST_PARAM = "safety.link_lost_pause"
"""The link parameter behind the rover's ``safety.on_link_lost`` (rover.host_session)."""


def link_lost_action(value: float) -> LinkLostAction:
    """``safety.link_lost_pause`` as the rover reads it (rover.core: pause when >= 0.5)."""
    return "pause" if value >= 0.5 else "continue"


class LinkLostSetting:
    """The rover's ``on_link_lost`` for its current boot; see the module docstring."""

    def __init__(self, log: LogFn) -> None:
        self._log = log
        self.value: LinkLostAction | None = None
        self._asked_boot: int | None = None  # the boot the last query went to
        self._request: int | None = None  # that query, while unanswered

    def ask(self, ep: HostEndpoint, now_s: float) -> None:
        """Send the query if the endpoint speaks to a boot not asked yet (call it when a
        rover heartbeat is verified: the endpoint is then ready)."""
        boot = ep.boot_id
        if boot is None or boot == self._asked_boot or not ep.ready:
            return
        self._asked_boot = boot
        self._request = ep.get_param(LINK_LOST_PARAM, now_s)

    def rover_rebooted(self) -> None:
        """The new boot may run another config: unknown until it answers."""
        self.value = None
        self._request = None

    def on_param(self, ev: ParamAcked | ParamValueReceived, now_s: float) -> bool:
        """Take a parameter answer; True when it answered the session's own query (so it
        is not shown as the operator's last command)."""
        mine = self._request is not None and ev.request_id == self._request
        if mine:
            self._request = None
        if ev.name != LINK_LOST_PARAM:
            return mine
        # A value read, or a write from this session that the rover accepted (a refusal
        # leaves the rover, and so the value, as it was).
        value = ev.value if isinstance(ev, ParamValueReceived) or ev.accepted else None
        if value is not None:
            self._learn(link_lost_action(value), now_s)
        return mine

    def on_failed(self, ev: CommandFailed) -> bool:
        """A request got no answer; True when it was the session's own query (the value
        stays unknown for this boot)."""
        if self._request is None or ev.request_id != self._request:
            return False
        self._request = None
        return True

    def _learn(self, action: LinkLostAction, now_s: float) -> None:
        if action == self.value:
            return
        self.value = action
        doing = ("continues its mission" if action == "continue"
                 else "pauses a running mission")
        self._log(now_s, EventSource.LINK, LogLevel.INFO, "ON_LINK_LOST",
                  f"on link loss the rover {doing} (safety.on_link_lost: {action})")
