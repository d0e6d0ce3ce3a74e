"""MAMR dynamics: the paper's equations of motion with exact Coulomb stick/slip at the brakes,
drive and brake actuator models, a mocap sensor model, and fixed-step simulation.

Typical use::

    from mamr_host.dynamics import Robot, get_preset
    robot = Robot(get_preset("paper_093"))
    state = robot.at_rest(x=-0.2, y=0.6)
    state = robot.step(state, brake1=0, brake2=1, F_d=3.0, dt=0.01)

docs/dynamics.md gives the equations, every deviation from the paper, and the presets.
"""

from .friction import implicit_coulomb_step, regularised_coulomb
from .model import DEFAULT_SUBSTEP, Robot, se2_increment
from .params import (
    PRESETS,
    BrakeActuator,
    DCMotorDrive,
    IdealDrive,
    ParameterError,
    RobotParams,
    get_preset,
)
from .sensor import MocapParams, MocapSensor, PoseSample, wrap_angle
from .simulate import Controller, Trajectory, simulate
from .state import BrakeState, State

__all__ = [
    "DEFAULT_SUBSTEP",
    "PRESETS",
    "BrakeActuator",
    "BrakeState",
    "Controller",
    "DCMotorDrive",
    "IdealDrive",
    "MocapParams",
    "MocapSensor",
    "ParameterError",
    "PoseSample",
    "Robot",
    "RobotParams",
    "State",
    "Trajectory",
    "get_preset",
    "implicit_coulomb_step",
    "regularised_coulomb",
    "se2_increment",
    "simulate",
    "wrap_angle",
]
