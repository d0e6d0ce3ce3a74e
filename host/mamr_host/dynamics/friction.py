"""Coulomb friction without the singularity at zero slip.

The paper writes each brake's friction as ``-c * v / |v|``, undefined at ``v = 0``. Coulomb's law
proper is set-valued there: ``|f| <= c`` when the contact sticks. :func:`implicit_coulomb_step`
applies that law exactly over one time step (Moreau's implicit time-stepping): the new velocity is
the unique minimiser of a strictly convex function, so a contact either slides with ``|f| = c`` or
sticks with exactly zero slip — no regularisation scale, no chatter, no step-size-dependent creep.

:func:`regularised_coulomb` is the smooth version (``v / sqrt(v^2 + eps^2)``) used only by the
reference right-hand side of the paper's equations, valid away from zero slip.

mamr_host/batch/mamr_batch_dynamics.c repeats this in C, held to it bit for bit by
tests/host/test_batch_dynamics.py and test_batch_equality.py: change both or neither.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import product


def regularised_coulomb(v: float, capacity: float, v_eps: float) -> float:
    """N, smooth Coulomb force opposing slip ``v`` (m/s): -capacity * v / sqrt(v^2 + v_eps^2)."""
    return -capacity * v / math.sqrt(v * v + v_eps * v_eps)


def _objective(q: tuple[float, float], q_star: tuple[float, float], a: tuple[float, float],
               contacts: Sequence[tuple[float, float, float]]) -> float:
    """Value of 1/2 |q - q*|_A^2 + sum w_k |J_k q| (the function the step minimises)."""
    du = q[0] - q_star[0]
    dr = q[1] - q_star[1]
    value = 0.5 * (a[0] * du * du + a[1] * dr * dr)
    for j0, j1, w in contacts:
        value += w * abs(j0 * q[0] + j1 * q[1])
    return value


def _slide(q_star, a, contacts, signs):
    """Velocity when every contact slides with the given sign of its slip."""
    u, r = q_star
    for (j0, j1, w), s in zip(contacts, signs):
        u -= s * w * j0 / a[0]
        r -= s * w * j1 / a[1]
    return (u, r)


def _stick(q0, a, contact):
    """Project q0 (in the A metric) onto the line where ``contact`` has zero slip."""
    j0, j1, _ = contact
    slip = j0 * q0[0] + j1 * q0[1]
    denom = j0 * j0 / a[0] + j1 * j1 / a[1]
    k = slip / denom
    return (q0[0] - k * j0 / a[0], q0[1] - k * j1 / a[1])


def _shrink(v: float, t: float) -> float:
    """Soft threshold: v moved towards 0 by t, stopping at exactly 0."""
    if v > t:
        return v - t
    if v < -t:
        return v + t
    return 0.0


def _separable_step(q_star, a, live) -> tuple[float, float] | None:
    """The minimiser in closed form when each contact acts on one coordinate only, at most one
    contact per coordinate (both brakes released: the gearbox on xdot_r, the omni rollers on
    thetadot). The objective then splits into two 1-D problems, each a soft threshold. None
    when the contacts do not split that way."""
    shrink = [0.0, 0.0]
    used = [False, False]
    for j0, j1, w in live:
        if j1 == 0.0 and j0 != 0.0:
            axis, j = 0, j0
        elif j0 == 0.0 and j1 != 0.0:
            axis, j = 1, j1
        else:
            return None
        if used[axis]:
            return None
        used[axis] = True
        shrink[axis] = w * abs(j) / a[axis]
    return (_shrink(q_star[0], shrink[0]), _shrink(q_star[1], shrink[1]))


def implicit_coulomb_step(q_star: tuple[float, float], a: tuple[float, float],
                          contacts: Sequence[tuple[float, float, float]]) -> tuple[float, float]:
    """Generalised velocity after one step of exact Coulomb friction.

    ``q_star`` is the velocity (xdot_r m/s, thetadot rad/s) the step would reach without friction,
    ``a`` the diagonal of the (positive) mass matrix (kg, kg*m^2), and each contact is
    ``(J0, J1, w)``: its slip is ``J0*xdot_r + J1*thetadot`` and ``w = h * capacity`` (N*s) is the
    most impulse it can give in the step. Returns the minimiser of
    ``1/2 |q - q*|_A^2 + sum w |J q|``, which is the implicit Euler step of Coulomb's law.

    Contacts must be pairwise non-parallel (true for the two brakes, the drive's gearbox friction
    and the omni rollers' sideways friction whenever y1 > 0 > y2). Then at the optimum either
    q = 0, or at most one contact sticks; every such pattern gives a candidate in closed form,
    and the candidate with the lowest objective is the exact minimiser (the true pattern is among
    them and the function is strictly convex).

    Two cases skip the enumeration (most sub-steps of a run, so SIL runs about 3x faster) and
    give the same velocities bit for bit on every scenario: at rest with nothing pushing
    (q* = 0, e.g. PARKED), and contacts that each act on one coordinate (both brakes released:
    the gearbox on xdot_r, the rollers on thetadot), where the problem splits into two soft
    thresholds. tests/host/test_dynamics_friction.py checks both against the enumeration.
    """
    live = [c for c in contacts if c[2] > 0.0]
    if not live:
        return q_star
    if q_star == (0.0, 0.0):
        return (0.0, 0.0)  # at rest and nothing pushes: the objective's minimum is 0, at 0
    separable = _separable_step(q_star, a, live)
    if separable is not None:
        return separable
    return _enumerate(q_star, a, live)


def _enumerate(q_star, a, live) -> tuple[float, float]:
    """The general case: every stick/slide pattern's candidate, the lowest objective wins."""
    best = (0.0, 0.0)
    best_value = _objective(best, q_star, a, live)
    n = len(live)
    for signs in product((-1.0, 1.0), repeat=n):
        q = _slide(q_star, a, live, signs)
        value = _objective(q, q_star, a, live)
        if value < best_value:
            best, best_value = q, value
    for k in range(n):
        others = live[:k] + live[k + 1:]
        for signs in product((-1.0, 1.0), repeat=n - 1):
            q = _stick(_slide(q_star, a, others, signs), a, live[k])
            value = _objective(q, q_star, a, live)
            if value < best_value:
                best, best_value = q, value
    return best
