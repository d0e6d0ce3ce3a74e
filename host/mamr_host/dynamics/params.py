"""Robot parameters (SI units) and the named presets.

Every dataclass here is frozen and validates itself in ``__post_init__``, so a bad value fails at
construction (also through :func:`dataclasses.replace`) with a :class:`ParameterError` that names
the field, its value and what would be accepted.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from numbers import Real

from ..errors import UserError


class ParameterError(UserError, ValueError):
    """A dynamics parameter is out of range or inconsistent; the message names the field."""


def check_number(cls_name: str, name: str, value: float, *, low: float = -math.inf,
           high: float = math.inf, low_open: bool = False) -> None:
    """Raise ParameterError unless ``value`` is a finite number in [low, high] (or (low, high])."""
    if not isinstance(value, Real) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(f"{cls_name}.{name} must be a finite number, got {value!r}")
    if value < low or (low_open and value == low) or value > high:
        bracket = "(" if low_open else "["
        raise ParameterError(f"{cls_name}.{name} = {value!r} is outside {bracket}{low}, {high}]")


@dataclass(frozen=True)
class IdealDrive:
    """The paper's drive: the omni wheel exerts exactly the commanded force ``F_d`` along x_r.

    No damping: under a constant force the robot accelerates without bound (see docs/dynamics.md).
    """

    kind: str = field(default="ideal", init=False)


@dataclass(frozen=True)
class DCMotorDrive:
    """Geared DC motor on the omni wheel, seen as a force at the wheel contact.

    The command is read as the force the motor would give at stall (i.e. PWM duty times stall
    force), then: ``F = clip(F_cmd, +-force_max) - damping * xdot_r``, minus the gearbox's Coulomb
    friction ``stiction`` (set-valued: at rest a command below ``stiction`` produces no motion).
    """

    force_max: float = 20.0  # N, stall force at full duty (saturation of the command)
    damping: float = 25.0  # N*s/m, back-EMF damping k_t*k_e/(R*r_w^2) referred to the wheel
    stiction: float = 1.5  # N, Coulomb friction of motor + gearbox at the wheel (dead zone)
    kind: str = field(default="dc_motor", init=False)

    def __post_init__(self) -> None:
        check_number("DCMotorDrive", "force_max", self.force_max, low=0.0, low_open=True)
        check_number("DCMotorDrive", "damping", self.damping, low=0.0)
        check_number("DCMotorDrive", "stiction", self.stiction, low=0.0)
        if self.stiction >= self.force_max:
            raise ParameterError(
                f"DCMotorDrive.stiction = {self.stiction} N must be below force_max = "
                f"{self.force_max} N, or the motor could never move the robot")


Drive = IdealDrive | DCMotorDrive


@dataclass(frozen=True)
class BrakeActuator:
    """Solenoid brake timing: a dead time after each command edge, then a first-order rise/fall.

    The engagement e in [0, 1] scales the brake's friction capacity ``e * mu * m * g / 3``.
    All zero (the default) is the paper's instantaneous ON/OFF brake.
    """

    delay_on: float = 0.0  # s, dead time from an ON command to the start of engagement
    delay_off: float = 0.0  # s, dead time from an OFF command to the start of release
    tau_on: float = 0.0  # s, time constant of engagement after the dead time (0 = a step)
    tau_off: float = 0.0  # s, time constant of release after the dead time (0 = a step)

    def __post_init__(self) -> None:
        for name in ("delay_on", "delay_off", "tau_on", "tau_off"):
            check_number("BrakeActuator", name, getattr(self, name), low=0.0, high=10.0)


@dataclass(frozen=True)
class RobotParams:
    """Rigid-body and contact parameters of the MAMR (paper, Table "Parameters").

    Body frame: origin at the centre of mass G, x_r forward, y_r to the left. Both braked wheels
    sit on the front axle at x_r = ``alpha``; point b = (alpha, 0) cannot move sideways.
    """

    m: float = 6.8  # kg, robot mass
    I: float = 1.0  # kg*m^2, yaw moment of inertia about G
    mu1: float = 0.46  # -, kinetic friction coefficient of brake 1 (left wheel) on the floor
    mu2: float = 0.46  # -, kinetic friction coefficient of brake 2 (right wheel)
    # -, static/kinetic ratio: a wheel that is stuck breaks loose at ratio * mu (paper: 1)
    static_ratio: float = 1.0
    g: float = 9.81  # m/s^2, gravitational acceleration
    alpha: float = 0.93  # m, x_r distance from G to the brake axle (paper's x_r^(i))
    y1: float = 0.155  # m, y_r of brake 1 (left, positive)
    y2: float = -0.155  # m, y_r of brake 2 (right, negative)
    normal_fraction: float = 1.0 / 3.0  # -, share of m*g on each braked wheel (paper: 1/3)
    # -, rolling-resistance coefficient of the omni wheel's rollers against sliding sideways
    # (paper: 0, i.e. a frictionless Swedish wheel). See roller_capacity.
    roller_resistance: float = 0.0
    drive: Drive = field(default_factory=IdealDrive)  # drive actuator model
    brake: BrakeActuator = field(default_factory=BrakeActuator)  # brake timing model
    outline_margin: float = 0.05  # m, footprint margin around the wheel contacts (plots only)

    def __post_init__(self) -> None:
        check_number("RobotParams", "m", self.m, low=0.0, low_open=True)
        check_number("RobotParams", "I", self.I, low=0.0, low_open=True)
        check_number("RobotParams", "mu1", self.mu1, low=0.0, high=5.0)
        check_number("RobotParams", "mu2", self.mu2, low=0.0, high=5.0)
        check_number("RobotParams", "static_ratio", self.static_ratio, low=1.0, high=3.0)
        check_number("RobotParams", "g", self.g, low=0.0, low_open=True)
        check_number("RobotParams", "alpha", self.alpha, low=0.0, low_open=True, high=10.0)
        check_number("RobotParams", "y1", self.y1, low=0.0, low_open=True, high=10.0)
        check_number("RobotParams", "y2", self.y2, low=-10.0, high=0.0)
        if self.y2 == 0.0:
            raise ParameterError("RobotParams.y2 must be negative (brake 2 is the right wheel), "
                                 "got 0.0")
        check_number("RobotParams", "normal_fraction", self.normal_fraction, low=0.0, low_open=True,
               high=1.0)
        check_number("RobotParams", "roller_resistance", self.roller_resistance, low=0.0,
                     high=0.5)
        if 2.0 * self.normal_fraction >= 1.0 and self.roller_resistance > 0.0:
            raise ParameterError(
                f"RobotParams.roller_resistance = {self.roller_resistance} needs load on the drive "
                f"wheel, but normal_fraction = {self.normal_fraction} puts all of m*g on the brakes")
        check_number("RobotParams", "outline_margin", self.outline_margin, low=0.0, high=1.0)
        if not isinstance(self.drive, (IdealDrive, DCMotorDrive)):
            raise ParameterError(f"RobotParams.drive must be IdealDrive or DCMotorDrive, "
                                 f"got {type(self.drive).__name__}")
        if not isinstance(self.brake, BrakeActuator):
            raise ParameterError(f"RobotParams.brake must be a BrakeActuator, "
                                 f"got {type(self.brake).__name__}")

    @property
    def inertia_b(self) -> float:
        """kg*m^2, yaw inertia about point b (the brake axle centre): I + m*alpha^2."""
        return self.I + self.m * self.alpha ** 2

    @property
    def brake_capacity(self) -> tuple[float, float]:
        """N, friction force each fully engaged brake can give: mu_i * m * g * normal_fraction."""
        w = self.m * self.g * self.normal_fraction
        return (self.mu1 * w, self.mu2 * w)

    @property
    def roller_capacity(self) -> float:
        """N, the most sideways force the omni wheel's rollers resist with while they spin.

        The Swedish wheel rolls sideways on its rollers, and a roller turning on its axle under
        load has rolling resistance like any wheel: ``roller_resistance`` times the drive wheel's
        load, ``m*g*(1 - 2*normal_fraction)``. It acts against the sideways slide of the drive
        wheel, ``-(alpha - x_drive) * thetadot`` = ``-3*alpha*thetadot``, so it is the one thing in
        the model that resists yaw while both brakes are released (docs/dynamics.md).
        """
        load_share = max(0.0, 1.0 - 2.0 * self.normal_fraction)
        return self.roller_resistance * self.m * self.g * load_share

    @property
    def x_drive(self) -> float:
        """m, x_r of the omni drive wheel: -2*alpha, since G is the centroid of the contacts."""
        return -2.0 * self.alpha

    def replace(self, **changes) -> RobotParams:
        """A copy with ``changes`` applied (validated); unknown names raise ParameterError."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ParameterError(f"unknown RobotParams field(s) {unknown}; valid: {sorted(names)}")
        return dataclasses.replace(self, **changes)


_PAPER = RobotParams()

# Ballast near G and skid-resistant paint (paper, "Parking Control"): the paper gives no numbers.
# 9.0 kg is the 6.8 kg robot with ~2.2 kg of ballast; 0.80 is a typical dry rubber-on-anti-slip
# coating value (vs 0.46 for rubber on the lab floor). Ballast at G leaves I unchanged.
_HIGH_FRICTION = {"m": 9.0, "mu1": 0.80, "mu2": 0.80}

# Rolling resistance of the omni wheel's rollers (polyurethane on plain bearings): 0.02 of the
# load, 0.44 N on the 6.8 kg robot. Chosen, not measured; the order of magnitude of hard rollers
# on a floor (0.005-0.03). It decelerates a coasting turn by about 7 deg/s^2, where the paper's
# frictionless rollers let a turn go on (and grow: the yaw mode is unstable when pushed from
# behind). docs/dynamics.md, "Omni rollers".
_ROLLER_RESISTANCE = 0.02

PRESETS: dict[str, RobotParams] = {
    # The paper's Table exactly: alpha = 0.93 m, ideal force drive, instantaneous brakes.
    "paper": _PAPER,
    # As "paper" but alpha = 0.093 m (a ~0.28 m wheelbase, the size of the prototype photo).
    "paper_093": _PAPER.replace(alpha=0.093),
    # The paper's increased-friction runs on the paper's geometry.
    "high_friction": _PAPER.replace(**_HIGH_FRICTION),
    # The increased-friction runs on the plausible geometry.
    "high_friction_093": _PAPER.replace(alpha=0.093, **_HIGH_FRICTION),
    # The paper's equations with the plausible geometry and the drive the paper describes (a DC
    # motor with a dead zone, and omni rollers that resist sliding sideways like any roller):
    # bounded speed under a constant F_d, stops when F_d = 0, and stops turning when the brakes
    # let go.
    "paper_093_dc": _PAPER.replace(alpha=0.093, drive=DCMotorDrive(),
                                   roller_resistance=_ROLLER_RESISTANCE),
    "high_friction_093_dc": _PAPER.replace(alpha=0.093, drive=DCMotorDrive(),
                                           roller_resistance=_ROLLER_RESISTANCE,
                                           **_HIGH_FRICTION),
    # Our best guess at the real prototype: small wheelbase, inertia of a 0.40 m x 0.35 m plate
    # of 6.8 kg (m*(a^2+b^2)/12 = 0.16 kg*m^2), DC-motor drive, ~20 ms solenoid pull-in and
    # ~30 ms drop-out (typical for a 12 V push solenoid of this size).
    "prototype": _PAPER.replace(
        alpha=0.093, I=0.16, drive=DCMotorDrive(), roller_resistance=_ROLLER_RESISTANCE,
        brake=BrakeActuator(delay_on=0.015, delay_off=0.025, tau_on=0.005, tau_off=0.005)),
}


def get_preset(name: str) -> RobotParams:
    """The preset called ``name``, or the preset file at ``name`` when it ends in ``.toml``
    (:mod:`.preset_file`); an unknown name raises ParameterError listing valid names."""
    if isinstance(name, str) and name.lower().endswith(".toml"):
        from .preset_file import load_preset_file
        return load_preset_file(name).params
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"unknown dynamics preset {name!r}; valid presets: "
                             f"{', '.join(sorted(PRESETS))}, or a preset file FILE.toml") \
            from None
