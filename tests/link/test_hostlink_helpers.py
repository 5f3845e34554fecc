"""Shared fixtures for the host-link tests (no tests here): keys, a clocked endpoint pair
wired back to back (h11's ConnectionPair idea), and an application stand-in for the rover.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rover_tui.link.hostlink import MAX_FRAME_BYTES, Message, encode
from rover_tui.link.hostlink_auth import Direction, make_signer
from rover_tui.link.hostlink_host import COUNTER_RESTART_MARGIN
from rover_tui.link.hostlink_session import (
    CommandReceived,
    HostEndpoint,
    HostEvent,
    HostLinkConfig,
    ParamGetRequested,
    ParamSetRequested,
    PlanReceived,
    RoverEndpoint,
    RoverEvent,
    RoverLinkConfig,
)

KEY = bytes(range(32))  # 000102...1f, the key of every golden vector
OTHER_KEY = bytes(range(100, 132))
BOOT = 0x0123456789ABCDEF
ROVER_ID = 3


def rover_frame(msg: Message, seq: int, *, boot_id: int = BOOT, key: bytes = KEY) -> bytes:
    return encode(msg, seq=seq, signer=make_signer(key, Direction.ROVER_TO_HOST, boot_id))


def host_frame(msg: Message, seq: int, *, boot_id: int = BOOT, key: bytes = KEY) -> bytes:
    return encode(msg, seq=seq, signer=make_signer(key, Direction.HOST_TO_ROVER, boot_id))


@dataclass
class Pair:
    """A host and a rover on a perfect in-memory link with a shared virtual clock.

    ``auto`` makes the rover answer like a trivial application: accept every plan and
    command, set params, answer reads with 1.0. ``pump`` moves frames until both queues are
    empty, collecting events and checking every frame's size."""

    host: HostEndpoint
    rover: RoverEndpoint
    now_s: float = 0.0
    auto: bool = True
    host_events: list[HostEvent] = field(default_factory=list)
    rover_events: list[RoverEvent] = field(default_factory=list)
    to_rover: list[bytes] = field(default_factory=list)  # every host frame ever sent
    to_host: list[bytes] = field(default_factory=list)

    @classmethod
    def make(cls, *, host_config: HostLinkConfig | None = None,
             rover_config: RoverLinkConfig | None = None, auto: bool = True,
             boot_id: int = BOOT) -> Pair:
        return cls(HostEndpoint(KEY, config=host_config, counter_offset=COUNTER_RESTART_MARGIN),
                   RoverEndpoint(KEY, ROVER_ID, boot_id, config=rover_config), auto=auto)

    def connect(self) -> Pair:
        self.poll()
        self.pump()
        assert self.host.ready
        return self

    def app(self, events: list[RoverEvent]) -> None:
        for ev in events:
            if not self.auto:
                continue
            if isinstance(ev, PlanReceived):
                self.rover.accept_plan(ev.plan_id, now_s=self.now_s)
            elif isinstance(ev, (CommandReceived, ParamSetRequested)):
                self.rover.ack_command(ev.request_id, True, now_s=self.now_s)
            elif isinstance(ev, ParamGetRequested):
                self.rover.reply_param(ev.request_id, ev.name, 1.0, now_s=self.now_s)

    def poll(self) -> None:
        self.host_events += self.host.poll(self.now_s)
        evs = self.rover.poll(self.now_s)
        self.rover_events += evs
        self.app(evs)

    def pump(self, rounds: int | None = None) -> None:
        """Deliver until quiet (or only ``rounds`` exchanges, then stop wherever it is)."""
        for _ in range(rounds or 1000):
            up, down = self.host.outgoing(), self.rover.outgoing()
            if not up and not down:
                return
            for f in up:
                assert len(f) <= MAX_FRAME_BYTES
                self.to_rover.append(f)
                evs = self.rover.receive_packet(f, self.now_s)
                self.rover_events += evs
                self.app(evs)
            for f in down:
                assert len(f) <= MAX_FRAME_BYTES
                self.to_host.append(f)
                self.host_events += self.host.receive_packet(f, self.now_s)
        if rounds is None:
            raise AssertionError("the endpoints kept talking")

    def run(self, seconds: float, step_s: float = 0.05) -> None:
        """Advance the clock, polling and pumping at each step."""
        end = self.now_s + seconds
        while self.now_s < end - 1e-9:
            self.now_s = round(self.now_s + step_s, 9)
            self.poll()
            self.pump()

    def host_of(self, kind: type) -> list[HostEvent]:
        return [e for e in self.host_events if isinstance(e, kind)]

    def rover_of(self, kind: type) -> list[RoverEvent]:
        return [e for e in self.rover_events if isinstance(e, kind)]
