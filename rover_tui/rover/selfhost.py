"""An operator in a box: the host side that ``rover-runner --sim --mission`` talks to.

This module owns ``MissionClient``, a sans-I/O ``HostEndpoint`` driver that does what an
operator does with the TUI, over the very same link bytes: wait for the rover's heartbeat,
upload the plan bytes (whose CRC-32 is the plan id), wait until telemetry says the position
and the IMU are good, START with that plan id (retrying while the rover refuses, e.g. the
filter is still starting), then watch telemetry until the mission ends. So a headless
simulated run exercises the whole chain: authentication, transactional upload, plan
decoding and validation on the rover, command acknowledgement.

It is an operator, not a monitor: RangeBatch frames (what a TUI plots) are dropped
unread in transparent mode, by the frame's type byte, and its timers run at most every
``poll_interval_s``. So a ``--speed max`` run spends its CPU on the rover, not on its
audience; everything it acts on still goes through the endpoint, authenticated.
"""

from __future__ import annotations

from dataclasses import dataclass

from rover_tui.link.hostlink import (
    OVERHEAD_BYTES,
    SYNC,
    LogLevel,
    MsgType,
    TelemetryFlags,
    plan_id_of,
)
from rover_tui.link.hostlink_session import (
    CommandAcked,
    CommandFailed,
    EventReceived,
    HostEndpoint,
    HostEvent,
    TelemetryReceived,
    UploadFailed,
    UploadSucceeded,
)
from rover_tui.link.xbee import RadioAdapter, RadioPayload, TransparentPassthrough
from rover_tui.nav.types import OperatorCommand, RunState

_READY = TelemetryFlags.POSITION_VALID | TelemetryFlags.IMU_OK
_ENDS = {RunState.COMPLETED: "completed", RunState.ABORTED: "aborted",
         RunState.FAULT: "fault", RunState.ESTOPPED: "aborted"}
_RANGES = int(MsgType.RANGES)


def drop_frames(data: bytes, msg_type: int) -> bytes:
    """``data`` (whole transparent-mode frames, docs/link-protocol.md §3) without the frames
    of ``msg_type``. Anything that does not parse as whole frames from the first byte on (a
    frame split across reads, noise) is passed on as it is, for the decoder to judge."""
    out: list[bytes] = []
    i, n = 0, len(data)
    while i + OVERHEAD_BYTES <= n and data[i:i + 2] == SYNC:
        end = i + OVERHEAD_BYTES + data[i + 8]  # header 9 (length last), payload, tag, CRC
        if end > n:
            break
        if data[i + 3] != msg_type:
            out.append(data[i:end])
        i = end
    if i == 0:
        return data
    if i < n:
        out.append(data[i:])
    return b"".join(out)


def _not_ready(flags: TelemetryFlags | None) -> str:
    """Why the rover's telemetry never said "ready to start", from its last health flags."""
    if flags is None:
        return "no telemetry from the rover"
    missing = []
    if not flags & TelemetryFlags.POSITION_VALID:
        missing.append("no valid position" + ("" if flags & TelemetryFlags.RCM_OK else
                                              " (the RCM is not ranging)"))
    if not flags & TelemetryFlags.IMU_OK:
        missing.append("no IMU yaw")
    return ("the rover still reported " + " and ".join(missing)) if missing else \
        "position or IMU never ready"


@dataclass(frozen=True, slots=True)
class ClientLog:
    t_s: float
    text: str


class MissionClient:
    """Uploads ``plan_bytes``, starts it, watches it (see the module docstring)."""

    def __init__(self, key: bytes, plan_bytes: bytes, *, start_s: float = 0.0,
                 radio: RadioAdapter | None = None, start_timeout_s: float = 60.0,
                 retry_s: float = 1.0, poll_interval_s: float = 0.1) -> None:
        self.endpoint = HostEndpoint(key, host_id=1, start_s=start_s,
                                     software_version="selfhost", counter_offset=1024)
        self.radio = radio if radio is not None else TransparentPassthrough()
        self.plan_bytes = plan_bytes
        self.plan_id = plan_id_of(plan_bytes)
        self.start_timeout_s = start_timeout_s
        self.retry_s = retry_s
        self.poll_interval_s = poll_interval_s
        self._next_poll_s = -1e300
        self.phase = "connecting"
        self.status: str | None = None  # completed / aborted / fault / failed when finished
        self.reason = ""
        self.log: list[ClientLog] = []
        self.events: list[EventReceived] = []
        self.last_state: RunState | None = None
        self.started_s: float | None = None
        self.ended_s: float | None = None
        self._ready_s: float | None = None
        self._next_try_s = 0.0
        self._start_rid: int | None = None
        self._last_fault = ""
        self._last_flags: TelemetryFlags | None = None

    @property
    def finished(self) -> bool:
        return self.status is not None

    def receive(self, data: bytes, now_s: float) -> None:
        if self.radio.packetized:
            events: list[HostEvent] = []
            for item in self.radio.unwrap(data):
                if isinstance(item, RadioPayload):
                    events += self.endpoint.receive_packet(item.data, now_s)
        else:
            events = self.endpoint.receive(drop_frames(data, _RANGES), now_s)
        for ev in events:
            self._on_event(ev, now_s)

    def take_output(self) -> bytes:
        return b"".join(self.radio.wrap(f) for f in self.endpoint.outgoing())

    def command(self, cmd: OperatorCommand, now_s: float) -> int:
        """Send another command (tests: pause, resume, e-stop)."""
        plan = self.plan_id if cmd is OperatorCommand.START else None
        return self.endpoint.command(cmd, now_s, plan_id=plan)

    def poll(self, now_s: float) -> None:
        """Timers (heartbeats, upload, START retries); does something at most every
        ``poll_interval_s``, so it can be called every control tick."""
        if now_s < self._next_poll_s:
            return
        self._next_poll_s = now_s + self.poll_interval_s
        for ev in self.endpoint.poll(now_s):
            self._on_event(ev, now_s)
        if self.finished:
            return
        ep = self.endpoint
        if self.phase == "connecting" and ep.ready:
            ep.upload(self.plan_bytes, now_s)
            self.phase = "uploading"
            self._note(now_s, f"uploading plan {self.plan_id:08X} ({len(self.plan_bytes)} B)")
            return
        if self.phase in ("waiting_sensors", "starting") and self._ready_s is not None \
                and now_s - self._ready_s > self.start_timeout_s:
            why = self.reason or _not_ready(self._last_flags)
            self._finish(now_s, "failed", f"not started within {self.start_timeout_s:g} s "
                                          f"of the upload: {why}")
            return
        if self.phase == "starting" and self._start_rid is None and now_s >= self._next_try_s:
            self._start_rid = ep.command(OperatorCommand.START, now_s, plan_id=self.plan_id)

    def _note(self, t_s: float, text: str) -> None:
        self.log.append(ClientLog(t_s, text))

    def _finish(self, t_s: float, status: str, reason: str = "") -> None:
        self.status = status
        self.reason = reason
        self.ended_s = t_s
        self._note(t_s, f"{status}{': ' + reason if reason else ''}")

    def _on_event(self, ev: HostEvent, now_s: float) -> None:
        if isinstance(ev, UploadSucceeded):
            self.phase = "waiting_sensors"
            self._ready_s = now_s  # the start timeout runs from here
            self._note(now_s, "plan accepted")
        elif isinstance(ev, UploadFailed):
            self._finish(now_s, "failed", f"upload refused: {ev.reason.name} {ev.text}")
        elif isinstance(ev, TelemetryReceived):
            tm = ev.telemetry
            self.last_state = tm.state
            self._last_flags = tm.flags
            if self.phase == "waiting_sensors" and tm.plan_id == self.plan_id \
                    and tm.flags & _READY == _READY and tm.state is RunState.LOADED:
                self.phase = "starting"
            elif self.phase == "running" and tm.state in _ENDS:
                self._finish(now_s, _ENDS[tm.state], self._last_fault)
        elif isinstance(ev, CommandAcked) and ev.request_id == self._start_rid:
            self._start_rid = None
            if ev.accepted:
                self.phase = "running"
                self.started_s = now_s
                self._note(now_s, "started")
            else:
                self.reason = ev.text
                self._next_try_s = now_s + self.retry_s
        elif isinstance(ev, CommandFailed) and ev.request_id == self._start_rid:
            self._start_rid = None
            self._next_try_s = now_s + self.retry_s
        elif isinstance(ev, EventReceived):
            self.events.append(ev)
            if ev.log.level >= LogLevel.ERROR and ev.log.code == "MISSION.FAULT":
                self._last_fault = ev.log.text
