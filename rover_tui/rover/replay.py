"""``rover-runner --replay LOG``: run the navigation core again on a run's logged inputs.

This module owns the replay: it rebuilds the ``Navigator`` from the log header's nav
settings (site, policy, filter and its parameters, control and executor parameters), feeds
it every logged input in the order the runner handled them (IMU samples, ranges with their
raw RANGE_INFO fields, plans, operator commands, control ticks) and compares each tick's
estimate and wheel command with the logged ones. The navigation core is deterministic and
the log keeps its inputs exactly (``repr``) and a CRC-32 of each tick's exact estimate and
command, so a replay of an unchanged core reproduces every one bit for bit: any difference
means the core (or its parameters) changed, which is what a replay is for. With ground
truth in the log (simulation) it also reports how far the logged and the replayed
estimates were from it.

A log can hold several runs (a runner appends to an existing log; each run starts at its
``hdr`` record). Each is replayed on its own, with a fresh ``Navigator`` built from its own
header, and reported on its own (``ReplayReport.runs``, and a line per run in ``notes``:
"run 2 of 2 (lines 5772-16816): 959 ticks, reproduced exactly"); the report's totals add
them up, and it is exact only if every run is. A header with nothing after it is a run with
nothing to replay.

Every field a replay reads is checked where its record becomes an input: a missing field or
one of the wrong type is a ``LogError`` naming the file, the line, the kind and the field
(``run.jsonl, line 3000: rng record: field 't' must be a number, got "abc"``), as is a
header of another log version (``runlog.LOG_VERSION``). A ``null`` IMU yaw is a NaN the
runner was given (the log writes non-finite numbers as ``null``), and so is replayed.
Records of a kind this replay does not know are skipped and listed in ``notes``, as the
log format allows a newer runner to add kinds that carry no navigation input (see
``runlog``); if one did carry some, the tick comparison shows it.
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rover_tui.errors import RoverError
from rover_tui.link.rcm import RangeInfo
from rover_tui.nav.types import OperatorCommand
from rover_tui.rover.navigator import Navigator, NavSettings, estimate_row
from rover_tui.rover.runlog import (
    LOG_VERSION,
    RAW_FIELDS,
    LogError,
    LogRead,
    read_log,
    tick_digest,
)

# Kinds a replay knows but feeds nothing from: "truth" is compared with, the rest is for
# people. Any other kind besides the inputs is unknown (a newer runner's): skipped, noted.
_NO_INPUT_KINDS = frozenset({"hdr", "param", "ev", "truth", "end", "auth", "imu_unused"})
_LINES_LISTED = 5  # per unknown kind, in its note


@dataclass(slots=True)
class ReplayReport:
    """One run's replay, or (``replay``'s result) the totals of a log's runs, in ``runs``."""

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
    first_mismatch_line: int | None = None
    torn_tail: bool = False
    final_state: str = ""
    logged_truth_rmse_m: float | None = None
    replay_truth_rmse_m: float | None = None
    truth_ticks: int = 0  # ticks compared with ground truth (weights the RMS of several runs)
    first_line: int = 0  # the lines of the log replayed (1-based, inclusive)
    last_line: int = 0
    notes: list[str] = field(default_factory=list)
    runs: list[ReplayReport] = field(default_factory=list)

    @property
    def exact(self) -> bool:
        return not (self.estimate_mismatches or self.command_mismatches
                    or self.state_mismatches)

    def as_dict(self) -> dict[str, Any]:
        def r(v: float | None, k: int = 6) -> float | None:
            return None if v is None else round(v, k)

        d = {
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
            "first_mismatch_line": self.first_mismatch_line,
            "lines": [self.first_line, self.last_line], "notes": self.notes,
        }
        if len(self.runs) > 1:  # one run: its report is this one
            d["runs"] = [run.as_dict() for run in self.runs]
        return d


# -- fields -------------------------------------------------------------------------------
class _FieldError(Exception):
    """A field a replay reads is missing or unusable; ``_replay_run`` adds where it is."""


_MISSING: Any = object()


def _got(value: Any) -> str:
    text = json.dumps(value)  # as it is in the file
    return text if len(text) <= 40 else text[:36] + " ..."


def _wrong(name: str, expected: str, value: Any) -> _FieldError:
    if value is _MISSING:
        return _FieldError(f"field {name!r} is missing")
    return _FieldError(f"field {name!r} must be {expected}, got {_got(value)}")


def _finite(v: Any) -> float | None:
    """``v`` as a float if it is a finite number (``type``: a bool is not one)."""
    if type(v) is float:
        return v if math.isfinite(v) else None
    if type(v) is int and abs(v) < 1e300:
        return float(v)
    return None


def _number(rec: dict[str, Any], name: str) -> float:
    v = rec.get(name, _MISSING)
    x = _finite(v)
    if x is None:
        raise _wrong(name, "a number", v)
    return x


def _typed(rec: dict[str, Any], name: str, kind: type, what: str,
           default: object = _MISSING) -> Any:
    """``rec[name]`` if it is exactly a ``kind`` (``type()``: true is not an integer)."""
    v = rec.get(name, default)
    if type(v) is not kind:
        raise _wrong(name, what, v)
    return v


def _integer(rec: dict[str, Any], name: str) -> int:
    value: int = _typed(rec, name, int, "an integer")
    return value


def _optional_integer(rec: dict[str, Any], name: str) -> int | None:
    v = rec.get(name)
    if v is not None and type(v) is not int:
        raise _wrong(name, "an integer or null", v)
    return v


def _flag(rec: dict[str, Any], name: str) -> bool:
    value: bool = _typed(rec, name, bool, "true or false")
    return value


def _text(rec: dict[str, Any], name: str, default: str | None = None) -> str:
    value: str = _typed(rec, name, str, "a string", _MISSING if default is None else default)
    return value


def _yaw(rec: dict[str, Any]) -> float:
    v = rec.get("yaw", _MISSING)
    if v is None:  # the runner's yaw was NaN (written as null): give the core the same
        return math.nan
    x = _finite(v)
    if x is None:
        raise _wrong("yaw", "a number or null", v)
    return x


def _reading(rec: dict[str, Any]) -> RangeInfo:
    raw = rec.get("raw", _MISSING)
    n = len(RAW_FIELDS)
    if type(raw) is not list:
        raise _wrong("raw", f"a list of {n} integers", raw)
    if len(raw) != n:
        raise _FieldError(f"field 'raw' has {len(raw)} values, expected {n}")
    for name, v in zip(RAW_FIELDS, raw, strict=True):
        if type(v) is not int:
            raise _FieldError(f"field 'raw': {name} must be an integer, got {_got(v)}")
    return RangeInfo(**dict(zip(RAW_FIELDS, raw, strict=True)))


def _logged_row(rec: dict[str, Any]) -> tuple[float, ...] | None:
    """A tick's logged estimate (``e``), ``null`` entries (not finite when logged) as NaN."""
    e = rec.get("e", _MISSING)
    if e is None:
        return None
    if type(e) is list and len(e) == 8:
        row = tuple(math.nan if v is None else _finite(v) for v in e)
        if None not in row:
            return row  # type: ignore[return-value]
    raise _wrong("e", "null or a list of 8 numbers or nulls", e)


def _plan_data(rec: dict[str, Any]) -> bytes:
    data = _text(rec, "data")
    try:
        return bytes.fromhex(data)
    except ValueError:
        raise _wrong("data", "hexadecimal bytes", data) from None


def _command(rec: dict[str, Any]) -> OperatorCommand:
    v = rec.get("cmd", _MISSING)
    if type(v) is str and v in OperatorCommand.__members__:
        return OperatorCommand[v]
    raise _wrong("cmd", "one of " + ", ".join(OperatorCommand.__members__), v)


# -- comparison ---------------------------------------------------------------------------
def _close(logged: tuple[float, ...] | None, row: tuple[float, ...] | None) -> bool:
    """The rounded logged estimate agrees with ``row`` to its 10 um / 1e-5 rad rounding
    (with the digest it decides exactness, and tells an estimate change from a command
    change)."""
    if logged is None or row is None:
        return logged is None and row is None
    for a, b in zip(logged, row, strict=True):
        if math.isnan(a):
            if not math.isnan(b):
                return False
        elif not abs(a - b) <= 6e-6:
            return False
    return True


def _close_pct(logged: tuple[float, float], cmd: tuple[float, float]) -> bool:
    """The logged wheel duties agree with ``cmd`` to their 0.001 % rounding."""
    return all(abs(a - b) <= 6e-4 for a, b in zip(logged, cmd, strict=True))


class _Truth:
    def __init__(self, rows: list[tuple[float, float, float]]) -> None:
        self.t = [r[0] for r in rows]
        self.xy = [(r[1], r[2]) for r in rows]

    def at(self, t_s: float) -> tuple[float, float] | None:
        i = bisect.bisect_left(self.t, t_s)
        if i >= len(self.t) or i == 0:
            return None
        t0, t1 = self.t[i - 1], self.t[i]
        (x0, y0), (x1, y1) = self.xy[i - 1], self.xy[i]
        a = (t_s - t0) / (t1 - t0) if t1 > t0 else 0.0
        return x0 + a * (x1 - x0), y0 + a * (y1 - y0)


# -- replay -------------------------------------------------------------------------------
def replay(path: str | Path) -> ReplayReport:
    """Replay every run of a log; see the module docstring. ``LogError`` for a log that is
    not one. The result adds up the runs; each run's own report is in ``runs``."""
    log = read_log(path)
    spans = log.runs()
    runs = [_replay_run(log, str(path), span) for span in spans]
    runs[-1].torn_tail = log.torn_tail
    total = ReplayReport(str(path), torn_tail=log.torn_tail, final_state=runs[-1].final_state,
                         first_line=1, last_line=len(log.records), runs=runs)
    sq_logged = sq_replay = 0.0
    for n, run in enumerate(runs, 1):
        for name in ("ticks", "ranges", "imu_samples", "commands", "plans",
                     "estimate_mismatches", "command_mismatches", "state_mismatches",
                     "truth_ticks"):
            setattr(total, name, getattr(total, name) + getattr(run, name))
        total.max_position_diff_m = max(total.max_position_diff_m, run.max_position_diff_m)
        if total.first_mismatch_line is None:
            total.first_mismatch_t_s = run.first_mismatch_t_s
            total.first_mismatch_line = run.first_mismatch_line
        if run.logged_truth_rmse_m is not None and run.replay_truth_rmse_m is not None:
            sq_logged += run.logged_truth_rmse_m ** 2 * run.truth_ticks
            sq_replay += run.replay_truth_rmse_m ** 2 * run.truth_ticks
        if len(runs) > 1:
            total.notes.append(f"run {n} of {len(runs)} ({_lines(run)}): {_outcome(run)}")
        total.notes += run.notes
    if len(runs) == 1:  # its own numbers, not recomputed from them (the last bit)
        total.logged_truth_rmse_m = runs[0].logged_truth_rmse_m
        total.replay_truth_rmse_m = runs[0].replay_truth_rmse_m
    elif total.truth_ticks:
        total.logged_truth_rmse_m = math.sqrt(sq_logged / total.truth_ticks)
        total.replay_truth_rmse_m = math.sqrt(sq_replay / total.truth_ticks)
    return total


def _lines(run: ReplayReport) -> str:
    if run.first_line == run.last_line:
        return f"line {run.first_line}"
    return f"lines {run.first_line}-{run.last_line}"


def _outcome(run: ReplayReport) -> str:
    if run.last_line == run.first_line:
        return "a header with nothing to replay"
    if run.ticks == 0:
        return "no control tick to compare (nothing was reproduced or contradicted)"
    if run.exact:
        return f"{run.ticks} ticks, reproduced exactly"
    return f"{run.ticks} ticks, {mismatch_text(run)}"


def mismatch_text(rep: ReplayReport) -> str:
    """``MISMATCH: 3 estimates (max 1.234 mm), 0 commands, 0 states, first at line 681
    (t = 5.400 s)``: a run's, or (the CLI) a whole log's."""
    t = rep.first_mismatch_t_s
    return (f"MISMATCH: {rep.estimate_mismatches} estimates (max "
            f"{rep.max_position_diff_m * 1000:.3f} mm), {rep.command_mismatches} commands, "
            f"{rep.state_mismatches} states, first at line {rep.first_mismatch_line} "
            f"(t = {'?' if t is None else f'{t:.3f}'} s)")


def _replay_run(log: LogRead, path: str, span: range) -> ReplayReport:
    """Replay the records ``span`` of ``log``: one run, from its header."""
    records = log.records
    hdr = records[span.start] if span else None
    if hdr is None or hdr["k"] != "hdr":
        raise LogError(f"{path}: no header record: not a rover-runner log")
    where = f"{path}, line {span.start + 1}"
    if type(hdr.get("v")) is not int or hdr["v"] != LOG_VERSION:  # type(): true == 1
        raise LogError(f"{where}: log version {hdr.get('v')!r}, this replay reads "
                       f"{LOG_VERSION}")
    try:
        settings = NavSettings.from_json(hdr["nav"])
    except KeyError as exc:
        raise LogError(f"{where}: the header's nav settings are unusable: field "
                       f"{exc.args[0]!r} is missing") from None
    except (TypeError, AttributeError) as exc:
        raise LogError(f"{where}: the header's nav settings are unusable: a field has the "
                       f"wrong type ({exc})") from None
    except (ValueError, RoverError) as exc:
        raise LogError(f"{where}: the header's nav settings are unusable: {exc}") from None
    nav = Navigator(settings)
    rep = ReplayReport(path, first_line=span.start + 1, last_line=span.stop)
    i = span.start
    k = "hdr"
    try:
        truth_rows: list[tuple[float, float, float]] = []
        for i in span:
            if records[i]["k"] == "truth":
                rec = records[i]
                k = "truth"
                truth_rows.append((_number(rec, "t"), _number(rec, "x"), _number(rec, "y")))
        truth = _Truth(truth_rows) if len(truth_rows) >= 2 else None
        sq_logged = sq_replay = 0.0
        unknown: dict[str, list[int]] = {}
        for i in span:
            rec = records[i]
            k = rec["k"]
            if k == "imu":
                nav.on_imu(_number(rec, "t"), _yaw(rec), _optional_integer(rec, "pc"))
                rep.imu_samples += 1
            elif k == "rng":
                nav.on_range(_number(rec, "t"), _number(rec, "rt"), _reading(rec))
                rep.ranges += 1
            elif k == "plan":
                nav.on_plan(_number(rec, "t"), _integer(rec, "id"), _plan_data(rec))
                rep.plans += 1
            elif k == "dev":
                nav.on_device(_number(rec, "t"), _text(rec, "dev"), _flag(rec, "lost"),
                              _text(rec, "why", ""))
            elif k == "op":
                nav.on_command(_number(rec, "t"), _command(rec),
                               _optional_integer(rec, "plan"),
                               source=_text(rec, "src", "host"))
                rep.commands += 1
            elif k == "tick":
                t = _number(rec, "t")
                logged = _logged_row(rec)
                digest = _text(rec, "d")
                state = _integer(rec, "s")
                logged_lr = (_number(rec, "l"), _number(rec, "r"))
                out = nav.tick(t)
                rep.ticks += 1
                row = estimate_row(nav.estimate)
                cmd = (out.command.left_pct, out.command.right_pct)
                bad = False
                # The digest is the exact check; the rounded fields people (and the TUI's
                # replay, the CSV export) read must agree with it too, or the line was edited.
                estimate_ok = _close(logged, row)
                if (tick_digest(row, *cmd) != digest or not estimate_ok
                        or not _close_pct(logged_lr, cmd)):
                    bad = True
                    if not estimate_ok:
                        rep.estimate_mismatches += 1
                    else:
                        rep.command_mismatches += 1
                    if logged is not None and row is not None:
                        d = math.hypot(row[0] - logged[0], row[1] - logged[1])
                        if math.isfinite(d):
                            rep.max_position_diff_m = max(rep.max_position_diff_m, d)
                if int(out.state) != state:
                    rep.state_mismatches += 1
                    bad = True
                if bad and rep.first_mismatch_line is None:
                    rep.first_mismatch_t_s = t
                    rep.first_mismatch_line = i + 1
                if (truth is not None and logged is not None and row is not None
                        and math.isfinite(logged[0] + logged[1] + row[0] + row[1])):
                    p = truth.at(t)
                    if p is not None:
                        rep.truth_ticks += 1
                        sq_logged += (logged[0] - p[0]) ** 2 + (logged[1] - p[1]) ** 2
                        sq_replay += (row[0] - p[0]) ** 2 + (row[1] - p[1]) ** 2
            elif k not in _NO_INPUT_KINDS:
                unknown.setdefault(k, []).append(i + 1)
    except _FieldError as exc:
        raise LogError(f"{path}, line {i + 1}: {k} record: {exc}") from None
    nav.events.clear()
    rep.final_state = nav.state.name
    if rep.truth_ticks:
        rep.logged_truth_rmse_m = math.sqrt(sq_logged / rep.truth_ticks)
        rep.replay_truth_rmse_m = math.sqrt(sq_replay / rep.truth_ticks)
    last = records[span.stop - 1] if span else None
    if last is not None and last["k"] != "end":
        last_t = last.get("t")
        when = f", t = {last_t:.3f} s" if isinstance(last_t, (int, float)) else ""
        rep.notes.append(f"the run has no end record: the runner was killed or crashed "
                         f"(its last record is line {span.stop}{when})")
    for kind, lines in unknown.items():
        shown = ", ".join(map(str, lines[:_LINES_LISTED]))
        rest = ", ..." if len(lines) > _LINES_LISTED else ""
        rep.notes.append(f"skipped {len(lines)} record{'s' if len(lines) > 1 else ''} of "
                         f"unknown kind {kind!r} (line{'s' if len(lines) > 1 else ''} "
                         f"{shown}{rest})")
    return rep
