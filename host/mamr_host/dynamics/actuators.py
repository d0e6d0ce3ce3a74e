"""Actuator models: solenoid brake timing and the drive force law.

Both are pure functions of their inputs, so :class:`mamr_host.dynamics.Robot` stays reentrant.

mamr_host/batch/mamr_batch_dynamics.c repeats this in C, held to it bit for bit by
tests/host/test_batch_dynamics.py and test_batch_equality.py: change both or neither.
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


def _relax(e: float, goal: float, tau: float, span: float) -> tuple[float, float]:
    """(engagement after span s, its integral over span in s) for de/dt = (goal - e)/tau."""
    if tau == 0.0:
        return goal, goal * span
    decay = math.exp(-span / tau)
    return goal + (e - goal) * decay, goal * span + (e - goal) * tau * (1.0 - decay)


def advance_brakes(state: BrakeState, t: float, h: float,
                   act: BrakeActuator) -> tuple[BrakeState, tuple[float, float]]:
    """(brake state at t + h, mean engagement of each brake over [t, t + h]).

    Edges due inside the interval switch the target at their exact time; the mean engagement is
    what scales the friction impulse of the sub-step, so dead times need not be multiples of it.
    """
    target = list(state.target)
    engagement = list(state.engagement)
    area = [0.0, 0.0]
    now = [t, t]  # how far each brake has been advanced
    pending = []
    for edge in sorted(state.pending):
        t_eff, i, value = edge
        if t_eff > t + h - _TIME_EPS:
            pending.append(edge)
            continue
        span = max(0.0, t_eff - now[i])
        tau = act.tau_on if target[i] else act.tau_off
        engagement[i], part = _relax(engagement[i], float(target[i]), tau, span)
        area[i] += part
        now[i] += span
        target[i] = value
    for i in (0, 1):
        span = t + h - now[i]
        tau = act.tau_on if target[i] else act.tau_off
        engagement[i], part = _relax(engagement[i], float(target[i]), tau, span)
        area[i] += part
    e = tuple(min(1.0, max(0.0, v)) for v in engagement)
    mean = tuple(min(1.0, max(0.0, a / h)) for a in area)
    return (BrakeState(command=state.command, engagement=e, target=(target[0], target[1]),
                       pending=tuple(pending)), mean)


def drive_terms(drive: Drive, f_cmd: float) -> tuple[float, float, float]:
    """(applied force N, damping N*s/m, gearbox Coulomb capacity N) of the drive for ``f_cmd`` N.

    The damping multiplies xdot_r and is integrated implicitly; the Coulomb capacity is handled
    by the set-valued friction step like a brake, which is what makes the dead zone exact.
    """
    if isinstance(drive, DCMotorDrive):
        force = max(-drive.force_max, min(drive.force_max, f_cmd))
        return (force, drive.damping, drive.stiction)
    return (f_cmd, 0.0, 0.0)
