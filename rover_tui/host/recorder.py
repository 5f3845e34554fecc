"""Session recording: every byte to and from the radio, timestamped, as JSON lines.

A session log is what a field run leaves behind: replayed by ``host.replay`` it rebuilds
every screen as it was, and it is a test fixture for free. The recorder sits at the I/O
edge (``host.operator``) and writes what the port saw, so a log replays through the same
radio adapter and endpoint code as the live link. Each line is flushed as it is written,
so a crash loses at most the line being written.

Format (``rover_tui-session/1``), one JSON object per line::

    {"format": "rover_tui-session/1", "started_utc": "...", "url": "...", "api_mode": 0,
     "key_id": "9f2c...", "software": "tui-0.1.0"}              # header, first line
    {"t": 1.234567, "rx": "a54c01..."}                          # bytes read from the port
    {"t": 1.250000, "tx": "a54c01..."}                          # bytes written to it
    {"t": 3.000000, "port": "lost", "detail": "..."}            # transport state change

``t`` is seconds since the session started on the host's monotonic clock. The key is never
written: ``key_id`` (a hash of it) lets a replay say "this log was recorded with another
key" instead of showing nothing.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import IO

from rover_tui.errors import RoverError
from rover_tui.link.transport import LinkState

__all__ = [
    "LOG_FORMAT",
    "LOG_SUFFIX",
    "LogHeader",
    "RecorderError",
    "SessionRecorder",
    "key_id",
    "log_name",
]

LOG_FORMAT = "rover_tui-session/1"
LOG_SUFFIX = ".jsonl"


class RecorderError(RoverError):
    """The session log could not be created or written (the path and why)."""


def key_id(key: bytes) -> str:
    """A short, non-reversible name for a link key (16 hex digits)."""
    return hashlib.sha256(b"rover_tui/key-id/1" + key).hexdigest()[:16]


def log_name(started: datetime) -> str:
    """``session-20261214-093005`` (the file's stem) for a session started then."""
    return started.strftime("session-%Y%m%d-%H%M%S")


@dataclass(frozen=True, slots=True)
class LogHeader:
    started_utc: str  # ISO 8601
    url: str
    api_mode: int
    key_id: str
    software: str

    def to_json(self) -> dict[str, object]:
        return {"format": LOG_FORMAT, "started_utc": self.started_utc, "url": self.url,
                "api_mode": self.api_mode, "key_id": self.key_id, "software": self.software}


class SessionRecorder:
    """Appends one session's bytes to ``path`` (created; never overwritten)."""

    def __init__(self, path: Path, header: LogHeader, *, start_s: float) -> None:
        self.path = path
        self._start_s = start_s
        self.lines = 0
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[str] | None = path.open("x", encoding="utf-8")
        except OSError as exc:
            raise RecorderError(f"cannot create session log {path}: {exc.strerror or exc}"
                                ) from exc
        self._write(header.to_json())

    @classmethod
    def create(cls, folder: Path, header: LogHeader, *, start_s: float,
               started: datetime) -> SessionRecorder:
        """A new log in ``folder`` named after ``started`` (``-2``, ``-3``... if taken)."""
        stem = log_name(started)
        for n in range(1, 1000):
            path = folder / (f"{stem}{'' if n == 1 else f'-{n}'}{LOG_SUFFIX}")
            if not path.exists():
                return cls(path, header, start_s=start_s)
        raise RecorderError(f"too many session logs named {stem}* in {folder}")

    def _write(self, obj: dict[str, object]) -> None:
        if self._file is None:
            return
        try:
            self._file.write(json.dumps(obj, separators=(",", ":")) + "\n")
            self._file.flush()
        except OSError as exc:
            self.close()
            raise RecorderError(f"cannot write session log {self.path}: "
                                f"{exc.strerror or exc}") from exc
        self.lines += 1

    def _t(self, now_s: float) -> float:
        return round(now_s - self._start_s, 6)

    def rx(self, data: bytes, now_s: float) -> None:
        if data:
            self._write({"t": self._t(now_s), "rx": data.hex()})

    def tx(self, data: bytes, now_s: float) -> None:
        if data:
            self._write({"t": self._t(now_s), "tx": data.hex()})

    def port(self, state: LinkState, detail: str, now_s: float) -> None:
        self._write({"t": self._t(now_s), "port": state.value, "detail": detail})

    @property
    def closed(self) -> bool:
        return self._file is None

    def close(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except OSError as exc:
                raise RecorderError(f"cannot close session log {self.path}: "
                                    f"{exc.strerror or exc}") from exc
