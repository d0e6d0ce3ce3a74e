"""Spreading a batch over worker processes: contiguous slices, results back in order."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence

from .experiment import Experiment

DEFAULT_CHUNK = 250  # experiments stepped together: big enough to amortise, small for progress


def _chunk(total: int, jobs: int, chunk: int | None) -> int:
    if chunk is not None:
        return max(1, int(chunk))
    # at least ~4 chunks per worker, so that progress moves and workers finish together
    return max(1, min(DEFAULT_CHUNK, -(-total // (4 * jobs))))


def run_sil(experiments: Sequence[Experiment], substep: float, *, jobs: int = 1,
            chunk: int | None = None,
            progress: Callable[[int, int], None] | None = None, library=None) -> list[dict]:
    from ..sil.core import library_path as core_library_path
    from .cbatch import library_path
    from .engine import run_experiments

    total = len(experiments)
    size = _chunk(total, jobs, chunk)
    if jobs == 1 or total <= size:
        done = (lambda n: progress(n, total)) if progress else None
        return run_experiments(experiments, substep, chunk=size, progress=done, library=library)
    library_path()  # build once here, so that the workers do not race to compile them
    library = library or core_library_path()
    pieces = [list(experiments[i:i + size]) for i in range(0, total, size)]
    results: list[list[dict] | None] = [None] * len(pieces)
    ctx = multiprocessing.get_context("spawn" if os.name == "nt" else "fork")
    finished = 0
    with ctx.Pool(min(jobs, len(pieces))) as pool:
        work = [(i, piece, substep, library) for i, piece in enumerate(pieces)]
        for i, rows in pool.imap_unordered(_piece, work):
            results[i] = rows
            finished += len(rows)
            if progress:
                progress(finished, total)
    return [row for rows in results for row in rows]  # type: ignore[union-attr]


def _piece(item):
    from .engine import run_experiments

    i, piece, substep, library = item
    return i, run_experiments(piece, substep, chunk=len(piece), library=library)
