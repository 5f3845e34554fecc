"""The rover's P410 conversation, sans-I/O: bring-up, then round-robin ranging.

This module owns what the runner says to its RCM and what it makes of the answers
(protocols §1), with time passed in; the bytes go through ``link.rcm``'s codec.

Bring-up (every time the port opens, and when the radio announces READY_INFO):
GET_CONFIG; the node id must be the site's rover radio id (``check_node_id``); when the
PII or the antenna mode differ from the config, SET_CONFIG (RAM only, persist 0) and read
the configuration back. Each request waits ``reply_timeout_s`` and is retried
``retries`` times; then the radio is FAILED (a ``DeviceEvent``) and bring-up starts again
after ``retry_s``, so a dead or wrong radio never hangs the runner.

Ranging: one conversation at a time, anchors in site order, round robin. Each RANGE_INFO
whose msg id is the pending request's is a measurement; INFOs with another id
(promiscuous, or late answers to a request given up) are ignored. When the next request
goes out is the ``schedule``:

* ``"reply"``: at once, from the ``feed`` that read the INFO (the radio's full rate, ~66
  ranges/s at PII 5 and 115200 baud; the loop must read the RCM as soon as an INFO can be
  complete, ``quiet_until_s``, so it wakes up once per range);
* ``"tick"``: from ``tick(now_s)``, which the loop calls once per control cycle: at most
  one range per tick, read at the next tick (the loop never waits on the RCM: one wake-up
  per control cycle).

A RANGE_CONFIRM with a failure status means no INFO will come: the next request goes out
after ``busy_backoff_s`` (at the next tick at the earliest). A request whose INFO has not
come ``request_timeout_s`` after it was sent is given up, so a lost reply never stalls
ranging.

Measurement time. A range describes the antenna distance during its conversation, which
starts when the request's last byte reaches the radio and lasts ``stopwatch_ms`` (the
radio's own measure; the PII's table value when 0)::

    t_meas = t_sent + len(request) * 10 / baud + stopwatch
    t_meas = min(t_meas, t_read - len(RANGE_INFO frame) * 10 / baud)

``t_sent`` is the time of the call that produced the request (the loop writes it at once);
the second line bounds it by the INFO's own transfer, in case a request sat in a buffer.
Parsing time and loop latency do not enter. (The end of the conversation, rather than its
middle, is what the simulator uses; at 7 cm/s the 4 ms difference is 0.3 mm.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

from rover_tui.link.framing import BadFrame
from rover_tui.link.rcm import (
    GetConfigConfirm,
    GetConfigRequest,
    RangeConfirm,
    RangeInfo,
    RangeRequest,
    RcmConfig,
    RcmDecoder,
    ReadyInfo,
    SetConfigConfirm,
    SetConfigRequest,
    encode,
)
from rover_tui.link.rcm.constants import PII_CONVERSATION_S, RANGE_INFO_FRAME_BYTES

_DEFAULT_ANTENNA = 0xFF  # requests: use the configured antenna mode
RANGE_ID_BASE = 0x8000  # ranging msg ids: 0x8001.. (bring-up uses 1..0x7FFF)
RANGE_ID_CYCLE = 1024
SCHEDULES = ("reply", "tick")


class RcmState(Enum):
    OFFLINE = "offline"  # port closed or lost
    CONFIGURING = "configuring"
    RANGING = "ranging"
    FAILED = "failed"  # bring-up gave up; retried after retry_s


@dataclass(frozen=True, slots=True)
class DeviceEvent:
    """A change the operator should hear about (sent to the host and logged)."""

    t_s: float
    device: str  # "rcm" or "imu"
    code: str  # e.g. "READY", "FAILED", "LOST"
    text: str
    error: bool = False


@dataclass(frozen=True, slots=True)
class RangeSample:
    """One RANGE_INFO answering our request, with its measurement time."""

    t_s: float  # when it was measured (see the module docstring)
    t_read_s: float  # when its bytes were read
    info: RangeInfo


@dataclass(slots=True)
class RcmStats:
    requests: int = 0
    ranges: int = 0
    failed_confirms: int = 0
    lost_replies: int = 0
    foreign_infos: int = 0
    bad_frames: int = 0
    bring_ups: int = 0


class RcmSession:
    """See the module docstring. Call ``start`` when the port opens."""

    def __init__(self, anchors: tuple[int, ...], node_id: int, *, pii: int = 5,
                 antenna_mode: int = 0, baud: int = 115200, check_node_id: bool = True,
                 request_timeout_s: float = 0.1, reply_timeout_s: float = 0.3,
                 retries: int = 4, retry_s: float = 2.0, busy_backoff_s: float = 0.005,
                 schedule: str = "reply") -> None:
        if not anchors:
            raise ValueError("ranging needs at least one anchor")
        if schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {SCHEDULES}; got {schedule!r}")
        self.schedule = schedule
        self._on_reply = schedule == "reply"
        self.anchors = anchors
        self.node_id = node_id
        self.pii = pii
        self.antenna_mode = antenna_mode
        self.byte_s = 10.0 / baud
        self.check_node_id = check_node_id
        # Never shorter than a timed-out conversation (1.5x) plus both frames on the wire.
        self.request_timeout_s = max(request_timeout_s,
                                     2.0 * PII_CONVERSATION_S.get(pii, 0.132) + 0.02)
        self.reply_timeout_s = reply_timeout_s
        self.retries = retries
        self.retry_s = retry_s
        self.busy_backoff_s = busy_backoff_s
        self.state = RcmState.OFFLINE
        self.stats = RcmStats()
        self.events: list[DeviceEvent] = []
        self.radio_config: RcmConfig | None = None
        self._decoder = RcmDecoder()
        self._out: list[bytes] = []
        self._msg_id = 0
        self._next_anchor = 0
        # bring-up: (what we wait for, msg id, deadline, tries so far)
        self._step: str | None = None
        self._step_id = 0
        self._deadline_s = 0.0
        self._tries = 0
        self._verified_set = False
        # ranging: the pending request
        self._pending_id: int | None = None
        self._pending_anchor = 0
        self._sent_s = 0.0
        self._request_s = 0.0  # uart time of one request
        self._due_s: float | None = None  # next request when no conversation is pending
        self._last_failure = ""
        self._range_seq = 0
        # A multiple of the anchor count: msg id and anchor advance together, so the
        # (msg id, anchor) pairs repeat every cycle and the request cache always hits.
        self._id_cycle = max(len(anchors), RANGE_ID_CYCLE - RANGE_ID_CYCLE % len(anchors))
        self._request_cache: dict[tuple[int, int], bytes] = {}

    # -- port ----------------------------------------------------------------------------
    def start(self, now_s: float) -> None:
        """The port is open: (re)start bring-up."""
        self._decoder = RcmDecoder()
        self.stats.bring_ups += 1
        self._pending_id = None
        self._due_s = None
        self._verified_set = False
        self.state = RcmState.CONFIGURING
        self._send_step("get_config", GetConfigRequest(self._new_id()), now_s, first=True)

    def port_lost(self, now_s: float, detail: str) -> None:
        if self.state is not RcmState.OFFLINE:
            self.events.append(DeviceEvent(now_s, "rcm", "LOST", f"RCM port lost: {detail}",
                                           error=True))
        self.state = RcmState.OFFLINE
        self._pending_id = None
        self._out.clear()

    def take_output(self) -> bytes:
        out = b"".join(self._out)
        self._out.clear()
        return out

    def next_deadline_s(self) -> float | None:
        """When ``poll`` has something to do (a timeout or a delayed request)."""
        if self.state is RcmState.CONFIGURING or self.state is RcmState.FAILED:
            return self._deadline_s
        if self.state is RcmState.RANGING:
            if self._pending_id is not None:
                return self._sent_s + self.request_timeout_s
            return self._due_s if self._on_reply else None  # tick: the next tick sends it
        return None

    def quiet_until_s(self) -> float:
        """No complete answer can arrive before this (the request on the wire, the
        conversation, the RANGE_INFO on the wire): a loop need not wait on the port."""
        if self.state is RcmState.RANGING and self._pending_id is not None:
            return (self._sent_s + self._request_s + PII_CONVERSATION_S.get(self.pii, 0.0)
                    + RANGE_INFO_FRAME_BYTES * self.byte_s)
        return 0.0

    # -- input -----------------------------------------------------------------------------
    def feed(self, data: bytes, t_s: float) -> list[RangeSample]:
        samples: list[RangeSample] = []
        for item in self._decoder.feed(data):
            if isinstance(item, RangeInfo):  # the usual two first: INFO and its CONFIRM
                s = self._on_info(item, t_s)
                if s is not None:
                    samples.append(s)
            elif isinstance(item, RangeConfirm):
                self._on_confirm(item, t_s)
            elif isinstance(item, BadFrame):
                self.stats.bad_frames += 1
            elif isinstance(item, GetConfigConfirm):
                self._on_get_config(item, t_s)
            elif isinstance(item, SetConfigConfirm):
                self._on_set_config(item, t_s)
            elif isinstance(item, ReadyInfo) and self.state is not RcmState.OFFLINE:
                self.events.append(DeviceEvent(t_s, "rcm", "BOOT", "RCM rebooted"))
                self.start(t_s)
        return samples

    def poll(self, now_s: float) -> None:
        """Timeouts and delayed requests; call on every loop iteration."""
        st = self.state
        if st is RcmState.CONFIGURING and now_s >= self._deadline_s:
            if self._tries > self.retries:
                self._fail(now_s, f"no answer to {self._step} after {self._tries} tries")
            else:
                assert self._step is not None
                self._resend_step(now_s)
        elif st is RcmState.FAILED and now_s >= self._deadline_s:
            self.start(now_s)
        elif st is RcmState.RANGING:
            if self._pending_id is not None:
                # The very expression next_deadline_s returns: a loop woken at that
                # deadline must see it expired (else it would wake again at the same time).
                if now_s >= self._sent_s + self.request_timeout_s:
                    self.stats.lost_replies += 1
                    self._pending_id = None
                    if self._on_reply:
                        self._request_next(now_s)
            elif self._on_reply and self._due_s is not None and now_s >= self._due_s:
                self._request_next(now_s)

    def tick(self, now_s: float) -> None:
        """A control cycle (``schedule="tick"``): the next request, unless one is pending
        (or backing off after a failed confirm). No-op for ``"reply"``."""
        if self._on_reply or self.state is not RcmState.RANGING:
            return
        self.poll(now_s)
        if self._pending_id is None and (self._due_s is None or now_s >= self._due_s):
            self._request_next(now_s)

    # -- bring-up ----------------------------------------------------------------------------
    def _new_id(self) -> int:
        self._msg_id = self._msg_id % (RANGE_ID_BASE - 1) + 1
        return self._msg_id

    def _send_step(self, step: str, msg: GetConfigRequest | SetConfigRequest, now_s: float,
                   first: bool) -> None:
        self._step, self._step_id = step, msg.msg_id
        self._step_msg = msg
        self._tries = 1 if first else self._tries + 1
        self._deadline_s = now_s + self.reply_timeout_s
        self._out.append(encode(msg))

    def _resend_step(self, now_s: float) -> None:
        msg = self._step_msg
        fresh = replace(msg, msg_id=self._new_id())
        self._send_step(self._step or "", fresh, now_s, first=False)

    def _fail(self, now_s: float, reason: str) -> None:
        self.state = RcmState.FAILED
        self._deadline_s = now_s + self.retry_s
        if reason != self._last_failure:
            self.events.append(DeviceEvent(now_s, "rcm", "FAILED", f"RCM bring-up failed: "
                                           f"{reason}; retrying every {self.retry_s:g} s",
                                           error=True))
        self._last_failure = reason

    def _on_get_config(self, msg: GetConfigConfirm, t_s: float) -> None:
        if self.state is not RcmState.CONFIGURING or self._step != "get_config" \
                or msg.msg_id != self._step_id:
            return
        cfg = msg.config
        self.radio_config = cfg
        if self.check_node_id and cfg.node_id != self.node_id:
            self._fail(t_s, f"radio node id {cfg.node_id}, the site's rover radio is "
                            f"{self.node_id}")
            return
        if cfg.pii != self.pii or cfg.antenna_mode != self.antenna_mode:
            if self._verified_set:
                self._fail(t_s, f"SET_CONFIG did not take: PII {cfg.pii}, antenna mode "
                                f"{cfg.antenna_mode}")
                return
            wanted = replace(cfg, pii=self.pii, antenna_mode=self.antenna_mode, persist=0)
            self._send_step("set_config", SetConfigRequest(self._new_id(), wanted), t_s,
                            first=True)
            return
        self._ready(t_s)

    def _on_set_config(self, msg: SetConfigConfirm, t_s: float) -> None:
        if self.state is not RcmState.CONFIGURING or self._step != "set_config" \
                or msg.msg_id != self._step_id:
            return
        if msg.status != 0:
            self._fail(t_s, f"SET_CONFIG refused with status {msg.status}")
            return
        self._verified_set = True
        self._send_step("get_config", GetConfigRequest(self._new_id()), t_s, first=True)

    def _ready(self, t_s: float) -> None:
        self.state = RcmState.RANGING
        self._step = None
        self._last_failure = ""
        self._request_s = len(encode(RangeRequest(1, self.anchors[0], _DEFAULT_ANTENNA))) \
            * self.byte_s
        self.events.append(DeviceEvent(t_s, "rcm", "READY", f"RCM node {self.node_id} ranging "
                                       f"{len(self.anchors)} anchors at PII {self.pii}"))
        if self._on_reply:
            self._request_next(t_s)

    # -- ranging -----------------------------------------------------------------------------
    def _request_next(self, now_s: float) -> None:
        anchor = self.anchors[self._next_anchor]
        self._next_anchor = (self._next_anchor + 1) % len(self.anchors)
        # Ranging msg ids cycle through ~RANGE_ID_CYCLE values (4 s of conversations at
        # PII 4: far longer than any late INFO), so the request bytes can be cached.
        self._range_seq = self._range_seq % self._id_cycle + 1
        msg_id = RANGE_ID_BASE + self._range_seq
        self._pending_id, self._pending_anchor, self._sent_s = msg_id, anchor, now_s
        self._due_s = None
        self.stats.requests += 1
        key = (msg_id, anchor)
        frame = self._request_cache.get(key)
        if frame is None:
            frame = self._request_cache[key] = encode(RangeRequest(msg_id, anchor,
                                                                   _DEFAULT_ANTENNA))
        self._out.append(frame)

    def _on_confirm(self, msg: RangeConfirm, t_s: float) -> None:
        if self.state is not RcmState.RANGING or msg.msg_id != self._pending_id:
            return
        if msg.status != 0:
            self.stats.failed_confirms += 1
            self._pending_id = None
            self._due_s = t_s + self.busy_backoff_s

    def _on_info(self, info: RangeInfo, t_s: float) -> RangeSample | None:
        if self.state is not RcmState.RANGING or info.msg_id != self._pending_id:
            self.stats.foreign_infos += 1
            return None
        conversation = info.stopwatch_ms / 1000.0 if info.stopwatch_ms > 0 else \
            PII_CONVERSATION_S.get(self.pii, 0.0)
        t_meas = min(self._sent_s + self._request_s + conversation,
                     t_s - RANGE_INFO_FRAME_BYTES * self.byte_s)
        self.stats.ranges += 1
        self._pending_id = None
        if self._on_reply:
            self._request_next(t_s)
        return RangeSample(t_meas, t_s, info)
