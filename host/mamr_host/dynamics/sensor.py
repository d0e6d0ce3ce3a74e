"""Motion-capture sensor model: frame rate, latency, Gaussian noise and dropouts.

The sensor captures the pose at exact frame instants k / rate_hz (interpolating between the
simulation samples it is shown), and delivers each frame ``latency`` s later. Randomness comes
only from the numpy Generator it is given, so a seed reproduces a run exactly.

mamr_host/batch/mamr_batch.c repeats this in C, held to it bit for bit by
tests/host/test_batch_dynamics.py and test_batch_equality.py: change both or neither.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..pose import Pose
from .params import ParameterError, check_number


@dataclass(frozen=True)
class MocapParams:
    """What the lab's motion-capture system does to the true pose."""

    rate_hz: float = 100.0  # Hz, frame rate
    latency: float = 0.010  # s, capture to delivery on the host
    sigma_xy: float = 0.0005  # m, standard deviation of the position noise (each axis)
    sigma_theta: float = math.radians(0.2)  # rad, standard deviation of the heading noise
    dropout_prob: float = 0.0  # -, long-run fraction of frames lost (marker occlusion)
    dropout_burst: float = 0.0  # frames, mean length of a dropout burst; 0 = independent frames

    def __post_init__(self) -> None:
        check_number("MocapParams", "rate_hz", self.rate_hz, low=0.0, low_open=True, high=10000.0)
        check_number("MocapParams", "latency", self.latency, low=0.0, high=10.0)
        check_number("MocapParams", "sigma_xy", self.sigma_xy, low=0.0, high=1.0)
        check_number("MocapParams", "sigma_theta", self.sigma_theta, low=0.0, high=math.pi)
        check_number("MocapParams", "dropout_prob", self.dropout_prob, low=0.0, high=0.99)
        if self.dropout_burst != 0.0:
            check_number("MocapParams", "dropout_burst", self.dropout_burst, low=1.0, high=1e6)
            # The chain must be able to enter bursts often enough to lose that many frames.
            shortest = self.dropout_prob / (1.0 - self.dropout_prob)
            if self.dropout_burst < shortest:
                raise ParameterError(
                    f"MocapParams.dropout_burst = {self.dropout_burst} frames is too short to "
                    f"lose {self.dropout_prob:.0%} of frames; use >= {shortest:.3g} or 0")


#: One mocap frame: the host's one pose type (:class:`mamr_host.pose.Pose`) under the model's
#: name. The model's frames carry ``t_arrival`` (t + latency, s) and theta wrapped to (-pi, pi];
#: a dropped frame has valid False and x, y, theta 0.
PoseSample = Pose


def wrap_angle(a: float) -> float:
    """Angle in rad wrapped to (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


class MocapSensor:
    """Stateful mocap model: call :meth:`update` with the true pose after each simulation step."""

    def __init__(self, params: MocapParams = MocapParams(),
                 rng: np.random.Generator | None = None, t0: float = 0.0) -> None:
        """``rng``: source of all noise and dropouts (default: seeded with 0); ``t0``: start, s."""
        self.params = params
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._period = 1.0 / params.rate_hz
        self._next_frame = math.ceil(t0 / self._period - 1e-9)
        self._last: tuple[float, tuple[float, float, float]] | None = None
        self._in_flight: deque[PoseSample] = deque()
        self._dropping = False
        p = params
        # Two-state Markov chain: leave a burst with probability 1/burst, enter one with the
        # probability that makes the long-run loss dropout_prob (independent: burst 1/(1-p)).
        burst = p.dropout_burst or 1.0 / (1.0 - p.dropout_prob)
        self._p_leave = 1.0 / burst
        self._p_enter = p.dropout_prob * self._p_leave / (1.0 - p.dropout_prob)

    def update(self, t: float, pose: tuple[float, float, float]) -> list[PoseSample]:
        """Show the sensor the true pose (x m, y m, theta rad) at time t (s, non-decreasing);
        returns the frames that arrive by t, oldest first."""
        if self._last is not None and t < self._last[0]:
            raise ParameterError(f"MocapSensor.update: time went back from {self._last[0]} "
                                 f"to {t} s")
        prev = self._last if self._last is not None else (t, pose)
        while self._next_frame * self._period <= t + 1e-12:
            tc = self._next_frame * self._period
            if tc >= prev[0] - 1e-12:
                self._in_flight.append(self._capture(tc, _interp(prev, (t, pose), tc)))
            self._next_frame += 1
        self._last = (t, tuple(pose))
        out = []
        while self._in_flight and self._in_flight[0].t_arrival <= t + 1e-12:
            out.append(self._in_flight.popleft())
        return out

    def _capture(self, tc: float, pose: tuple[float, float, float]) -> PoseSample:
        """One frame at capture time tc from the true pose: dropout draw, then noise."""
        p = self.params
        flip = self.rng.random()
        self._dropping = flip >= self._p_leave if self._dropping else flip < self._p_enter
        noise = self.rng.normal(size=3)
        arrival = tc + p.latency
        if self._dropping:
            return PoseSample(t=tc, x=0.0, y=0.0, theta=0.0, valid=False, t_arrival=arrival)
        return PoseSample(t=tc, x=pose[0] + p.sigma_xy * noise[0],
                          y=pose[1] + p.sigma_xy * noise[1],
                          theta=wrap_angle(pose[2] + p.sigma_theta * noise[2]),
                          valid=True, t_arrival=arrival)


def _interp(a, b, tc):
    """Pose linearly interpolated at tc between samples a = (t, pose) and b = (t, pose)."""
    ta, pa = a
    tb, pb = b
    s = 0.0 if tb <= ta else min(1.0, max(0.0, (tc - ta) / (tb - ta)))
    return tuple(pa[i] + s * (pb[i] - pa[i]) for i in range(3))
