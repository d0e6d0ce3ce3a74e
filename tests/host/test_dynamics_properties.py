"""Physical properties of the model that must hold for any state and input (hypothesis)."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from mamr_host.dynamics import PRESETS, BrakeActuator, DCMotorDrive, Robot, State, get_preset

IDEAL_PRESETS = ["paper", "paper_093", "high_friction", "high_friction_093"]
SETTINGS = settings(max_examples=25, deadline=None)

presets = st.sampled_from(sorted(PRESETS))
brake_pair = st.tuples(st.integers(0, 1), st.integers(0, 1))


@st.composite
def moving_states(draw, u_max=1.0, r_max=2.0):
    return State(x=draw(st.floats(-3, 3)), y=draw(st.floats(-3, 3)),
                 theta=draw(st.floats(-math.pi, math.pi)),
                 xdot_r=draw(st.floats(-u_max, u_max)), thetadot=draw(st.floats(-r_max, r_max)))


def run(robot, state, brakes, forces, dt=0.02):
    """States after each (brake pair, force) segment of length dt."""
    out = [state]
    for (b1, b2), f in zip(brakes, forces):
        out.append(robot.step(out[-1], b1, b2, f, dt))
    return out


@SETTINGS
@given(name=presets, s0=moving_states(), brakes=st.lists(brake_pair, min_size=5, max_size=40),
       force=st.floats(-8, 8))
def test_point_b_never_slides_sideways(name, s0, brakes, force):
    robot = Robot(name)
    p = robot.params
    states = run(robot, s0, brakes, [force] * len(brakes), dt=robot.substep)
    for a, b in itertools.pairwise(states):
        (xa, ya), (xb, yb) = robot.point_b(a), robot.point_b(b)
        # Point b moves on an arc tangent to the heading, so its chord follows the mean heading.
        mid = 0.5 * (a.theta + b.theta)
        lateral = -math.sin(mid) * (xb - xa) + math.cos(mid) * (yb - ya)
        assert abs(lateral) <= 1e-12 + 1e-9 * math.hypot(xb - xa, yb - ya)
        assert robot.ydot_r(b) == -p.alpha * b.thetadot


@SETTINGS
@given(name=presets, s0=moving_states(), brakes=st.lists(brake_pair, min_size=5, max_size=60),
       ratio=st.sampled_from([1.0, 1.0, 1.3, 2.0]))
def test_kinetic_energy_never_rises_without_drive(name, s0, brakes, ratio):
    robot = Robot(get_preset(name).replace(static_ratio=ratio))
    states = run(robot, s0, brakes, [0.0] * len(brakes))
    energy = [robot.kinetic_energy(s) for s in states]
    for before, after in itertools.pairwise(energy):
        assert after <= before * (1 + 1e-12) + 1e-15


def mirrored(params):
    return params.replace(y1=-params.y2, y2=-params.y1, mu1=params.mu2, mu2=params.mu1)


@SETTINGS
@given(name=presets, s0=moving_states(), brakes=st.lists(brake_pair, min_size=5, max_size=40),
       forces=st.lists(st.floats(-8, 8), min_size=40, max_size=40),
       y1=st.floats(0.05, 0.3), y2=st.floats(-0.3, -0.05), mu1=st.floats(0.1, 1.0),
       mu2=st.floats(0.1, 1.0), ratio=st.sampled_from([1.0, 1.4]))
def test_mirroring_y_and_swapping_brakes_mirrors_the_trajectory(name, s0, brakes, forces, y1, y2,
                                                                mu1, mu2, ratio):
    params = get_preset(name).replace(y1=y1, y2=y2, mu1=mu1, mu2=mu2, static_ratio=ratio)
    robot, twin = Robot(params), Robot(mirrored(params))
    m0 = State(x=s0.x, y=-s0.y, theta=-s0.theta, xdot_r=s0.xdot_r, thetadot=-s0.thetadot)
    a = run(robot, s0, brakes, forces)
    b = run(twin, m0, [(b2, b1) for b1, b2 in brakes], forces)
    for sa, sb in zip(a, b):
        assert np.allclose([sa.x, sa.y, sa.theta, sa.xdot_r, sa.thetadot],
                           [sb.x, -sb.y, -sb.theta, sb.xdot_r, -sb.thetadot], atol=1e-9)


@SETTINGS
@given(name=st.sampled_from(IDEAL_PRESETS), which=st.integers(0, 1), share=st.floats(0.05, 0.6),
       duration=st.floats(0.2, 2.0), reverse=st.booleans())
def test_one_brake_from_rest_pivots_about_that_wheel(name, which, share, duration, reverse):
    robot = Robot(name)
    p = robot.params
    cap = p.brake_capacity[which]
    y_i = (p.y1, p.y2)[which]
    force = share * cap * (-1.0 if reverse else 1.0)
    inertia = p.I + p.m * (p.alpha ** 2 + y_i ** 2)  # about the braked wheel
    rdot = force * y_i / inertia
    r_end = rdot * duration
    # Stay where static friction can still hold the wheel (it must also give the centripetal
    # force): friction needed = m*y*rdot + m*alpha*r^2 - F.
    assume(abs(p.m * y_i * rdot + p.m * p.alpha * r_end ** 2 - force) < 0.95 * cap)
    s0 = robot.at_rest(x=0.4, y=-0.3, theta=0.7)
    pivot = robot.brake_points(s0)[which]
    n = round(duration / 0.01)
    states = run(robot, s0, [((1, 0), (0, 1))[which]] * n, [force] * n, dt=0.01)
    for s in states:
        assert math.dist(robot.brake_points(s)[which], pivot) < 1e-9
    turned = states[-1].theta - s0.theta
    t_end = states[-1].t
    assert turned == pytest.approx(0.5 * rdot * t_end ** 2, rel=0.02)
    # Left brake + forward push turns left; the opposite when the push is reversed (paper).
    assert math.copysign(1.0, turned) == math.copysign(1.0, force * y_i)


@SETTINGS
@given(name=presets, s0=moving_states(u_max=1.5, r_max=3.0), share=st.floats(-0.5, 0.5))
def test_both_brakes_bring_it_to_rest_in_finite_time(name, s0, share):
    robot = Robot(name)
    p = robot.params
    cap = min(p.brake_capacity)
    force = share * cap  # at most half of what one brake holds: the brakes must win
    # Energy bound: dKE/dt <= -(cap - |F|/2)(|v1| + |v2|) and |v1| + |v2| >= k*sqrt(KE).
    phis = np.linspace(0, 2 * math.pi, 3601)
    u = np.sqrt(2 / p.m) * np.cos(phis)
    r = np.sqrt(2 / p.inertia_b) * np.sin(phis)
    k = np.min(np.abs(u - p.y1 * r) + np.abs(u - p.y2 * r))
    ke0 = robot.kinetic_energy(s0)
    t_bound = 2 * math.sqrt(ke0) / ((cap - abs(force) / 2) * k) + 0.1
    state = s0
    while state.xdot_r != 0.0 or state.thetadot != 0.0:
        state = robot.step(state, 1, 1, force, 0.02)
        assert state.t <= t_bound
    rest = state
    for _ in range(25):  # and it stays exactly at rest
        state = robot.step(state, 1, 1, force, 0.02)
    assert (state.x, state.y, state.theta, state.xdot_r, state.thetadot) == (
        rest.x, rest.y, rest.theta, 0.0, 0.0)


extreme = get_preset("paper_093").replace(
    drive=DCMotorDrive(), brake=BrakeActuator(delay_on=0.013, delay_off=0.021, tau_on=0.004))


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(sorted(PRESETS) + ["extreme"]),
       s0=moving_states(u_max=20.0, r_max=50.0),
       steps=st.lists(st.tuples(brake_pair, st.floats(-1000, 1000), st.floats(1e-4, 0.1)),
                      min_size=1, max_size=12))
def test_no_nan_for_any_state_and_input(name, s0, steps):
    robot = Robot(extreme if name == "extreme" else name)
    state = s0
    for (b1, b2), force, dt in steps:
        state = robot.step(state, b1, b2, force, dt)  # State() itself rejects NaN/inf
        assert all(0.0 <= e <= 1.0 for e in state.brakes.engagement)
    assert math.isfinite(robot.kinetic_energy(state))


def _coast(name: str, **changes):
    """thetadot along 3 s of driving at 4 N with both brakes off, from 0.1 m/s turning 10 deg/s."""
    p = get_preset(name)
    robot = Robot(p.replace(**changes) if changes else p)
    s = State(x=0.0, y=0.0, theta=0.0, xdot_r=0.1, thetadot=math.radians(10.0))
    rates = []
    for _ in range(300):
        s = robot.step(s, 0, 0, 4.0, 0.01)
        rates.append(s.thetadot)
    return robot.params, np.array(rates)


def test_omni_rollers_stop_a_coasting_turn():
    """The rollers' Coulomb force (docs/dynamics.md, "Omni rollers") decelerates the turn at
    3 alpha * capacity / I_b, then holds it at exactly zero: the robot goes straight."""
    p, rates = _coast("paper_093_dc")
    lever = p.alpha - p.x_drive
    decel = lever * p.roller_capacity / p.inertia_b  # rad/s^2, ignoring the small gyroscopic term
    stop = math.radians(10.0) / decel
    assert 0.5 < stop < 3.0  # the preset's value stops a 10 deg/s turn within the run
    k = int(stop / 0.01)  # the gyroscopic term, ~10 % of the rollers' moment, delays the stop
    assert rates[int(0.9 * k)] > 0.0 and np.all(rates[int(1.3 * k):] == 0.0)
    assert np.all(np.diff(rates[: int(0.9 * k)]) < 0.0)


def test_without_rollers_a_coasting_turn_grows():
    """The paper's frictionless omni wheel: pushed from behind with its lateral constraint in
    front, the robot's turn rate grows (at about m alpha xdot_r / I_b) instead of dying out."""
    _, rates = _coast("paper_093_dc", roller_resistance=0.0)
    assert rates[-1] > rates[0] > 0.0
    assert np.all(np.diff(rates) > 0.0)
