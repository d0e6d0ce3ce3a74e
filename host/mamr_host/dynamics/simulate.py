"""Open-loop or closed-loop simulation of the model at a fixed control period."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .model import Robot
from .params import ParameterError
from .state import State

# controller(t s, state) -> (brake1 0/1, brake2 0/1, F_d N), called once per control period.
Controller = Callable[[float, State], tuple[int, int, float]]


@dataclass(frozen=True)
class Trajectory:
    """Samples at each control instant; row k holds the state at t[k] and the command applied
    from t[k] to t[k+1] (the last row repeats the previous command)."""

    t: np.ndarray  # s
    x: np.ndarray  # m
    y: np.ndarray  # m
    theta: np.ndarray  # rad, continuous
    xdot_r: np.ndarray  # m/s
    thetadot: np.ndarray  # rad/s
    brake1: np.ndarray  # 0/1, command
    brake2: np.ndarray  # 0/1, command
    F_d: np.ndarray  # N, drive command
    engagement1: np.ndarray  # -, brake 1 engagement in [0, 1]
    engagement2: np.ndarray  # -, brake 2 engagement in [0, 1]
    states: tuple[State, ...]  # the full states, same rows


def simulate(robot: Robot, state0: State, controller: Controller, duration: float,
             control_dt: float = 0.01, stop: Callable[[State], bool] | None = None
             ) -> Trajectory:
    """Run ``controller`` every ``control_dt`` s for ``duration`` s (or until ``stop(state)``)."""
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ParameterError(f"simulate duration = {duration!r} s must be >= 0")
    if not (math.isfinite(control_dt) and control_dt > 0.0):
        raise ParameterError(f"simulate control_dt = {control_dt!r} s must be > 0")
    n = round(duration / control_dt)
    states = [state0]
    commands = []
    state = state0
    for _ in range(n):
        b1, b2, f = controller(state.t, state)
        commands.append((int(bool(b1)), int(bool(b2)), float(f)))
        state = robot.step(state, b1, b2, f, control_dt)
        states.append(state)
        if stop is not None and stop(state):
            break
    commands.append(commands[-1] if commands else (0, 0, 0.0))
    cmd = np.array(commands, dtype=float)

    def col(name: str) -> np.ndarray:
        return np.array([getattr(s, name) for s in states], dtype=float)

    return Trajectory(
        t=col("t"), x=col("x"), y=col("y"), theta=col("theta"), xdot_r=col("xdot_r"),
        thetadot=col("thetadot"), brake1=cmd[:, 0].astype(int), brake2=cmd[:, 1].astype(int),
        F_d=cmd[:, 2], engagement1=np.array([s.brakes.engagement[0] for s in states]),
        engagement2=np.array([s.brakes.engagement[1] for s in states]), states=tuple(states))
