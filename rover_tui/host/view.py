"""What the operator sees of the rover: frozen snapshots the screens render.

``HostSession.view(now_s)`` returns a :class:`RoverView`; nothing in it needs the link, a
clock or a decoder to be read, so a screen (or a snapshot test) renders it as it is. Words
for the radio's status codes and flags are decided here, once, with no UI imports, so the
range table, the event log and the CSV export agree on them and are tested without a UI.

Units follow the architecture rules: SI inside (``x_m``, ``age_s``, ``rate_hz``), the
protocol's units where the operator reads protocol values (``prm_mm``, ``heading_deg``).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Literal

from rover_tui.link.hostlink import LogLevel, RangeVerdict, Reason, TelemetryFlags
from rover_tui.link.rcm import LedFlags, led_flag_names
from rover_tui.link.transport import LinkState
from rover_tui.nav.mission import Plan
from rover_tui.nav.types import RunState

__all__ = [
    "Alarm",
    "AlarmKind",
    "AnchorRow",
    "CommandResult",
    "CommandStatus",
    "EstopStatus",
    "EventRow",
    "EventSource",
    "LinkLostAction",
    "LinkView",
    "RoverView",
    "TelemetryView",
    "UploadPhase",
    "UploadView",
    "flag_words",
    "led_short",
    "led_words",
    "quit_warning",
    "reason_text",
    "state_word",
    "verdict_accepted",
    "verdict_short",
    "verdict_word",
]


# --- Words ------------------------------------------------------------------------------

_STARTABLE = (RunState.LOADED, RunState.COMPLETED, RunState.ABORTED)
_RESETTABLE = (RunState.ESTOPPED, RunState.FAULT, RunState.ABORTED, RunState.COMPLETED)
_VERDICT_WORDS = {
    RangeVerdict.ACCEPTED: "accepted",
    RangeVerdict.REJECTED_POLICY: "rejected: policy",
    RangeVerdict.REJECTED_GATE: "rejected: gate",
    RangeVerdict.GATE_REOPENED: "accepted: gate reopened",
    RangeVerdict.REJECTED_STATUS: "rejected: status",
    RangeVerdict.NOT_USED: "not used",
}

_FLAG_WORDS = (
    (TelemetryFlags.POSITION_VALID, "position", "NO POSITION"),
    (TelemetryFlags.IMU_OK, "IMU", "IMU FAULT"),
    (TelemetryFlags.RCM_OK, "UWB", "UWB FAULT"),
    (TelemetryFlags.HOST_LINK_OK, "uplink", "ROVER DOES NOT HEAR US"),
)


def verdict_word(verdict: RangeVerdict) -> str:
    """The filter's verdict on one range, in words."""
    return _VERDICT_WORDS.get(verdict, verdict.name.lower())


def verdict_accepted(verdict: RangeVerdict) -> bool:
    return verdict in (RangeVerdict.ACCEPTED, RangeVerdict.GATE_REOPENED)


def led_words(flags: int) -> str:
    """P410 LED flags in words ("LOS", "NLOS, SNR too low"), "-" when none is set."""
    words = led_flag_names(flags)
    return ", ".join(words) if words else "-"


_LED_SHORT = (
    (LedFlags.LOS, "LOS"),
    (LedFlags.NLOS, "NLOS"),
    (LedFlags.SATURATED, "SATURATED"),
    (LedFlags.SNR_LOW, "LOW-SNR"),
    (LedFlags.SCAN_WINDOW_SHORT, "SCAN-SHORT"),
)
_VERDICT_SHORT = {
    RangeVerdict.ACCEPTED: "accepted",
    RangeVerdict.REJECTED_POLICY: "rej policy",
    RangeVerdict.REJECTED_GATE: "rej gate",
    RangeVerdict.GATE_REOPENED: "reopened",
    RangeVerdict.REJECTED_STATUS: "rej status",
    RangeVerdict.NOT_USED: "not used",
}


_LED_COMPACT = {LedFlags.SATURATED: "SAT"}
"""Narrow terminals: the one long word (saturation, on every LOS anchor within 4.9 m)
shortened, so "LOS SAT" fits a narrow range table; the others stay as they are."""


def led_short(flags: int, *, compact: bool = False) -> tuple[str, ...]:
    """LED flags as short upper-case words for a table cell ("LOS", "NLOS", "LOW-SNR");
    unknown bits as "0x20". ``compact``: "SAT" for saturated (narrow terminals)."""
    words = [_LED_COMPACT.get(bit, w) if compact else w for bit, w in _LED_SHORT if flags & bit]
    if flags & ~0x1F:
        words.append(f"0x{flags & ~0x1F:X}")
    return tuple(words)


def verdict_short(verdict: RangeVerdict) -> str:
    return _VERDICT_SHORT.get(verdict, verdict.name.lower())


def flag_words(flags: TelemetryFlags) -> tuple[tuple[str, bool], ...]:
    """Health flags as (word, good) pairs, e.g. ("IMU FAULT", False): a healthy item is
    named, a failed one shouted. The step-timeout flag appears only when set."""
    out = [(on if flags & bit else off, bool(flags & bit)) for bit, on, off in _FLAG_WORDS]
    if flags & TelemetryFlags.MISSION_STEP_TIMEOUT:
        out.append(("STEP OVER TIME", False))
    return tuple(out)


def state_word(state: RunState | None) -> str:
    """A RunState as the banner shows it ("E-STOPPED"), "NO DATA" when unknown."""
    if state is None:
        return "NO DATA"
    return "E-STOPPED" if state is RunState.ESTOPPED else state.name


def _ago(age_s: float | None, form: str) -> str:
    """``form`` with ``3.2 s ago`` in it, "" when the age is unknown."""
    return "" if age_s is None else form.format(f"{age_s:.1f} s ago")


LinkLostAction = Literal["continue", "pause"]
"""What the rover does with a running mission when it loses the host link: its
``safety.on_link_lost`` (the link parameter ``safety.link_lost_pause``, 1 pause)."""

_QUIT_WARNING = {
    None: ("The rover carries on without this link: once it notices the link is lost it "
           "does what its safety.on_link_lost setting says, continue (the default: it drives "
           "the mission unsupervised) or pause."),
    "continue": ("The rover carries on without this link: its safety.on_link_lost is "
                 "continue, so a running mission keeps driving with no operator watching "
                 "and no e-stop from here."),
    "pause": ("The rover carries on without this link until it notices the link is lost "
              "(its link timeout): its safety.on_link_lost is pause, so it then pauses a "
              "running mission and waits for an operator."),
}
_SAFE_FIRST = " Pause (p), abort (a) or e-stop (f12) it first to be safe."
_WHILE_LOST = {"continue": "rover drives on (on_link_lost: continue)",
               "pause": "rover pauses (on_link_lost: pause)"}
"""The stale note's second line, short enough for the 42-column state panel."""


def quit_warning(on_link_lost: LinkLostAction | None) -> str:
    """What quitting during a mission leaves behind: the rover's ``on_link_lost`` when it
    told us, else both possible behaviours."""
    return _QUIT_WARNING[on_link_lost] + _SAFE_FIRST


def reason_text(reason: Reason, text: str = "") -> str:
    """``WRONG_PLAN: plan mismatch``: the reason's name, and the rover's text if any."""
    name = reason.name if isinstance(reason, Reason) else str(reason)
    return f"{name}: {text}" if text else name


# --- Snapshot parts ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LinkView:
    """The link as the operator needs it: is anything coming in, how well, from whom."""

    transport: LinkState | None  # None: no port (a replay)
    transport_detail: str
    ready: bool  # a rover heartbeat verified: requests can be sent
    link_ok: bool  # an authenticated rover frame within the link timeout
    heartbeat_age_s: float | None
    loss_ratio: float
    frames_received: int
    frames_lost: int
    frames_sent: int
    retries: int
    rtt_s: float | None  # smoothed round trip time (RFC 6298)
    crc_errors: int
    bad_frames: int
    auth_failures: int  # rover frames we refused (tag, replay, stale boot, wrong rover)
    rover_auth_failures: int  # host-direction frames the rover refused
    radio_tx_failures: int  # API mode: TX status frames that reported no delivery
    rover_id: int | None
    rover_software: str
    rover_protocol: tuple[int, int] | None
    protocol_mismatch: bool
    boot_id: int | None
    url: str


@dataclass(frozen=True, slots=True)
class TelemetryView:
    """The latest telemetry frame, in the operator's units."""

    age_s: float
    rover_time_ms: int
    state: RunState
    plan_id: int
    step_index: int  # 0-based
    step_count: int
    x_m: float
    y_m: float
    vx_m_s: float
    vy_m_s: float
    std_x_m: float
    std_y_m: float
    std_vx_m_s: float
    std_vy_m_s: float
    heading_deg: float | None
    heading_std_deg: float | None
    imu_yaw_deg: float
    yaw_offset_deg: float | None
    left_pwm_pct: int
    right_pwm_pct: int
    flags: TelemetryFlags
    fix_x_m: float | None
    fix_y_m: float | None
    fix_age_ms: int | None

    @property
    def position_valid(self) -> bool:
        return bool(self.flags & TelemetryFlags.POSITION_VALID)

    @property
    def step_text(self) -> str:
        """``step 3 of 8`` (1-based for people), ``no plan`` when the rover has none."""
        if self.step_count == 0:
            return "no plan"
        return f"step {min(self.step_index + 1, self.step_count)} of {self.step_count}"


@dataclass(frozen=True, slots=True)
class AnchorRow:
    """One anchor's latest range report and the filter's view of it."""

    anchor_id: int
    prm_mm: int
    cre_mm: int
    fre_mm: int
    prm_err_mm: int
    cre_err_mm: int
    fre_err_mm: int
    measurement_type: int
    range_status: int
    status_text: str
    requester_led: int
    responder_led: int
    predicted_mm: int | None
    innovation_mm: int | None
    verdict: RangeVerdict
    rate_hz: float | None
    age_s: float
    reports: int

    @property
    def status_ok(self) -> bool:
        return self.range_status == 0

    @property
    def leds(self) -> int:
        return self.requester_led | self.responder_led

    @property
    def nlos(self) -> bool:
        return bool(self.leds & LedFlags.NLOS)

    @property
    def saturated(self) -> bool:
        return bool(self.leds & LedFlags.SATURATED)

    @property
    def low_snr(self) -> bool:
        return bool(self.leds & LedFlags.SNR_LOW)

    @property
    def accepted(self) -> bool:
        return verdict_accepted(self.verdict)

    @property
    def verdict_text(self) -> str:
        return verdict_word(self.verdict)

    @property
    def requester_text(self) -> str:
        return led_words(self.requester_led)

    @property
    def responder_text(self) -> str:
        return led_words(self.responder_led)

    @property
    def warnings(self) -> tuple[str, ...]:
        """The conditions the table highlights, as words."""
        out = []
        if self.nlos:
            out.append("NLOS")
        if self.saturated:
            out.append("SATURATED")
        if self.low_snr:
            out.append("LOW SNR")
        return tuple(out)


class EventSource(enum.Enum):
    ROVER = "rover"  # a LogEvent from the runner
    OPERATOR = "operator"  # something this TUI asked for
    LINK = "link"  # the link itself: connected, lost, rebooted, refused frames


@dataclass(frozen=True, slots=True)
class EventRow:
    t_s: float  # seconds since the session started (host clock)
    source: EventSource
    level: LogLevel
    code: str
    text: str


class UploadPhase(enum.Enum):
    NONE = "none"
    UPLOADING = "uploading"
    ACCEPTED = "accepted"
    REFUSED = "refused"  # the rover's verdict: the old plan stays
    FAILED = "failed"  # no verdict (timeout, reboot, superseded)


@dataclass(frozen=True, slots=True)
class UploadView:
    phase: UploadPhase = UploadPhase.NONE
    plan_id: int | None = None
    mission_name: str = ""
    chunks_acked: int = 0
    chunk_count: int = 0
    reason: str = ""
    outcome_known: bool = True  # False: check the plan id in telemetry


class CommandStatus(enum.Enum):
    PENDING = "pending"
    ACCEPTED = "accepted"
    REFUSED = "refused"  # the rover answered no
    FAILED = "failed"  # no answer; ``outcome_known`` says whether the rover may have acted


@dataclass(frozen=True, slots=True)
class CommandResult:
    request_id: int
    name: str  # START, PAUSE, ..., or the parameter name
    status: CommandStatus
    text: str
    outcome_known: bool
    t_s: float


class EstopStatus(enum.Enum):
    NONE = "none"
    REQUESTED = "requested"  # wanted; sending (and re-sending) until the rover acks
    ACKED = "acked"  # the rover acknowledged; latched until RESET


class AlarmKind(enum.Enum):
    LINK_LOST = "link lost"
    ESTOP = "e-stop"
    FAULT = "fault"
    AUTH = "authentication"
    PROTOCOL = "protocol"


@dataclass(frozen=True, slots=True)
class Alarm:
    """Something the operator must not miss; ``title`` is short and upper case."""

    kind: AlarmKind
    title: str
    detail: str


@dataclass(frozen=True, slots=True)
class RoverView:
    """Everything the screens render, at ``now_s``; ``revision`` grows with every change
    of the underlying data, so a renderer can skip identical frames."""

    now_s: float
    revision: int
    link: LinkView
    state: RunState | None  # heartbeat or telemetry; None before either
    plan_id: int | None  # the rover's active plan (None: unknown or IDLE)
    telemetry: TelemetryView | None
    anchors: tuple[AnchorRow, ...]
    track_m: tuple[tuple[float, float], ...]
    fixes_m: tuple[tuple[float, float], ...]
    events: tuple[EventRow, ...]
    upload: UploadView
    uploaded_plan_id: int | None  # the plan this session uploaded and the rover accepted
    plan: Plan | None  # that plan's legs on the floor, for the trajectory plot
    last_command: CommandResult | None
    estop: EstopStatus
    alarms: tuple[Alarm, ...]
    read_only: bool = False
    on_link_lost: LinkLostAction | None = None  # as the rover said this boot; None: unknown

    @property
    def state_text(self) -> str:
        return state_word(self.state)

    @property
    def stale(self) -> bool:
        """The link is lost (or closed, or no rover answers): the state and telemetry shown
        are the last known, not live. Decided by the link alarm, not by ``link_ok``: a
        lost port raises the alarm at once, while ``link_ok`` holds until the timeout."""
        return self.state is not None and self.alarm(AlarmKind.LINK_LOST) is not None

    @property
    def data_age_s(self) -> float | None:
        """Seconds since the newest heartbeat or telemetry (None before either)."""
        ages = [a for a in (self.link.heartbeat_age_s,
                            None if self.telemetry is None else self.telemetry.age_s)
                if a is not None]
        return min(ages) if ages else None

    @property
    def state_label(self) -> str:
        """The state for the banner: ``RUNNING``, or ``last known: RUNNING (3.2 s ago)``
        while ``stale``."""
        if not self.stale:
            return self.state_text
        return f"last known: {self.state_text}{_ago(self.data_age_s, ' ({})')}"

    @property
    def stale_note(self) -> str:
        """A panel's warning while ``stale`` (``LAST KNOWN 3.2 s ago · link lost``), "" while
        live. When the last known state is RUNNING and the rover's ``on_link_lost`` is
        known, a second line says what it does meanwhile (``rover drives on
        (on_link_lost: continue)``)."""
        alarm = self.alarm(AlarmKind.LINK_LOST)
        if not self.stale or alarm is None:
            return ""
        note = f"LAST KNOWN{_ago(self.data_age_s, ' {}')} · {alarm.title.lower()}"
        if self.state is RunState.RUNNING and self.on_link_lost is not None:
            note += "\n" + _WHILE_LOST[self.on_link_lost]
        return note

    @property
    def quit_warning(self) -> str:
        """The quit confirmation's text while ``mission_under_way`` (``quit_warning()``)."""
        return quit_warning(self.on_link_lost)

    @property
    def can_command(self) -> bool:
        return self.link.ready and not self.read_only

    @property
    def mission_under_way(self) -> bool:
        """The rover is running (or pausing) a mission: leaving it unwatched is not safe."""
        return self.state in (RunState.RUNNING, RunState.PAUSED)

    def alarm(self, kind: AlarmKind) -> Alarm | None:
        return next((a for a in self.alarms if a.kind is kind), None)

    def allows(self, action: str) -> bool:
        """Whether the rover's state admits operator ``action`` (``upload``, ``start``,
        ``pause``, ``resume``, ``abort``, ``reset``) now; ``can_command`` is separate."""
        state = self.state
        return {
            "upload": True,
            "start": state in _STARTABLE
            and (self.uploaded_plan_id or self.plan_id) is not None,
            "pause": state is RunState.RUNNING,
            "resume": True,
            "abort": state in (RunState.RUNNING, RunState.PAUSED),
            "reset": state in _RESETTABLE,
        }[action]
