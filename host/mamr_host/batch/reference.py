"""The batch's definition: one :func:`closed_loop.run` per experiment (the equality oracle)."""

from __future__ import annotations

from ..dynamics.model import DEFAULT_SUBSTEP
from ..sil import closed_loop
from . import features
from .experiment import Experiment


def run_one(e: Experiment, engine: str = "sil", substep: float = DEFAULT_SUBSTEP,
            library=None) -> dict:
    """Summary plus features of one experiment run by the single-run engine (``library``: the
    SIL's core library, default the current sources')."""
    res = closed_loop.run(e.scenario, engine, seed=e.seed, substep=substep, mocap=e.mocap,
                          robot_params=e.robot,
                          engine_kwargs={"library": library} if library else None)
    r = res.rows
    out = res.summary()
    period = 1.0 / (e.mocap or closed_loop.mocap_for(e.scenario)).rate_hz
    out["features"] = features.from_rows(e.scenario.goal, r["t"], r["x"], r["y"], r["mode"],
                                         period=period)
    return out
