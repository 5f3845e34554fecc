"""One tree of errors for the whole package.

Remote garbage (a corrupted serial frame) is never an exception: decoders return
``BadFrame`` objects and count them. Exceptions are for our own misuse (encoding a value
that does not fit a field), for input that a person wrote (YAML files), and for devices
that do not behave. Every message names where (file, line, step, field, byte offset) and
what (expected vs got).
"""

from __future__ import annotations

from dataclasses import dataclass


class RoverError(Exception):
    """Base of every error raised on purpose by rover_tui."""


class LinkProtocolError(RoverError):
    """Local misuse of a codec: a message that cannot be encoded as given."""


class TransportError(RoverError):
    """A port could not be opened or used (after the transport's own retries)."""


class DeviceError(RoverError):
    """A device did not answer as its protocol says (handshake failed, timed out)."""


class GeometryError(RoverError):
    """Multilateration input that has no meaningful answer (too few ranges, NaN, ...)."""


@dataclass(frozen=True, slots=True)
class Issue:
    """One problem found in a file a person wrote, with where it is."""

    message: str
    file: str | None = None
    line: int | None = None  # 1-based
    column: int | None = None  # 1-based
    step: int | None = None  # 1-based mission step number
    field: str | None = None

    def __str__(self) -> str:
        where = []
        if self.file:
            where.append(self.file)
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.step is not None:
            where.append(f"step {self.step}")
        if self.field:
            where.append(f"field '{self.field}'")
        prefix = ", ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message


class ConfigError(RoverError):
    """A configuration, site or mission file is invalid; ``issues`` lists every problem."""

    def __init__(self, issues: list[Issue] | Issue | str) -> None:
        if isinstance(issues, str):
            issues = [Issue(issues)]
        elif isinstance(issues, Issue):
            issues = [issues]
        self.issues: list[Issue] = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


class MissionError(ConfigError):
    """A mission file is invalid (unknown key, bad value, leaves the site, empty...)."""
