"""Replaying session logs: list them, play one back into a fresh session, export CSV.

A ``LogPlayer`` feeds the recorded port bytes of a ``host.recorder`` log into a new,
read-only ``HostSession`` at playback time (play, pause, seek, speed), so the Live screen
shows a past run through exactly the code that showed it live. It is sans-I/O like the
session: the caller passes the wall clock (``wall_s``) and the player maps it to log time.
Seeking backwards rebuilds the session from the start (the endpoint's replay protection
and link timers only run forwards).

The bytes are verified with the operator's key, as they were live; ``key_matches`` says
whether the log was recorded with the same key (its header carries a hash of the key).
Operator actions are recovered from the recorded host frames and shown as event rows.
``export_csv`` writes the trajectory (time, position, heading, state, step, raw fix).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from rover_tui.errors import RoverError
from rover_tui.host.recorder import LOG_FORMAT, LOG_SUFFIX, LogHeader, key_id
from rover_tui.host.session import HostSession
from rover_tui.host.view import EventSource, RoverView
from rover_tui.link.hostlink import Command, LinkDecoder, LinkFrame, LogLevel, UploadBegin
from rover_tui.link.hostlink_host import COUNTER_RESTART_MARGIN
from rover_tui.link.hostlink_session import HostEvent, TelemetryReceived
from rover_tui.link.transport import LinkState
from rover_tui.link.xbee import TransmitRequest, Tx16Request, Tx64Request, XbeeDecoder

__all__ = [
    "CSV_COLUMNS",
    "SPEEDS",
    "LogFormatError",
    "LogInfo",
    "LogPlayer",
    "LogRecord",
    "SessionLog",
    "export_csv",
    "list_logs",
    "read_log",
]

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
CSV_COLUMNS = ("t_s", "rover_time_ms", "x_m", "y_m", "heading_deg", "state", "step",
               "step_count", "fix_x_m", "fix_y_m", "fix_age_ms")


class LogFormatError(RoverError):
    """A file that is not a session log, or a damaged line in one (file and line)."""


@dataclass(frozen=True, slots=True)
class LogRecord:
    t_s: float
    kind: Literal["rx", "tx", "port"]
    data: bytes = b""
    state: str = ""
    detail: str = ""


@dataclass(frozen=True, slots=True)
class SessionLog:
    path: Path
    header: LogHeader
    records: tuple[LogRecord, ...]
    truncated_tail: bool  # the last line was cut (the app stopped mid-write)

    @property
    def duration_s(self) -> float:
        return self.records[-1].t_s if self.records else 0.0


@dataclass(frozen=True, slots=True)
class LogInfo:
    """What the Logs screen lists for one file (read without loading the whole log)."""

    path: Path
    started_utc: str
    url: str
    duration_s: float
    size_bytes: int

    @property
    def name(self) -> str:
        return self.path.stem


def _header(obj: object, where: str) -> LogHeader:
    if not isinstance(obj, dict) or obj.get("format") != LOG_FORMAT:
        raise LogFormatError(f"{where}: not a {LOG_FORMAT} log (no header line)")
    try:
        return LogHeader(str(obj["started_utc"]), str(obj["url"]), int(obj["api_mode"]),
                         str(obj["key_id"]), str(obj["software"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise LogFormatError(f"{where}: header lacks a valid {exc}") from exc


def _record(obj: object, where: str) -> LogRecord:
    if not isinstance(obj, dict) or not isinstance(obj.get("t"), (int, float)):
        raise LogFormatError(f"{where}: expected an object with a time 't'")
    t = float(obj["t"])
    try:
        if "rx" in obj:
            return LogRecord(t, "rx", bytes.fromhex(obj["rx"]))
        if "tx" in obj:
            return LogRecord(t, "tx", bytes.fromhex(obj["tx"]))
        if "port" in obj:
            LinkState(obj["port"])
            return LogRecord(t, "port", state=str(obj["port"]),
                             detail=str(obj.get("detail", "")))
    except (TypeError, ValueError) as exc:
        raise LogFormatError(f"{where}: bad value ({exc})") from exc
    raise LogFormatError(f"{where}: expected one of rx, tx, port")


def read_log(path: str | os.PathLike[str]) -> SessionLog:
    """Read a whole log; ``LogFormatError`` names the file and line of a damaged line. A
    cut last line (the app died while writing it) is dropped and flagged."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{p}: cannot read: {exc}") from exc
    lines = text.split("\n")
    unterminated = bool(lines[-1])  # a complete log ends with a newline
    truncated = False
    if not lines[0]:
        raise LogFormatError(f"{p}: empty file, not a session log")
    try:
        header = _header(json.loads(lines[0]), f"{p}: line 1")
    except json.JSONDecodeError as exc:
        raise LogFormatError(f"{p}: line 1: not JSON ({exc.msg})") from exc
    records: list[LogRecord] = []
    body = lines[1:] if unterminated else lines[1:-1]
    for n, line in enumerate(body, start=2):
        if not line:
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            if unterminated and n == len(lines):
                truncated = True  # the cut last line
                break
            raise LogFormatError(f"{p}: line {n}: not JSON ({exc.msg})") from exc
        records.append(_record(obj, f"{p}: line {n}"))
    return SessionLog(p, header, tuple(records), truncated)


def _last_time(p: Path, size: int) -> float:
    with p.open("rb") as f:
        f.seek(max(0, size - 4096))
        tail = f.read().decode("utf-8", errors="replace").split("\n")
    for line in reversed(tail):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            continue  # the cut first line of the tail, or a cut last line
        if isinstance(obj, dict) and isinstance(obj.get("t"), (int, float)):
            return float(obj["t"])
    return 0.0


def list_logs(folder: str | os.PathLike[str]) -> tuple[list[LogInfo], list[str]]:
    """The session logs in ``folder``, newest first, and a line for each file that is not
    a readable log (so the screen can say why a file is missing from the list)."""
    d = Path(folder)
    if not d.is_dir():
        return [], []
    infos: list[LogInfo] = []
    problems: list[str] = []
    for p in sorted(d.glob(f"*{LOG_SUFFIX}"), reverse=True):
        try:
            size = p.stat().st_size
            with p.open(encoding="utf-8") as f:
                first = f.readline()
            header = _header(json.loads(first), p.name)
            infos.append(LogInfo(p, header.started_utc, header.url, _last_time(p, size), size))
        except json.JSONDecodeError:
            problems.append(f"{p.name}: not a session log (its first line is not JSON)")
        except (OSError, UnicodeDecodeError) as exc:
            problems.append(f"{p.name}: cannot read: {exc}")
        except LogFormatError as exc:
            problems.append(str(exc))
    return infos, problems


class _TxDecoder:
    """The host frames of a log, to show what the operator did (no key needed)."""

    def __init__(self, api_mode: int) -> None:
        self._xbee = XbeeDecoder(escaped=api_mode == 2) if api_mode else None
        self._link = LinkDecoder()

    def feed(self, data: bytes) -> list[LinkFrame]:
        pieces = [data]
        if self._xbee is not None:
            pieces = [f.data for f in self._xbee.feed(data)
                      if isinstance(f, (Tx16Request, Tx64Request, TransmitRequest))]
        out: list[LinkFrame] = []
        for piece in pieces:
            out += [f for f in self._link.feed(piece) if isinstance(f, LinkFrame)]
        return out


class LogPlayer:
    """Plays a session log into a fresh read-only ``HostSession``; see the module docstring."""

    def __init__(self, log: SessionLog, key: bytes) -> None:
        self.log = log
        self._key = key
        self.speed = 1.0
        self.playing = False
        self._wall_s: float | None = None
        self._session = self._new_session()
        self._tx = _TxDecoder(log.header.api_mode)
        self._index = 0
        self._position_s = 0.0
        self._seen_requests: set[int] = set()

    def _new_session(self) -> HostSession:
        return HostSession(self._key, start_s=0.0, api_mode=self.log.header.api_mode,
                           read_only=True, url=self.log.header.url,
                           counter_offset=COUNTER_RESTART_MARGIN)

    @property
    def session(self) -> HostSession:
        return self._session

    @property
    def key_matches(self) -> bool:
        return key_id(self._key) == self.log.header.key_id

    @property
    def position_s(self) -> float:
        return self._position_s

    @property
    def duration_s(self) -> float:
        return self.log.duration_s

    @property
    def at_end(self) -> bool:
        return self._position_s >= self.duration_s

    def view(self) -> RoverView:
        return self._session.view(self._position_s)

    # --- Transport controls ------------------------------------------------------------

    def play(self, wall_s: float) -> None:
        if self.at_end:
            self.seek(0.0)
        self.playing = True
        self._wall_s = wall_s

    def pause(self, wall_s: float) -> None:
        self.update(wall_s)
        self.playing = False

    def toggle(self, wall_s: float) -> None:
        if self.playing:
            self.pause(wall_s)
        else:
            self.play(wall_s)

    def set_speed(self, speed: float, wall_s: float) -> None:
        if not speed > 0:
            raise ValueError(f"playback speed must be > 0; got {speed}")
        self.update(wall_s)
        self.speed = speed

    def faster(self, wall_s: float) -> None:
        self.set_speed(next((s for s in SPEEDS if s > self.speed), SPEEDS[-1]), wall_s)

    def slower(self, wall_s: float) -> None:
        self.set_speed(next((s for s in reversed(SPEEDS) if s < self.speed), SPEEDS[0]), wall_s)

    def control(self, command: str, value: float, wall_s: float) -> None:
        """A replay key: ``toggle``, ``seek`` (by ``value`` s) or ``speed`` (``value`` > 0
        faster, else slower)."""
        if command == "toggle":
            self.toggle(wall_s)
        elif command == "seek":
            self.update(wall_s)
            self.seek(self._position_s + value)
        elif command == "speed":
            (self.faster if value > 0 else self.slower)(wall_s)
        else:
            raise ValueError(f"unknown replay command {command!r}")

    def seek(self, t_s: float) -> None:
        """Jump to log time ``t_s`` (clamped to the log)."""
        t = min(max(t_s, 0.0), self.duration_s)
        if t < self._position_s:
            self._session = self._new_session()
            self._tx = _TxDecoder(self.log.header.api_mode)
            self._index = 0
            self._position_s = 0.0
            self._seen_requests.clear()
        self._feed_to(t)

    def update(self, wall_s: float) -> None:
        """Advance playback to the wall clock ``wall_s`` (no-op while paused)."""
        if self.playing and self._wall_s is not None:
            target = self._position_s + (wall_s - self._wall_s) * self.speed
            self._feed_to(min(target, self.duration_s))
            if self.at_end:
                self.playing = False
        self._wall_s = wall_s

    # --- Feeding -------------------------------------------------------------------------

    def _feed_to(self, t_s: float, on_events: Callable[[list[HostEvent]], None] | None = None,
                 ) -> None:
        s = self._session
        recs = self.log.records
        while self._index < len(recs) and recs[self._index].t_s <= t_s:
            r = recs[self._index]
            self._index += 1
            s.poll(r.t_s)
            s.outgoing()  # a read-only session never writes; keep its queue empty
            if r.kind == "rx":
                events = s.receive(r.data, r.t_s)
                if on_events is not None:
                    on_events(events)
            elif r.kind == "tx":
                for frame in self._tx.feed(r.data):
                    self._note_operator(frame, r.t_s)
            else:
                s.transport_changed(LinkState(r.state), r.detail, r.t_s)
        s.poll(t_s)
        s.outgoing()
        self._position_s = max(self._position_s, t_s)

    def _note_operator(self, frame: LinkFrame, t_s: float) -> None:
        msg = frame.msg
        if isinstance(msg, Command) and msg.request_id not in self._seen_requests:
            self._seen_requests.add(msg.request_id)
            plan = f" plan 0x{msg.plan_id:08X}" if msg.plan_id else ""
            level = LogLevel.CRITICAL if msg.command.name == "ESTOP" else LogLevel.INFO
            self._session.note(f"{msg.command.name}{plan} sent", t_s, code=msg.command.name,
                               source=EventSource.OPERATOR, level=level)
        elif isinstance(msg, UploadBegin) and msg.transfer_id not in self._seen_requests:
            self._seen_requests.add(msg.transfer_id)
            self._session.note(f"upload plan 0x{msg.plan_id:08X} ({msg.total_bytes} B)", t_s,
                               code="UPLOAD", source=EventSource.OPERATOR)


def export_csv(log: SessionLog, key: bytes, out_path: str | os.PathLike[str]) -> int:
    """Write the trajectory of ``log`` as CSV (``CSV_COLUMNS``); returns the row count."""
    rows: list[list[object]] = []

    def collect(events: list[HostEvent]) -> None:
        for ev in events:
            if not isinstance(ev, TelemetryReceived):
                continue
            t = ev.telemetry
            fix = t.fix
            rows.append([
                f"{ev.now_s:.3f}", t.rover_time_ms, f"{t.x_mm / 1000:.3f}",
                f"{t.y_mm / 1000:.3f}",
                "" if t.heading_deg is None else f"{t.heading_deg:.2f}",
                t.state.name, min(t.step_index + 1, t.step_count), t.step_count,
                "" if fix is None else f"{fix.x_mm / 1000:.3f}",
                "" if fix is None else f"{fix.y_mm / 1000:.3f}",
                "" if fix is None else fix.age_ms,
            ])

    player = LogPlayer(log, key)
    player._feed_to(log.duration_s, collect)
    out = Path(out_path)
    try:
        with out.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(CSV_COLUMNS)
            w.writerows(rows)
    except OSError as exc:
        raise LogFormatError(f"cannot write {out}: {exc.strerror or exc}") from exc
    return len(rows)
