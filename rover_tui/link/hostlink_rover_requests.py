"""The rover's request bookkeeping: admission and the response cache, and the plan receiver.

``RequestAdmission`` decides whether an authenticated request (Command, SetParam, GetParam,
UploadBegin) may reach the application: at most once per request id, retries re-answered
from a bounded cache, ids above the frame counter or reused for a different request
refused, and state-changing requests refused as STALE_REQUEST when their rover-time
reference is too old (docs/link-protocol.md §6.4, §7). ``PlanReceiver`` is the rover end of
the transactional upload (§4.6): it admits an ``UploadBegin`` through the cache, collects
and checks chunks, verifies the plan's CRC-32 on commit and repeats its verdict.

Both are collaborators of ``hostlink_rover.RoverEndpoint`` and share its ``Outbox``; the
boundary is there because this is the endpoint's reliability layer (what was asked, what
was answered, what is half-received), while the endpoint itself owns authentication,
routing and the rover's status. Neither is public API: import ``RoverEndpoint`` from
``hostlink_session``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from rover_tui.errors import LinkProtocolError
from rover_tui.link.hostlink import (
    MAX_CHUNK_BYTES,
    MAX_REASON_TEXT_BYTES,
    Command,
    CommandAck,
    GetParam,
    Message,
    MsgType,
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
    Outbox,
    PlanReceived,
    PlanTransferExpired,
    RequestKind,
    RoverEvent,
    RoverLinkConfig,
)
from rover_tui.nav.types import RunState

__all__ = [
    "Pending",
    "PlanReceiver",
    "Refusal",
    "RequestAdmission",
    "Transfer",
    "ack",
    "ack_refusal",
    "clip_utf8",
]

_BUSY_STATES = frozenset({RunState.RUNNING, RunState.PAUSED})
_RefusalBuilder = Callable[[Reason, str], Message]


def clip_utf8(text: str, max_bytes: int) -> str:
    """``text`` cut to at most ``max_bytes`` UTF-8 bytes on a character boundary."""
    data = text.encode("utf-8", errors="replace")
    if len(data) <= max_bytes:
        return text
    return data[: max(0, max_bytes - 3)].decode("utf-8", errors="ignore") + "..."


@dataclass(frozen=True, slots=True)
class Pending:
    """A request the application has been shown and not yet answered."""

    kind: RequestKind
    asked: Message  # the request with its time reference zeroed: what a retry repeats


def _asked(msg: Command | SetParam | GetParam | UploadBegin) -> Message:
    """A request's identity: everything but the time reference, which a retry refreshes."""
    return replace(msg, rover_time_ref_ms=0)


@dataclass(frozen=True, slots=True)
class Refusal:
    """How to say no to one kind of request (CommandAck or UploadResult)."""

    build: _RefusalBuilder

    def make(self, reason: Reason, text: str) -> Message:
        return self.build(reason, text)


def ack(request: Message, accepted: bool, reason: Reason, text: str) -> CommandAck:
    """The CommandAck answering ``request`` (a Command, SetParam or GetParam)."""
    if isinstance(request, Command):
        return CommandAck(request.request_id, MsgType.COMMAND, request.command, accepted,
                          reason, text)
    assert isinstance(request, (SetParam, GetParam))
    return CommandAck(request.request_id, request.TYPE, None, accepted, reason, text)


def ack_refusal(request: Command | SetParam | GetParam) -> Refusal:
    return Refusal(lambda r, t: ack(request, False, r, t))


class RequestAdmission:
    """Which requests reach the application, and the answers retries are given again.

    ``rover_time_ms`` is the endpoint's clock on the wire (u32 ms since its ``start_s``),
    the reference freshness is judged against."""

    def __init__(self, out: Outbox, config: RoverLinkConfig,
                 rover_time_ms: Callable[[float], int]) -> None:
        self._out = out
        self._config = config
        self._rover_time_ms = rover_time_ms
        # request id -> (what was asked, the answer); a retry must ask the same thing
        self.responses: OrderedDict[int, tuple[Message, Message]] = OrderedDict()
        self.awaiting: dict[int, Pending] = {}
        self._floor = 0  # highest request id evicted from the response cache
        self.stale_requests = 0
        self.duplicate_requests = 0

    def answer(self, request_id: int, asked: Message, response: Message) -> None:
        self.responses[request_id] = (asked, response)
        while len(self.responses) > self._config.response_cache:
            old_id, _ = self.responses.popitem(last=False)
            self._floor = max(self._floor, old_id)
        self._out.put(response)

    def fresh_age_ms(self, ref_ms: int, now_s: float) -> int | None:
        """Age of a rover-time reference in ms, or None if it is in the future."""
        age = (self._rover_time_ms(now_s) - ref_ms) & 0xFFFF_FFFF
        return None if age >= 0x8000_0000 else age

    def is_fresh(self, ref_ms: int, now_s: float) -> bool:
        age = self.fresh_age_ms(ref_ms, now_s)
        return age is not None and age <= self._config.max_request_age_s * 1000.0

    def admit(self, msg: Command | SetParam | GetParam | UploadBegin, frame_seq: int,
              now_s: float, must_be_fresh: bool, refusal: Refusal) -> Message | None:
        """The request's identity if it is new and may reach the application. Otherwise
        answers a retry from the cache, or refuses without caching (a later, fresher retry
        may succeed), and returns None."""
        rid = msg.transfer_id if isinstance(msg, UploadBegin) else msg.request_id
        asked = _asked(msg)
        cached = self.responses.get(rid)
        pending = self.awaiting.get(rid)
        if (cached is not None and cached[0] != asked) or (
                pending is not None and pending.asked != asked):
            # Not a retry: another request under a used id (a restarted host whose id
            # range met its predecessor's). Never answer it with someone else's answer.
            self._out.put(refusal.make(Reason.BAD_REQUEST, "request id already used"))
            return None
        if cached is not None:
            self.duplicate_requests += 1
            self._out.put(cached[1])
            return None
        if pending is not None:
            self.duplicate_requests += 1  # the application is still deciding
            return None
        if rid == 0 or rid > frame_seq:
            self._out.put(refusal.make(Reason.BAD_REQUEST, "request id above frame counter"))
            return None
        if rid <= self._floor:
            self.stale_requests += 1
            self._out.put(refusal.make(Reason.STALE_REQUEST, "request too old to deduplicate"))
            return None
        if must_be_fresh and not self.is_fresh(msg.rover_time_ref_ms, now_s):
            self.stale_requests += 1
            age = self.fresh_age_ms(msg.rover_time_ref_ms, now_s)
            self._out.put(refusal.make(
                Reason.STALE_REQUEST,
                "rover time reference in the future" if age is None
                else f"rover time reference {age} ms old"))
            return None
        return asked


@dataclass(slots=True)
class Transfer:
    """The one open plan transfer: its announced shape and the chunks received so far."""

    transfer_id: int
    plan_id: int
    total_bytes: int
    chunk_count: int
    chunk_bytes: int
    last_activity_s: float
    chunks: dict[int, bytes] = field(default_factory=dict)
    awaiting_app: bool = False

    def expected_len(self, index: int) -> int:
        if index < self.chunk_count - 1:
            return self.chunk_bytes
        return self.total_bytes - self.chunk_bytes * (self.chunk_count - 1)


class PlanReceiver:
    """The rover end of the mission upload (§4.6): one transfer open at a time."""

    def __init__(self, out: Outbox, config: RoverLinkConfig,
                 admission: RequestAdmission) -> None:
        self._out = out
        self._config = config
        self._admission = admission
        self.transfer: Transfer | None = None
        self._last_verdict: UploadResult | None = None

    def poll(self, now_s: float, events: list[RoverEvent]) -> None:
        """Drop a transfer the host has stopped feeding (not one the application holds)."""
        t = self.transfer
        if (t is not None and not t.awaiting_app
                and now_s - t.last_activity_s > self._config.stale_transfer_s):
            self.finish(t, False, Reason.STALE_TRANSFER,
                        f"no upload activity for {self._config.stale_transfer_s:g} s")
            events.append(PlanTransferExpired(t.transfer_id, t.plan_id, now_s))

    def deciding(self, plan_id: int) -> Transfer:
        t = self.transfer
        if t is None or not t.awaiting_app or t.plan_id != plan_id:
            raise LinkProtocolError(f"plan {plan_id:08X} is not waiting for a decision")
        return t

    def finish(self, t: Transfer, accepted: bool, reason: Reason, text: str) -> None:
        verdict = UploadResult(t.transfer_id, t.plan_id, accepted, reason,
                               clip_utf8(text, MAX_REASON_TEXT_BYTES))
        self._last_verdict = verdict
        self.transfer = None
        self._out.put(verdict)

    def on_begin(self, msg: UploadBegin, frame_seq: int, now_s: float,
                 state: RunState) -> None:
        """``state`` is the rover's RunState: no new plan while running or paused."""
        tid = msg.transfer_id
        refusal = Refusal(lambda r, t: UploadResult(tid, msg.plan_id, False, r, t))
        asked = self._admission.admit(msg, frame_seq, now_s, True, refusal)
        if asked is None:
            return
        answer = self._admission.answer
        problem = ""
        if msg.total_bytes < 1 or not 1 <= msg.chunk_bytes <= MAX_CHUNK_BYTES:
            problem = f"total {msg.total_bytes} B, chunks of {msg.chunk_bytes} B"
        elif msg.chunk_count != -(-msg.total_bytes // msg.chunk_bytes):
            problem = (f"{msg.chunk_count} chunks cannot hold {msg.total_bytes} B "
                       f"in chunks of {msg.chunk_bytes} B")
        if problem:
            answer(tid, asked, refusal.make(Reason.BAD_REQUEST, problem))
        elif msg.total_bytes > self._config.max_plan_bytes:
            answer(tid, asked, refusal.make(
                Reason.TOO_LARGE, f"{msg.total_bytes} B > {self._config.max_plan_bytes} B"))
        elif state in _BUSY_STATES:
            answer(tid, asked, refusal.make(Reason.BUSY, f"rover is {state.name}"))
        elif self.transfer is not None and self.transfer.awaiting_app:
            answer(tid, asked, refusal.make(Reason.BUSY, "still deciding on the previous plan"))
        else:
            # A new transfer replaces an unfinished one (the host moved on).
            self.transfer = Transfer(tid, msg.plan_id, msg.total_bytes, msg.chunk_count,
                                     msg.chunk_bytes, last_activity_s=now_s)
            answer(tid, asked, UploadAck(tid, UploadStage.BEGIN, 0, 0))

    def _on_unknown_transfer(self, transfer_id: int) -> None:
        """A chunk or commit for a transfer that is not open: repeat its verdict if it
        finished, else refuse so the host stops."""
        if self._last_verdict is not None and self._last_verdict.transfer_id == transfer_id:
            self._out.put(self._last_verdict)
            return
        cached = self._admission.responses.get(transfer_id)
        if cached is not None and isinstance(cached[1], UploadResult):
            self._out.put(cached[1])  # the begin was refused
            return
        self._out.put(UploadResult(transfer_id, 0, False, Reason.OUT_OF_ORDER,
                                   "no open transfer with this id"))

    def on_chunk(self, msg: UploadChunk, now_s: float) -> None:
        t = self.transfer
        if t is None or t.transfer_id != msg.transfer_id:
            self._on_unknown_transfer(msg.transfer_id)
            return
        if not t.awaiting_app:
            if msg.index >= t.chunk_count:
                self.finish(t, False, Reason.BAD_REQUEST,
                            f"chunk {msg.index} of {t.chunk_count}")
                return
            expected = t.expected_len(msg.index)
            if len(msg.data) != expected:
                self.finish(t, False, Reason.BAD_REQUEST,
                            f"chunk {msg.index} has {len(msg.data)} B, expected {expected}")
                return
            t.chunks[msg.index] = msg.data
            t.last_activity_s = now_s
        self._out.put(UploadAck(t.transfer_id, UploadStage.CHUNK, msg.index, len(t.chunks)))

    def on_commit(self, msg: UploadCommit, now_s: float, events: list[RoverEvent]) -> None:
        t = self.transfer
        if t is None or t.transfer_id != msg.transfer_id:
            self._on_unknown_transfer(msg.transfer_id)
            return
        if t.awaiting_app:
            self._out.put(UploadAck(t.transfer_id, UploadStage.COMMIT, 0, len(t.chunks)))
            return
        if not self._admission.is_fresh(msg.rover_time_ref_ms, now_s):
            self._admission.stale_requests += 1
            self.finish(t, False, Reason.STALE_REQUEST, "commit with a stale time reference")
            return
        if len(t.chunks) != t.chunk_count:
            self.finish(t, False, Reason.OUT_OF_ORDER,
                        f"commit with {len(t.chunks)} of {t.chunk_count} chunks")
            return
        data = b"".join(t.chunks[i] for i in range(t.chunk_count))
        if plan_id_of(data) != t.plan_id:
            self.finish(t, False, Reason.CHECKSUM_MISMATCH,
                        f"CRC-32 {plan_id_of(data):08X} != plan id {t.plan_id:08X}")
            return
        t.awaiting_app = True
        self._out.put(UploadAck(t.transfer_id, UploadStage.COMMIT, 0, t.chunk_count))
        events.append(PlanReceived(t.transfer_id, t.plan_id, data, now_s))
