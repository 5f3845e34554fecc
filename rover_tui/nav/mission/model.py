"""The mission model: limits, quantisation and the frozen ``Mission`` with its steps.

This module owns what a mission *is*, independent of how it is written: the steps
(``Forward``, ``Turn``, ``Wait``, ``Goto``) and the ``Mission`` that holds them, SI inside;
the limits operators see next to the fields (file units: cm, degrees, seconds); and the
quantisation applied when a model is built (0.1 mm, 0.001 deg, 1 ms, 0.1 mm/s), so YAML,
bytes and model round-trip exactly and the same mission always gives the same plan id.
The small file-unit helpers (``_cm``, ``_deg``, ``_fmt``) live here because the checks, the
YAML writer and the plan messages all format values the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, TypeAlias

from rover_tui.nav.geometry import wrap_angle
from rover_tui.nav.types import Pose2D

# --- Limits (file units). Named so the TUI can show them next to the fields. ------------
MIN_FORWARD_CM = 1.0  # below this the UWB fix noise (~2 cm) is larger than the move
MAX_FORWARD_CM = 2000.0  # 20 m: longer than any indoor lab; split longer moves
MIN_TURN_DEG = 0.5  # smaller turns are inside the turn tolerance (1 deg by default)
MAX_TURN_DEG = 360.0  # one full turn; |turn| may be 360 (a spin on the spot)
MAX_WAIT_S = 3600.0  # 1 h
MIN_SPEED_CM_S = 1.0
MAX_SPEED_CM_S = 15.0  # ~2x the thesis's 7 cm/s; faster cannot stop on a 0.8 s fix
MAX_COORD_CM = 100_000.0  # 1 km: keeps coordinates inside the int32 wire fields
MAX_HEADING_DEG = 360.0
MAX_STEPS = 200  # keeps the encoded plan under ~2.6 KB
MAX_NAME_CHARS = 64
MAX_DESCRIPTION_CHARS = 2000

DEFAULT_SPEED_M_S = 0.07  # thesis 3.3: 7 cm/s at the base PWM
GOTO_MIN_TURN_RAD = math.radians(0.5)  # a goto already facing its point gets no turn leg

# --- Quantisation: integer counts per SI unit. -------------------------------------------
_M_SCALE = 10_000  # 0.1 mm
_DEG_SCALE = 1_000  # 0.001 deg
_S_SCALE = 1_000  # 1 ms
_M_S_SCALE = 10_000  # 0.1 mm/s


def _q(value: float, scale: int) -> float:
    scaled = value * scale
    if not math.isfinite(scaled):
        return value  # left for the checks to report
    return round(scaled) / scale


def _q_angle(angle_rad: float) -> float:
    deg = math.degrees(angle_rad) * _DEG_SCALE
    if not math.isfinite(deg):
        return angle_rad
    return math.radians(round(deg) / _DEG_SCALE)


def _q_heading(heading_rad: float) -> float:
    if not math.isfinite(heading_rad):
        return heading_rad
    return wrap_angle(_q_angle(wrap_angle(heading_rad)))


# --- Model ----------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Forward:
    """Drive ``distance_m`` along the current heading (``forward: <cm>``)."""

    distance_m: float
    speed_m_s: float | None = None  # None: the mission's default speed
    line: int | None = field(default=None, compare=False)  # 1-based source line

    def __post_init__(self) -> None:
        object.__setattr__(self, "distance_m", _q(self.distance_m, _M_SCALE))
        if self.speed_m_s is not None:
            object.__setattr__(self, "speed_m_s", _q(self.speed_m_s, _M_S_SCALE))


@dataclass(frozen=True, slots=True)
class Turn:
    """Turn in place by ``angle_rad``, counter-clockwise positive; 270 deg stays 270 deg."""

    angle_rad: float
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle_rad", _q_angle(self.angle_rad))


@dataclass(frozen=True, slots=True)
class Wait:
    """Hold still for ``duration_s``."""

    duration_s: float
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", _q(self.duration_s, _S_SCALE))


@dataclass(frozen=True, slots=True)
class Goto:
    """Turn towards the site point (``x_m``, ``y_m``), then drive to it."""

    x_m: float
    y_m: float
    speed_m_s: float | None = None
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_m", _q(self.x_m, _M_SCALE))
        object.__setattr__(self, "y_m", _q(self.y_m, _M_SCALE))
        if self.speed_m_s is not None:
            object.__setattr__(self, "speed_m_s", _q(self.speed_m_s, _M_S_SCALE))


Step: TypeAlias = Forward | Turn | Wait | Goto


@dataclass(frozen=True, slots=True)
class Mission:
    """A parsed mission, SI inside. ``source_file`` and ``start_line`` are for messages and
    not compared."""

    name: str
    start: Pose2D | None
    steps: tuple[Step, ...]
    description: str = ""
    source_file: str | None = field(default=None, compare=False)
    speed_m_s: float | None = None  # top-level default speed; None: DEFAULT_SPEED_M_S
    start_line: int | None = field(default=None, compare=False)  # 1-based line of 'start:'

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", tuple(self.steps))
        if self.start is not None:
            s = self.start
            object.__setattr__(
                self,
                "start",
                Pose2D(_q(s.x_m, _M_SCALE), _q(s.y_m, _M_SCALE), _q_heading(s.heading_rad)),
            )
        if self.speed_m_s is not None:
            object.__setattr__(self, "speed_m_s", _q(self.speed_m_s, _M_S_SCALE))


class SiteLike(Protocol):
    """What mission checks need from ``nav.site.Site``: the boundary polygon in metres."""

    @property
    def boundary_m(self) -> tuple[tuple[float, float], ...]: ...


# --- File units, as an operator writes them (checks, path messages, YAML writer) -----
def _fmt(value: float) -> str:
    """A number as an operator would write it: 100, not 100.0."""
    if math.isfinite(value) and value == round(value) and abs(value) < 1e15:
        return str(round(value))
    return repr(value)


def _cm(v_m: float) -> float:
    return _q(v_m * 100.0, 100)


def _deg(v_rad: float) -> float:
    return round(math.degrees(v_rad) * _DEG_SCALE) / _DEG_SCALE if math.isfinite(v_rad) else v_rad
