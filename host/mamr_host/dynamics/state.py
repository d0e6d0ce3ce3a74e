"""The robot's state: pose in the global frame, body velocities, and the brake actuators.

The lateral velocity of G is not a state: the no-slip constraint at the brake axle fixes it,
``ydot_r = -alpha * thetadot`` (see :meth:`mamr_host.dynamics.Robot.ydot_r`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real

from .params import ParameterError


@dataclass(frozen=True)
class BrakeState:
    """What each solenoid brake is doing; index 0 is brake 1 (left), index 1 is brake 2 (right)."""

    command: tuple[int, int] = (0, 0)  # 0/1, the last command received for each brake
    engagement: tuple[float, float] = (0.0, 0.0)  # -, in [0, 1]; scales the friction capacity
    target: tuple[int, int] = (0, 0)  # 0/1, the command the engagement is moving towards now
    # Command edges still inside their dead time: (time it takes effect in s, brake index, value).
    pending: tuple[tuple[float, int, int], ...] = ()

    def __post_init__(self) -> None:
        for e in self.engagement:
            if not (0.0 <= e <= 1.0):
                raise ParameterError(f"BrakeState.engagement must be in [0, 1], got "
                                     f"{self.engagement}")

    @classmethod
    def settled(cls, brake1: int, brake2: int) -> BrakeState:
        """Brakes that have been held at (brake1, brake2) long enough to be fully settled."""
        cmd = (int(bool(brake1)), int(bool(brake2)))
        return cls(command=cmd, engagement=(float(cmd[0]), float(cmd[1])), target=cmd)


@dataclass(frozen=True)
class State:
    """Robot state. Heading ``theta`` is continuous (not wrapped), so turns can be counted; rad,
    as everywhere inside the host (rows are in deg: docs/architecture.md, "Host angle units")."""

    x: float = 0.0  # m, centre of mass G in the global frame
    y: float = 0.0  # m, centre of mass G in the global frame
    theta: float = 0.0  # rad, heading of x_r from the global x axis, counter-clockwise
    xdot_r: float = 0.0  # m/s, forward speed of G along x_r
    thetadot: float = 0.0  # rad/s, yaw rate
    t: float = 0.0  # s, simulated time
    brakes: BrakeState = field(default_factory=BrakeState)  # brake actuator state
    # 0/1 per brake: its wheel ended the last sub-step stuck (static friction applies next).
    stuck: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "xdot_r", "thetadot", "t"):
            value = getattr(self, name)
            if not isinstance(value, Real) or isinstance(value, bool) or not math.isfinite(value):
                raise ParameterError(f"State.{name} must be a finite number, got {value!r}")
            # Plain floats (not numpy scalars) keep states comparable and cheap to copy.
            object.__setattr__(self, name, float(value))
        if len(self.stuck) != 2:
            raise ParameterError(f"State.stuck must be two 0/1 flags, got {self.stuck!r}")
        object.__setattr__(self, "stuck", (int(bool(self.stuck[0])), int(bool(self.stuck[1]))))

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x m, y m, theta rad) of G."""
        return (self.x, self.y, self.theta)
