"""What the host-link endpoints report and how they are tuned: events, configs, statistics.

The endpoints (``hostlink_rover.RoverEndpoint``, ``hostlink_host.HostEndpoint``, both
re-exported by ``hostlink_session``) are sans-I/O in the h11 style: bytes and the caller's
``now_s`` go in, frozen events and frames come out. This module holds the vocabulary both
sides share, plus the ``Outbox`` that assigns frame counters and tags at the moment frames
are handed to the radio (so priority frames can jump the queue without breaking the
receiver's strictly increasing counter check).
"""

from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Literal, TypeAlias

from rover_tui.errors import LinkProtocolError
from rover_tui.link.framing import BadFrame
from rover_tui.link.hostlink import (
    HostHeartbeat,
    LinkDecoder,
    LinkFrame,
    LogEvent,
    Message,
    RangeBatch,
    Reason,
    RoverHeartbeat,
    Telemetry,
    build_frame,
    encode_parts,
)
from rover_tui.link.hostlink_auth import Direction, TagKey
from rover_tui.link.hostlink_wire import SEQ_MAX
from rover_tui.nav.types import OperatorCommand

__all__ = [
    "AuthRejected",
    "CommandAcked",
    "CommandFailed",
    "CommandReceived",
    "EventReceived",
    "HeartbeatReceived",
    "HostEvent",
    "HostHeartbeatReceived",
    "HostLinkConfig",
    "HostLinkStats",
    "LinkLost",
    "LinkNotReady",
    "LinkRestored",
    "ParamAcked",
    "ParamGetRequested",
    "ParamSetRequested",
    "ParamValueReceived",
    "PeerUnsupported",
    "PlanReceived",
    "PlanTransferExpired",
    "RangesReceived",
    "RequestKind",
    "RoverEvent",
    "RoverLinkConfig",
    "RoverLinkStats",
    "RoverRebooted",
    "TelemetryReceived",
    "UploadFailed",
    "UploadProgress",
    "UploadSucceeded",
]


class LinkNotReady(LinkProtocolError):
    """The host asked to send a request before it heard a rover heartbeat (it cannot tag
    frames for a rover boot it does not know). Check ``HostEndpoint.ready`` first."""


RequestKind = Literal["command", "set_param", "get_param"]
AuthRejectReason = Literal["bad_tag", "replay", "unknown_boot", "stale_boot", "wrong_rover"]

# --- Events both sides report ----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AuthRejected:
    """A frame with a valid CRC was refused: tag wrong (other key, tampered, other boot),
    counter not above the high-water mark (replay, rollback), or unknown rover boot."""

    reason: AuthRejectReason
    seq: int
    msg_type: int
    now_s: float


@dataclass(frozen=True, slots=True)
class LinkLost:
    """No authenticated frame from the peer for ``link_timeout_s``."""

    now_s: float
    last_heard_s: float | None


@dataclass(frozen=True, slots=True)
class LinkRestored:
    now_s: float


@dataclass(frozen=True, slots=True)
class PeerUnsupported:
    """The peer answered ``Unsupported`` to our frame ``seq`` (a type or value it lacks)."""

    msg_type: int
    version: int
    seq: int
    now_s: float


# --- Rover-side events ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class HostHeartbeatReceived:
    heartbeat: HostHeartbeat
    now_s: float


@dataclass(frozen=True, slots=True)
class CommandReceived:
    """An authenticated, fresh, first-seen command: execute it, then ``ack_command``."""

    request_id: int
    command: OperatorCommand
    plan_id: int  # for START: the plan the operator expects (already checked to match)
    now_s: float


@dataclass(frozen=True, slots=True)
class ParamSetRequested:
    """Apply it, then ``ack_command(request_id, accepted, reason)``."""

    request_id: int
    name: str
    value: float
    now_s: float


@dataclass(frozen=True, slots=True)
class ParamGetRequested:
    """Answer with ``reply_param`` or refuse with ``ack_command(..., accepted=False)``."""

    request_id: int
    name: str
    now_s: float


@dataclass(frozen=True, slots=True)
class PlanReceived:
    """A complete plan whose CRC-32 equals ``plan_id``. Validate it, then call
    ``accept_plan`` (it becomes the active plan) or ``reject_plan`` (the old one stays)."""

    transfer_id: int
    plan_id: int
    data: bytes = field(repr=False)
    now_s: float


@dataclass(frozen=True, slots=True)
class PlanTransferExpired:
    """An unfinished transfer saw no chunk for ``stale_transfer_s`` and was dropped."""

    transfer_id: int
    plan_id: int
    now_s: float


RoverEvent: TypeAlias = (
    HostHeartbeatReceived | CommandReceived | ParamSetRequested | ParamGetRequested
    | PlanReceived | PlanTransferExpired | AuthRejected | LinkLost | LinkRestored
    | PeerUnsupported
)

# --- Host-side events -------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class HeartbeatReceived:
    heartbeat: RoverHeartbeat
    now_s: float


@dataclass(frozen=True, slots=True)
class RoverRebooted:
    """The rover announced a new boot id: its plan and pending work are gone; every pending
    request and upload has failed with ``ROVER_REBOOTED``."""

    old_boot_id: int
    new_boot_id: int
    now_s: float


@dataclass(frozen=True, slots=True)
class TelemetryReceived:
    telemetry: Telemetry
    now_s: float


@dataclass(frozen=True, slots=True)
class RangesReceived:
    batch: RangeBatch
    now_s: float


@dataclass(frozen=True, slots=True)
class EventReceived:
    log: LogEvent
    now_s: float


@dataclass(frozen=True, slots=True)
class CommandAcked:
    """The rover answered a command: ``accepted`` or refused with ``reason``/``text``.
    ``rtt_s`` is None when the answer followed a retry (Karn: ambiguous)."""

    request_id: int
    command: OperatorCommand
    accepted: bool
    reason: Reason
    text: str
    rtt_s: float | None
    now_s: float


@dataclass(frozen=True, slots=True)
class ParamAcked:
    """The rover answered ``set_param`` (or refused a ``get_param``: ``value`` None)."""

    request_id: int
    name: str
    value: float | None
    accepted: bool
    reason: Reason
    text: str
    now_s: float


@dataclass(frozen=True, slots=True)
class ParamValueReceived:
    """A parameter's value: the answer to ``get_param`` or unsolicited (request_id 0)."""

    request_id: int
    name: str
    value: float
    now_s: float


@dataclass(frozen=True, slots=True)
class CommandFailed:
    """No answer: ``TIMEOUT`` or ``ROVER_REBOOTED`` (the rover may or may not have acted),
    ``UNSUPPORTED`` or ``COUNTER_EXHAUSTED`` (it did not act)."""

    request_id: int
    kind: RequestKind
    command: OperatorCommand | None
    reason: Reason
    now_s: float

    @property
    def outcome_known(self) -> bool:
        """True when the rover certainly did not act on the request."""
        return self.reason not in (Reason.TIMEOUT, Reason.ROVER_REBOOTED)


@dataclass(frozen=True, slots=True)
class UploadProgress:
    transfer_id: int
    plan_id: int
    chunks_acked: int
    chunk_count: int
    now_s: float


@dataclass(frozen=True, slots=True)
class UploadSucceeded:
    """The rover verified and accepted the plan: it is now the rover's active plan."""

    transfer_id: int
    plan_id: int
    text: str
    now_s: float


@dataclass(frozen=True, slots=True)
class UploadFailed:
    """The upload failed. ``outcome_known`` is False only when the host gave up waiting for
    the verdict after committing: then check the plan id in telemetry. Otherwise the
    rover's previous plan is still active."""

    transfer_id: int
    plan_id: int
    reason: Reason
    text: str
    outcome_known: bool
    now_s: float


HostEvent: TypeAlias = (
    HeartbeatReceived | RoverRebooted | TelemetryReceived | RangesReceived | EventReceived
    | CommandAcked | ParamAcked | ParamValueReceived | CommandFailed | UploadProgress
    | UploadSucceeded | UploadFailed | AuthRejected | LinkLost | LinkRestored
    | PeerUnsupported
)

# --- Configuration -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RoverLinkConfig:
    """Rover endpoint timers and limits (defaults in docs/link-protocol.md §8)."""

    heartbeat_interval_s: float = 1.0
    """``poll`` sends a heartbeat this often (also the host's freshness reference)."""
    link_timeout_s: float = 3.0
    """No authenticated host frame for this long: ``LinkLost``, HOST_LINK_OK cleared."""
    stale_transfer_s: float = 30.0
    """An unfinished upload with no activity for this long is dropped."""
    max_plan_bytes: int = 16384
    """Larger plans are refused with TOO_LARGE at UploadBegin."""
    max_request_age_s: float = 10.0
    """Requests whose rover-time reference is older are refused STALE_REQUEST
    (ESTOP, ABORT, PAUSE and GetParam are exempt: executing them late is safe)."""
    response_cache: int = 64
    """How many answered requests are remembered to re-answer retries."""


@dataclass(frozen=True, slots=True)
class HostLinkConfig:
    """Host endpoint timers and limits (defaults in docs/link-protocol.md §8)."""

    heartbeat_interval_s: float = 1.0
    link_timeout_s: float = 3.0
    retry_interval_s: float = 0.5
    """Commands, parameters, UploadBegin: resend after this long without an answer."""
    request_timeout_s: float = 5.0
    """... and give up (``CommandFailed(TIMEOUT)``) after this long."""
    chunk_retry_s: float = 1.0
    chunk_max_attempts: int = 6
    window: int = 4
    """Upload chunks in flight (selective repeat)."""
    commit_retry_s: float = 1.0
    verdict_timeout_s: float = 15.0
    """After UploadCommit: how long to wait for the rover's verdict."""
    fragment_timeout_s: float = 5.0


# --- Statistics -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class HostLinkStats:
    """What the TUI shows about the link; a snapshot from ``HostEndpoint.stats(now_s)``."""

    frames_received: int  # authenticated rover frames
    frames_lost: int  # from gaps in the rover's frame counter
    frames_sent: int
    duplicates: int
    crc_errors: int
    bad_frames: int  # other decoder rejects (length, type, payload, truncated)
    auth_failures: int
    retries: int  # frames re-sent for requests, chunks and commits
    rtt_last_s: float | None
    rtt_smoothed_s: float | None
    last_heartbeat_s: float | None
    heartbeat_age_s: float | None
    rover_auth_failures: int  # what the rover reports refusing from us (or strangers)

    @property
    def loss_ratio(self) -> float:
        total = self.frames_received + self.frames_lost
        return self.frames_lost / total if total else 0.0


@dataclass(frozen=True, slots=True)
class RoverLinkStats:
    """A snapshot from ``RoverEndpoint.stats(now_s)``."""

    frames_received: int
    frames_sent: int
    duplicates: int
    crc_errors: int
    bad_frames: int
    auth_failures: int
    stale_requests: int
    duplicate_requests: int
    last_host_frame_s: float | None
    host_frame_age_s: float | None


# --- Shared machinery ---------------------------------------------------------------------


@dataclass(slots=True)
class _Queued:
    kind: type
    parts: list[tuple[int, bytes]]  # (type, payload) per frame, already validated
    owner: int | None
    priority: bool = False


@dataclass(slots=True)
class Outbox:
    """Messages waiting for the radio. Messages are encoded (and so validated: a bad value
    raises ``LinkProtocolError`` at ``put``, in the caller's code) and fragmented when
    queued; counters and tags are assigned in ``drain``, in the order the frames leave, so
    ``put(priority=True)`` cannot make the receiver see a counter go backwards."""

    tag_key: TagKey
    direction: Direction
    next_seq: int | None = 1  # None: unknown yet (host before the first heartbeat)
    frames_sent: int = 0
    exhausted: bool = False
    _queue: deque[_Queued] = field(default_factory=deque)
    _message_id: int = 0
    seq_owner: OrderedDict[int, int] = field(default_factory=OrderedDict)

    def reserve(self) -> int:
        """Take one counter value for a request id (never used as a frame seq)."""
        if self.next_seq is None:
            raise LinkNotReady("no rover heartbeat yet: the frame counter is unknown")
        if self.next_seq > SEQ_MAX:
            self.exhausted = True
            raise LinkNotReady("frame counter exhausted for this rover boot")
        value = self.next_seq
        self.next_seq += 1
        return value

    def put(self, msg: Message, *, owner: int | None = None, priority: bool = False,
            coalesce: bool = False) -> None:
        """Queue ``msg``; ``coalesce`` replaces a queued message of the same type (the
        newest telemetry or heartbeat is the only one worth sending)."""
        self._message_id = (self._message_id + 1) & 0xFFFF
        parts = encode_parts(msg, self._message_id)  # encoded (and checked) once
        item = _Queued(type(msg), [(int(t), p) for t, p in parts], owner, priority)
        if coalesce:
            for i, q in enumerate(self._queue):
                if q.kind is item.kind:
                    self._queue[i] = item
                    return
        if priority:  # ahead of ordinary frames, behind earlier priority frames
            ahead = next((i for i, q in enumerate(self._queue) if not q.priority),
                         len(self._queue))
            self._queue.insert(ahead, item)
        else:
            self._queue.append(item)

    def discard(self, owner: int) -> None:
        self._queue = deque(q for q in self._queue if q.owner != owner)

    def clear(self) -> None:
        self._queue.clear()

    def __len__(self) -> int:
        return len(self._queue)

    def drain(self, boot_id: int | None) -> list[bytes]:
        if boot_id is None or self.next_seq is None or not self._queue:
            return []
        signer = self.tag_key.signer(self.direction, boot_id)
        frames: list[bytes] = []
        while self._queue:
            item = self._queue.popleft()
            if self.next_seq + len(item.parts) - 1 > SEQ_MAX:
                self.exhausted = True
                self._queue.clear()
                break
            for msg_type, payload in item.parts:
                seq = self.next_seq
                self.next_seq += 1
                frames.append(build_frame(msg_type, seq, payload, signer))
                if item.owner is not None:
                    self.seq_owner[seq] = item.owner
                    while len(self.seq_owner) > 256:
                        self.seq_owner.popitem(last=False)
        self.frames_sent += len(frames)
        return frames


@dataclass(slots=True)
class Inbound:
    """The decoder plus the two ways bytes arrive: a transparent-mode stream, or one API
    packet holding exactly one frame (then a partial frame must not wait for the next)."""

    decoder: LinkDecoder = field(default_factory=LinkDecoder)

    def stream(self, data: bytes) -> list[LinkFrame | BadFrame]:
        return self.decoder.feed(data)

    def packet(self, data: bytes) -> list[LinkFrame | BadFrame]:
        out: list[LinkFrame | BadFrame] = list(self.decoder.feed(data))
        out.extend(self.decoder.flush())
        return out

    @property
    def crc_errors(self) -> int:
        return self.decoder.stats.rejected["bad_checksum"]

    @property
    def bad_frames(self) -> int:
        return sum(self.decoder.stats.rejected.values()) - self.crc_errors
