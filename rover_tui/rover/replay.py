"""``rover-runner --replay LOG``: run the navigation core again on a run's logged inputs.

This module owns the replay: it rebuilds the ``Navigator`` from the log header's nav
settings (site, policy, filter and its parameters, control and executor parameters), feeds
it every logged input in the order the runner handled them (IMU samples, ranges with their
raw RANGE_INFO fields, plans, operator commands, control ticks) and compares each tick's
estimate and wheel command with the logged ones. The navigation core is deterministic and
the log keeps its inputs exactly (``repr``) and a CRC-32 of each tick's exact estimate and
command, so a replay of an unchanged core reproduces every one bit for bit: any difference
means the core (or its parameters) changed, which is what a replay is for. With ground truth in the log (simulation) it also reports how far
the logged and the replayed estimates were from it.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rover_tui.errors import RoverError
from rover_tui.link.rcm import RangeInfo
from rover_tui.nav.types import OperatorCommand
from rover_tui.rover.navigator import Navigator, NavSettings, estimate_row
from rover_tui.rover.runlog import LOG_VERSION, RAW_FIELDS, LogError, read_log, tick_digest


@dataclass(slots=True)
class ReplayReport:
    path: str
    ticks: int = 0
    ranges: int = 0
    imu_samples: int = 0
    commands: int = 0
    plans: int = 0
    estimate_mismatches: int = 0
    command_mismatches: int = 0
    state_mismatches: int = 0
    max_position_diff_m: float = 0.0
    first_mismatch_t_s: float | None = None
    torn_tail: bool = False
    final_state: str = ""
    logged_truth_rmse_m: float | None = None
    replay_truth_rmse_m: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def exact(self) -> bool:
        return not (self.estimate_mismatches or self.command_mismatches
                    or self.state_mismatches)

    def as_dict(self) -> dict[str, Any]:
        def r(v: float | None, k: int = 6) -> float | None:
            return None if v is None else round(v, k)

        return {
            "log": self.path, "exact": self.exact, "ticks": self.ticks, "ranges": self.ranges,
            "imu_samples": self.imu_samples, "commands": self.commands, "plans": self.plans,
            "estimate_mismatches": self.estimate_mismatches,
            "command_mismatches": self.command_mismatches,
            "state_mismatches": self.state_mismatches,
            "max_position_diff_mm": r(self.max_position_diff_m * 1000.0, 3),
            "first_mismatch_t_s": self.first_mismatch_t_s, "torn_tail": self.torn_tail,
            "final_state": self.final_state,
            "logged_truth_rmse_cm": r(None if self.logged_truth_rmse_m is None
                                      else self.logged_truth_rmse_m * 100.0, 3),
            "replay_truth_rmse_cm": r(None if self.replay_truth_rmse_m is None
                                      else self.replay_truth_rmse_m * 100.0, 3),
        }


def _reading(raw: list[int]) -> RangeInfo:
    if len(raw) != len(RAW_FIELDS):
        raise LogError(f"a range record has {len(raw)} raw fields, expected {len(RAW_FIELDS)}")
    return RangeInfo(**dict(zip(RAW_FIELDS, raw, strict=True)))


def _close(logged: list[float | None] | None, row: tuple[float, ...] | None) -> bool:
    """The rounded logged estimate agrees with ``row`` to its 10 um / 1e-5 rad rounding
    (the digest decides exactness; this tells an estimate change from a command change)."""
    if logged is None or row is None:
        return logged is None and row is None
    for a, b in zip(logged, row, strict=True):
        if a is None:
            if not math.isnan(b):
                return False
        elif not abs(a - b) <= 6e-6:
            return False
    return True


class _Truth:
    def __init__(self, rows: list[dict[str, Any]]) -> None:
        self.t = [float(r["t"]) for r in rows]
        self.xy = [(float(r["x"]), float(r["y"])) for r in rows]

    def at(self, t_s: float) -> tuple[float, float] | None:
        i = bisect.bisect_left(self.t, t_s)
        if i >= len(self.t) or i == 0:
            return None
        t0, t1 = self.t[i - 1], self.t[i]
        (x0, y0), (x1, y1) = self.xy[i - 1], self.xy[i]
        a = (t_s - t0) / (t1 - t0) if t1 > t0 else 0.0
        return x0 + a * (x1 - x0), y0 + a * (y1 - y0)


def replay(path: str | Path) -> ReplayReport:
    """Replay one log; see the module docstring. ``LogError`` for a log that is not one."""
    log = read_log(path)
    hdr = log.header
    if hdr is None:
        raise LogError(f"{path}: no header record: not a rover-runner log")
    if hdr.get("v") != LOG_VERSION:
        raise LogError(f"{path}: log version {hdr.get('v')!r}, this replay reads {LOG_VERSION}")
    try:
        settings = NavSettings.from_json(hdr["nav"])
    except (KeyError, TypeError, ValueError, RoverError) as exc:
        raise LogError(f"{path}: the header's nav settings are unusable: {exc}") from None
    nav = Navigator(settings)
    rep = ReplayReport(str(path), torn_tail=log.torn_tail)
    truth_rows = [r for r in log.records if r["k"] == "truth"]
    truth = _Truth(truth_rows) if len(truth_rows) >= 2 else None
    sq_logged = sq_replay = 0.0
    n_truth = 0
    for rec in log.records[1:]:
        k = rec["k"]
        t = float(rec["t"])
        if k == "imu":
            nav.on_imu(t, float(rec["yaw"]), rec.get("pc"))
            rep.imu_samples += 1
        elif k == "rng":
            nav.on_range(t, float(rec["rt"]), _reading(rec["raw"]))
            rep.ranges += 1
        elif k == "plan":
            nav.on_plan(t, int(rec["id"]), bytes.fromhex(rec["data"]))
            rep.plans += 1
        elif k == "op":
            cmd = OperatorCommand[rec["cmd"]]
            nav.on_command(t, cmd, rec.get("plan"), source=rec.get("src", "host"))
            rep.commands += 1
        elif k == "tick":
            out = nav.tick(t)
            rep.ticks += 1
            row = estimate_row(nav.estimate)
            logged = rec["e"]
            bad = False
            same = tick_digest(row, out.command.left_pct, out.command.right_pct) == rec["d"]
            if not same:
                bad = True
                if (logged is None) != (row is None) or not _close(logged, row):
                    rep.estimate_mismatches += 1
                else:
                    rep.command_mismatches += 1
                if logged is not None and row is not None:
                    d = math.hypot(row[0] - logged[0], row[1] - logged[1])
                    rep.max_position_diff_m = max(rep.max_position_diff_m, d)
            if int(out.state) != rec["s"]:
                rep.state_mismatches += 1
                bad = True
            if bad and rep.first_mismatch_t_s is None:
                rep.first_mismatch_t_s = t
            if truth is not None and logged is not None and row is not None:
                p = truth.at(t)
                if p is not None:
                    n_truth += 1
                    sq_logged += (logged[0] - p[0]) ** 2 + (logged[1] - p[1]) ** 2
                    sq_replay += (row[0] - p[0]) ** 2 + (row[1] - p[1]) ** 2
    nav.events.clear()
    rep.final_state = nav.state.name
    if n_truth:
        rep.logged_truth_rmse_m = math.sqrt(sq_logged / n_truth)
        rep.replay_truth_rmse_m = math.sqrt(sq_replay / n_truth)
    return rep
