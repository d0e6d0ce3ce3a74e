"""Logs as a capture system would have recorded them, from a simulation's true poses.

``mamr-host sim --log`` writes the model's true pose at each control instant. A stream log of
the same run would hold, at each row, the pose captured one mocap latency earlier, with the
capture system's noise: :func:`as_captured` makes that log, so closed-loop runs can test the
identification under realistic measurements (tests, benchmarks).

:data:`TRUTH_TOML` is the robot those round trips recover (:func:`truth_robot` as parameters).
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics import MocapParams, RobotParams
from ..dynamics.preset_file import parse_preset

#: The robot the identification round trips recover (tests and benchmarks), as a preset file:
#: the prototype with other values in every group the fit estimates, so that no built-in preset
#: is the answer.
TRUTH_TOML = """\
base = "prototype"
I = 0.21
mu1 = 0.52
mu2 = 0.41
roller_resistance = 0.03
[drive]
force_max = 16.0
damping = 31.0
stiction = 1.2
[brake]
delay_on = 0.022
delay_off = 0.031
tau_on = 0.004
tau_off = 0.006
"""


def truth_robot() -> RobotParams:
    """:data:`TRUTH_TOML` as parameters."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    return parse_preset(tomllib.loads(TRUTH_TOML), "mamr_host.identify.synthetic.TRUTH_TOML").params


def as_captured(rows: dict[str, np.ndarray], mocap: MocapParams,
                rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Columns with x, y, theta replaced by the pose at t - latency plus Gaussian noise; rows
    before the first capture are marked invalid (``valid`` = 0)."""
    t = np.asarray(rows["t"], dtype=float)
    tau = t - mocap.latency
    out = dict(rows)
    th = np.unwrap(np.radians(np.asarray(rows["theta"], dtype=float)))
    n = len(t)
    noise = rng.normal(size=(n, 3))
    x = np.interp(tau, t, rows["x"]) + mocap.sigma_xy * noise[:, 0]
    y = np.interp(tau, t, rows["y"]) + mocap.sigma_xy * noise[:, 1]
    theta = np.interp(tau, t, th) + mocap.sigma_theta * noise[:, 2]
    valid = tau >= t[0]
    out["x"] = np.where(valid, x, math.nan)
    out["y"] = np.where(valid, y, math.nan)
    out["theta"] = np.where(valid, np.degrees(theta), math.nan)
    out["valid"] = valid.astype(float)
    return out
