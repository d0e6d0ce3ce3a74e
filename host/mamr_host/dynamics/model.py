"""The MAMR's equations of motion and their fixed-step integration.

Generalised velocity q = (xdot_r, thetadot); the constraint gives ydot_r = -alpha * thetadot.
With M = diag(m, I + m*alpha^2) the paper's equations read (docs/dynamics.md derives them)::

    m * xddot_r           = F_d + sum_i f_i - m*alpha*thetadot^2
    (I + m*alpha^2) * thetaddot = -sum_i y_i * f_i + m*alpha*xdot_r*thetadot

with f_i the friction of brake i along x_r, opposing its slip v_i = xdot_r - y_i*thetadot.
Beyond the paper (zero in its preset): the omni wheel's rollers resist the wheel's sideways
slide ``(x_drive - alpha) * thetadot`` with a Coulomb force (``RobotParams.roller_capacity``).
Each sub-step is split so that every physical guarantee holds exactly in discrete time:

1. gyroscopic terms by an implicit-midpoint (Cayley) update, which conserves kinetic energy;
2. drive force explicitly, back-EMF damping implicitly;
3. Coulomb friction of both brakes, the drive gearbox and the omni rollers by the exact implicit
   step (:func:`implicit_coulomb_step`): stick or slide, never a NaN, never chatter;
4. the pose by the exact SE(2) exponential of the constant body twist, so a stuck brake point
   does not move and point b only moves along the heading.

The batch engine (``mamr_host/batch/mamr_batch_dynamics.c``) carries this integration, with
:mod:`.friction` and :mod:`.actuators`, in C for speed; tests/host/test_batch_dynamics.py holds
it to this definition bit for bit, so a change here must be made there too.
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np

from .actuators import advance_brakes, command_brakes, drive_terms
from .friction import implicit_coulomb_step, regularised_coulomb
from .params import ParameterError, RobotParams, get_preset
from .state import BrakeState, State

# m/s; a slip this small after the friction step is a stuck wheel (the exact step leaves ~1e-17).
_STUCK_SLIP = 1e-12
DEFAULT_SUBSTEP = 1e-3  # s; halving it moves a 10 s run by < 1 mm (tests/host/test_dynamics_*)


def se2_increment(theta: float, u: float, w: float, r: float, h: float) -> tuple[float, float]:
    """Global (dx, dy) in m of G after h s at constant body twist (u, w m/s, r rad/s)."""
    phi = r * h
    if abs(phi) < 1e-6:
        # Taylor series of sin(phi)/phi and (1 - cos(phi))/phi, exact to rounding here.
        s = h * (1.0 - phi * phi / 6.0)
        c = h * (phi / 2.0 - phi ** 3 / 24.0)
    else:
        s = math.sin(phi) / r
        c = (1.0 - math.cos(phi)) / r
    bx = s * u - c * w
    by = c * u + s * w
    ct, st = math.cos(theta), math.sin(theta)
    return (ct * bx - st * by, st * bx + ct * by)


class Robot:
    """The MAMR's dynamics for one parameter set; reentrant (all state is in :class:`State`)."""

    def __init__(self, params: RobotParams | str = "paper",
                 substep: float = DEFAULT_SUBSTEP) -> None:
        """``params``: a RobotParams or a preset name; ``substep``: internal step in s."""
        self.params = get_preset(params) if isinstance(params, str) else params
        if not isinstance(self.params, RobotParams):
            raise ParameterError(f"Robot needs RobotParams or a preset name, got {params!r}")
        if not (isinstance(substep, Real) and 1e-6 <= substep <= 0.05):
            raise ParameterError(f"Robot substep = {substep!r} s must be in [1e-6, 0.05]")
        self.substep = float(substep)

    # --- integration -------------------------------------------------------------------------

    def step(self, state: State, brake1: int, brake2: int, F_d: float, dt: float) -> State:
        """State after ``dt`` s with the brake commands (0/1) and drive command ``F_d`` (N) held.

        ``dt`` is split into equal sub-steps no longer than ``self.substep``.
        """
        if not (isinstance(dt, Real) and math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f"step dt = {dt!r} s must be a positive finite number")
        if not (isinstance(F_d, Real) and math.isfinite(F_d)):
            raise ParameterError(f"step F_d = {F_d!r} N must be a finite number")
        if brake1 not in (0, 1) or brake2 not in (0, 1):
            raise ParameterError(f"step brake1, brake2 = {brake1!r}, {brake2!r} must be 0 or 1")
        p = self.params
        n = max(1, math.ceil(dt / self.substep - 1e-9))
        h = dt / n
        t0 = state.t
        brakes = command_brakes(state.brakes, brake1, brake2, t0, p.brake)
        force, damping, stiction = drive_terms(p.drive, float(F_d))
        cap1, cap2 = p.brake_capacity
        roller = p.roller_capacity
        x, y, th, u, r = state.x, state.y, state.theta, state.xdot_r, state.thetadot
        stuck = state.stuck
        for k in range(n):
            brakes, (e1, e2) = advance_brakes(brakes, t0 + k * h, h, p.brake)
            u, r, stuck = self._velocity_substep(u, r, h, force, damping, stiction,
                                                 (e1 * cap1, e2 * cap2), roller, stuck)
            dx, dy = se2_increment(th, u, -p.alpha * r, r, h)
            x, y, th = x + dx, y + dy, th + r * h
        return State(x=x, y=y, theta=th, xdot_r=u, thetadot=r, t=t0 + float(dt), brakes=brakes,
                     stuck=stuck)

    def _velocity_substep(self, u, r, h, force, damping, stiction, caps, roller, stuck):
        """(xdot_r, thetadot, stuck flags) after one sub-step: gyroscopic, drive, friction.

        ``caps``: kinetic friction capacity of each brake now (N); ``roller``: the omni rollers'
        sideways capacity (N); ``stuck``: which wheels ended the previous sub-step stuck, so may
        hold up to ``static_ratio`` times more.
        """
        p = self.params
        ib = p.inertia_b
        # 1. Cayley update of q' = (h*m*alpha*r) M^-1 S q with S = [[0, -1], [1, 0]]:
        #    the gyroscopic force does no work, and this update keeps that exactly.
        kappa = h * p.m * p.alpha * r
        a = kappa / (2.0 * p.m)
        b = kappa / (2.0 * ib)
        det = 1.0 + a * b
        u, r = ((1.0 - a * b) * u - 2.0 * a * r) / det, ((1.0 - a * b) * r + 2.0 * b * u) / det
        # 2. Drive impulse; the damping sits in the metric, i.e. it is implicit (stable, exact
        #    dead zone: at rest a command below the gearbox friction gives exactly no motion).
        mass = (p.m + h * damping, ib)
        q_star = ((p.m * u + h * force) / mass[0], r)
        # 3. Exact Coulomb step for the braked wheels, the gearbox and the rollers.
        boost = stuck if p.static_ratio != 1.0 else (0, 0)
        qu, qr = implicit_coulomb_step(q_star, mass,
                                       self._contacts(h, caps, stiction, roller, boost))
        now = self._stuck_flags(qu, qr, caps)
        if (boost[0] and not now[0]) or (boost[1] and not now[1]):
            # A wheel broke loose: it slides with kinetic friction from this sub-step on.
            boost = (boost[0] and now[0], boost[1] and now[1])
            qu, qr = implicit_coulomb_step(q_star, mass,
                                           self._contacts(h, caps, stiction, roller, boost))
            now = self._stuck_flags(qu, qr, caps)
        return qu, qr, now

    def _contacts(self, h, caps, stiction, roller, boost):
        """(J0, J1, impulse bound N*s) of brake 1, brake 2, the gearbox and the omni rollers
        for one sub-step (a contact with a zero bound drops out of the step)."""
        p = self.params
        k1 = p.static_ratio if boost[0] else 1.0
        k2 = p.static_ratio if boost[1] else 1.0
        return ((1.0, -p.y1, h * caps[0] * k1), (1.0, -p.y2, h * caps[1] * k2),
                (1.0, 0.0, h * stiction), (0.0, p.x_drive - p.alpha, h * roller))

    def _stuck_flags(self, u, r, caps):
        """0/1 per brake: engaged and (to rounding) not slipping."""
        p = self.params
        return (int(caps[0] > 0.0 and abs(u - p.y1 * r) <= _STUCK_SLIP),
                int(caps[1] > 0.0 and abs(u - p.y2 * r) <= _STUCK_SLIP))

    # --- derived quantities ------------------------------------------------------------------

    def ydot_r(self, state: State) -> float:
        """m/s, lateral velocity of G along y_r, fixed by the constraint: -alpha * thetadot."""
        return -self.params.alpha * state.thetadot

    def global_velocity(self, state: State) -> tuple[float, float, float]:
        """(xdot m/s, ydot m/s, thetadot rad/s) of G in the global frame."""
        w = self.ydot_r(state)
        c, s = math.cos(state.theta), math.sin(state.theta)
        return (c * state.xdot_r - s * w, s * state.xdot_r + c * w, state.thetadot)

    def kinetic_energy(self, state: State) -> float:
        """J, 1/2 m (xdot_r^2 + ydot_r^2) + 1/2 I thetadot^2."""
        p = self.params
        w = self.ydot_r(state)
        return 0.5 * p.m * (state.xdot_r ** 2 + w ** 2) + 0.5 * p.I * state.thetadot ** 2

    def slip_velocities(self, state: State) -> tuple[float, float]:
        """m/s, forward slip of brake points 1 and 2: xdot_r - y_i * thetadot."""
        p = self.params
        return (state.xdot_r - p.y1 * state.thetadot, state.xdot_r - p.y2 * state.thetadot)

    def speed(self, state: State) -> float:
        """m/s, magnitude of the velocity of G: hypot(xdot_r, ydot_r)."""
        return math.hypot(state.xdot_r, self.ydot_r(state))

    def contact_modes(self, state: State, v_tol: float = 1e-9) -> tuple[str, str]:
        """Per brake: "off" (not engaged), "stick" (|slip| <= v_tol m/s) or "slide"."""
        slips = self.slip_velocities(state)
        return tuple("off" if e == 0.0 else ("stick" if abs(v) <= v_tol else "slide")
                     for e, v in zip(state.brakes.engagement, slips))

    def body_to_global(self, state: State, xr: float, yr: float) -> tuple[float, float]:
        """Global (x, y) in m of the body point (xr, yr) m."""
        c, s = math.cos(state.theta), math.sin(state.theta)
        return (state.x + c * xr - s * yr, state.y + s * xr + c * yr)

    def point_b(self, state: State) -> tuple[float, float]:
        """Global (x, y) in m of point b, the middle of the brake axle."""
        return self.body_to_global(state, self.params.alpha, 0.0)

    def brake_points(self, state: State) -> tuple[tuple[float, float], tuple[float, float]]:
        """Global (x, y) in m of brake 1 (left) and brake 2 (right)."""
        p = self.params
        return (self.body_to_global(state, p.alpha, p.y1),
                self.body_to_global(state, p.alpha, p.y2))

    def outline(self, state: State) -> np.ndarray:
        """(5, 2) closed polygon in m: a rectangle around the three wheel contacts, for plots."""
        p = self.params
        mg = p.outline_margin
        corners = [(p.alpha + mg, p.y1 + mg), (p.x_drive - mg, p.y1 + mg),
                   (p.x_drive - mg, p.y2 - mg), (p.alpha + mg, p.y2 - mg)]
        pts = [self.body_to_global(state, cx, cy) for cx, cy in corners]
        return np.array(pts + pts[:1])

    def derivatives(self, state: State, brake1: float, brake2: float, F_d: float,
                    v_eps: float = 1e-4) -> tuple[float, float, float, float, float]:
        """The paper's equations, friction regularised with ``v_eps`` (m/s), as a plain ODE.

        Returns (xdot, ydot, thetadot, xddot_r, thetaddot) in SI units. A reference for
        cross-checks while the brakes slide; :meth:`step` does not use it. ``brake1``/``brake2``
        are the engagements F^(i) in [0, 1] (the brake delay model is not applied here).
        """
        p = self.params
        u, r = state.xdot_r, state.thetadot
        w = -p.alpha * r
        cap1, cap2 = p.brake_capacity
        force, damping, stiction = drive_terms(p.drive, float(F_d))
        f1 = regularised_coulomb(u - p.y1 * r, brake1 * cap1, v_eps)
        f2 = regularised_coulomb(u - p.y2 * r, brake2 * cap2, v_eps)
        fd = force - damping * u + regularised_coulomb(u, stiction, v_eps)
        lever = p.x_drive - p.alpha  # the rollers' sideways slide per rad/s of yaw
        f_roll = regularised_coulomb(lever * r, p.roller_capacity, v_eps)
        xddot_r = (fd + f1 + f2) / p.m + w * r
        thetaddot = (-(p.y1 * f1 + p.y2 * f2) + lever * f_roll
                     + p.m * p.alpha * u * r) / p.inertia_b
        xdot, ydot, _ = self.global_velocity(state)
        return (xdot, ydot, r, xddot_r, thetaddot)

    def at_rest(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0,
                brake1: int = 0, brake2: int = 0) -> State:
        """A state at rest at pose (x m, y m, theta rad) with settled brakes (whose wheels stick)."""
        brakes = BrakeState.settled(brake1, brake2)
        return State(x=x, y=y, theta=theta, brakes=brakes, stuck=brakes.command)
