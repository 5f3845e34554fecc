"""The navigation core of the runner: ranges and IMU samples in, estimates and wheel commands out.

This module owns every decision the rover takes about where it is and how to drive:
the range policy (``nav.ranging.assess``), the filter (``nav.ekf.RangeEkf`` by default,
``nav.kf_thesis.ThesisPipeline`` as ``filter: thesis``), its initialisation from a
multilateration fix, plan loading (``nav.mission``) and the mission executor. It is pure
and deterministic: inputs come with their times, nothing reads a clock or a port. It also
writes its own inputs and outputs to the run log, in the order it handles them, so that
``rover.replay`` can feed the same inputs to a fresh ``Navigator`` and check that it takes
the same decisions (the same estimates, bit for bit).

Initialisation (EKF): once accepted ranges from at least three anchors (every anchor of
a 3- or 4-anchor site, any four of a larger one) have arrived within ``init_window_s``,
the rover (at rest before a mission) is located by ``SiteLocator`` and the filter starts
there with an unknown heading. A fix that fails its chi-square test is retried with the
next ranges, up to ``max_suspect_fixes`` times. With fewer anchors answering (one switched
off or out of range) and a plan loaded whose start every range agrees with (within
``START_AGREEMENT_M``), the filter starts at the plan's start instead: the operator
placed the rover there. At START, if the filter does not know the heading yet,
it is re-initialised at its estimate with the plan's start heading (the operator placed
the rover as the mission says, thesis 5.2), which the executor also uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import attrgetter
from typing import TYPE_CHECKING, Any

import numpy as np

from rover_tui.errors import GeometryError, MissionError
from rover_tui.link.hostlink import RangeVerdict
from rover_tui.nav.control import ControlParams
from rover_tui.nav.ekf import ENGINES, EkfParams, RangeEkf, RangeInnovation
from rover_tui.nav.ekf import Reason as EkfReason
from rover_tui.nav.executor import (
    CommandResult,
    ExecutorEvent,
    ExecutorOutput,
    ExecutorParams,
    MissionExecutor,
    SensorHealth,
)
from rover_tui.nav.mission import decode_plan, plan_path
from rover_tui.nav.mission import plan_id as mission_plan_id
from rover_tui.nav.ranging import POLICIES, RangeAssessment, RangeReading, assess
from rover_tui.nav.site import Anchor, Site
from rover_tui.nav.trilateration import SiteLocator
from rover_tui.nav.types import STOP, Estimate, OperatorCommand, Pose2D, RunState, WheelCommand
from rover_tui.rover.config import FILTER_KINDS, kwargs
from rover_tui.rover.runlog import RAW_FIELDS, RunLog

if TYPE_CHECKING:
    from rover_tui.nav.kf_thesis import ThesisPipeline
    from rover_tui.rover.imu_session import UnusedImuSample

START_AGREEMENT_M = 0.3  # a range within this of the plan start's: the rover is there
START_PRIOR_STD_M = 0.1  # position std when the filter starts at the plan's start
_RAW = attrgetter(*RAW_FIELDS)  # a RANGE_INFO's logged fields, in order
_ACCEPTED = frozenset({EkfReason.OK, EkfReason.LATE, EkfReason.GATE_OPEN,
                       EkfReason.GATE_RESET})


@dataclass(frozen=True, slots=True)
class NavSettings:
    """Everything that decides the navigation core's behaviour (logged in the header)."""

    site: Site
    filter_kind: str = "ekf"
    policy: str = "default"
    filter_params: tuple[tuple[str, float], ...] = ()
    control: tuple[tuple[str, float], ...] = ()
    executor: tuple[tuple[str, float], ...] = ()
    init_window_s: float = 0.5
    max_suspect_fixes: int = 10
    filter_engine: str = "float"
    """``nav.ekf.ENGINES``: the EKF's arithmetic (the same filter; logs before the option
    existed were made with "filterpy", which ``from_json`` assumes when it is missing)."""

    def to_json(self) -> dict[str, Any]:
        s = self.site
        return {
            "site": {"name": s.name, "anchors": [[a.id, a.x_m, a.y_m, a.z_m] for a in s.anchors],
                     "rover_radio_id": s.rover_radio_id,
                     "rover_antenna_height_m": s.rover_antenna_height_m,
                     "boundary_m": [list(p) for p in s.boundary_m]},
            "filter_kind": self.filter_kind, "policy": self.policy,
            "filter_params": [list(p) for p in self.filter_params],
            "control": [list(p) for p in self.control],
            "executor": [list(p) for p in self.executor],
            "init_window_s": self.init_window_s, "max_suspect_fixes": self.max_suspect_fixes,
            "filter_engine": self.filter_engine,
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> NavSettings:
        s = d["site"]
        site = Site(s["name"], tuple(Anchor(int(a[0]), a[1], a[2], a[3]) for a in s["anchors"]),
                    int(s["rover_radio_id"]), s["rover_antenna_height_m"],
                    tuple((p[0], p[1]) for p in s["boundary_m"]))

        def pairs(key: str) -> tuple[tuple[str, float], ...]:
            return tuple((str(k), v) for k, v in d[key])

        kind, engine = d["filter_kind"], d.get("filter_engine", "filterpy")
        if kind not in FILTER_KINDS:  # else it would silently be replayed with the EKF
            raise ValueError(f"filter_kind {kind!r} is not one of {', '.join(FILTER_KINDS)}")
        if engine not in ENGINES:
            raise ValueError(f"filter_engine {engine!r} is not one of {', '.join(ENGINES)}")
        return cls(site, kind, d["policy"], pairs("filter_params"),
                   pairs("control"), pairs("executor"), d["init_window_s"],
                   d["max_suspect_fixes"], engine)


@dataclass(frozen=True, slots=True)
class RangeResult:
    """One range as the navigation core judged it."""

    t_s: float
    assessment: RangeAssessment
    innovation: RangeInnovation | None
    verdict: RangeVerdict


@dataclass(slots=True)
class _Init:
    latest: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    suspect: int = 0


def _verdict(a: RangeAssessment, inn: RangeInnovation | None, status: int) -> RangeVerdict:
    if not a.accepted:
        return RangeVerdict.REJECTED_STATUS if status != 0 else RangeVerdict.REJECTED_POLICY
    if inn is None:
        return RangeVerdict.NOT_USED
    if inn.reason is EkfReason.GATE_REOPENED:
        return RangeVerdict.GATE_REOPENED
    if inn.reason in _ACCEPTED:
        return RangeVerdict.ACCEPTED
    if inn.reason is EkfReason.GATE:
        return RangeVerdict.REJECTED_GATE
    return RangeVerdict.NOT_USED


class Navigator:
    """See the module docstring."""

    def __init__(self, settings: NavSettings, log: RunLog | None = None) -> None:
        self.settings = settings
        self.site = settings.site
        self.log = log
        self.policy = POLICIES[settings.policy]
        self.executor = MissionExecutor(ExecutorParams(**kwargs(settings.executor)),
                                        ControlParams(**kwargs(settings.control)))
        self.ekf: RangeEkf | None = None
        self.thesis: ThesisPipeline | None = None
        if settings.filter_kind == "thesis":
            # Imported here: filterpy (and its scipy.stats) only for the thesis filter.
            from rover_tui.nav.kf_thesis import ThesisPipeline

            self.thesis = ThesisPipeline(self.site, policy=self.policy)
        else:
            self.ekf = RangeEkf(self.site, EkfParams(**kwargs(settings.filter_params)),
                                engine=settings.filter_engine)
        self._locator = SiteLocator(self.site)
        self._init = _Init()
        # Every anchor of a 3- or 4-anchor site; any 4 of a larger one (some may be far).
        self._need = min(len(self.site.anchors), 4)
        self.latest: dict[int, tuple[float, float, float]] = {}  # accepted: (t, r, sigma)
        self.last_position_t_s: float | None = None
        self.last_imu_t_s: float | None = None
        self.devices_lost: dict[str, str] = {}  # "rcm"/"imu" whose port is gone: why
        self.last_yaw_rad: float | None = None
        self.estimate: Estimate | None = None
        self.wheels: WheelCommand = STOP
        self.output: ExecutorOutput | None = None
        self.events: list[ExecutorEvent] = []
        self.notes: list[str] = []  # navigation messages for the operator (filter started)
        self.leg_end_s: list[float] = []  # when each leg of the running plan ended
        self._leg_index: int | None = None

    # -- inputs ------------------------------------------------------------------------------
    def on_imu(self, t_s: float, yaw_rad: float, packet_counter: int | None = None) -> None:
        if self.log is not None:
            self.log.imu(t_s, yaw_rad, packet_counter)
        self.last_imu_t_s = t_s
        self.last_yaw_rad = yaw_rad
        self.executor.on_imu(t_s, yaw_rad)  # every sample: the yaw filter runs at the IMU rate
        if self.ekf is not None:
            self.ekf.add_imu_yaw(t_s, yaw_rad)

    def on_imu_unused(self, samples: list[UnusedImuSample]) -> None:
        """Samples the IMU session did not use (its filter not valid, a yaw not finite): to
        the log only, so it holds every sample the MTi sent."""
        if self.log is not None:
            for s in samples:
                self.log.imu_unused(s.t_s, s.yaw_rad, s.packet_counter, s.status_word, s.why)

    def on_device(self, t_s: float, device: str, lost: bool, why: str = "") -> None:
        """A device's port was lost (``why``: for the fault a leg that needs it gets at its
        next tick) or is open again (its data then makes it fresh as before). ``device``:
        "rcm" or "imu"."""
        if self.log is not None:
            self.log.record("dev", t_s, dev=device, lost=lost, why=why)
        if lost:
            self.devices_lost[device] = why or f"{device.upper()} lost"
        else:
            self.devices_lost.pop(device, None)

    def on_range(self, t_s: float, t_read_s: float, reading: RangeReading) -> RangeResult:
        a = assess(reading, self.policy)
        inn: RangeInnovation | None = None
        if a.accepted:
            self.latest[a.anchor_id] = (t_s, a.range_m, a.sigma_m)
        if self.ekf is not None:
            if self.ekf.initialized:
                if a.accepted:
                    inn = self.ekf.update_range(t_s, a.anchor_id, a.range_m, a.sigma_m)
                    if inn.accepted:
                        self.last_position_t_s = t_s
            elif a.accepted:
                self._try_init(t_s)
        else:
            assert self.thesis is not None
            fix = self.thesis.add_assessment(t_s, a)
            if fix is not None:
                self.last_position_t_s = fix.t_s
        result = RangeResult(t_s, a, inn, _verdict(a, inn, reading.range_status))
        if self.log is not None:
            raw = _RAW(reading)
            self.log.range(t_s, t_read_s, raw, a.accepted, a.range_m, a.sigma_m, a.reason,
                           None if inn is None else inn.predicted_m,
                           None if inn is None else inn.innovation_m,
                           None if inn is None else inn.nis,
                           "" if inn is None else inn.reason.value, int(result.verdict))
        return result

    def _try_init(self, t_s: float) -> None:
        assert self.ekf is not None
        recent = {a: v for a, v in self.latest.items() if t_s - v[0] <= self.settings.init_window_s}
        if len(recent) < self._need:
            if len(recent) >= 2:
                self._init_at_plan_start(t_s, recent)
            return
        try:
            fix = self._locator.locate({a: v[1] for a, v in recent.items()},
                                       {a: v[2] for a, v in recent.items()}, "auto")
        except GeometryError:
            return
        if fix.suspect and self._init.suspect < self.settings.max_suspect_fixes:
            self._init.suspect += 1
            return
        self.ekf.initialize_from_fix(t_s, fix)
        self.last_position_t_s = t_s
        self.notes.append(f"filter started at ({fix.position[0] * 100:.1f}, "
                          f"{fix.position[1] * 100:.1f}) cm from a fix on {len(recent)} anchors")

    def _init_at_plan_start(self, t_s: float,
                            recent: dict[int, tuple[float, float, float]]) -> None:
        """Too few anchors for a fix (one out of range or off): with a plan loaded whose
        start every recent range agrees with, start the filter there (the operator
        placed the rover as the mission says); the ranges it has then keep it right."""
        assert self.ekf is not None
        plan = self.executor.plan
        if plan is None:
            return
        s = plan.start
        h = self.site.rover_antenna_height_m
        for aid, (_, r_m, _) in recent.items():
            a = self.site.anchor(aid)
            predicted = math.sqrt((a.x_m - s.x_m) ** 2 + (a.y_m - s.y_m) ** 2 + (a.z_m - h) ** 2)
            if abs(r_m - predicted) > START_AGREEMENT_M:
                return
        var = START_PRIOR_STD_M**2
        self.ekf.initialize(t_s, s.x_m, s.y_m, position_cov_m2=np.diag([var, var]))
        self.last_position_t_s = t_s
        self.notes.append(f"filter started at the plan's start ({s.x_m * 100:.1f}, "
                          f"{s.y_m * 100:.1f}) cm: only {len(recent)} anchors answer, the "
                          "ranges agree with it")

    def on_plan(self, t_s: float, plan_id: int, data: bytes) -> CommandResult:
        """Decode, plan and load a plan the link verified (CRC-32 = ``plan_id``)."""
        result = self._load(t_s, plan_id, data)
        if result.accepted and self.ekf is not None and not self.ekf.initialized:
            self._try_init(t_s)
        self.events.extend(result.events)
        if self.log is not None:
            self.log.record("plan", t_s, id=plan_id, data=data.hex(), ok=result.accepted,
                            why=result.reason)
        return result

    def _load(self, t_s: float, plan_id: int, data: bytes) -> CommandResult:
        state = self.executor.state
        try:
            mission = decode_plan(data)
            start: Pose2D | None = None
            if mission.start is None:
                est = self.estimate
                if est is None or est.heading_rad is None:
                    return CommandResult(False, "the mission has no start and the rover does "
                                         "not know its position and heading yet", state)
                start = Pose2D(est.x_m, est.y_m, est.heading_rad)
            plan = plan_path(mission, start, site=self.site)
        except MissionError as exc:
            return CommandResult(False, "; ".join(str(i) for i in exc.issues), state)
        if mission_plan_id(mission) != plan_id:
            return CommandResult(False, "the plan bytes are not in canonical form", state)
        return self.executor.load(plan, plan_id, t_s)

    def on_command(self, t_s: float, cmd: OperatorCommand, plan_id: int | None,
                   source: str = "host") -> CommandResult:
        result = self.executor.command(cmd, t_s, plan_id)
        if cmd is OperatorCommand.ESTOP:
            self.estop_now(t_s)
        if (result.accepted and cmd is OperatorCommand.START and self.ekf is not None
                and self.ekf.initialized and not self.ekf.heading_known
                and self.executor.plan is not None):
            est = self.ekf.estimate(t_s)
            self.ekf.initialize(t_s, est.x_m, est.y_m,
                                heading_rad=self.executor.plan.start.heading_rad,
                                position_cov_m2=np.asarray(est.cov)[:2, :2])
            self.notes.append("heading taken from the plan's start")
        if result.accepted and cmd is OperatorCommand.START:
            self.leg_end_s = []
            self._leg_index = None
        self.events.extend(result.events)
        if self.log is not None:
            self.log.record("op", t_s, cmd=cmd.name, plan=plan_id, src=source,
                            ok=result.accepted, why=result.reason)
        return result

    # -- control cycle ------------------------------------------------------------------------
    def tick(self, t_s: float) -> ExecutorOutput:
        est: Estimate | None = None
        if self.ekf is not None:
            if self.ekf.initialized:
                est = self.ekf.estimate(t_s)
        elif self.thesis is not None and self.thesis.tracker.fixes:
            est = self.thesis.estimate(t_s)
        lost = self.devices_lost
        health = SensorHealth(self.last_position_t_s, self.last_imu_t_s,
                              lost.get("rcm", ""), lost.get("imu", ""))
        out = self.executor.update(t_s, est, None, health)
        if self.ekf is not None:
            self.ekf.set_wheels(t_s, out.command)
        self.estimate = est
        self.wheels = out.command
        if out.leg_index != self._leg_index:
            if (self._leg_index is not None and out.leg_index == self._leg_index + 1
                    and len(self.leg_end_s) == self._leg_index):
                self.leg_end_s.append(t_s)  # the executor handed over to the next leg
            self._leg_index = out.leg_index
        if out.state is RunState.COMPLETED and self._leg_index is not None \
                and len(self.leg_end_s) == self._leg_index:
            self.leg_end_s.append(t_s)
        self.output = out
        self.events.extend(out.events)
        if self.log is not None:
            self.log.tick(t_s, estimate_row(est), out.command.left_pct, out.command.right_pct,
                          int(out.state))
        return out

    def estop_now(self, t_s: float) -> None:
        """Motors off at once (the e-stop took effect; the next tick confirms it)."""
        self.wheels = STOP
        if self.ekf is not None:
            self.ekf.set_wheels(t_s, STOP)

    @property
    def state(self) -> RunState:
        return self.executor.state

    def latest_fix(self, now_s: float,
                   max_age_s: float = 1.0) -> tuple[float, float, float] | None:
        """(x, y, age): the ``lls`` multilateration fix from the latest accepted range of
        each anchor (the telemetry's raw fix), and the age of its oldest range."""
        if self.thesis is not None:
            f = self.thesis.last_fix
            return None if f is None else (float(f.fix.position[0]), float(f.fix.position[1]),
                                           now_s - f.t_s)
        recent = {a: v for a, v in self.latest.items() if now_s - v[0] <= max_age_s}
        if len(recent) < 3:
            return None
        try:
            x, y = self._locator.lls_point({a: v[1] for a, v in recent.items()})
        except GeometryError:
            return None
        return x, y, now_s - max(v[0] for v in recent.values())


def estimate_row(est: Estimate | None) -> tuple[float, ...] | None:
    """The logged form of an estimate (what replay compares, exactly)."""
    if est is None:
        return None
    nan = math.nan
    cov = est.cov
    # Estimate.position_std_m, with math.sqrt (correctly rounded, as numpy's: the same bits)
    sx, sy = math.sqrt(float(cov[0, 0])), math.sqrt(float(cov[1, 1]))
    return (est.x_m, est.y_m, est.vx_m_s, est.vy_m_s,
            nan if est.heading_rad is None else est.heading_rad,
            nan if est.yaw_offset_rad is None else est.yaw_offset_rad, sx, sy)
