"""The batch's unit of work and its front door, :func:`run_batch`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..dynamics import MocapParams, RobotParams
from ..dynamics.model import DEFAULT_SUBSTEP
from ..errors import UserError
from ..scenarios import Scenario

ENGINES = ("sil", "reference", "float")


@dataclass(frozen=True)
class Experiment:
    """One closed-loop run: the scenario, and what may differ from the scenario's defaults."""

    scenario: Scenario  # c0, goal, preset, duration, firmware params (scenario.params)
    robot: RobotParams | None = None  # None: get_preset(scenario.preset)
    mocap: MocapParams | None = None  # None: closed_loop.mocap_for(scenario)
    seed: int = 0  # the mocap noise/dropout seed of this experiment


def run_batch(experiments: Sequence[Experiment], *, substep: float = DEFAULT_SUBSTEP,
              engine: str = "sil", progress: Callable[[int, int], None] | None = None
              ) -> list[dict]:
    """One dict per experiment, in order: the run's summary plus ``"features"``.

    ``engine``: ``"sil"`` (the firmware core), ``"float"`` (the float design, single runs) or
    ``"reference"`` (``sil`` by single runs of :func:`closed_loop.run`, the oracle).
    ``progress(done, total)`` is called as experiments finish.
    """
    experiments = list(experiments)
    for i, e in enumerate(experiments):
        if not isinstance(e, Experiment):
            raise UserError(f"run_batch: experiment {i} must be an Experiment, "
                            f"got {type(e).__name__}")
    if engine not in ENGINES:
        raise UserError(f"run_batch: unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    from .reference import run_one

    single = "sil" if engine == "reference" else engine
    out = []
    for i, e in enumerate(experiments):
        out.append(run_one(e, engine=single, substep=substep))
        if progress:
            progress(i + 1, len(experiments))
    return out
