"""Vocabulary shared by the navigation core, the runner, the link and the operator side.

Internally everything is SI: metres, seconds, radians, with the unit in the name. Headings
are in the site frame, counter-clockwise from the site's +x axis (ENU-like, as the MTi's
yaw), wrapped to (-pi, pi].
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray


class RunState(IntEnum):
    """The mission executor's state; the numbers are on the wire (host link telemetry)."""

    IDLE = 0  # no plan loaded
    LOADED = 1  # a verified plan is loaded, not started
    RUNNING = 2
    PAUSED = 3
    COMPLETED = 4
    ABORTED = 5
    ESTOPPED = 6  # emergency stop latched until reset
    FAULT = 7  # safe stop after a fault (lost position/IMU, step timeout); reason in events


class OperatorCommand(IntEnum):
    """What an operator can ask of the executor; the numbers are on the wire."""

    START = 1
    PAUSE = 2
    RESUME = 3
    ABORT = 4
    ESTOP = 5
    RESET = 6  # clear a latched e-stop, fault, abort or completion back to LOADED/IDLE


@dataclass(frozen=True, slots=True)
class Pose2D:
    x_m: float
    y_m: float
    heading_rad: float


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Signed PWM duty per side in percent of full scale; positive drives forward."""

    left_pct: float
    right_pct: float

    @property
    def is_stop(self) -> bool:
        return self.left_pct == 0.0 and self.right_pct == 0.0


STOP = WheelCommand(0.0, 0.0)


@dataclass(frozen=True, slots=True, eq=False)
class Estimate:
    """The rover's state as a filter believes it at ``t_s``.

    ``cov`` is the 4x4 covariance of (x, y, vx, vy) in m and m/s. ``heading_rad`` is the
    site-frame heading when the filter knows it (IMU yaw plus the estimated offset).
    """

    t_s: float
    x_m: float
    y_m: float
    vx_m_s: float
    vy_m_s: float
    cov: NDArray[np.float64]
    heading_rad: float | None = None
    heading_std_rad: float | None = None
    yaw_offset_rad: float | None = None  # site heading = IMU yaw + this offset

    @property
    def position_std_m(self) -> tuple[float, float]:
        return float(np.sqrt(self.cov[0, 0])), float(np.sqrt(self.cov[1, 1]))

    @property
    def velocity_std_m_s(self) -> tuple[float, float]:
        return float(np.sqrt(self.cov[2, 2])), float(np.sqrt(self.cov[3, 3]))
