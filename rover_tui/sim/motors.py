"""The motor driver the runner uses, in its simulated form: commands go to the world.

On the BeagleBone the same interface writes PWM and direction to sysfs (see ``sysfs`` for
the layout); here it applies the command to ``SimWorld`` at the clock's now, so the
runner's control loop drives simulation and hardware through one interface.
"""

from __future__ import annotations

from rover_tui.nav.types import STOP, WheelCommand
from rover_tui.sim.world import SimWorld


class SimMotors:
    """``set(cmd)``, ``stop()`` and ``last_command``; see the module docstring."""

    def __init__(self, world: SimWorld) -> None:
        self._world = world
        self.last_command: WheelCommand = STOP
        self.commands = 0

    def set(self, cmd: WheelCommand) -> None:
        """Apply a per-side signed PWM command (%) now."""
        self._world.set_wheels(cmd)
        self.last_command = cmd
        self.commands += 1

    def stop(self) -> None:
        self.set(STOP)
