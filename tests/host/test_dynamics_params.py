"""Parameters, presets and input validation of mamr_host.dynamics."""

import dataclasses
import math

import pytest
from mamr_host.dynamics import (
    PRESETS,
    BrakeActuator,
    DCMotorDrive,
    IdealDrive,
    ParameterError,
    Robot,
    RobotParams,
    State,
    get_preset,
)
from mamr_host.errors import UserError


def test_paper_preset_is_the_papers_table():
    p = get_preset("paper")
    assert (p.m, p.I, p.mu1, p.mu2, p.alpha, p.y1, p.y2) == (6.8, 1.0, 0.46, 0.46, 0.93,
                                                             0.155, -0.155)
    assert isinstance(p.drive, IdealDrive)
    assert p.brake == BrakeActuator()
    # Each brake carries a third of the weight (paper, assumption 8).
    assert p.brake_capacity[0] == pytest.approx(0.46 * 6.8 * 9.81 / 3)


def test_paper_093_differs_from_paper_only_in_alpha():
    a, b = get_preset("paper"), get_preset("paper_093")
    assert b.alpha == 0.093
    assert dataclasses.replace(b, alpha=a.alpha) == a


def test_high_friction_is_heavier_and_grippier():
    base, hf = get_preset("paper"), get_preset("high_friction")
    assert hf.m > base.m and hf.mu1 > base.mu1 and hf.mu2 > base.mu2
    assert hf.brake_capacity[0] > 1.5 * base.brake_capacity[0]
    assert get_preset("high_friction_093").alpha == 0.093


def test_dc_presets_change_only_the_drive_and_the_rollers():
    for name, base in (("paper_093_dc", "paper_093"), ("high_friction_093_dc", "high_friction_093")):
        p = get_preset(name)
        assert isinstance(p.drive, DCMotorDrive) and p.roller_resistance > 0.0
        assert get_preset(base).roller_resistance == 0.0  # the paper's frictionless omni wheel
        assert p.replace(drive=IdealDrive(), roller_resistance=0.0) == get_preset(base)


def test_roller_capacity_is_the_drive_wheels_share_of_the_load():
    p = get_preset("paper_093_dc")
    assert p.roller_capacity == pytest.approx(p.roller_resistance * p.m * p.g / 3)
    with pytest.raises(ParameterError, match="roller_resistance"):
        p.replace(roller_resistance=-0.1)
    with pytest.raises(ParameterError, match="normal_fraction"):
        p.replace(normal_fraction=0.5)


def test_every_preset_builds_a_robot():
    for name, params in PRESETS.items():
        assert Robot(name).params is params


def test_unknown_preset_lists_the_valid_names():
    with pytest.raises(ParameterError) as err:
        get_preset("papr")
    for name in PRESETS:
        assert name in str(err.value)
    assert isinstance(err.value, UserError)


@pytest.mark.parametrize("field, value", [
    ("m", 0.0), ("m", -1.0), ("I", 0.0), ("mu1", -0.1), ("mu2", math.nan), ("g", 0.0),
    ("alpha", 0.0), ("alpha", -0.93), ("y1", 0.0), ("y1", -0.155), ("y2", 0.0), ("y2", 0.155),
    ("normal_fraction", 0.0), ("normal_fraction", 1.5), ("m", math.inf), ("m", "6.8"),
])
def test_bad_robot_params_name_the_field(field, value):
    with pytest.raises(ParameterError, match=field):
        RobotParams(**{field: value})


def test_replace_validates_and_rejects_unknown_fields():
    p = get_preset("paper")
    assert p.replace(m=7.0).m == 7.0
    with pytest.raises(ParameterError, match="mass"):
        p.replace(mass=7.0)
    with pytest.raises(ParameterError, match="alpha"):
        p.replace(alpha=-1.0)


def test_bad_actuator_params():
    with pytest.raises(ParameterError, match="stiction"):
        DCMotorDrive(force_max=2.0, stiction=3.0)
    with pytest.raises(ParameterError, match="damping"):
        DCMotorDrive(damping=-1.0)
    with pytest.raises(ParameterError, match="delay_on"):
        BrakeActuator(delay_on=-0.01)
    with pytest.raises(ParameterError, match="drive"):
        RobotParams(drive="dc")


def test_bad_step_inputs():
    robot = Robot("paper")
    s = robot.at_rest()
    for dt in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(ParameterError, match="dt"):
            robot.step(s, 0, 0, 1.0, dt)
    with pytest.raises(ParameterError, match="F_d"):
        robot.step(s, 0, 0, math.nan, 0.01)
    with pytest.raises(ParameterError, match="brake1"):
        robot.step(s, 0.5, 0, 1.0, 0.01)
    with pytest.raises(ParameterError, match="substep"):
        Robot("paper", substep=0.0)
    with pytest.raises(ParameterError, match="State.x"):
        State(x=math.nan)


def test_numpy_scalars_are_accepted_as_plain_floats():
    import numpy as np
    robot = Robot("paper_093")
    s = robot.step(State(x=np.float32(0.5)), np.int64(1), 0, np.float32(2.0), np.float64(0.01))
    assert type(s.x) is float and type(State(y=np.float64(1.0)).y) is float
