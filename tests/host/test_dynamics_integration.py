"""Integration accuracy: step-size independence, agreement with the paper's ODE, API shape."""

import math

import numpy as np
import pytest
from mamr_host.dynamics import Robot, State, get_preset, simulate
from scipy.integrate import solve_ivp

# A fuzzy-controller-like brake sequence: (start time s, brake1, brake2), constant push except
# while both brakes are on (the SAFE state), including short pulses and a both-brakes stop.
SEQUENCE = [(0.0, 0, 1), (1.5, 0, 0), (2.0, 1, 0), (3.2, 0, 0), (4.0, 0, 1), (4.3, 0, 0),
            (5.0, 1, 0), (5.2, 0, 0), (6.5, 1, 1), (7.0, 0, 0), (8.0, 0, 1), (9.0, 0, 0)]


def switching(t, _state):
    b1 = b2 = 0
    for start, a, b in SEQUENCE:
        if t >= start - 1e-9:
            b1, b2 = a, b
    return b1, b2, 0.0 if (b1 and b2) else 4.0


@pytest.mark.parametrize("name", ["paper", "paper_093", "high_friction", "prototype"])
def test_halving_the_substep_changes_a_10s_run_by_under_1mm(name):
    coarse = simulate(Robot(name), State(y=0.6), switching, 10.0, control_dt=0.02)
    fine = simulate(Robot(name, substep=0.0005), State(y=0.6), switching, 10.0,
                    control_dt=0.02)
    gap = np.hypot(coarse.x - fine.x, coarse.y - fine.y)
    assert gap.max() < 1e-3
    assert np.abs(coarse.theta - fine.theta).max() < math.radians(0.1)
    # The run is not trivial: it travels and turns.
    assert math.hypot(fine.x[-1], fine.y[-1] - 0.6) > 0.3
    assert np.ptp(fine.theta) > math.radians(10)


def test_splitting_a_step_at_substep_boundaries_changes_nothing():
    robot = Robot("prototype")
    s = robot.at_rest(y=0.2)
    one = robot.step(s, 1, 0, 5.0, 0.02)
    two = robot.step(robot.step(s, 1, 0, 5.0, 0.01), 1, 0, 5.0, 0.01)
    assert one == two


def paper_ode(robot, b1, b2, force, v_eps=1e-6):
    def rhs(_t, z):
        s = State(x=z[0], y=z[1], theta=z[2], xdot_r=z[3], thetadot=z[4])
        return robot.derivatives(s, b1, b2, force, v_eps=v_eps)
    return rhs


@pytest.mark.parametrize("b1, b2, force, u0, r0", [
    (1, 1, 25.0, 0.3, 0.5),   # both brakes sliding under a push stronger than both
    (1, 0, 15.0, 0.5, 0.0),   # one brake sliding: the push exceeds what it can hold
    (0, 1, -15.0, -0.5, 0.2),  # the same in reverse, on the other wheel
    (0, 0, 5.0, 0.2, 0.8),    # no brake: only the constraint's gyroscopic coupling
])
def test_step_agrees_with_the_papers_equations_while_sliding(b1, b2, force, u0, r0):
    robot = Robot(get_preset("paper_093"), substep=2.5e-4)
    s0 = State(x=0.1, y=-0.2, theta=0.3, xdot_r=u0, thetadot=r0)
    ref = solve_ivp(paper_ode(robot, b1, b2, force), (0.0, 1.0),
                    [s0.x, s0.y, s0.theta, u0, r0], rtol=1e-10, atol=1e-12,
                    dense_output=True)
    state = s0
    for k in range(1, 51):
        state = robot.step(state, b1, b2, force, 0.02)
        z = ref.sol(k * 0.02)
        v = robot.slip_velocities(state)
        assert min(abs(v[0]) if b1 else 1, abs(v[1]) if b2 else 1) > 0.02  # really sliding
        assert np.allclose([state.x, state.y, state.theta], z[:3], atol=2e-4)
        assert np.allclose([state.xdot_r, state.thetadot], z[3:], atol=2e-3)


def test_simulate_records_commands_and_states():
    robot = Robot("paper_093")
    traj = simulate(robot, State(), lambda t, s: (int(t >= 0.5), 0, 2.0), 1.0, control_dt=0.1)
    assert traj.t == pytest.approx(np.arange(11) * 0.1)
    assert list(traj.brake1) == [0] * 5 + [1] * 6
    assert traj.F_d.tolist() == [2.0] * 11
    assert traj.states[-1].x == traj.x[-1]
    stopped = simulate(robot, State(), lambda t, s: (0, 0, 2.0), 5.0, control_dt=0.1,
                       stop=lambda s: s.x > 0.1)
    assert stopped.x[-1] > 0.1 and stopped.t[-1] < 5.0


def test_outline_and_brake_points_in_the_global_frame():
    robot = Robot("paper_093")
    p = robot.params
    s = State(x=1.0, y=2.0, theta=math.pi / 2)
    (x1, y1), (x2, y2) = robot.brake_points(s)
    # Facing +y, the left brake is towards -x.
    assert (x1, y1) == pytest.approx((1.0 - p.y1, 2.0 + p.alpha))
    assert (x2, y2) == pytest.approx((1.0 - p.y2, 2.0 + p.alpha))
    poly = robot.outline(s)
    assert poly.shape == (5, 2) and np.array_equal(poly[0], poly[-1])
    length = p.alpha - p.x_drive + 2 * p.outline_margin
    assert np.ptp(poly[:, 1]) == pytest.approx(length)
    assert np.ptp(poly[:, 0]) == pytest.approx(p.y1 - p.y2 + 2 * p.outline_margin)


def test_contact_modes_and_speed():
    robot = Robot("paper_093")
    s = robot.at_rest(brake1=1)
    assert robot.contact_modes(s) == ("stick", "off")
    s = robot.step(s, 1, 0, 3.0, 0.5)  # pivots on brake 1: stuck, still stuck
    assert robot.contact_modes(s) == ("stick", "off")
    assert robot.speed(s) == pytest.approx(math.hypot(s.xdot_r, robot.params.alpha * s.thetadot))
    s = robot.step(State(xdot_r=0.5), 1, 0, 15.0, 0.2)  # pushed harder than it can hold
    assert robot.contact_modes(s) == ("slide", "off")


def mode_switches(robot, force, duration=4.0):
    """(number of stick/slide changes of brake 1, time of the first change) pivoting on it."""
    state = robot.at_rest(brake1=1)
    h = robot.substep
    modes = []
    for _ in range(round(duration / h)):
        state = robot.step(state, 1, 0, force, h)
        modes.append(robot.contact_modes(state)[0])
    changes = [k * h for k in range(1, len(modes)) if modes[k] != modes[k - 1]]
    return len(changes), changes[0] if changes else None


@pytest.mark.parametrize("name, share", [("paper_093", 0.98), ("paper_093", 1.02),
                                         ("paper", 1.02), ("prototype", 0.98)])
def test_stick_slip_boundary_does_not_chatter(name, share):
    # Push near the most a stuck brake holds; the centripetal demand then breaks it loose later.
    p = get_preset(name)
    hold = p.brake_capacity[0] * (p.I + p.m * (p.alpha ** 2 + p.y1 ** 2)) / p.inertia_b
    coarse = mode_switches(Robot(name), share * hold)
    fine = mode_switches(Robot(name, substep=5e-4), share * hold)
    assert coarse[0] == fine[0] <= 2
    if coarse[1] is not None:
        assert coarse[1] == pytest.approx(fine[1], abs=0.03)


@pytest.mark.parametrize("name", ["paper_093", "paper_093_dc"])
def test_stick_mode_is_the_limit_of_the_papers_regularised_model(name):
    # The paper's ODE with v/|v| smoothed at 1e-5 m/s, solved by a stiff solver between brake
    # switches, sticks and slides like the exact stepper does: the stick mode is no extra
    # physics, it is what the paper's equations mean at zero slip.
    robot = Robot(name, substep=2.5e-4)
    z = np.array([0.0, 0.6, 0.0, 0.0, 0.0])
    state = robot.at_rest(y=0.6)
    ends = [start for start, _, _ in SEQUENCE[1:]] + [10.0]
    for (start, b1, b2), end in zip(SEQUENCE, ends):
        force = 0.0 if (b1 and b2) else 4.0
        ref = solve_ivp(paper_ode(robot, b1, b2, force, v_eps=1e-5), (start, end), z,
                        method="Radau", rtol=1e-8, atol=1e-10, dense_output=True)
        for _ in range(round((end - start) / 0.02)):
            state = robot.step(state, b1, b2, force, 0.02)
            zt = ref.sol(state.t)
            assert math.hypot(zt[0] - state.x, zt[1] - state.y) < 5e-4
            assert abs(zt[2] - state.theta) < math.radians(0.05)
        z = ref.y[:, -1]


def test_the_api_example_in_the_docs_runs():
    from pathlib import Path
    doc = Path(__file__).resolve().parents[2] / "docs" / "dynamics.md"
    text = doc.read_text()
    code = text.split("## API summary", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    exec(compile(code, str(doc), "exec"), {})  # noqa: S102 -- our own committed doc
