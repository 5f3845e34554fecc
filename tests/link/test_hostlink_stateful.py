"""A host and a rover over a lossy in-memory link, driven by Hypothesis (h2's
test_stateful_interactions idea).

The link drops, duplicates, corrupts, reorders and splits frames, injects garbage, and the
rover can reboot and the TUI restart at any time. The rover's application is a small model
that accepts every valid plan (plans starting with ``X`` are invalid), executes every
command and sometimes sits on a plan before deciding. Checked throughout:

* the rover's committed plan is always byte-for-byte one the host fully uploaded under
  that transfer id (never a prefix, never a mix), and START only ever runs the committed
  plan;
* a failed upload whose outcome is known never committed; a success did;
* each request is executed at most once per rover boot; an accepted ack means it ran, a
  refusal by the endpoint or a known failure means it did not;
* every frame on the air fits one 94-byte packet;
* once the link is good again, a new upload and a new command complete (``settle``).

Reordering is modelled: the counter check turns a reordered frame into a loss (refused as
a replay), which costs a retry but never correctness.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from hypothesis import event, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)

from rover_tui.link.hostlink import MAX_FRAME_BYTES, Reason, plan_id_of
from rover_tui.link.hostlink_host import COUNTER_RESTART_MARGIN
from rover_tui.link.hostlink_session import (
    CommandAcked,
    CommandFailed,
    CommandReceived,
    HostEndpoint,
    HostEvent,
    ParamAcked,
    ParamGetRequested,
    ParamSetRequested,
    PlanReceived,
    RoverEndpoint,
    RoverEvent,
    UploadFailed,
    UploadSucceeded,
)
from rover_tui.nav.types import OperatorCommand, RunState
from tests.link.test_hostlink_helpers import BOOT, KEY, ROVER_ID

PLANS = [b"p", bytes(range(64)), bytes(range(65)), b"plan-" * 60, bytes(1500),
         b"X invalid mission" * 5]
ENDPOINT_REFUSALS = {Reason.NO_PLAN, Reason.WRONG_PLAN, Reason.STALE_REQUEST,
                     Reason.BAD_REQUEST}


class HostRoverLink(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.now_s = 0.0
        self.boot_id = BOOT
        self.boots = 0
        self.host = HostEndpoint(KEY, counter_offset=COUNTER_RESTART_MARGIN)
        self.host_generation = 0
        self.rover = RoverEndpoint(KEY, ROVER_ID, self.boot_id)
        self.stream_mode = False
        self.up: list[bytes] = []  # host -> rover, in flight
        self.down: list[bytes] = []
        # the rover application's model
        self.app_state = RunState.IDLE
        self.app_plan: bytes | None = None
        self.app_delay = False
        self.undecided: list[PlanReceived] = []
        # what the test knows
        # Ids are unique per rover boot (a TUI restarted after a reboot may reuse one), so
        # everything is keyed by the boot the host was talking to: the only boot whose
        # rover can accept those frames.
        self.boot_index = {BOOT: 0}
        self.uploaded: dict[tuple[int, int], bytes] = {}  # (boot, transfer id) -> bytes
        self.committed: set[tuple[int, int]] = set()  # (boot, transfer id) accepted
        self.executed: Counter[tuple[int, int]] = Counter()  # (boot, request id)
        self.request_boot: dict[tuple[int, int], int] = {}  # (TUI generation, id) -> boot
        self.settled = 0
        self.seen: list[HostEvent] = []  # host events since ``settle`` started

    # --- plumbing -------------------------------------------------------------------

    def collect(self) -> None:
        for f in self.host.outgoing():
            assert len(f) <= MAX_FRAME_BYTES
            self.up.append(f)
        for f in self.rover.outgoing():
            assert len(f) <= MAX_FRAME_BYTES
            self.down.append(f)

    def to_rover(self, data: bytes) -> None:
        fn = self.rover.receive if self.stream_mode else self.rover.receive_packet
        self.on_rover_events(fn(data, self.now_s))

    def to_host(self, data: bytes) -> None:
        fn = self.host.receive if self.stream_mode else self.host.receive_packet
        self.on_host_events(fn(data, self.now_s))

    def on_rover_events(self, events: list[RoverEvent]) -> None:
        for ev in events:
            if isinstance(ev, PlanReceived):
                assert plan_id_of(ev.data) == ev.plan_id
                assert ev.data == self.uploaded[(self.boots, ev.transfer_id)]  # exact, whole
                if self.app_delay:
                    self.undecided.append(ev)
                else:
                    self.decide(ev)
            elif isinstance(ev, CommandReceived):
                self.execute(ev.request_id)
                self.run_command(ev)
                self.rover.ack_command(ev.request_id, True, now_s=self.now_s)
            elif isinstance(ev, ParamSetRequested):
                self.execute(ev.request_id)
                self.rover.ack_command(ev.request_id, True, now_s=self.now_s)
            elif isinstance(ev, ParamGetRequested):
                self.execute(ev.request_id)
                self.rover.reply_param(ev.request_id, ev.name, 2.0, now_s=self.now_s)
        self.collect()

    def execute(self, request_id: int) -> None:
        key = (self.boots, request_id)
        self.executed[key] += 1
        assert self.executed[key] == 1, f"request {request_id} executed twice"

    def run_command(self, ev: CommandReceived) -> None:
        c, s = ev.command, self.app_state
        if c is OperatorCommand.START:
            assert self.app_plan is not None and ev.plan_id == plan_id_of(self.app_plan)
            s = RunState.RUNNING
        elif c is OperatorCommand.PAUSE and s is RunState.RUNNING:
            s = RunState.PAUSED
        elif c is OperatorCommand.RESUME and s is RunState.PAUSED:
            s = RunState.RUNNING
        elif c is OperatorCommand.ABORT and s in (RunState.RUNNING, RunState.PAUSED):
            s = RunState.ABORTED
        elif c is OperatorCommand.ESTOP:
            s = RunState.ESTOPPED
        elif c is OperatorCommand.RESET:
            s = RunState.IDLE if self.app_plan is None else RunState.LOADED
        self.app_state = s
        self.rover.set_status(s, 0 if self.app_plan is None else plan_id_of(self.app_plan))

    def decide(self, ev: PlanReceived) -> None:
        if ev.data.startswith(b"X"):
            self.rover.reject_plan(ev.plan_id, Reason.INVALID_MISSION, "bad", now_s=self.now_s)
            return
        self.rover.accept_plan(ev.plan_id, now_s=self.now_s)
        self.committed.add((self.boots, ev.transfer_id))
        self.app_plan = ev.data
        if self.app_state is RunState.IDLE:
            self.app_state = RunState.LOADED
        self.rover.set_status(self.app_state, ev.plan_id)

    def host_boot(self) -> int:
        """The boot the host is talking to: the only one that can accept its frames."""
        assert self.host.boot_id is not None
        return self.boot_index[self.host.boot_id]

    def sent(self, request_id: int) -> None:
        self.request_boot[(self.host_generation, request_id)] = self.host_boot()

    def on_host_events(self, events: list[HostEvent]) -> None:
        gen = self.host_generation
        self.seen += events
        for ev in events:
            if isinstance(ev, (UploadSucceeded, UploadFailed, CommandAcked, CommandFailed)):
                event(f"{type(ev).__name__} {getattr(ev, 'reason', Reason.OK).name}")
            if isinstance(ev, UploadSucceeded):
                key = (self.request_boot[(gen, ev.transfer_id)], ev.transfer_id)
                assert key in self.committed, ev
                assert ev.plan_id == plan_id_of(self.uploaded[key])
            elif isinstance(ev, UploadFailed) and ev.outcome_known:
                key = (self.request_boot[(gen, ev.transfer_id)], ev.transfer_id)
                assert key not in self.committed, ev
            elif isinstance(ev, (CommandAcked, ParamAcked)):
                ran = self.executed[(self.request_boot[(gen, ev.request_id)], ev.request_id)]
                if ev.accepted:
                    assert ran == 1, ev
                elif ev.reason in ENDPOINT_REFUSALS:
                    assert ran == 0, ev
            elif isinstance(ev, CommandFailed) and ev.outcome_known:
                boot = self.request_boot[(gen, ev.request_id)]
                assert self.executed[(boot, ev.request_id)] == 0, ev
        self.collect()

    def tick(self, dt: float) -> None:
        self.now_s = round(self.now_s + dt, 6)
        self.on_host_events(self.host.poll(self.now_s))
        self.on_rover_events(self.rover.poll(self.now_s))

    # --- rules ------------------------------------------------------------------------

    @initialize(stream=st.booleans())
    def start(self, stream: bool) -> None:
        self.stream_mode = stream
        self.tick(0.0)

    @rule(dt=st.sampled_from([0.05, 0.2, 0.5, 1.0, 3.0]))
    def time_passes(self, dt: float) -> None:
        self.tick(dt)

    @precondition(lambda self: self.host.ready)
    @rule(which=st.integers(0, len(PLANS) - 1))
    def upload(self, which: int) -> None:
        plan = PLANS[which]
        tid = self.host.upload(plan, self.now_s)
        self.uploaded[(self.host_boot(), tid)] = plan
        self.sent(tid)
        self.on_host_events([])

    @precondition(lambda self: self.host.ready)
    @rule(cmd=st.sampled_from(OperatorCommand), which=st.integers(-1, len(PLANS) - 1))
    def command(self, cmd: OperatorCommand, which: int) -> None:
        if cmd is OperatorCommand.START:  # -1: the plan the rover runs (if any)
            plan = PLANS[which] if which >= 0 else self.app_plan or b"p"
            self.sent(self.host.command(cmd, self.now_s, plan_id=plan_id_of(plan)))
        else:
            self.sent(self.host.command(cmd, self.now_s))
        self.on_host_events([])

    @precondition(lambda self: self.host.ready)
    @rule(read=st.booleans())
    def parameter(self, read: bool) -> None:
        if read:
            self.sent(self.host.get_param("ekf.q", self.now_s))
        else:
            self.sent(self.host.set_param("ekf.q", 0.5, self.now_s))
        self.on_host_events([])

    @rule(to_rover=st.booleans(), fate=st.sampled_from(
        ["deliver", "deliver", "deliver", "drop", "duplicate", "corrupt", "swap", "split"]),
        data=st.data())
    def air(self, to_rover: bool, fate: str, data: st.DataObject) -> None:
        queue = self.up if to_rover else self.down
        if not queue:
            return
        deliver = self.to_rover if to_rover else self.to_host
        frame = queue.pop(0)
        if fate == "drop":
            return
        if fate == "swap" and queue:
            frame, queue[0] = queue[0], frame
        if fate == "corrupt":
            i = data.draw(st.integers(0, len(frame) - 1))
            frame = frame[:i] + bytes([frame[i] ^ data.draw(st.integers(1, 255))]) + frame[i + 1:]
        if fate == "split" and self.stream_mode:
            cut = data.draw(st.integers(1, len(frame) - 1))
            deliver(frame[:cut])
            deliver(frame[cut:])
            return
        deliver(frame)
        if fate == "duplicate":
            deliver(frame)

    @rule(to_rover=st.booleans(), noise=st.binary(min_size=1, max_size=30))
    def garbage(self, to_rover: bool, noise: bytes) -> None:
        (self.to_rover if to_rover else self.to_host)(noise)

    @rule(n=st.integers(1, 30))
    def good_link(self, n: int) -> None:
        for _ in range(n):
            if not self.up and not self.down:
                return
            if self.up:
                self.to_rover(self.up.pop(0))
            if self.down:
                self.to_host(self.down.pop(0))

    @rule()
    def app_toggles_delay(self) -> None:
        self.app_delay = not self.app_delay

    @precondition(lambda self: bool(self.undecided))
    @rule()
    def app_decides(self) -> None:
        pending, self.undecided = self.undecided, []
        for ev in pending:
            self.decide(ev)
        self.collect()

    @rule()
    def rover_reboots(self) -> None:
        self.boots += 1
        self.boot_id = (self.boot_id * 6364136223846793005 + 1442695040888963407) % 2**64
        self.boot_index[self.boot_id] = self.boots
        self.rover = RoverEndpoint(KEY, ROVER_ID, self.boot_id, start_s=self.now_s)
        self.app_state, self.app_plan, self.undecided = RunState.IDLE, None, []
        self.collect()

    @rule()
    def tui_restarts(self) -> None:
        self.host_generation += 1
        # Deterministic stand-in for the random offset: each TUI lands in a fresh id range.
        offset = COUNTER_RESTART_MARGIN + 5000 * self.host_generation
        self.host = HostEndpoint(KEY, start_s=self.now_s, counter_offset=offset)
        self.collect()

    @rule()
    def settle(self) -> None:
        """With a perfect link, a new command and a new upload complete."""
        self.app_delay = False
        self.app_decides_all()

        def run_until(done: Callable[[], bool], limit_s: float) -> None:
            end = self.now_s + limit_s
            while self.now_s < end and not done():
                self.tick(0.1)
                while self.up or self.down:
                    if self.up:
                        self.to_rover(self.up.pop(0))
                    if self.down:
                        self.to_host(self.down.pop(0))

        run_until(lambda: self.host.boot_id == self.boot_id and not self.host.pending_requests
                  and not self.host.uploading, 40.0)
        assert self.host.boot_id == self.boot_id
        self.seen.clear()
        events = self.seen
        stop = self.host.command(OperatorCommand.ABORT, self.now_s)
        self.sent(stop)
        run_until(lambda: any(getattr(e, "request_id", None) == stop for e in events), 10.0)
        plan = b"settled plan %d" % self.settled
        tid = self.host.upload(plan, self.now_s)
        self.uploaded[(self.host_boot(), tid)] = plan
        self.sent(tid)
        run_until(lambda: any(getattr(e, "transfer_id", None) == tid for e in events), 30.0)
        acks = [e for e in events if isinstance(e, CommandAcked) and e.request_id == stop]
        assert acks and acks[0].accepted, events
        assert any(isinstance(e, UploadSucceeded) and e.transfer_id == tid for e in events), events
        assert self.app_plan == plan
        self.settled += 1

    def app_decides_all(self) -> None:
        pending, self.undecided = self.undecided, []
        for ev in pending:
            self.decide(ev)
        self.collect()

    # --- invariants -------------------------------------------------------------------

    @invariant()
    def committed_plan_is_one_the_host_uploaded(self) -> None:
        if self.app_plan is not None:
            assert self.app_plan in self.uploaded.values()
            assert self.rover.plan_id == plan_id_of(self.app_plan)

    @invariant()
    def committed_transfers_were_uploaded(self) -> None:
        assert self.committed <= set(self.uploaded)


HostRoverLink.TestCase.settings = settings(
    HostRoverLink.TestCase.settings, max_examples=150, stateful_step_count=50
)
TestHostRoverLink = HostRoverLink.TestCase
