"""What every pose source delivers, and the guard that turns bad frames into invalid poses.

A source yields :class:`Pose` objects already in the world frame of the robot's point G (the
source applies the :class:`~mamr_host.frames.Calibration`). The stream never holds a previous
value: a frame the guard does not trust is sent to the robot as *invalid* (valid = 0), so the
firmware skips the control step and, after ``timeout_ms``, goes SAFE.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Pose:
    """One pose sample of the robot's point G in the world frame."""

    t: float  # s, capture time on the source's clock (monotonic within one run)
    x: float  # m
    y: float  # m
    yaw: float  # rad, CCW from world +x
    valid: bool = True
    reason: str = ""  # why the pose is invalid ("lost tracking", "NaN", ...); "" when valid
    frame: int | None = None  # the source's frame number, when it has one (repeat detection)

    def invalid(self, reason: str) -> Pose:
        return replace(self, valid=False, reason=reason)

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.yaw)


class PoseSource(ABC):
    """A stream of poses. ``read`` blocks up to ``timeout`` s and returns None if no frame came."""

    #: Hz the source delivers at, when known (the stream sends at this rate by default).
    nominal_rate: float | None = None
    #: True when bit-identical consecutive values are legitimate (noise-free sim, replays).
    exact_repeats_ok: bool = False
    #: Becomes True when a finite source (replay) has delivered its last frame.
    finished: bool = False

    def open(self) -> None:
        """Connect / bind / load; raise :class:`~mamr_host.errors.UserError` with the culprit."""

    @abstractmethod
    def read(self, timeout: float) -> Pose | None:
        """The next frame, or None when none arrived within ``timeout`` s."""

    def close(self) -> None:
        """Release sockets, threads and files; safe to call twice."""

    def on_telemetry(self, fields: dict, t_host: float) -> None:
        """TELEMETRY fields from the board (the ``sim`` source drives its model with them)."""

    def describe(self) -> dict:
        """What the run log's metadata records about this source."""
        return {"kind": type(self).__name__}

    def __enter__(self) -> PoseSource:  # noqa: PYI034 - Self needs Python 3.11
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class PoseGuard:
    """Marks untrustworthy frames invalid; one instance per stream, fed every frame in order.

    * not finite (NaN / inf) in any of x, y, yaw;
    * outside the box |x|, |y| <= ``bound`` m (the firmware refuses > 100 m anyway);
    * a repeated frame: the frame number or the capture time does not advance, or (unless the
      source says exact repeats are legitimate) x, y, yaw are bit-identical to the previous
      frame more than ``max_identical`` times in a row; real mocap noise never does that, a
      bridge re-sending its last value does.
    """

    bound: float = 50.0  # m
    max_identical: int = 2
    exact_repeats_ok: bool = False
    _last_t: float | None = None
    _last_frame: int | None = None
    _last_values: tuple | None = None
    _identical: int = 0

    def check(self, pose: Pose) -> Pose:
        if not pose.valid:
            return pose if pose.reason else pose.invalid("source marked the pose invalid")
        values = (pose.x, pose.y, pose.yaw)
        if not all(math.isfinite(v) for v in values):
            return pose.invalid("NaN or inf in pose")
        if abs(pose.x) > self.bound or abs(pose.y) > self.bound:
            return pose.invalid(f"out of range: |x| or |y| > {self.bound:g} m")
        if pose.frame is not None and self._last_frame is not None \
                and pose.frame <= self._last_frame:
            return pose.invalid(f"repeated frame {pose.frame} (last {self._last_frame})")
        if self._last_t is not None and pose.t <= self._last_t:
            return pose.invalid(f"capture time did not advance ({pose.t:.6f} s)")
        self._identical = self._identical + 1 if values == self._last_values else 0
        self._last_t, self._last_frame, self._last_values = pose.t, pose.frame, values
        if self._identical > self.max_identical and not self.exact_repeats_ok:
            return pose.invalid(f"frozen values: {self._identical + 1} identical frames")
        return pose
