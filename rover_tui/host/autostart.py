"""``--autostart``: upload a mission and start it once, as soon as the rover can take it.

For demos and smoke tests. A small state machine over the session's public state, stepped
on every tick: wait for a verified rover that is not busy, upload, wait for the verdict,
START the accepted plan, wait for the answer. Any refusal or failure ends it with a
sentence in ``text`` (and an event row), and it never retries on its own.
"""

from __future__ import annotations

import enum

from rover_tui.host.session import ActionRefused, HostSession
from rover_tui.host.view import CommandStatus, EventSource, UploadPhase
from rover_tui.link.hostlink import LogLevel
from rover_tui.nav.mission import Mission
from rover_tui.nav.types import RunState

__all__ = ["AutoStart", "AutoStartPhase"]

_IDLE_STATES = (RunState.IDLE, RunState.LOADED, RunState.COMPLETED, RunState.ABORTED)
_STARTED_STATES = (RunState.RUNNING, RunState.PAUSED, RunState.COMPLETED)


class AutoStartPhase(enum.Enum):
    WAITING = "waiting for the rover"
    UPLOADING = "uploading"
    STARTING = "starting"
    STARTED = "started"
    FAILED = "failed"


class AutoStart:
    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.phase = AutoStartPhase.WAITING
        self.text = "waiting for the rover"
        self._plan_id: int | None = None
        self._start_request: int | None = None
        self._start_seen_ms = 0  # rover time when START was sent: telemetry after it counts

    @property
    def done(self) -> bool:
        return self.phase in (AutoStartPhase.STARTED, AutoStartPhase.FAILED)

    def _fail(self, session: HostSession, text: str, now_s: float) -> None:
        self.phase = AutoStartPhase.FAILED
        self.text = text
        session.note(f"autostart: {text}", now_s, code="AUTOSTART", source=EventSource.OPERATOR,
                     level=LogLevel.ERROR)

    def step(self, session: HostSession, now_s: float) -> None:
        if self.done:
            return
        if self.phase is AutoStartPhase.WAITING:
            state = session.endpoint.rover_state
            if not session.ready or session.telemetry is None or state not in _IDLE_STATES:
                return
            try:
                self._plan_id = session.upload(self.mission, now_s)
            except ActionRefused as exc:
                self._fail(session, str(exc), now_s)
                return
            self.phase, self.text = AutoStartPhase.UPLOADING, "uploading"
        elif self.phase is AutoStartPhase.UPLOADING:
            up = session.upload_view
            if up.phase is UploadPhase.ACCEPTED and up.plan_id == self._plan_id:
                try:
                    self._start_request = session.start(now_s)
                except ActionRefused as exc:
                    self._fail(session, str(exc), now_s)
                    return
                self.phase, self.text = AutoStartPhase.STARTING, "starting"
                t = session.telemetry
                self._start_seen_ms = t.rover_time_ms if t is not None else 0
            elif up.phase in (UploadPhase.REFUSED, UploadPhase.FAILED):
                self._fail(session, f"upload {up.phase.value}: {up.reason}", now_s)
        elif self.phase is AutoStartPhase.STARTING:
            t = session.telemetry
            if t is not None and t.plan_id == self._plan_id and t.state in _STARTED_STATES:
                # The rover's own word: an answer can be lost, or be a refusal of one copy
                # while a fresher retry of the same START ran (link-protocol §11.2).
                self.phase, self.text = AutoStartPhase.STARTED, "started"
                return
            r = session.last_command
            if r is None or r.request_id != self._start_request:
                return
            if r.status is CommandStatus.ACCEPTED:
                self.phase, self.text = AutoStartPhase.STARTED, "started"
            elif r.status is not CommandStatus.PENDING and (
                    t is None or t.rover_time_ms > self._start_seen_ms + 2000):
                self._fail(session, f"START {r.text}", now_s)
