"""Actuator models: solenoid brake timing and the drive force law.

Both are pure functions of their inputs, so :class:`mamr_host.dynamics.Robot` stays reentrant.
"""

from __future__ import annotations

import math

from .params import BrakeActuator, DCMotorDrive, Drive
from .state import BrakeState

# Command edges closer than this to a sub-step boundary count as due at it (float round-off of t).
_TIME_EPS = 1e-9  # s


def command_brakes(state: BrakeState, brake1: int, brake2: int, t: float,
                   act: BrakeActuator) -> BrakeState:
    """Register a brake command received at time ``t`` (s); edges take effect after their delay."""
    cmd = (int(bool(brake1)), int(bool(brake2)))
    if cmd == state.command:
        return state
    pending = list(state.pending)
    for i in (0, 1):
        if cmd[i] != state.command[i]:
            t_eff = t + (act.delay_on if cmd[i] else act.delay_off)
            # A newer edge supersedes older ones of the same brake that would land after it
            # (possible when delay_off < delay_on), so the brake always ends where commanded.
            pending = [e for e in pending if e[1] != i or e[0] < t_eff]
            pending.append((t_eff, i, cmd[i]))
    return BrakeState(command=cmd, engagement=state.engagement, target=state.target,
                      pending=tuple(pending))


def advance_brakes(state: BrakeState, t: float, h: float, act: BrakeActuator) -> BrakeState:
    """Brake state at ``t + h`` (s): apply edges due by ``t``, then the first-order rise/fall."""
    target = list(state.target)
    pending = []
    for edge in sorted(state.pending):
        if edge[0] <= t + _TIME_EPS:
            target[edge[1]] = edge[2]
        else:
            pending.append(edge)
    engagement = []
    for i in (0, 1):
        e = state.engagement[i]
        tau = act.tau_on if target[i] else act.tau_off
        goal = float(target[i])
        # Exact solution of de/dt = (goal - e)/tau over h for a constant goal.
        e = goal if tau == 0.0 else goal + (e - goal) * math.exp(-h / tau)
        engagement.append(min(1.0, max(0.0, e)))
    return BrakeState(command=state.command, engagement=(engagement[0], engagement[1]),
                      target=(target[0], target[1]), pending=tuple(pending))


def drive_terms(drive: Drive, f_cmd: float) -> tuple[float, float, float]:
    """(applied force N, damping N*s/m, gearbox Coulomb capacity N) of the drive for ``f_cmd`` N.

    The damping multiplies xdot_r and is integrated implicitly; the Coulomb capacity is handled
    by the set-valued friction step like a brake, which is what makes the dead zone exact.
    """
    if isinstance(drive, DCMotorDrive):
        force = max(-drive.force_max, min(drive.force_max, f_cmd))
        return (force, drive.damping, drive.stiction)
    return (f_cmd, 0.0, 0.0)
