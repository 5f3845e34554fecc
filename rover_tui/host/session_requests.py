"""What became of the operator's requests: commands, parameter writes and the plan upload.

``HostSession`` sends; ``RequestBook`` remembers what was sent (a name per request id, the
plan of the upload in flight) and turns the endpoint's answers into the view's
:class:`~rover_tui.host.view.CommandResult` and :class:`~rover_tui.host.view.UploadView`
and an event-log row each. It lives apart from the session because it is pure
bookkeeping over events: it never sends, and the e-stop latch (which does send) stays in
the session, which reads the same acknowledgements for it.
"""

from __future__ import annotations

from rover_tui.host.session_auth import LogFn
from rover_tui.host.view import (
    CommandResult,
    CommandStatus,
    EventSource,
    UploadPhase,
    UploadView,
    reason_text,
)
from rover_tui.link.hostlink import LogLevel, Reason
from rover_tui.link.hostlink_session import (
    CommandAcked,
    CommandFailed,
    ParamAcked,
    ParamValueReceived,
    UploadFailed,
    UploadProgress,
    UploadSucceeded,
)
from rover_tui.nav.mission import Plan

__all__ = ["RequestBook"]


class RequestBook:
    """Requests in flight and the outcome of the last one and of the upload."""

    def __init__(self, log: LogFn) -> None:
        self._log = log
        self._requests: dict[int, str] = {}
        self.last_command: CommandResult | None = None
        self.upload = UploadView()
        self._upload_name = ""
        self.uploaded_plan_id: int | None = None
        self._sent_plan: Plan | None = None  # the plan of the upload in flight
        self.plan: Plan | None = None  # the plan of the accepted upload, for drawing

    # --- Sent ------------------------------------------------------------------------

    def pending(self, rid: int, name: str, now_s: float) -> None:
        """Request ``rid`` (shown as ``name``) was sent; its answer is awaited."""
        self._requests[rid] = name
        self.last_command = CommandResult(rid, name, CommandStatus.PENDING, "waiting for the "
                                          "rover", True, now_s)

    def upload_started(self, plan_id: int, name: str, chunk_count: int, plan: Plan) -> None:
        """An upload of ``plan`` (from mission ``name``) in ``chunk_count`` chunks began."""
        self._upload_name = name
        self._sent_plan = plan
        self.upload = UploadView(UploadPhase.UPLOADING, plan_id, name, 0, chunk_count)

    # --- Answers ---------------------------------------------------------------------

    def on_ack(self, ev: CommandAcked, now_s: float) -> None:
        name = self._requests.pop(ev.request_id, ev.command.name)
        if ev.accepted:
            status, text, level = CommandStatus.ACCEPTED, "accepted", LogLevel.INFO
        else:
            status, text = CommandStatus.REFUSED, "refused: " + reason_text(ev.reason, ev.text)
            level = LogLevel.WARNING
        self.last_command = CommandResult(ev.request_id, name, status, text, True, now_s)
        self._log(now_s, EventSource.LINK, level, f"{name}.ACK", f"{name} {text}")

    def on_failed(self, ev: CommandFailed, now_s: float, *, retried: bool = False) -> None:
        """``retried``: the session sends the command again (an e-stop, until acked), so
        whether this attempt happened does not matter."""
        name = self._requests.pop(ev.request_id,
                                  ev.command.name if ev.command is not None else ev.kind)
        known = ev.outcome_known
        text = f"no answer ({ev.reason.name})" + (
            ": sending it again until the rover acks it" if retried else
            "" if known else ": it may or may not have happened - check the telemetry")
        self.last_command = CommandResult(ev.request_id, name, CommandStatus.FAILED, text,
                                          known, now_s)
        self._log(now_s, EventSource.LINK, LogLevel.WARNING, f"{name}.FAIL", f"{name} {text}")

    def on_param(self, ev: ParamAcked | ParamValueReceived, now_s: float) -> None:
        name = self._requests.pop(ev.request_id, ev.name)
        if isinstance(ev, ParamValueReceived):
            status, text = CommandStatus.ACCEPTED, f"= {ev.value:g}"
        elif ev.accepted:
            status, text = CommandStatus.ACCEPTED, "accepted"
        else:
            status, text = CommandStatus.REFUSED, "refused: " + reason_text(ev.reason, ev.text)
        self.last_command = CommandResult(ev.request_id, name, status, text, True, now_s)
        self._log(now_s, EventSource.LINK, LogLevel.INFO, "PARAM", f"{name} {text}")

    def on_upload_progress(self, ev: UploadProgress) -> None:
        self.upload = UploadView(UploadPhase.UPLOADING, ev.plan_id, self._upload_name,
                                 ev.chunks_acked, ev.chunk_count)

    def on_upload_succeeded(self, ev: UploadSucceeded, now_s: float) -> None:
        self.uploaded_plan_id = ev.plan_id
        self.plan = self._sent_plan
        self.upload = UploadView(UploadPhase.ACCEPTED, ev.plan_id, self._upload_name,
                                 self.upload.chunk_count, self.upload.chunk_count, ev.text)
        self._log(now_s, EventSource.LINK, LogLevel.INFO, "UPLOAD.OK",
                  f"rover accepted plan 0x{ev.plan_id:08X}" + (
                      f": {ev.text}" if ev.text else ""))

    def on_upload_failed(self, ev: UploadFailed, now_s: float) -> None:
        refused = not ev.reason.is_local and ev.reason is not Reason.UNSUPPORTED
        phase = UploadPhase.REFUSED if refused else UploadPhase.FAILED
        text = reason_text(ev.reason, ev.text)
        if not ev.outcome_known:
            text += " - outcome unknown: check the plan id in telemetry"
        self.upload = UploadView(phase, ev.plan_id, self._upload_name,
                                 self.upload.chunks_acked, self.upload.chunk_count, text,
                                 ev.outcome_known)
        word = "refused" if refused else "failed"
        self._log(now_s, EventSource.LINK, LogLevel.ERROR, "UPLOAD.FAIL",
                  f"upload of plan 0x{ev.plan_id:08X} {word}: {text}")

    def rover_rebooted(self) -> None:
        """An upload in flight died with the rover's restart."""
        if self.upload.phase is UploadPhase.UPLOADING:
            self.upload = UploadView(UploadPhase.FAILED, self.upload.plan_id,
                                     self._upload_name, reason="ROVER_REBOOTED")
