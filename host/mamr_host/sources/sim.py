"""``sim``: the dynamics model as a virtual robot, driven by the board's own telemetry.

Hardware-in-the-loop without a robot: a real UNO (or the virtual board) on the desk receives the
model's poses, and every TELEMETRY it sends back (brake bits and drive command) becomes the
model's input for the next frame period. URL::

    sim[:PRESET][?c0=x,y,theta][&scenario=NAME][&rate=100][&noise=0.0005][&noise_deg=0.2]
       [&latency=0][&dropout=0][&seed=0][&speed=1][&heading_bias=0]

c0 in m, m, deg (default: the scenario's, else the paper's full-parking start -0.2,0.6,0);
PRESET a :mod:`mamr_host.dynamics` preset (default: the scenario's, else ``paper_093_dc``: the
paper's equations with a DC-motor drive, whose speed stays bounded under a constant force); noise in
m and deg (default 0: noise-free); latency in s; dropout the fraction of lost frames;
heading_bias in deg is added to every heading the source reports (a robot whose calibration's
body_yaw is off by that much: what the stream's heading check catches).

The model advances exactly one frame period per frame, and frames are paced by the wall clock,
so a late host slows simulated time instead of skipping model steps. ``speed=4`` runs the model
four times faster than real time (frame timestamps stay in simulated time, so the board's
controller sees the nominal rate; only its wall-clock timers, dwell and timeout, do not scale).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import UserError
from .base import Pose, PoseSource, WallPacer

DEFAULT_C0 = (-0.20, 0.60, 0.0)  # m, m, deg: the paper's full-parking start


class SimSource(PoseSource):
    """A simulated robot whose actuators follow the board's TELEMETRY."""

    def __init__(self, preset: str | None = None, c0: tuple[float, float, float] | None = None,
                 rate: float = 100.0, noise_m: float = 0.0, noise_deg: float = 0.0,
                 latency: float = 0.0, dropout: float = 0.0, seed: int = 0,
                 scenario: str | None = None, speed: float = 1.0,
                 heading_bias_deg: float = 0.0) -> None:
        if scenario:
            from ..scenarios import get_scenario
            sc = get_scenario(scenario)
            preset = preset or sc.preset
            c0 = c0 or sc.c0
        self.preset = preset or "paper_093_dc"
        self.c0 = tuple(c0 or DEFAULT_C0)
        if not (math.isfinite(rate) and 0 < rate <= 1000):
            raise UserError(f"sim source rate: expected 0 < rate <= 1000 Hz, found {rate}")
        if not (math.isfinite(speed) and 0 < speed <= 20):
            raise UserError(f"sim source speed: expected 0 < speed <= 20, found {speed}")
        if not (math.isfinite(heading_bias_deg) and -360 <= heading_bias_deg <= 360):
            raise UserError(f"sim source heading_bias: expected -360..360 deg, found "
                            f"{heading_bias_deg}")
        self.heading_bias = math.radians(heading_bias_deg)
        self.rate, self.speed = float(rate), float(speed)
        # Frames per wall-clock second: a faster-than-real-time sim sends proportionally more.
        self.nominal_rate = self.rate * self.speed
        self.noise_m, self.noise_deg = noise_m, noise_deg
        self.latency, self.dropout, self.seed, self.scenario = latency, dropout, seed, scenario
        self.exact_repeats_ok = noise_m == 0 and noise_deg == 0
        self.command = (0, 0, 0.0)  # brake1, brake2, drive N: what the board last commanded
        self.state = None
        self._k = 0

    def open(self) -> None:
        from ..dynamics import MocapParams, MocapSensor, Robot
        self.robot = Robot(self.preset)
        x, y, th = self.c0
        self.state = self.robot.at_rest(x, y, math.radians(th))
        self.sensor = MocapSensor(
            MocapParams(rate_hz=self.rate, latency=self.latency, sigma_xy=self.noise_m,
                        sigma_theta=math.radians(self.noise_deg), dropout_prob=self.dropout),
            rng=np.random.default_rng(self.seed))
        self.sensor.update(0.0, self.state.pose)
        self._pace = WallPacer()  # starts at the first read
        self._k = 0

    #: s without telemetry after which the model assumes the board went SAFE (brakes on, drive
    #: off), as the firmware does after ``timeout_ms`` without poses (a pulled cable).
    telemetry_timeout = 0.25
    #: With ``wait_for_answers`` (set by ``mamr-host experiment --port``), s the model waits past
    #: a frame's due time for the board's answer to the previous frame, so that answer is the
    #: input of the step it belongs to (the contract of a run log: row k's commands act from
    #: row k on) even when the host loop or the link is a few ms slow: the log is then exact
    #: for identification. Off by default: the model runs on as a robot would.
    answer_grace = 0.1
    wait_for_answers = False

    def on_telemetry(self, fields: dict, t_host: float) -> None:
        bits = int(fields.get("outputs", 0))
        self.command = (bits & 1, (bits >> 1) & 1, int(fields.get("drive_mN", 0)) / 1000.0)
        self._last_telemetry = time.monotonic()
        self._awaiting = None

    def read(self, timeout: float) -> Pose | None:
        period = 1.0 / self.rate
        due = self._pace.wait((self._k + 1) * period / self.speed, timeout)
        if due is None:
            return None
        sent = getattr(self, "_awaiting", None) if self.wait_for_answers else None
        if sent is not None and time.monotonic() - max(due, sent) < self.answer_grace:
            time.sleep(min(max(timeout, 0.0), 0.0005))
            return None  # the answer to the last frame is on its way: step with it
        self._awaiting = None
        self._k += 1
        last = getattr(self, "_last_telemetry", None)
        if last is not None and time.monotonic() - last > self.telemetry_timeout:
            self.command = (1, 1, 0.0)  # the board has gone SAFE by now
        b1, b2, force = self.command
        self.state = self.robot.step(self.state, b1, b2, force, period)
        frames = self.sensor.update(self._k * period, self.state.pose)
        if not frames:
            return None
        f = frames[-1]
        if not f.valid:
            return Pose(f.t, math.nan, math.nan, math.nan, False, "lost tracking (sim dropout)",
                        self._k)
        self._awaiting = time.monotonic()
        return Pose(float(f.t), float(f.x), float(f.y), float(f.theta) + self.heading_bias, True,
                    "", self._k)

    def truth(self) -> tuple[float, float, float]:
        """True pose (m, m, rad) of the model now."""
        return self.state.pose

    def describe(self) -> dict:
        return {"kind": "sim", "preset": self.preset, "c0": list(self.c0),
                "rate_hz": self.rate, "speed": self.speed, "noise_m": self.noise_m,
                "noise_deg": self.noise_deg, "latency_s": self.latency,
                "dropout": self.dropout, "seed": self.seed, "scenario": self.scenario,
                "heading_bias_deg": math.degrees(self.heading_bias)}
