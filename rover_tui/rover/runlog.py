"""The run log: append-only JSON lines, flushed in whole lines every 0.1 s, read back tolerantly.

This module owns the log's file format. One JSON object per line, ``"k"`` naming the
record kind and ``"t"`` its time (s, on the runner's clock; measurement time for ranges
and IMU samples)::

    hdr    version, software, boot id, nav settings (site, policy, filter, params), sim;
           ``utc``: the date and time at its ``t`` (wall time of any record: utc + t - t_hdr)
    dev    an RCM / IMU port lost or open again (an input of the navigation core)
    rng    a range: raw RANGE_INFO fields, the policy's assessment, the filter's innovation
    imu    an IMU sample: yaw (rad), packet counter
    imu_unused  an IMU sample not used (``why``: "filter": the status word ``sw`` says the
           MTi's filter is not valid; "yaw": not finite, written null); not an input
    tick   a control cycle: estimate (or none), wheel command, executor state
    op     an operator command (from the host, or the link-loss policy) and its result
    plan   plan bytes received (hex) and whether they were loaded
    param  a parameter change
    ev     an event (executor, devices, link), as sent to the host
    truth  ground truth (simulation only)
    auth   a host frame the link refused (reason, counter, message type)
    end    clean shutdown

A file can hold several runs: a runner appends to an existing log (it never destroys one),
so each run starts at its ``hdr`` record and ends before the next one (``LogRead.runs``).

``LOG_VERSION`` (the header's ``v``) changes whenever a replay of the previous version could
not reproduce a new log: a field of a kind changes its meaning, or a new kind carries
navigation inputs. A kind that carries none (as ``auth``) may be added without a change, so
a replay skips kinds it does not know, and says so.

Inputs (measurement times, raw RANGE_INFO fields, IMU yaw, command times) are written
with ``repr``, which round-trips floats exactly, so a replay feeds the navigation core the
very same numbers; outputs are rounded for people, and each tick carries a CRC-32 of its
exact estimate and wheel command, so a replay can check it reproduced them bit for bit.
The hot records (rng, imu, tick) are formatted by hand: the runner writes ~216 lines/s
(~30 kB/s) and must stay cheap on a 1 GHz Cortex-A8.

Crash safety: records are collected as whole lines and written with one ``write`` per
flush, so the runner never leaves half a line of its own in the file (only the kernel can:
a full disk, or a kill in the middle of a large write). ``flush_due`` (every control tick)
writes at the first tick ``FLUSH_INTERVAL_S`` (0.1 s: every tick at the 10 Hz cruise rate,
every fifth at the 50 Hz fine rate: ~10 writes a second) after the last write, and at the
next tick after any rare record (header, operator command, plan, parameter, event, end).
So a crash or a kill loses at most the last 0.1 s of ranges, IMU samples and ticks, never
an operator command or an event from an earlier tick; ``close`` writes everything. No
fsync, which would stall the loop on an SD card: a power cut can additionally lose what
the kernel had not written back, but never leaves a hole.
A failed write (a full disk, an SD card remounted read-only, a pulled USB stick) stops
the log, not the run: ``failure`` says why (the runner tells the operator once, as
``LOG.FAILED``), the file keeps the records written before (it may end in a torn line),
and nothing more is written to it, so it stays a valid prefix; ``dropped`` counts the
records lost. (At start-up the header's write failing is the runner's error instead.)
``read_log`` accepts a torn last line and reports it; a bad line anywhere else is
corruption (``LogError``). So ``records[i]`` is line ``i + 1`` of the file, which lets a
reader name the line of a record it cannot use.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rover_tui.errors import RoverError

LOG_VERSION = 1
FLUSH_INTERVAL_S = 0.1  # see "Crash safety" above
_MAX_PENDING = 512  # lines (~2 s of a run): written at once, whatever the interval


class LogError(RoverError):
    """A log that is not a valid prefix of a run log."""


def _f(x: float | None) -> str:
    """A JSON number (``repr``: exact round trip), ``null`` for None, NaN/inf as null."""
    if x is None or not math.isfinite(x):
        return "null"
    return repr(float(x))


_FIXED = {d: f"%.{d}f" for d in range(10)}  # %-format: ~30 % cheaper than f"{x:.{d}f}"


def _r(x: float | None, digits: int) -> str:
    """A rounded JSON number for informational fields (not replay inputs)."""
    if x is None or not math.isfinite(x):
        return "null"
    return _FIXED[digits] % x


_ROW5 = {n: "[" + ",".join(["%.5f"] * n) + "]" for n in (8,)}


def _row5(values: tuple[float, ...]) -> str:
    """``[_r(v, 5), ...]`` for a row: one %-format for the whole row (a third of the cost),
    per value only when one is not finite ("nan"/"inf" contain an "n"; digits do not)."""
    fmt = _ROW5.get(len(values))
    if fmt is not None:
        text = fmt % values
        if "n" not in text:
            return text
    return "[" + ",".join([_r(v, 5) for v in values]) + "]"


def utc_now() -> str:
    """The wall-clock time for a header's ``utc`` (ISO 8601, ms): record times ``t`` are
    the runner's monotonic clock (virtual in simulation), so the header ties its own ``t``
    to the date and time, for matching a log with a video or a lab notebook."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


class RunLog:
    """Appends records to one file; ``flush_due(now_s)`` at every control tick."""

    def __init__(self, path: str | Path, flush_interval_s: float = FLUSH_INTERVAL_S) -> None:
        self.path = Path(path)  # its folder must exist: a typo is an error, not a new folder
        _drop_torn_tail(self.path)
        # Unbuffered: the lines are buffered here, as whole lines (see "Crash safety").
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT,
                                       0o644)
        self.flush_interval_s = flush_interval_s
        self.lines = 0
        self._pending: list[str] = []
        self._urgent = False  # a rare record is pending: flush at the next flush_due
        self._flushed_s = -math.inf
        self._why: dict[str, str] = {}
        self.failure: str | None = None  # why writing stopped (see "A failed write")
        self.os_error = ""  # the OS's reason for it
        self.dropped = 0  # lines lost to the failure: unwritten then, or recorded since

    @property
    def closed(self) -> bool:
        return self._fd is None

    def _put(self, line: str) -> None:
        if self._fd is not None:
            pending = self._pending
            pending.append(line)
            self.lines += 1
            if len(pending) >= _MAX_PENDING:
                self.flush()
        elif self.failure is not None:
            self.dropped += 1

    def record(self, kind: str, t_s: float, **fields: Any) -> None:
        """A general record (rare kinds): ``{"k": kind, "t": t_s, **fields}``."""
        body = {"k": kind, "t": t_s, **fields}
        self._put(json.dumps(body, separators=(",", ":"), allow_nan=False, default=str) + "\n")
        self._urgent = True

    def imu(self, t_s: float, yaw_rad: float, packet_counter: int | None) -> None:
        pc = "null" if packet_counter is None else str(packet_counter)
        self._put(f'{{"k":"imu","t":{_f(t_s)},"yaw":{_f(yaw_rad)},"pc":{pc}}}\n')

    def imu_unused(self, t_s: float, yaw_rad: float, packet_counter: int | None,
                   status_word: int | None, why: str) -> None:
        """An IMU sample the runner did not use (``why``: "filter", "yaw"); not an input."""
        pc = "null" if packet_counter is None else str(packet_counter)
        sw = "null" if status_word is None else str(status_word)
        self._put(f'{{"k":"imu_unused","t":{_f(t_s)},"yaw":{_f(yaw_rad)},"pc":{pc},'
                  f'"sw":{sw},"why":{json.dumps(why)}}}\n')

    def range(self, t_s: float, t_read_s: float, raw: tuple[int, ...], accepted: bool,
              range_m: float, sigma_m: float, why: str, predicted_m: float | None,
              innovation_m: float | None, nis: float | None, filt: str, verdict: int) -> None:
        """``raw``: the RANGE_INFO fields of ``RAW_FIELDS`` in that order. The measurement
        time and the raw fields (the replay's inputs) are exact; the assessment and the
        innovation (outputs, recomputed by a replay) are rounded to 0.1 mm."""
        raw_text = ",".join(map(str, raw))
        why_json = self._why.get(why)
        if why_json is None:
            why_json = json.dumps(why)
            if len(self._why) < 256:  # a handful of reasons repeat
                self._why[why] = why_json
        self._put(
            f'{{"k":"rng","t":{_f(t_s)},"rt":{_r(t_read_s, 6)},"raw":[{raw_text}],'
            f'"ok":{"true" if accepted else "false"},"r":{_r(range_m, 4)},'
            f'"s":{_r(sigma_m, 4)},"why":{why_json},"pred":{_r(predicted_m, 4)},'
            f'"inn":{_r(innovation_m, 4)},"nis":{_r(nis, 3)},"f":"{filt}","v":{verdict}}}\n'
        )

    def tick(self, t_s: float, est: tuple[float, ...] | None, left_pct: float,
             right_pct: float, state: int) -> None:
        """``est``: (x, y, vx, vy, heading or nan, yaw offset or nan, std_x, std_y), written
        rounded (10 um, 1e-5 rad) for people; ``d`` is a CRC-32 of the exact estimate and
        command, which a replay must reproduce bit for bit."""
        e = "null" if est is None else _row5(est)
        self._put(f'{{"k":"tick","t":{_f(t_s)},"e":{e},"l":{_r(left_pct, 3)},'
                  f'"r":{_r(right_pct, 3)},"s":{state},'
                  f'"d":"{tick_digest(est, left_pct, right_pct)}"}}\n')

    def flush_due(self, now_s: float) -> None:
        """A control tick: flush if a rare record is pending or ``flush_interval_s`` has
        passed since the last flush (on the caller's clock)."""
        if self._urgent or now_s - self._flushed_s >= self.flush_interval_s:
            self._flushed_s = now_s
            self.flush()

    def flush(self) -> None:
        """Write every pending line now, in one ``write`` (whole lines only)."""
        self._urgent = False
        if self._fd is None or not self._pending:
            return
        data = "".join(self._pending).encode("utf-8")
        self._pending.clear()
        view = memoryview(data)
        try:
            while view:  # a regular file takes it all; a pipe may take it in parts
                view = view[os.write(self._fd, view):]
        except OSError as exc:
            self._fail(exc, bytes(view).count(b"\n"))

    def _fail(self, exc: OSError, unwritten_lines: int) -> None:
        self.os_error = exc.strerror or str(exc)
        written = self.lines - unwritten_lines
        self.failure = (f"{self.path}: cannot write the run log ({self.os_error}); logging "
                        f"stopped after {written} record{'' if written == 1 else 's'}, "
                        "the run goes on")
        self.dropped += unwritten_lines
        fd, self._fd = self._fd, None
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)

    def close(self) -> None:
        try:
            self.flush()  # a failure closes the file itself
        finally:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None


_DOUBLES = {n: struct.Struct(f"<{n}d") for n in (2, 10)}  # no estimate; 8 + 2 values


def tick_digest(est: tuple[float, ...] | None, left_pct: float, right_pct: float) -> str:
    """CRC-32 (hex) of the exact bytes of an estimate row and a wheel command."""
    values = (*(est or ()), left_pct, right_pct)
    st = _DOUBLES.get(len(values)) or struct.Struct(f"<{len(values)}d")
    return f"{zlib.crc32(st.pack(*values)):08x}"


def _drop_torn_tail(path: Path) -> None:
    """Cut an unterminated last line (a crash mid-write) before appending a new run."""
    if not path.is_file():  # new, or a pipe / device (e.g. a FIFO a tool reads)
        return
    try:
        with open(path, "r+b") as f:
            size = f.seek(0, 2)
            if size == 0:
                return
            f.seek(max(0, size - 65536))
            chunk = f.read()
            if chunk.endswith(b"\n"):
                return
            cut = chunk.rfind(b"\n")
            f.truncate(size - len(chunk) + cut + 1 if cut >= 0 else 0)
    except FileNotFoundError:
        return


# RANGE_INFO fields kept in a "rng" record's "raw" list, in this order.
RAW_FIELDS = (
    "msg_id", "responder_id", "range_status", "antenna_mode", "stopwatch_ms", "prm_mm",
    "cre_mm", "fre_mm", "prm_err_mm", "cre_err_mm", "fre_err_mm", "frv_mm_s",
    "frv_err_mm_s", "measurement_type", "req_led_flags", "resp_led_flags", "noise",
    "vpeak", "coarse_tof_bins", "timestamp_ms",
)


@dataclass(frozen=True, slots=True)
class LogRead:
    """What ``read_log`` found: the records (``records[i]`` is line ``i + 1``), and whether
    the last line was torn."""

    records: list[dict[str, Any]]
    torn_tail: bool
    path: Path

    def of_kind(self, kind: str) -> Iterator[dict[str, Any]]:
        return (r for r in self.records if r.get("k") == kind)

    def runs(self) -> list[range]:
        """The indices of each run's records, in order: a run starts at its ``hdr`` record
        (``--log`` appends). Records before the first header, if any, form the first run
        (one with no header: not a runner's log). Never empty: an empty log is one empty
        run."""
        starts = [i for i, r in enumerate(self.records) if r["k"] == "hdr"]
        if not starts or starts[0] != 0:
            starts.insert(0, 0)
        return [range(a, b) for a, b in zip(starts, [*starts[1:], len(self.records)],
                                            strict=True)]


def read_log(path: str | Path) -> LogRead:
    """Every complete record of a log; a torn (unterminated or unparsable) last line is
    dropped and reported, a bad line before it raises ``LogError``."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise LogError(f"{p}: cannot read the log: {exc.strerror}") from None
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    records: list[dict[str, Any]] = []
    torn = bool(tail)
    for i, raw in enumerate(lines):
        try:
            rec = json.loads(raw)
        except ValueError as exc:
            raise LogError(f"{p}: line {i + 1} is not a log record ({exc})") from None
        if not isinstance(rec, dict) or not isinstance(rec.get("k"), str):
            raise LogError(f'{p}: line {i + 1} is not a log record (not an object with a "k" '
                           "string naming its kind)")
        records.append(rec)
    return LogRead(records, torn, p)
