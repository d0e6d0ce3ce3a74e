"""The one pose type of the host: a sample of the robot's point G in the world frame.

Pose sources deliver it (:mod:`mamr_host.sources`), the mocap model makes it
(:class:`mamr_host.dynamics.sensor.MocapSensor`, whose ``PoseSample`` is this type under the
model's name), and :func:`mamr_host.wire.sample_pose_fields` encodes it as a POSE frame.

theta is in rad, as everywhere inside the host; rows and what people read are in degrees
(the one rule: docs/architecture.md, "Host angle units").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Pose:
    """One pose sample. When ``valid`` is False the x, y, theta mean nothing (sources give NaN,
    the mocap model 0) and ``reason`` says why."""

    t: float  # s, capture time on the source's clock (monotonic within one run)
    x: float  # m
    y: float  # m
    theta: float  # rad, heading CCW from world +x (the mocap's yaw)
    valid: bool = True
    reason: str = ""  # why the pose is invalid ("lost tracking", "NaN", ...); "" when valid
    frame: int | None = None  # the source's frame number, when it has one (repeat detection)
    t_arrival: float | None = None  # s, when the host receives it (the mocap model: t + latency)

    def invalid(self, reason: str) -> Pose:
        return replace(self, valid=False, reason=reason)

    @property
    def yaw(self) -> float:
        """The heading under the mocap's name (rad): the same value as ``theta``."""
        return self.theta

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta)


__all__ = ["Pose"]
