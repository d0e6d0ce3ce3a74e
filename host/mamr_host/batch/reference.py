"""The batch's definition: one :func:`closed_loop.run` per experiment (the equality oracle)."""

from __future__ import annotations

from ..dynamics.model import DEFAULT_SUBSTEP
from ..sil import closed_loop
from . import features
from .experiment import Experiment


def run_one(e: Experiment, engine: str = "sil", substep: float = DEFAULT_SUBSTEP,
            engine_kwargs: dict | None = None) -> dict:
    """Summary plus features of one experiment run by the single-run engine."""
    res = closed_loop.run(e.scenario, engine, seed=e.seed, substep=substep, mocap=e.mocap,
                          robot_params=e.robot, engine_kwargs=engine_kwargs)
    r = res.rows
    out = res.summary()
    period = 1.0 / (e.mocap or closed_loop.mocap_for(e.scenario)).rate_hz
    out["features"] = features.from_rows(e.scenario.goal, r["x"], r["y"], r["mode"], period)
    return out
