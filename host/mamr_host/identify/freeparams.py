"""The parameters ``mamr-host identify`` can fit, and how each maps onto RobotParams.

Geometry (alpha, y1, y2) and the mass are measured with a ruler and a scale, not fitted; the
rest are what a log can show. ``latency`` is the mocap's, kept beside the robot's parameters.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..dynamics import DCMotorDrive, ParameterError, RobotParams


@dataclass(frozen=True)
class FreeParam:
    """One fittable parameter: where it lives, its unit, typical size and bounds."""

    name: str
    where: str  # "robot", "drive", "brake" or "mocap"
    unit: str
    scale: float  # typical magnitude: the optimiser works in value / scale
    lower: float
    upper: float
    step: float  # finite-difference step, in value units (signed: the direction to probe)
    what: str  # what excites it (for the warnings)


PARAMS: dict[str, FreeParam] = {p.name: p for p in (
    FreeParam("I", "robot", "kg*m^2", 0.2, 1e-3, 20.0, -1e-3,
              "turning: a pivot on a brake"),
    FreeParam("m", "robot", "kg", 5.0, 0.5, 100.0, -5e-3, "accelerating (better weighed)"),
    FreeParam("mu1", "robot", "-", 0.5, 0.01, 3.0, -5e-4, "brake 1 sliding: a pivot at a high "
              "drive force or a brake pulse while moving"),
    FreeParam("mu2", "robot", "-", 0.5, 0.01, 3.0, -5e-4, "brake 2 sliding: a pivot at a high "
              "drive force or a brake pulse while moving"),
    FreeParam("roller_resistance", "robot", "-", 0.02, 0.0, 0.5, 2e-4,
              "a turn coasting with both brakes released"),
    FreeParam("force_max", "drive", "N", 20.0, 0.5, 200.0, -2e-2,
              "a drive command above the stall force (drive step)"),
    FreeParam("damping", "drive", "N*s/m", 25.0, 0.0, 500.0, -2e-2,
              "driving at steady speeds (coast-down, drive step)"),
    FreeParam("stiction", "drive", "N", 1.5, 0.0, 50.0, 2e-3,
              "a coast-down to rest, small drive commands"),
    FreeParam("delay_on", "brake", "s", 0.02, 0.0, 0.2, 2e-4,
              "brake ON edges while moving (brake pulses)"),
    FreeParam("delay_off", "brake", "s", 0.02, 0.0, 0.2, 2e-4,
              "brake OFF edges while moving (brake pulses)"),
    FreeParam("tau_on", "brake", "s", 0.01, 0.0, 0.2, 2e-4,
              "brake ON edges while moving (brake pulses of several widths)"),
    FreeParam("tau_off", "brake", "s", 0.01, 0.0, 0.2, 2e-4,
              "brake OFF edges while moving (brake pulses of several widths)"),
    FreeParam("latency", "mocap", "s", 0.02, 0.0, 0.1, 2e-4,
              "any motion that starts or stops (drive step)"),
)}

#: Fitted by default: everything but the mass (weigh the robot; a log cannot tell a heavier
#: robot from a weaker drive without knowing one of them).
DEFAULT_FREE = ("I", "mu1", "mu2", "force_max", "damping", "stiction", "roller_resistance",
                "delay_on", "delay_off", "tau_on", "tau_off", "latency")


def parse_free(text: str | None, base: RobotParams) -> list[str]:
    """The --free list (comma separated), checked against the base preset's models."""
    names = [n.strip() for n in text.split(",") if n.strip()] if text else list(DEFAULT_FREE)
    unknown = [n for n in names if n not in PARAMS]
    if unknown:
        raise ParameterError(f"--free: unknown parameter(s) {', '.join(unknown)}; expected some "
                             f"of {', '.join(PARAMS)}")
    if len(set(names)) != len(names):
        raise ParameterError(f"--free: a parameter is named twice in {text!r}")
    if not isinstance(base.drive, DCMotorDrive):
        drive = [n for n in names if PARAMS[n].where == "drive"]
        if drive and text:
            raise ParameterError(f"--free {', '.join(drive)}: the base preset's drive is ideal "
                                 f"(no such parameters); use a dc_motor base such as prototype")
        names = [n for n in names if PARAMS[n].where != "drive"]
    return names


def get_value(params: RobotParams, latency: float, name: str) -> float:
    """Current value of ``name`` in (params, latency)."""
    where = PARAMS[name].where
    if where == "mocap":
        return latency
    if where == "drive":
        return getattr(params.drive, name)
    if where == "brake":
        return getattr(params.brake, name)
    return getattr(params, name)


def with_values(params: RobotParams, latency: float,
                values: dict[str, float]) -> tuple[RobotParams, float]:
    """(params, latency) with ``values`` set; keeps stiction below force_max so that the
    optimiser's trial points are always valid models."""
    robot = {k: v for k, v in values.items() if PARAMS[k].where == "robot"}
    drive = {k: v for k, v in values.items() if PARAMS[k].where == "drive"}
    brake = {k: v for k, v in values.items() if PARAMS[k].where == "brake"}
    changes: dict = dict(robot)
    if drive:
        d = dataclasses.asdict(params.drive)
        d.pop("kind", None)
        d.update(drive)
        d["stiction"] = min(d["stiction"], 0.95 * d["force_max"])
        changes["drive"] = DCMotorDrive(**d)
    if brake:
        changes["brake"] = dataclasses.replace(params.brake, **brake)
    new = params.replace(**changes) if changes else params
    return new, float(values.get("latency", latency))
