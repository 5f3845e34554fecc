"""What the rover does with a running mission when it loses the host link, as it told us.

The rover's ``safety.on_link_lost`` (``continue`` or ``pause``) is the link parameter
``safety.link_lost_pause`` (1 pause, 0 continue; ``rover.host_session``). The operator needs
it at two moments when the link cannot be asked any more: quitting during a mission, and
while the link is lost. So ``HostSession`` asks for it once per rover boot, as soon as a
heartbeat of a boot not yet asked is verified (a rebooted rover may run another config),
and ``LinkLostSetting`` keeps the answer. A query that gets no answer at all (the radio
lost it and its retries) is sent again at a heartbeat ``RETRY_AFTER_S`` later, up to
``MAX_QUERIES`` per boot: a lossy minute at the start must not leave the operator without
it for the whole session. A refusal (an older runner) is an answer and is not asked
again. A successful write of the parameter from this session (the palette's "On link
loss" commands: ``LINK_LOST_ACTIONS``) updates it. It lives apart from the session
because it is bookkeeping over one request and its answer, which stay out of the
operator's own "last command" line: the operator did not ask.

``value`` is None until the rover answers, and for the rest of the boot when it refused
(an older runner without the parameter) or left ``MAX_QUERIES`` queries unanswered; the
operator is then told both possible behaviours (``view.quit_warning``).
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

__all__ = ["LINK_LOST_ACTIONS", "LINK_LOST_PARAM", "MAX_QUERIES", "RETRY_AFTER_S",
           "LinkLostSetting", "link_lost_action"]

LINK_LOST_PARAM = "safety.link_lost_pause"
"""The link parameter behind the rover's ``safety.on_link_lost`` (rover.host_session)."""

LINK_LOST_ACTIONS: dict[str, float] = {"link_lost_pause": 1.0, "link_lost_continue": 0.0}
"""The operator actions (``HostSession.perform``) that write the parameter, and the value:
the rover keeps it until the runner restarts (its config's ``safety.on_link_lost`` then)."""

RETRY_AFTER_S = 10.0
"""After an unanswered query, the next is sent at the first heartbeat this much later (s)."""

MAX_QUERIES = 3
"""Queries per rover boot before the value is left unknown for that boot."""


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
        self._queries = 0  # sent to that boot
        self._retry_at_s: float | None = None  # an unanswered query: ask again from then

    def ask(self, ep: HostEndpoint, now_s: float) -> None:
        """Send the query if the endpoint speaks to a boot not asked yet, or to one whose
        last query went unanswered ``RETRY_AFTER_S`` ago (call it when a rover heartbeat is
        verified: the endpoint is then ready)."""
        boot = ep.boot_id
        if boot is None or not ep.ready:
            return
        if boot != self._asked_boot:
            self._asked_boot, self._queries = boot, 0
        elif self._retry_at_s is None or now_s < self._retry_at_s:
            return
        self._retry_at_s = None
        self._queries += 1
        self._request = ep.get_param(LINK_LOST_PARAM, now_s)

    def rover_rebooted(self) -> None:
        """The new boot may run another config: unknown until it answers."""
        self.value = None
        self._request = None
        self._retry_at_s = None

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
        stays unknown until a later query is answered, if one is left for this boot)."""
        if self._request is None or ev.request_id != self._request:
            return False
        self._request = None
        if self._queries < MAX_QUERIES:
            self._retry_at_s = ev.now_s + RETRY_AFTER_S
        return True

    def _learn(self, action: LinkLostAction, now_s: float) -> None:
        if action == self.value:
            return
        self.value = action
        doing = ("continues its mission" if action == "continue"
                 else "pauses a running mission")
        self._log(now_s, EventSource.LINK, LogLevel.INFO, "ON_LINK_LOST",
                  f"on link loss the rover {doing} (safety.on_link_lost: {action})")
