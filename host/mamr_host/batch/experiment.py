"""The batch's unit of work and its front door, :func:`run_batch`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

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


def substep_of(e: Experiment, substep: float | None) -> float:
    """The integration sub-step of an experiment: ``substep`` when given, else the scenario's
    (when scenarios carry one), else the single run's default."""
    if substep is not None:
        return substep
    own = getattr(e.scenario, "substep", None)
    if own is not None:
        return own
    from ..sil import closed_loop

    return getattr(closed_loop, "SUBSTEP", DEFAULT_SUBSTEP)


def run_batch(experiments: Sequence[Experiment], *, substep: float | None = DEFAULT_SUBSTEP,
              engine: str = "sil", progress: Callable[[int, int], None] | None = None,
              jobs: int = 1, chunk: int | None = None,
              library: str | Path | None = None) -> list[dict]:
    """One dict per experiment, in order: the run's summary plus ``"features"``.

    ``substep`` (s): the dynamics' integration sub-step of every experiment; None takes each
    scenario's own (as :func:`closed_loop.run` does), else the single run's default.
    ``engine``: ``"sil"`` (the firmware core, all experiments stepped together by the batch
    engine), ``"reference"`` (the same by one :func:`closed_loop.run` after another: the oracle)
    or ``"float"`` (the float design, single runs). ``progress(done, total)`` is called as
    experiments finish. ``jobs`` worker processes share the batch (1: this process); ``chunk``
    experiments are stepped together at a time (default: up to 250, so that progress moves).
    ``library``: the firmware core library to run, as built by
    :func:`mamr_host.firmware_build.build_core_library` (e.g. from a candidate spec; default:
    the current sources'), for the ``sil`` and ``reference`` engines.
    """
    experiments = list(experiments)
    for i, e in enumerate(experiments):
        if not isinstance(e, Experiment):
            raise UserError(f"run_batch: experiment {i} must be an Experiment, "
                            f"got {type(e).__name__}")
    if engine not in ENGINES:
        raise UserError(f"run_batch: unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    if not isinstance(jobs, int) or jobs < 1:
        raise UserError(f"run_batch: jobs must be an integer >= 1, got {jobs!r}")
    total = len(experiments)
    if engine == "sil":
        from .parallel import run_sil

        return run_sil(experiments, substep, jobs=jobs, chunk=chunk, progress=progress,
                       library=library)
    from .reference import run_one

    out = []
    for i, e in enumerate(experiments):
        out.append(run_one(e, engine="sil" if engine == "reference" else engine,
                           substep=substep_of(e, substep),
                           library=library if engine == "reference" else None))
        if progress:
            progress(i + 1, total)
    return out
