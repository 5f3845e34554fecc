"""The host's outstanding work: requests waiting for answers and the one mission upload.

``HostRequests`` is the reliability layer of ``hostlink_host.HostEndpoint``: it turns
``command``/``set_param``/``get_param`` into retried requests and ``upload`` into the
acknowledged, windowed transfer of docs/link-protocol.md §4.6 (UploadBegin, UploadChunk
with per-chunk retries, UploadCommit until a verdict), matches the rover's answers to
them, and ends each in exactly one event: an answer, or a local failure (TIMEOUT,
SUPERSEDED, ROVER_REBOOTED, UNSUPPORTED, COUNTER_EXHAUSTED). It also keeps the retry count
and the RTT estimate that first-attempt answers sample.

The boundary is there because none of this depends on how frames are authenticated or
which boot the rover is in: it needs only the endpoint's ``Outbox`` (to reserve ids and
queue frames), its config and the rover time reference of the newest heartbeat
(``time_ref_ms``, which the endpoint updates). The endpoint owns the session: receiving,
authentication, boot changes and heartbeats. Not public API: use ``HostEndpoint``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink import (
    MAX_CHUNK_BYTES,
    Command,
    CommandAck,
    GetParam,
    Message,
    MsgType,
    ParamValue,
    Reason,
    SetParam,
    UploadAck,
    UploadBegin,
    UploadChunk,
    UploadCommit,
    UploadResult,
    UploadStage,
    plan_id_of,
)
from rover_tui.link.hostlink_events import (
    CommandAcked,
    CommandFailed,
    HostEvent,
    HostLinkConfig,
    Outbox,
    ParamAcked,
    ParamValueReceived,
    RequestKind,
    UploadFailed,
    UploadProgress,
    UploadSucceeded,
)
from rover_tui.nav.types import OperatorCommand

__all__ = ["HostRequests"]

# Stop commands jump the outgoing queue (ahead of upload chunks).
_PRIORITY = frozenset({OperatorCommand.ESTOP, OperatorCommand.ABORT, OperatorCommand.PAUSE})
_MAX_CHUNKS = 0xFFFF
_KIND_TYPE: dict[RequestKind, MsgType] = {
    "command": MsgType.COMMAND, "set_param": MsgType.SET_PARAM, "get_param": MsgType.GET_PARAM,
}


@dataclass(slots=True)
class _Request:
    request_id: int
    kind: RequestKind
    command: OperatorCommand | None
    plan_id: int
    name: str
    value: float | None
    first_sent_s: float
    last_sent_s: float
    attempts: int = 1
    sent_ref_ms: int = -1
    """The rover-time reference the newest copy carried."""
    refusal: CommandAck | None = None
    """A STALE_REQUEST refusal held back while a fresher copy may still succeed."""


@dataclass(slots=True)
class _ChunkTry:
    first_sent_s: float
    last_sent_s: float
    attempts: int = 1


@dataclass(slots=True)
class _Upload:
    transfer_id: int
    plan_id: int
    chunks: list[bytes]
    chunk_bytes: int
    total_bytes: int
    phase: Literal["begin", "chunks", "commit"]
    phase_started_s: float
    last_sent_s: float
    attempts: int = 1
    acked: set[int] = field(default_factory=set)
    in_flight: dict[int, _ChunkTry] = field(default_factory=dict)
    next_index: int = 0


class HostRequests:
    """Requests in flight and the upload in progress, for one ``HostEndpoint``."""

    def __init__(self, out: Outbox, config: HostLinkConfig) -> None:
        self._out = out
        self._config = config
        self.requests: dict[int, _Request] = {}
        self.upload: _Upload | None = None
        self.time_ref_ms = 0
        """The rover uptime of the newest verified rover heartbeat (freshness, §6.4)."""
        self.retries = 0
        self.rtt_last_s: float | None = None
        self.rtt_smoothed_s: float | None = None

    # --- Starting work -------------------------------------------------------------------

    def new_request(self, kind: RequestKind, cmd: OperatorCommand | None, plan_id: int,
                    name: str, value: float | None, now_s: float) -> int:
        rid = self._out.reserve()
        req = _Request(rid, kind, cmd, plan_id, name, value, now_s, now_s)
        self._send_request(req)  # validates the fields before the request is registered
        self.requests[rid] = req
        return rid

    def start_upload(self, plan_bytes: bytes, now_s: float, chunk_bytes: int,
                     events: list[HostEvent]) -> int:
        """A superseded upload's ``UploadFailed`` goes to ``events``."""
        if not plan_bytes:
            raise LinkProtocolError("an empty plan cannot be uploaded")
        if not 1 <= chunk_bytes <= MAX_CHUNK_BYTES:
            raise LinkProtocolError(f"chunk_bytes {chunk_bytes} outside 1..{MAX_CHUNK_BYTES}")
        chunks = [bytes(plan_bytes[i : i + chunk_bytes])
                  for i in range(0, len(plan_bytes), chunk_bytes)]
        if len(chunks) > _MAX_CHUNKS:
            raise LinkProtocolError(f"{len(plan_bytes)} B needs more than {_MAX_CHUNKS} chunks")
        tid = self._out.reserve()
        if self.upload is not None:
            self.fail_upload(Reason.SUPERSEDED, "a newer upload replaced this one", now_s,
                             events)
        self.upload = _Upload(tid, plan_id_of(plan_bytes), chunks, chunk_bytes,
                              len(plan_bytes), "begin", now_s, now_s)
        self._send_begin(self.upload)
        return tid

    # --- Timers --------------------------------------------------------------------------

    def poll(self, now_s: float, events: list[HostEvent]) -> None:
        """Request retries and timeouts, then the upload's."""
        cfg = self._config
        for req in list(self.requests.values()):
            if now_s - req.first_sent_s >= cfg.request_timeout_s:
                if req.refusal is not None:  # the rover's own word beats a timeout
                    self._finish_request(req, req.refusal, now_s, events)
                else:
                    self._fail_request(req, Reason.TIMEOUT, now_s, events)
            elif now_s - req.last_sent_s >= cfg.retry_interval_s:
                req.attempts += 1
                req.last_sent_s = now_s
                self.retries += 1
                self._send_request(req)
        self._poll_upload(now_s, events)

    def _poll_upload(self, now_s: float, events: list[HostEvent]) -> None:
        u = self.upload
        if u is None:
            return
        cfg = self._config
        if u.phase == "begin":
            if now_s - u.phase_started_s >= cfg.request_timeout_s:
                self.fail_upload(Reason.TIMEOUT, "no answer to UploadBegin", now_s, events)
            elif now_s - u.last_sent_s >= cfg.retry_interval_s:
                u.last_sent_s = now_s
                u.attempts += 1
                self.retries += 1
                self._send_begin(u)
        elif u.phase == "chunks":
            for index, tr in sorted(u.in_flight.items()):
                if now_s - tr.last_sent_s < cfg.chunk_retry_s:
                    continue
                if tr.attempts >= cfg.chunk_max_attempts:
                    self.fail_upload(Reason.TIMEOUT, f"chunk {index} not acknowledged", now_s,
                                     events)
                    return
                tr.attempts += 1
                tr.last_sent_s = now_s
                self.retries += 1
                self._send_chunk(u, index)
            self._fill_window(u, now_s)
        else:
            if now_s - u.phase_started_s >= cfg.verdict_timeout_s:
                self.fail_upload(Reason.TIMEOUT, "no verdict after commit", now_s, events)
            elif now_s - u.last_sent_s >= cfg.commit_retry_s:
                u.last_sent_s = now_s
                self.retries += 1
                self._send_commit(u)

    # --- Sending -------------------------------------------------------------------------

    def _request_message(self, req: _Request) -> Message:
        ref = self.time_ref_ms
        if req.kind == "command":
            assert req.command is not None
            return Command(req.request_id, ref, req.command, req.plan_id)
        if req.kind == "set_param":
            assert req.value is not None
            return SetParam(req.request_id, ref, req.name, req.value)
        return GetParam(req.request_id, ref, req.name)

    def _send_request(self, req: _Request) -> None:
        self._out.discard(req.request_id)  # an unsent older copy is worthless now
        req.sent_ref_ms = self.time_ref_ms
        self._out.put(self._request_message(req), owner=req.request_id,
                      priority=req.command in _PRIORITY)

    def _send_begin(self, u: _Upload) -> None:
        self._out.put(UploadBegin(u.transfer_id, self.time_ref_ms, u.plan_id,
                                  u.total_bytes, len(u.chunks), u.chunk_bytes),
                      owner=u.transfer_id)

    def _send_commit(self, u: _Upload) -> None:
        self._out.put(UploadCommit(u.transfer_id, self.time_ref_ms), owner=u.transfer_id)

    def _send_chunk(self, u: _Upload, index: int) -> None:
        self._out.put(UploadChunk(u.transfer_id, index, u.chunks[index]), owner=u.transfer_id)

    def _fill_window(self, u: _Upload, now_s: float) -> None:
        while len(u.in_flight) < self._config.window and u.next_index < len(u.chunks):
            i = u.next_index
            u.next_index += 1
            if i in u.acked:
                continue
            u.in_flight[i] = _ChunkTry(now_s, now_s)
            self._send_chunk(u, i)

    def _rtt_sample(self, rtt_s: float) -> None:
        self.rtt_last_s = rtt_s
        s = self.rtt_smoothed_s
        self.rtt_smoothed_s = rtt_s if s is None else 0.875 * s + 0.125 * rtt_s  # RFC 6298

    # --- Failures ------------------------------------------------------------------------

    def _fail_request(self, req: _Request, reason: Reason, now_s: float,
                      events: list[HostEvent]) -> None:
        del self.requests[req.request_id]
        self._out.discard(req.request_id)
        events.append(CommandFailed(req.request_id, req.kind, req.command, reason, now_s))

    def fail_upload(self, reason: Reason, text: str, now_s: float,
                    events: list[HostEvent]) -> None:
        u = self.upload
        if u is None:
            return
        self.upload = None
        self._out.discard(u.transfer_id)
        # The rover can only have accepted a plan it was asked to commit.
        events.append(UploadFailed(u.transfer_id, u.plan_id, reason, text,
                                   outcome_known=u.phase != "commit", now_s=now_s))

    def fail_all(self, reason: Reason, now_s: float, events: list[HostEvent]) -> None:
        for req in list(self.requests.values()):
            self._fail_request(req, reason, now_s, events)
        self.fail_upload(reason, reason.name.lower(), now_s, events)

    def on_unsupported(self, seq: int, now_s: float, events: list[HostEvent]) -> None:
        """The rover did not understand our frame ``seq``: fail whatever sent it."""
        owner = self._out.seq_owner.get(seq)
        if owner is not None and owner in self.requests:
            self._fail_request(self.requests[owner], Reason.UNSUPPORTED, now_s, events)
        elif owner is not None and self.upload and self.upload.transfer_id == owner:
            self.fail_upload(Reason.UNSUPPORTED, "the rover does not support uploads",
                             now_s, events)

    # --- Answers -------------------------------------------------------------------------

    def on_ack(self, ack: CommandAck, now_s: float, events: list[HostEvent]) -> None:
        req = self.requests.get(ack.request_id)
        if req is None or ack.request_type is not _KIND_TYPE[req.kind] or (
                ack.command is not req.command):
            return  # an answer we already have, or to another request under this id
        if (not ack.accepted and ack.reason is Reason.STALE_REQUEST
                and now_s - req.first_sent_s < self._config.request_timeout_s):
            # The rover does not cache this refusal: it answers one copy, and a later copy
            # with a fresher time reference may yet be accepted (and its ack may be on its
            # way). So it is final only when the request's time is up; resend at once when
            # a newer heartbeat has freshened the reference since the last copy.
            req.refusal = ack
            if self.time_ref_ms != req.sent_ref_ms:
                req.attempts += 1
                req.last_sent_s = now_s
                self.retries += 1
                self._send_request(req)
            return
        self._finish_request(req, ack, now_s, events)

    def _finish_request(self, req: _Request, ack: CommandAck, now_s: float,
                        events: list[HostEvent]) -> None:
        del self.requests[req.request_id]
        self._out.discard(req.request_id)
        rtt = now_s - req.first_sent_s if req.attempts == 1 else None
        if rtt is not None:
            self._rtt_sample(rtt)
        if req.kind == "command":
            assert req.command is not None
            events.append(CommandAcked(req.request_id, req.command, ack.accepted, ack.reason,
                                       ack.text, rtt, now_s))
        else:
            events.append(ParamAcked(req.request_id, req.name, req.value, ack.accepted,
                                     ack.reason, ack.text, now_s))

    def on_param_value(self, pv: ParamValue, now_s: float, events: list[HostEvent]) -> None:
        if pv.request_id:
            req = self.requests.get(pv.request_id)
            if req is None or req.kind != "get_param":
                return
            del self.requests[pv.request_id]
            self._out.discard(pv.request_id)
            if req.attempts == 1:
                self._rtt_sample(now_s - req.first_sent_s)
        events.append(ParamValueReceived(pv.request_id, pv.name, pv.value, now_s))

    def on_upload_ack(self, ack: UploadAck, now_s: float, events: list[HostEvent]) -> None:
        u = self.upload
        if u is None or ack.transfer_id != u.transfer_id:
            return
        if ack.stage is UploadStage.BEGIN and u.phase == "begin":
            if u.attempts == 1:
                self._rtt_sample(now_s - u.phase_started_s)
            u.phase = "chunks"
            u.phase_started_s = now_s
            self._fill_window(u, now_s)
        elif ack.stage is UploadStage.CHUNK and u.phase == "chunks":
            if ack.index >= len(u.chunks) or ack.index in u.acked:
                return
            u.acked.add(ack.index)
            tr = u.in_flight.pop(ack.index, None)
            if tr is not None and tr.attempts == 1:
                self._rtt_sample(now_s - tr.first_sent_s)
            events.append(UploadProgress(u.transfer_id, u.plan_id, len(u.acked), len(u.chunks),
                                         now_s))
            if len(u.acked) == len(u.chunks):
                u.phase = "commit"
                u.phase_started_s = u.last_sent_s = now_s
                self._send_commit(u)
            else:
                self._fill_window(u, now_s)
        # UploadAck(COMMIT): the rover verified the bytes and the application is deciding;
        # keep asking (commit retries) until the verdict arrives.

    def on_upload_result(self, res: UploadResult, now_s: float,
                         events: list[HostEvent]) -> int | None:
        """The plan id the rover now runs when it accepted our upload, else None."""
        u = self.upload
        if u is None or res.transfer_id != u.transfer_id:
            return None
        self.upload = None
        self._out.discard(u.transfer_id)
        if res.accepted and res.plan_id == u.plan_id:
            events.append(UploadSucceeded(u.transfer_id, u.plan_id, res.text, now_s))
            return u.plan_id
        reason = res.reason if not res.accepted else Reason.UNKNOWN
        events.append(UploadFailed(u.transfer_id, u.plan_id, reason, res.text,
                                   outcome_known=True, now_s=now_s))
        return None
