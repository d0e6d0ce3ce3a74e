"""The batch SIL engine: N firmware cores, N mocap models and N robots stepped together.

Each experiment gets its own instance of the firmware core (the very library SilEngine loads,
or a candidate spec's: the same C, the same generated table; the driver,
:func:`mamr_host.firmware_build.build_batch_library`, calls it through its public API),
configured by :class:`mamr_host.sil.engines.SilEngine` itself (SET_PARAM frames, then START,
NAKs refused), and its own robot parameters, mocap model and seed. Then
``mb_run`` (``mamr_batch.c``) advances every experiment period by period: sensor, POSE frames
into the core, poll, outputs, dynamics, and the summary's figures, with no Python in the loop.

The random numbers of a noisy or lossy mocap come from the experiment's own ``numpy``
Generator (seeded as the single run seeds it), drawn in C through numpy's C random API in the
very order :class:`~mamr_host.dynamics.MocapSensor` draws them (one uniform, then three
normals, per frame), so a seed gives the same run as :func:`mamr_host.sil.closed_loop.run`
with that seed. A noiseless, lossless mocap draws nothing: its draws would be multiplied by
zero, so they could not change a frame.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .. import protocol
from ..dynamics import MocapSensor, Robot, get_preset
from ..errors import UserError
from ..firmware_build_hostcore import load_library
from ..sil import closed_loop
from ..sil.core import library_path as core_library_path
from ..sil.engines import SilEngine, mode_name
from . import cbatch, features
from .experiment import Experiment

ROW_NAMES = ("x", "y", "theta", "drive", "mode", "brake1", "brake2")


class _Prepared:
    """One experiment made ready for the C loop (owns the buffers the struct points into)."""

    def __init__(self, e: Experiment, substep: float, record: bool, lib_path: str,
                 api: cbatch.CoreApiC) -> None:
        sc = e.scenario
        duration = sc.duration
        if not (math.isfinite(duration) and 0 < duration <= 3600):
            raise UserError(f"--duration must be in (0, 3600] s, got {duration}")
        params = e.robot or get_preset(sc.preset)
        robot = Robot(params, substep=substep)  # validates the substep as the single run does
        mocap = e.mocap or closed_loop.mocap_for(sc)
        sensor = MocapSensor(mocap, rng=np.random.default_rng(e.seed))
        self.experiment, self.period = e, 1.0 / mocap.rate_hz
        self.n = int(round(duration / self.period))
        x0, y0, th0 = sc.c0_rad
        c = cbatch.ExpC()
        c.robot = cbatch.robot_struct(params, robot.substep)
        c.state = cbatch.state_struct(robot.at_rest(x=x0, y=y0, theta=th0))
        m = c.mocap
        m.period, m.latency = sensor._period, mocap.latency
        m.sigma_xy, m.sigma_theta = mocap.sigma_xy, mocap.sigma_theta
        m.p_leave, m.p_enter = sensor._p_leave, sensor._p_enter
        if mocap.sigma_xy != 0.0 or mocap.sigma_theta != 0.0 or mocap.dropout_prob != 0.0:
            self.rng = sensor.rng  # drawn from in C; kept alive here for the run
            m.bitgen = self.rng.bit_generator.ctypes.bit_generator.value
        # The single run's own engine object sets the parameters and the goal and STARTs
        # (frames in, NAKs refused), then hands its core and frame counter to the C loop.
        self.engine = SilEngine(library=lib_path)
        self.engine.configure(sc.goal, dict(sc.params), t=0.0)
        c.core = ctypes.addressof(self.engine.core._mem)
        c.api = ctypes.pointer(api)
        c.seq = self.engine.seq
        c.n, c.period = self.n, self.period
        c.goal_x, c.goal_y = sc.goal.x, sc.goal.y
        c.cb, c.sb = math.cos(sc.goal.beta), math.sin(sc.goal.beta)
        c.mode_align = protocol.enum_value("MODE", "ALIGN")
        c.mode_parked = protocol.enum_value("MODE", "PARKED")
        c.k_align = c.k_park = -1
        self.rows: dict[str, np.ndarray] = {}
        if record:
            for name in ROW_NAMES:
                dtype = np.float64 if name in ("x", "y", "theta", "drive") else np.int64
                self.rows[name] = np.zeros(self.n + 1, dtype)
            c.row_x, c.row_y, c.row_th, c.row_drive = (
                self.rows[k].ctypes.data_as(cbatch.DP) for k in ("x", "y", "theta", "drive"))
            c.row_mode, c.row_b1, c.row_b2 = (
                self.rows[k].ctypes.data_as(cbatch.IP) for k in ("mode", "brake1", "brake2"))
        self.c = c

    def result(self) -> dict:
        """The summary (as RunResult.summary computes it) plus the features."""
        c, sc = self.c, self.experiment.scenario
        if c.error:
            raise UserError(f"batch experiment {sc.name!r}: {cbatch.ERRORS.get(c.error, c.error)}")
        s = c.state
        t_of = lambda k: None if k < 0 else round(round(k * self.period, 6), 3)
        theta_deg = math.degrees(s.th)
        ex, ey, eth = closed_loop.goal_errors(sc, s.x, s.y, theta_deg)
        final = mode_name(c.final_mode)
        ok = (final == "PARKED" and abs(ey) <= closed_loop.TOL_Y
              and abs(eth) <= closed_loop.TOL_THETA_DEG
              and (sc.goal.free_x or abs(ex) <= closed_loop.TOL_X))
        out = {
            "scenario": sc.name, "engine": "sil", "preset": sc.preset,
            "converged": bool(ok), "t_align": t_of(c.k_align), "t_park": t_of(c.k_park),
            "x": round(float(s.x), 4), "y": round(float(s.y), 4), "theta": round(theta_deg, 3),
            "e_x": round(ex, 4), "e_y": round(ey, 4), "e_theta": round(eth, 3),
            "final_mode": final, "duration": round(round(self.n * self.period, 6), 3),
            "brake_switches": int(c.brake_switches),
        }
        order = [int(c.mode_order[j]) for j in range(c.n_modes)]
        counts = {mode_name(m): int(c.mode_count[m]) for m in order if c.mode_count[m]}
        out["features"] = features.assemble(
            max_abs_e_y=c.max_abs_e_y, overshoot=max(0.0, c.overshoot),
            path_length=c.path_length, mode_counts=counts, modes=[mode_name(m) for m in order],
            period=self.period)
        return out

    def recorded_rows(self) -> dict[str, np.ndarray]:
        """The rows in closed_loop.run's units (theta in deg, modes as names)."""
        r = self.rows
        return {"t": np.array([round(k * self.period, 6) for k in range(self.n + 1)]),
                "x": r["x"], "y": r["y"], "theta": np.array([math.degrees(v) for v in r["theta"]]),
                "mode": np.array([mode_name(int(m)) for m in r["mode"]]),
                "brake1": r["brake1"], "brake2": r["brake2"], "drive": r["drive"]}


def run_experiments(experiments: Sequence[Experiment], substep: float, *, chunk: int = 250,
                    progress: Callable[[int], None] | None = None, record: bool = False,
                    library: str | Path | None = None
                    ) -> list[dict] | tuple[list[dict], list[dict]]:
    """Run the experiments in lockstep, ``chunk`` at a time; ``progress(n)`` after each chunk
    with how many have finished. ``library``: the firmware core library to run (default: the
    current sources', as SilEngine). With ``record`` also returns each experiment's rows."""
    lib = cbatch.library()
    lib_path = str(library or core_library_path())
    try:
        api = cbatch.core_api(load_library(lib_path))
    except (OSError, AttributeError) as exc:
        raise UserError(f"run_batch: cannot use {lib_path} as the firmware core library: "
                        f"{exc}") from None
    out: list[dict] = []
    rows: list[dict] = []
    for lo in range(0, len(experiments), chunk):
        prepared = [_Prepared(e, substep, record, lib_path, api)
                    for e in experiments[lo:lo + chunk]]
        array = (cbatch.ExpC * len(prepared))(*[p.c for p in prepared])
        last = max(p.n for p in prepared)
        lib.mb_run(array, len(prepared), 0, last + 1)
        for i, p in enumerate(prepared):
            p.c = array[i]
            out.append(p.result())
            if record:
                rows.append(p.recorded_rows())
        if progress:
            progress(len(out))
    return (out, rows) if record else out
