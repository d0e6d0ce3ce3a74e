"""How fast the batch closed-loop engine is, side by side with the single-run engine.

    python3 benchmarks/batch_speed.py [--starts 1000] [--duration 90] [--single 3] [--json F]

The workload is the region-of-attraction sweep's: ``--starts`` starts (a y0 x theta0 grid,
x0 = 0, y0 in [-1.5, 1.5] m, theta0 in [-90, 90] deg) to the goal 7,0,0 on ``paper_093_dc``,
``--duration`` simulated seconds each, the ``sil`` engine (the firmware core in C).

* batch: ``mamr_host.batch.run_batch`` of every start, in this process (``jobs=1``) and on
  both cores (``jobs=2``), wall clock of the whole call (library load, configuration and
  summaries included);
* single-run: ``mamr_host.sil.closed_loop.run`` of ``--single`` of the same starts, one after
  another; its wall time per run gives what the same sweep costs one run at a time
  (the sweep spread those runs over 2 worker processes before the batch engine);
* the batch's summaries of those starts are checked equal to the single runs' (the full
  equality tests are tests/host/test_batch_equality.py).
Wall clock on a shared machine, one measurement each, and the CPU seconds the same work took
(this process and its worker processes): on a loaded machine the wall clock grows with the
load, the CPU time much less, and on two idle cores the batch's wall time on 2 processes is
about half its CPU time.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import numpy as np
from figures_out import add_json_option, emit  # a sibling script (benchmarks/)
from mamr_host.batch import Experiment, run_batch
from mamr_host.scenarios import Goal
from mamr_host.sweep import SweepSpec, grid


def starts(n: int) -> list[tuple[float, float, float]]:
    """About n starts on a y0 x theta0 grid (theta0 fastest), as `mamr-host sweep` makes."""
    n_y = max(1, int(round(np.sqrt(n / 1.6))))
    n_th = max(1, -(-n // n_y))
    ys = np.linspace(-1.5, 1.5, n_y).tolist() if n_y > 1 else [0.5]
    ths = np.linspace(-90.0, 90.0, n_th).tolist() if n_th > 1 else [0.0]
    return grid([0.0], [round(v, 6) for v in ys], [round(v, 6) for v in ths])[:n]


def _cpu() -> float:
    """CPU s of this process and its reaped children (the worker processes) so far."""
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def measure(n_starts: int = 1000, duration: float = 90.0, n_single: int = 3) -> dict:
    spec = SweepSpec(Goal(7.0, 0.0, 0.0), preset="paper_093_dc", duration=duration)
    exps = [Experiment(spec.scenario(c0)) for c0 in starts(n_starts)]
    run_batch(exps[:1])  # builds/loads the batch library outside the timing
    batch = {}
    for jobs in (1, 2):
        c0, t0 = _cpu(), time.perf_counter()
        rows = run_batch(exps, jobs=jobs)
        wall = time.perf_counter() - t0
        batch[f"jobs_{jobs}"] = {
            "wall_s": round(wall, 3), "cpu_s": round(_cpu() - c0, 2),
            "runs_per_s": round(len(exps) / wall, 1),
            "sim_s_per_wall_s": round(len(exps) * duration / wall, 1)}
    picks = np.linspace(0, len(exps) - 1, n_single).round().astype(int).tolist()
    sample = [exps[i] for i in picks]
    run_batch(sample[:1], engine="reference")  # loads the single-run core library
    c0, t0 = _cpu(), time.perf_counter()
    single = run_batch(sample, engine="reference")
    per_run = (time.perf_counter() - t0) / len(sample)
    cpu_per_run = (_cpu() - c0) / len(sample)
    equal = single == [rows[i] for i in picks]
    one_job = per_run * len(exps)
    return {
        "load_average_1_5_15_at_start": [round(v, 2) for v in os.getloadavg()],
        "starts": len(exps), "simulated_s_per_run": duration, "preset": spec.preset,
        "goal": "7,0,0", "parked": sum(bool(r["converged"]) for r in rows),
        "batch": batch,
        "single_run": {"runs_timed": len(sample), "wall_s_per_run": round(per_run, 3),
                       "cpu_s_per_run": round(cpu_per_run, 3),
                       "projected_cpu_s": round(cpu_per_run * len(exps), 1),
                       "sim_s_per_wall_s": round(duration / per_run, 1),
                       "projected_wall_s_1_job": round(one_job, 1),
                       "projected_wall_s_2_jobs": round(one_job / 2, 1)},
        "speedup_2_jobs_vs_single_run_2_jobs": round(one_job / 2 / batch["jobs_2"]["wall_s"], 1),
        "sample_equal_to_single_run": bool(equal),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=1000, help="experiments in the batch")
    ap.add_argument("--duration", type=float, default=90.0, help="simulated s per experiment")
    ap.add_argument("--single", type=int, default=3, help="single runs timed for comparison")
    add_json_option(ap)
    args = ap.parse_args()
    return emit(measure(args.starts, args.duration, args.single), args.json)


if __name__ == "__main__":
    sys.exit(main())
