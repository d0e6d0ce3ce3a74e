"""Run a list of experiments as batches on an executor (local cores or Dask).

The experiments are cut into chunks; each chunk is one :func:`mamr_host.batch.run_batch`
call on some worker, so that the batch engine gets many robots at once and the progress bar
still moves. A chunk carries the candidate spec's text, not a library path: a Dask worker on
another machine builds (and caches) the library itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..dynamics.model import DEFAULT_SUBSTEP

#: Chunks per worker: enough for a live progress bar and load balance, few enough to keep
#: batches big.
CHUNKS_PER_WORKER = 4
MAX_CHUNK = 256


@dataclass(frozen=True)
class Chunk:
    """One unit of work: experiments, the engine, and optionally a candidate spec's text."""

    experiments: tuple
    engine: str = "sil"
    spec_text: str | None = None
    substep: float = DEFAULT_SUBSTEP


def run_chunk(chunk: Chunk) -> list[dict]:
    """Run one chunk (module level, so worker processes and Dask can import it)."""
    from ..batch import run_batch

    if chunk.spec_text is None:
        return run_batch(chunk.experiments, substep=chunk.substep, engine=chunk.engine)
    if chunk.engine == "float":  # the candidate's float design, one run after another
        return [_float_run(e, chunk.spec_text, chunk.substep) for e in chunk.experiments]
    from ..sil.spec_library import library_for

    return run_batch(chunk.experiments, substep=chunk.substep, engine=chunk.engine,
                     library=library_for(chunk.spec_text))


def _float_run(e, spec_text: str, substep: float) -> dict:
    """One experiment on the float design of a candidate spec: run_batch's summary and
    features, as its reference engine computes them."""
    from ..batch import features
    from ..sil import closed_loop
    from ..sil.spec_library import SpecDesign

    res = closed_loop.run(e.scenario, "float", seed=e.seed, substep=substep, mocap=e.mocap,
                          robot_params=e.robot,
                          engine_kwargs={"spec": SpecDesign(spec_text, "candidate")})
    out = res.summary()
    r = res.rows
    period = 1.0 / (e.mocap or closed_loop.mocap_for(e.scenario)).rate_hz
    out["features"] = features.from_rows(e.scenario.goal, r["t"], r["x"], r["y"], r["mode"],
                                         period=period)
    return out


def chunks(experiments: Sequence, workers: int, engine: str = "sil",
           spec_text: str | None = None) -> list[Chunk]:
    n = len(experiments)
    size = max(1, min(MAX_CHUNK, math.ceil(n / max(1, workers * CHUNKS_PER_WORKER))))
    return [Chunk(tuple(experiments[i:i + size]), engine, spec_text)
            for i in range(0, n, size)]


def prepare(spec_text: str | None) -> None:
    """Build the library once here before workers fork, so they do not all compile it."""
    from ..batch.cbatch import library_path as batch_library_path

    batch_library_path()  # the batch driver, whatever the table
    if spec_text is None:
        from ..sil.core import library_path

        library_path()
    else:
        from ..sil.spec_library import library_for

        library_for(spec_text)


def run_experiments(experiments: Sequence, executor, *, engine: str = "sil",
                    spec_text: str | None = None,
                    progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """Results of every experiment, in order, run in chunks on ``executor``."""
    if engine == "sil":
        prepare(spec_text)
    work = chunks(list(experiments), executor.workers, engine, spec_text)
    parts = executor.map(run_chunk, work, progress=progress,
                         weights=[len(c.experiments) for c in work])
    return [r for part in parts for r in part]
