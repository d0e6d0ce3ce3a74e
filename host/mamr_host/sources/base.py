"""What every pose source delivers, and the guard that turns bad frames into invalid poses.

A source yields :class:`Pose` objects already in the world frame of the robot's point G (the
source applies the :class:`~mamr_host.sources.calibration.Calibration`). The stream never holds
a previous value: a frame the guard does not trust is sent to the robot as *invalid* (valid =
0), so the firmware skips the control step and, after ``timeout_ms``, goes SAFE.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from ..pose import Pose


class WallPacer:
    """Paces a recorded or simulated source on the wall clock. Its clock starts at the first
    :meth:`wait`, not at open: the streamer's handshake comes in between, and a late start
    would send a burst of poses to catch up."""

    def __init__(self) -> None:
        self._t0: float | None = None  # host time of the first wait

    def wait(self, offset: float, timeout: float) -> float | None:
        """Sleep until ``offset`` s after the first call; the host time it was due, or None
        (after sleeping ``timeout``) when that is further than ``timeout`` away."""
        if self._t0 is None:
            self._t0 = time.monotonic()
        due = self._t0 + offset
        wait = due - time.monotonic()
        if wait > timeout:
            time.sleep(max(0.0, timeout))
            return None
        if wait > 0:
            time.sleep(wait)
        return due


class PoseSource(ABC):
    """A stream of poses. ``read`` blocks up to ``timeout`` s and returns None if no frame came."""

    #: Hz the source delivers at, when known (the stream sends at this rate by default).
    nominal_rate: float | None = None
    #: True when bit-identical consecutive values are legitimate (noise-free sim, replays).
    exact_repeats_ok: bool = False
    #: Becomes True when a finite source (replay) has delivered its last frame.
    finished: bool = False

    def open(self) -> None:
        """Connect / bind / load; raise :class:`~mamr_host.errors.UserError` with the culprit.

        A source whose open can wait (a mocap connect) polls :meth:`cancelled` and gives up."""

    def cancelled(self) -> bool:
        """True once the user asked to end the run (the stream replaces this per run)."""
        return False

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

    * not finite (NaN / inf) in any of t, x, y, yaw, or |t| beyond ``max_t`` s;
    * outside the box |x|, |y| <= ``bound`` m (the firmware refuses > 100 m anyway);
    * a repeated or old frame: the frame number or the capture time does not advance, or (unless
      the source says exact repeats are legitimate) x, y, yaw are bit-identical to the previous
      frame more than ``max_identical`` times in a row; real mocap noise never does that, a
      bridge re-sending its last value does.

    A source whose clock restarts (a bridge restarted) is told from a stray old datagram by what
    follows: only after ``restart_frames`` consecutive frames that all lie behind the trusted
    clock, and advance among themselves, is the new clock trusted (:attr:`restarts` counts it).
    Until then each of them is invalid, so one late or replayed datagram is never sent as valid.
    """

    bound: float = 50.0  # m
    max_identical: int = 2
    exact_repeats_ok: bool = False
    restart_frames: int = 3
    max_t: float = 1e11  # s; Unix time is 1.8e9, anything beyond overflows the us mapping
    restarts: int = 0
    _last_t: float | None = None
    _last_frame: int | None = None
    _last_values: tuple | None = None
    _identical: int = 0
    _behind: list = field(default_factory=list)  # (t, frame) of a candidate restarted clock

    def check(self, pose: Pose) -> Pose:
        if not pose.valid:
            return pose if pose.reason else pose.invalid("source marked the pose invalid")
        values = (pose.x, pose.y, pose.theta)
        if not all(math.isfinite(v) for v in values):
            return pose.invalid("NaN or inf in pose")
        if not (isinstance(pose.t, (int, float)) and math.isfinite(pose.t)
                and abs(pose.t) <= self.max_t):
            return pose.invalid(f"capture time not a usable number ({pose.t!r} s)")
        if abs(pose.x) > self.bound or abs(pose.y) > self.bound:
            return pose.invalid(f"out of range: |x| or |y| > {self.bound:g} m")
        if abs(pose.theta) > 64 * math.pi:  # a heading is a few turns at most; beyond: garbage
            return pose.invalid(f"out of range: |yaw| = {abs(pose.theta):.3g} rad")
        old_frame = pose.frame is not None and self._last_frame is not None \
            and pose.frame <= self._last_frame
        old_t = self._last_t is not None and pose.t <= self._last_t
        if old_frame or old_t:
            if not self._restarted(pose):
                return pose.invalid(f"repeated frame {pose.frame} (last {self._last_frame})"
                                    if old_frame else
                                    f"capture time did not advance ({pose.t:.6f} s, last "
                                    f"{self._last_t:.6f} s)")
        else:
            self._behind = []
        self._identical = self._identical + 1 if values == self._last_values else 0
        self._last_t, self._last_frame, self._last_values = pose.t, pose.frame, values
        if self._identical > self.max_identical and not self.exact_repeats_ok:
            return pose.invalid(f"frozen values: {self._identical + 1} identical frames")
        return pose

    def _restarted(self, pose: Pose) -> bool:
        """Whether ``pose`` completes a run of frames showing the source clock restarted."""
        if self._behind:
            t, frame = self._behind[-1]
            if not (pose.t > t and (frame is None or pose.frame is None or pose.frame > frame)):
                self._behind = []
        self._behind.append((pose.t, pose.frame))
        if len(self._behind) < self.restart_frames:
            return False
        self._behind = []
        self.restarts += 1
        return True
