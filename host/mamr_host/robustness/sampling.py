"""Draw samples from an uncertainty set and turn each into one closed-loop experiment.

Sampling is on the unit cube (Latin hypercube or scrambled Sobol from ``scipy.stats.qmc``,
seeded), then each column goes through its distribution's inverse CDF, so that a seed gives the
same samples on every machine and for every candidate controller (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamics import MocapParams, RobotParams, get_preset
from ..dynamics.params import BrakeActuator, DCMotorDrive, ParameterError
from ..errors import UserError
from ..scenarios import Goal, Scenario
from .uncertainty import SetError, UncertaintySet, load_set

SAMPLERS = ("lhs", "sobol", "random")
#: Goal when a set names none: 7 m ahead on the world x axis (the sweep's default goal).
DEFAULT_GOAL = {"goal.x": 7.0, "goal.y": 0.0, "goal.beta_deg": 0.0}


@dataclass(frozen=True)
class Samples:
    """n samples of a set: ``values[i, j]`` is quantity ``names[j]`` of sample i."""

    names: list[str]
    values: np.ndarray  # (n, len(names)), in the units of the set (ms, mm, deg, ...)
    seeds: list[int]  # per-sample seed of the mocap noise and dropouts

    def row(self, i: int) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.values[i])}

    def __len__(self) -> int:
        return len(self.seeds)


def unit_cube(n: int, d: int, seed: int, method: str = "lhs") -> np.ndarray:
    """n points in [0, 1)^d, reproducible from ``seed``."""
    if n < 1:
        raise UserError(f"--samples must be >= 1, got {n}")
    if method not in SAMPLERS:
        raise UserError(f"sampler {method!r}: expected one of {', '.join(SAMPLERS)}")
    if d == 0:
        return np.zeros((n, 0))
    from scipy.stats import qmc

    if method == "lhs":
        return qmc.LatinHypercube(d=d, seed=seed).random(n)
    if method == "sobol":
        # Sobol points are balanced in powers of two; other n are still fine, just less even.
        return qmc.Sobol(d=d, scramble=True, seed=seed).random(n)
    return np.random.default_rng(seed).random((n, d))


def draw(uset: UncertaintySet, n: int, seed: int = 0, method: str = "lhs") -> Samples:
    """n samples of ``uset``; the same (set, n, seed, method) always gives the same samples."""
    names = uset.names
    u = unit_cube(n, len(names), seed, method)
    values = np.column_stack([uset.uncertain[k].ppf(u[:, j]) for j, k in enumerate(names)]) \
        if names else np.zeros((n, 0))
    seeds = [int(s) for s in np.random.SeedSequence(seed).generate_state(n)]
    return Samples(names, values, seeds)


def quantities(uset: UncertaintySet, sample: dict[str, float]) -> dict[str, float]:
    """Every named quantity of one sample: the set's fixed values overlaid by the sample's."""
    return {**uset.fixed, **sample}


def robot_for(uset: UncertaintySet, q: dict[str, float]) -> RobotParams:
    """The base preset with the sample's dynamics quantities applied."""
    base = get_preset(uset.preset)
    robot = {k.split(".", 1)[1]: v for k, v in q.items() if k.startswith("robot.")}
    if "mu" in robot:
        robot["mu1"] = robot["mu2"] = robot.pop("mu")
    drive = {k.split(".", 1)[1]: v for k, v in q.items() if k.startswith("drive.")}
    brake = {k.split(".", 1)[1][:-3]: v / 1000.0 for k, v in q.items() if k.startswith("brake.")}
    try:
        if drive:
            # A set that names drive constants means a DC motor, whatever the preset had.
            base_drive = base.drive if isinstance(base.drive, DCMotorDrive) else DCMotorDrive()
            robot["drive"] = DCMotorDrive(**{**_fields(base_drive), **drive})
        if brake:
            robot["brake"] = BrakeActuator(**{**_fields(base.brake), **brake})
        return base.replace(**robot)
    except ParameterError as exc:
        raise SetError(uset.source, "robot", "a consistent robot for every sample", str(exc)) \
            from None


def _fields(obj) -> dict:
    from dataclasses import fields

    return {f.name: getattr(obj, f.name) for f in fields(obj) if f.init}


def mocap_for(q: dict[str, float]) -> MocapParams:
    """The default mocap (docs/streaming.md) with the sample's mocap quantities applied."""
    base = MocapParams()
    m = {k.split(".", 1)[1]: v for k, v in q.items() if k.startswith("mocap.")}
    conv = {"latency_ms": ("latency", 1e-3), "sigma_xy_mm": ("sigma_xy", 1e-3),
            "sigma_theta_deg": ("sigma_theta", math.pi / 180.0)}
    kw = {}
    for key, value in m.items():
        name, scale = conv.get(key, (key, 1.0))
        kw[name] = value * scale
    try:
        return MocapParams(**{**_fields(base), **kw})
    except ParameterError as exc:
        raise UserError(f"mocap of a sample: {exc}") from None


def start_goal(uset: UncertaintySet, q: dict[str, float]) -> tuple[tuple, Goal]:
    """(c0 as x m, y m, theta deg; goal in the world frame) of one sample."""
    x0, y0, th0 = q.get("start.x", 0.0), q.get("start.y", 0.0), q.get("start.theta_deg", 0.0)
    g = {k: q.get(k, DEFAULT_GOAL[k]) for k in DEFAULT_GOAL}
    gx, gy, beta = g["goal.x"], g["goal.y"], g["goal.beta_deg"]
    if uset.goal_frame == "start":
        # x ahead of the start pose, y to its left: behind and beside are negative x and y != 0.
        c, s = math.cos(math.radians(th0)), math.sin(math.radians(th0))
        gx, gy, beta = x0 + c * gx - s * gy, y0 + s * gx + c * gy, th0 + beta
    beta = math.degrees(math.remainder(math.radians(beta), 2 * math.pi))
    return (x0, y0, th0), Goal(round(gx, 6), round(gy, 6), round(beta, 6), free_x=uset.free_x)


def experiments(uset: UncertaintySet, samples: Samples, params: dict[str, int] | None = None):
    """One :class:`mamr_host.batch.Experiment` per sample (firmware ``params`` for every one)."""
    from ..batch import Experiment

    out = []
    for i in range(len(samples)):
        q = quantities(uset, samples.row(i))
        c0, goal = start_goal(uset, q)
        sc = Scenario(f"{uset.name}#{i}", f"sample {i} of the uncertainty set {uset.name}",
                      c0, goal, preset=uset.preset, duration=uset.duration,
                      mocap_rate=mocap_for(q).rate_hz, params=dict(params or {}))
        out.append(Experiment(scenario=sc, robot=robot_for(uset, q), mocap=mocap_for(q),
                              seed=samples.seeds[i]))
    return out


def picked(set_name: str, n: int, seed: int, indices, params: dict[str, int] | None = None):
    """Samples ``indices`` of ``mamr-host robustness SET --samples n --seed seed`` as
    experiments (firmware ``params`` for each): a run named in a robustness report, again."""
    uset = load_set(set_name)
    exps = experiments(uset, draw(uset, n, seed=seed), params)
    return [exps[i] for i in indices]
