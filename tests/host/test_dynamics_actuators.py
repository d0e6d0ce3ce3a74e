"""Drive models (ideal force, DC motor with dead zone), brake actuation delay, static friction."""

import math

import pytest
from mamr_host.dynamics import BrakeActuator, BrakeState, DCMotorDrive, Robot, State, get_preset


def test_ideal_drive_accelerates_at_f_over_m():
    robot = Robot("paper_093")
    s = robot.step(State(), 0, 0, 3.4, 1.0)
    assert s.xdot_r == pytest.approx(3.4 / 6.8, rel=1e-12)
    assert s.x == pytest.approx(0.5 * 3.4 / 6.8, rel=2e-3)


def test_dc_motor_dead_zone_holds_below_the_gearbox_friction():
    drive = DCMotorDrive(force_max=20.0, damping=25.0, stiction=1.5)
    robot = Robot(get_preset("paper_093").replace(drive=drive))
    s = State()
    for _ in range(100):
        s = robot.step(s, 0, 0, 1.49, 0.01)
    assert (s.x, s.y, s.xdot_r, s.thetadot) == (0.0, 0.0, 0.0, 0.0)
    s = robot.step(s, 0, 0, -1.49, 0.5)
    assert s.xdot_r == 0.0
    assert robot.step(s, 0, 0, 1.6, 0.1).xdot_r > 0.0


def test_dc_motor_reaches_its_terminal_speed():
    drive = DCMotorDrive(force_max=20.0, damping=25.0, stiction=1.5)
    robot = Robot(get_preset("paper_093").replace(drive=drive))
    s = robot.step(State(), 0, 0, 5.0, 3.0)  # time constant m/b = 0.27 s
    assert s.xdot_r == pytest.approx((5.0 - 1.5) / 25.0, rel=1e-4)
    # The command saturates at force_max.
    fast = robot.step(State(), 0, 0, 100.0, 3.0)
    assert fast.xdot_r == pytest.approx((20.0 - 1.5) / 25.0, rel=1e-4)
    # With the drive off, damping and gearbox friction stop the robot (the paper's free-x stop).
    assert robot.step(s, 0, 0, 0.0, 2.0).xdot_r == 0.0


ACT = BrakeActuator(delay_on=0.015, delay_off=0.025, tau_on=0.005, tau_off=0.0)


def test_brake_engages_after_its_dead_time_then_rises():
    robot = Robot(get_preset("paper_093").replace(brake=ACT))
    s = robot.step(State(), 1, 0, 0.0, 0.015)
    assert s.brakes.engagement == (0.0, 0.0) and s.brakes.command == (1, 0)
    s = robot.step(s, 1, 0, 0.0, 0.005)
    assert 0.5 < s.brakes.engagement[0] < 0.7  # 1 - exp(-1) = 0.63 after one tau
    s = robot.step(s, 1, 0, 0.0, 0.05)
    assert s.brakes.engagement[0] == pytest.approx(1.0, abs=1e-4)
    s = robot.step(s, 0, 0, 0.0, 0.024)
    assert s.brakes.engagement[0] > 0.99
    s = robot.step(s, 0, 0, 0.0, 0.002)
    assert s.brakes.engagement[0] == 0.0 and s.brakes.pending == ()


def test_a_short_pulse_ends_where_commanded():
    # OFF comes 5 ms after ON; with delay_off < delay_on it lands first and must win.
    act = BrakeActuator(delay_on=0.030, delay_off=0.010)
    robot = Robot(get_preset("paper_093").replace(brake=act))
    s = robot.step(State(), 1, 1, 0.0, 0.005)
    s = robot.step(s, 0, 1, 0.0, 0.1)
    assert s.brakes.engagement == (0.0, 1.0)


def test_delayed_brake_lets_the_robot_roll_first():
    robot = Robot(get_preset("paper_093").replace(brake=BrakeActuator(delay_on=0.05)))
    s = robot.step(State(xdot_r=0.5), 1, 1, 0.0, 0.05)
    assert s.xdot_r == pytest.approx(0.5)  # no friction before the dead time ends
    s = robot.step(s, 1, 1, 0.0, 0.05)
    assert s.xdot_r < 0.5 - 0.04 * 2 * 9.81 * 0.46 / 3  # then both brakes slow it


def test_settled_brake_state():
    assert BrakeState.settled(1, 0).engagement == (1.0, 0.0)
    assert Robot("prototype").at_rest(brake2=1).brakes.target == (0, 1)


def test_dead_time_is_exact_even_between_sub_steps():
    # 12.5 ms is not a multiple of the 1 ms sub-step; the friction impulse still starts then.
    robot = Robot(get_preset("paper_093").replace(brake=BrakeActuator(delay_on=0.0125)))
    s = robot.step(State(xdot_r=0.5), 1, 1, 0.0, 0.02)
    decel = sum(robot.params.brake_capacity) / robot.params.m
    assert s.xdot_r == pytest.approx(0.5 - decel * (0.02 - 0.0125), rel=1e-9)
    lag = Robot(get_preset("paper_093").replace(brake=BrakeActuator(delay_on=0.0125,
                                                                    tau_on=0.004)))
    # With a first-order rise the impulse is the integral of 1 - exp(-t/tau) after the delay.
    s = lag.step(State(xdot_r=0.5), 1, 1, 0.0, 0.02)
    active = 0.0075 - 0.004 * (1 - math.exp(-0.0075 / 0.004))
    assert s.xdot_r == pytest.approx(0.5 - decel * active, rel=1e-9)


def test_static_friction_holds_a_stuck_wheel_until_breakaway():
    base = get_preset("paper_093")
    hold = base.brake_capacity[0] * (base.I + base.m * (base.alpha ** 2 + base.y1 ** 2)) \
        / base.inertia_b
    for ratio, sticks in ((1.0, False), (1.3, True)):
        robot = Robot(base.replace(static_ratio=ratio))
        s0 = robot.at_rest(brake1=1)
        s = robot.step(s0, 1, 0, 1.2 * hold, 0.3)
        assert (robot.contact_modes(s)[0] == "stick") is sticks
        assert s.stuck == ((1, 0) if sticks else (0, 0))
        moved = math.dist(robot.brake_points(s)[0], robot.brake_points(s0)[0])
        assert (moved < 1e-9) is sticks


def test_a_sliding_wheel_uses_kinetic_friction():
    # Sliding straight on both brakes decelerates at 2 mu_k g / 3 whatever the static ratio.
    robot = Robot(get_preset("paper_093").replace(static_ratio=2.0))
    s = robot.step(State(xdot_r=0.5, stuck=(1, 1)), 1, 1, 0.0, 0.05)
    assert s.xdot_r == pytest.approx(0.5 - 0.05 * 2 * 0.46 * 9.81 / 3, rel=1e-9)
