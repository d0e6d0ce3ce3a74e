"""Excitation experiments: open-loop command schedules that make each parameter visible.

A schedule is a list of phases, each holding brake and drive commands for a time. The kinds:

* ``coast_down``: drive on, then off, at two forces, both brakes released (damping, stiction),
  and a turn left to coast out (roller resistance);
* ``pivot``: a pivot on each brake at two drive forces (inertia; brake friction once the high
  force makes the brake slide);
* ``brake_pulses``: driving straight, pulses of each brake of several widths (delays and time
  constants of the brakes, brake friction); forward and back, so it ends near its start;
* ``drive_step``: steps of the drive force from rest, one above the stall force (stall force,
  damping, the mocap latency: the drive has no dead time, so the first motion dates the poses).

Every phase ends with a short rest, brakes on. :func:`run_on_model` runs a schedule on the
dynamics model with a mocap model (``--source sim``); ``mamr-host experiment --port`` sends the
same schedule to the firmware's EXCITE mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamics import DCMotorDrive, MocapParams, MocapSensor, Robot, RobotParams
from ..errors import UserError

REST = 0.4  # s with both brakes on between phases: the fit sees the robot settle


@dataclass(frozen=True)
class Phase:
    """Commands held for ``duration`` s."""

    duration: float  # s
    brake1: int  # 0/1
    brake2: int  # 0/1
    drive: float  # N
    label: str


@dataclass(frozen=True)
class Schedule:
    """An experiment: its phases, back to back from t = 0."""

    kind: str
    phases: tuple[Phase, ...]

    @property
    def duration(self) -> float:
        return sum(p.duration for p in self.phases)

    def command(self, t: float) -> tuple[int, int, float, str]:
        """(brake1, brake2, drive N, phase label) in force at time t; brakes on after the end."""
        edge = 0.0
        for p in self.phases:
            edge += p.duration
            if t < edge - 1e-9:
                return p.brake1, p.brake2, p.drive, p.label
        return 1, 1, 0.0, "end"

    def max_drive(self) -> float:
        return max(abs(p.drive) for p in self.phases)


def _rest(label: str = "rest") -> Phase:
    return Phase(REST, 1, 1, 0.0, label)


def coast_down(force: float) -> Schedule:
    ph = [_rest()]
    for f in (force, 0.5 * force):
        ph += [Phase(1.5, 0, 0, f, f"drive {f:g} N"), Phase(1.5, 0, 0, 0.0, "coast"),
               Phase(1.5, 0, 0, -f, f"drive {-f:g} N"), Phase(1.5, 0, 0, 0.0, "coast"), _rest()]
    # a turn, then both brakes released: only the rollers (and the gearbox) slow the yaw
    ph += [Phase(0.6, 1, 0, force, "turn on brake 1"), Phase(2.0, 0, 0, 0.0, "coast turn"),
           _rest(), Phase(0.6, 0, 1, force, "turn on brake 2"),
           Phase(2.0, 0, 0, 0.0, "coast turn"), _rest()]
    return Schedule("coast_down", tuple(ph))


def pivot(force: float) -> Schedule:
    ph = [_rest()]
    # forward at both forces first, then the same backwards (it ends near its start)
    for f in (0.5 * force, 1.5 * force, -0.5 * force, -1.5 * force):
        ph += [Phase(1.2, 1, 0, f, f"pivot brake 1 at {f:g} N"), _rest(),
               Phase(1.2, 0, 1, f, f"pivot brake 2 at {f:g} N"), _rest()]
    return Schedule("pivot", tuple(ph))


def brake_pulses(force: float, widths: tuple[float, ...] = (0.03, 0.06, 0.12, 0.25)) -> Schedule:
    ph = [_rest()]
    for k, w in enumerate(widths):
        f = force if k % 2 == 0 else -force
        ph += [Phase(1.0, 0, 0, f, "run up"),
               Phase(w, 1, 0, f, f"brake 1 pulse {w * 1000:g} ms"), Phase(0.8, 0, 0, f, "run"),
               Phase(w, 0, 1, f, f"brake 2 pulse {w * 1000:g} ms"), Phase(0.8, 0, 0, f, "run"),
               _rest()]
    return Schedule("brake_pulses", tuple(ph))


def drive_step(force: float, force_max: float) -> Schedule:
    high = 1.5 * force_max  # saturates: the stall force shows as the top speed
    ph = [_rest()]
    for f in (force, high, -force, -high):
        ph += [Phase(0.3, 0, 0, 0.0, "release"), Phase(1.2, 0, 0, f, f"step {f:g} N"),
               Phase(1.2, 0, 0, 0.0, "coast"), _rest()]
    return Schedule("drive_step", tuple(ph))


KINDS = ("coast_down", "pivot", "brake_pulses", "drive_step")


def default_force(params: RobotParams) -> float:
    """N: 40 % of the stall force (8 N for an ideal drive)."""
    return 0.4 * params.drive.force_max if isinstance(params.drive, DCMotorDrive) else 8.0


def schedule(kind: str, params: RobotParams, force: float | None = None) -> Schedule:
    """The schedule of ``kind`` for a robot like ``params`` (forces scale with its drive)."""
    f = default_force(params) if force is None else float(force)
    if not (math.isfinite(f) and 0 < f <= 30.0):
        raise UserError(f"--force: expected a force in (0, 30] N, found {force}")
    if kind == "coast_down":
        return coast_down(f)
    if kind == "pivot":
        return pivot(f)
    if kind == "brake_pulses":
        return brake_pulses(f)
    if kind == "drive_step":
        fmax = params.drive.force_max if isinstance(params.drive, DCMotorDrive) else f / 0.4
        return drive_step(f, min(fmax, 20.0))
    raise UserError(f"experiment kind: expected one of {', '.join(KINDS)}, found {kind!r}")


#: Extra run-log columns an experiment writes (the base columns come first).
EXPERIMENT_COLUMNS = ["valid", "t_capture", "phase"]


def run_on_model(sched: Schedule, params: RobotParams, mocap: MocapParams, *, seed: int = 0,
                 c0: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 substep: float | None = None) -> list[dict]:
    """Run-log rows of ``sched`` on the model, as ``mamr-host stream`` would log them.

    Each mocap frame (captured at k / rate) reaches the host one latency later; that is the
    row's time, its pose is the frame's (noise included), and its commands are the schedule's
    at that time, held until the next row. ``c0`` in m, m, rad.
    """
    robot = Robot(params) if substep is None else Robot(params, substep=substep)
    state = robot.at_rest(c0[0], c0[1], c0[2], brake1=1, brake2=1)
    sensor = MocapSensor(mocap, rng=np.random.default_rng(seed))
    period, lat = 1.0 / mocap.rate_hz, mocap.latency
    n = int(math.floor(sched.duration / period))
    stops = sorted({round(k * period, 9) for k in range(n + 1)}
                   | {round(k * period + lat, 9) for k in range(n + 1)})
    rows: list[dict] = []
    cmd = (1, 1, 0.0, "start")
    t = 0.0
    sensor.update(0.0, state.pose)
    for tb in stops:
        if tb > t:
            state = robot.step(state, cmd[0], cmd[1], cmd[2], tb - t)
            t = tb
        for f in sensor.update(t, state.pose):
            cmd = sched.command(t)
            rows.append({"t": round(t, 9), "x": f.x if f.valid else math.nan,
                         "y": f.y if f.valid else math.nan,
                         "theta": math.degrees(f.theta) if f.valid else math.nan,
                         "mode": "EXCITE", "brake1": cmd[0], "brake2": cmd[1],
                         "drive": cmd[2], "F": 0.0, "valid": int(f.valid),
                         "t_capture": round(f.t, 9), "phase": cmd[3]})
    return rows


def rows_to_columns(rows: list[dict]) -> dict[str, np.ndarray]:
    """Column arrays (as :func:`mamr_host.runlog.read_run_log` returns them) of dict rows."""
    cols = {}
    for name in rows[0]:
        vals = [r.get(name) for r in rows]
        cols[name] = (np.array(vals, dtype=object) if isinstance(vals[0], str)
                      else np.array(vals, dtype=float))
    return cols
