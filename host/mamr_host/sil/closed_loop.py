"""Run a scenario: controller engine and dynamics model in lockstep on simulated time.

Simulated time drives everything: the mocap model samples the true pose at its rate, each frame
reaches the engine at its arrival time (capture + latency) with the engine's clock set to that
time, the engine's outputs are held until the next frame, and the model integrates in between
with its fixed internal sub-step (1 ms by default; ``tests/sil`` shows that halving it changes
nothing that matters). Nothing depends on wall time, so a run is reproducible bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..dynamics import MocapParams, MocapSensor, Robot, RobotParams, get_preset
from ..dynamics.model import DEFAULT_SUBSTEP
from ..errors import UserError
from ..scenarios import Scenario
from ..wire import Telemetry
from .engine import Engine, make_engine

#: Columns of a run, in log order: the run-log contract's first columns, then extras.
COLUMNS = ("t", "x", "y", "theta", "mode", "brake1", "brake2", "drive", "F",
           "e_x", "e_y", "e_theta", "de_theta", "valid")

#: Integration sub-step of the closed loop, s. The brakes and the omni rollers are stiff
#: contacts; with the heading tracker the closed loop is converged at 1 ms on every preset
#: (prototype full parking: 17, 17, 19 brake switches at 1, 0.5, 0.25 ms and park times
#: within 0.5 %; before the tracker's known input 67, 69, 71, and 27 at 2 ms, which was not
#: converged), as scripts/envelope.py measures and docs/envelope.md shows.
SUBSTEP = DEFAULT_SUBSTEP

#: Acceptance bands of the paper reproduction (issue: |e_y| <= 5 cm, |e_theta| <= 5 deg, ...).
TOL_Y, TOL_THETA_DEG, TOL_X = 0.05, 5.0, 0.05


@dataclass
class RunResult:
    """One closed-loop run: a row per control period, and its summary."""

    scenario: Scenario
    engine: str
    rows: dict[str, np.ndarray]
    telemetry: list[Telemetry] = field(default_factory=list)

    def summary(self) -> dict:
        r, sc = self.rows, self.scenario
        modes = r["mode"]
        # Left ALIGN because y and theta converged: into APPROACH_X (or PARKED with free x).
        # A halt or SAFE out of ALIGN is not an alignment.
        t_align = _first(r["t"], np.isin(modes, ("APPROACH_X", "PARKED")), after=modes == "ALIGN")
        t_park = _first(r["t"], modes == "PARKED")
        ex, ey, eth = goal_errors(sc, r["x"][-1], r["y"][-1], r["theta"][-1])
        ok = (modes[-1] == "PARKED" and abs(ey) <= TOL_Y and abs(eth) <= TOL_THETA_DEG
              and (sc.goal.free_x or abs(ex) <= TOL_X))
        return {
            "scenario": sc.name, "engine": self.engine, "preset": sc.preset,
            "converged": bool(ok), "t_align": t_align, "t_park": t_park,
            "x": round(float(r["x"][-1]), 4), "y": round(float(r["y"][-1]), 4),
            "theta": round(float(r["theta"][-1]), 3),
            "e_x": round(ex, 4), "e_y": round(ey, 4), "e_theta": round(eth, 3),
            "final_mode": str(modes[-1]), "duration": round(float(r["t"][-1]), 3),
            "brake_switches": int(np.count_nonzero(np.diff(r["brake1"]))
                                  + np.count_nonzero(np.diff(r["brake2"]))),
            # What the controller itself said last: why it halted, how often it re-aligned.
            "halt_reason": self.telemetry[-1].halt_reason if self.telemetry else "NONE",
            "attempts": self.telemetry[-1].attempts if self.telemetry else 0,
        }


def _first(t: np.ndarray, cond: np.ndarray, after: np.ndarray | None = None) -> float | None:
    """First time cond holds (after ``after`` has held at least once, when given)."""
    if after is not None:
        seen = np.cumsum(after) > 0
        cond = cond & seen
    idx = np.flatnonzero(cond)
    return round(float(t[idx[0]]), 3) if idx.size else None


def goal_errors(sc: Scenario, x, y, theta_deg) -> tuple[float, float, float]:
    """(e_x m, e_y m, e_theta deg) of a world pose in the goal frame (the paper's frame change)."""
    b = sc.goal.beta
    dx, dy = x - sc.goal.x, y - sc.goal.y
    e_x = -(dx * math.cos(b) + dy * math.sin(b))
    e_y = -(dy * math.cos(b) - dx * math.sin(b))
    e_th = math.degrees(math.remainder(b - math.radians(theta_deg), 2 * math.pi))
    return float(e_x), float(e_y), float(e_th)


def mocap_for(sc: Scenario) -> MocapParams:
    return MocapParams(rate_hz=sc.mocap_rate, latency=sc.mocap_latency,
                       sigma_xy=sc.mocap_noise_m, sigma_theta=math.radians(sc.mocap_noise_deg),
                       dropout_prob=sc.mocap_dropout, dropout_burst=sc.mocap_dropout_burst)


def run(scenario: Scenario, engine: str | Engine = "sil", *, duration: float | None = None,
        seed: int = 0, substep: float | None = None, mocap: MocapParams | None = None,
        engine_kwargs: dict | None = None, progress: Callable[[float], None] | None = None,
        pose_filter: Callable | None = None,
        robot_params: RobotParams | None = None,
        observe: Callable[[dict[str, list]], None] | None = None) -> RunResult:
    """Run ``scenario`` on ``engine`` for ``duration`` s (default: the scenario's).

    ``engine``: a name for :func:`~.engine.make_engine` (with ``engine_kwargs``), or an
    :class:`~.engine.Engine` built by the caller (a test's instrumented engine); either way the
    run owns it and closes it at the end.

    ``pose_filter(sample) -> list[sample]`` may drop, repeat or alter frames on their way to
    the engine (fault injection); ``progress(t)`` is called about once per simulated second;
    ``robot_params`` replace the scenario's dynamics preset (what-if studies of the model);
    ``substep`` (s) overrides the scenario's, which defaults to :data:`SUBSTEP`;
    ``observe(columns)`` sees the growing column lists at progress's cadence (``--plot-live``).
    """
    if substep is None:
        substep = SUBSTEP if scenario.substep is None else scenario.substep
    duration = scenario.duration if duration is None else duration
    if not (math.isfinite(duration) and 0 < duration <= 3600):
        raise UserError(f"--duration must be in (0, 3600] s, got {duration}")
    robot = Robot(robot_params or get_preset(scenario.preset), substep=substep)
    x0, y0, th0 = scenario.c0_rad
    state = robot.at_rest(x=x0, y=y0, theta=th0)
    sensor = MocapSensor(mocap or mocap_for(scenario), rng=np.random.default_rng(seed))
    if isinstance(engine, str):
        eng = make_engine(engine, **(engine_kwargs or {}))
    elif engine_kwargs:
        raise TypeError("engine_kwargs go with an engine name, not an Engine instance")
    else:
        eng = engine
    period = 1.0 / sensor.params.rate_hz
    n = int(round(duration / period))
    cols: dict[str, list] = {c: [] for c in COLUMNS}
    telemetry: list[Telemetry] = []
    last: Telemetry | None = None
    last_valid = 0
    try:
        eng.configure(scenario.goal, dict(scenario.params), t=0.0)
        for k in range(n + 1):
            t = k * period
            for sample in sensor.update(t, state.pose):
                for s in (pose_filter(sample) if pose_filter else [sample]):
                    last_valid = int(s.valid)
                    tel = eng.pose(t, s)
                    if tel is not None:
                        telemetry.append(tel)
                        last = tel
            eng.poll(t)
            b1, b2, drive = eng.outputs()
            _record(cols, t, state, last, eng.current_mode(), b1, b2, drive, last_valid)
            if k % int(round(1.0 / period)) == 0:
                if progress:
                    progress(t)
                if observe:
                    observe(cols)
            if k < n:
                state = robot.step(state, b1, b2, drive, period)
    finally:
        eng.close()
    rows = {c: np.array(v) for c, v in cols.items()}
    return RunResult(scenario, eng.name, rows, telemetry)


def _record(cols, t, state, tel, mode, b1, b2, drive, valid) -> None:
    cols["t"].append(round(t, 6))
    cols["x"].append(state.x)
    cols["y"].append(state.y)
    cols["theta"].append(math.degrees(state.theta))
    cols["mode"].append(mode)
    cols["brake1"].append(int(b1))
    cols["brake2"].append(int(b2))
    cols["drive"].append(float(drive))
    for name in ("F", "e_x", "e_y", "e_theta", "de_theta"):
        cols[name].append(getattr(tel, name) if tel else 0.0)
    cols["valid"].append(valid)
