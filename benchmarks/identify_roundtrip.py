"""All parameters at once: the four excitation experiments (and optionally a parking run) made
on the model with a robot that is no built-in preset, identified back by ``mamr_host.identify``.

    python3 benchmarks/identify_roundtrip.py [--park 30 --seconds 30] [--json out.json]

Truth: the prototype with I 0.21, mu 0.52/0.41, rollers 0.03, drive 16 N / 31 N*s/m / 1.2 N,
brakes 22/31 ms dead time and 4/6 ms time constants; mocap 0.5 mm / 0.2 deg noise, 17 ms
latency. The fit starts from the prototype preset and frees the default set (12 parameters).
Prints each estimate against the truth, and the wall and CPU seconds of the fit (the issue's
budget: 5 logs of 30 s in under a minute). ``run_all.py --only identify`` calls
:func:`measure`: two seeds, one thread and one per CPU.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

from figures_out import add_json_option, emit

from mamr_host.dynamics import PRESETS, MocapParams
from mamr_host.identify import experiments as ex
from mamr_host.identify.fit import FitOptions, fit
from mamr_host.identify.freeparams import DEFAULT_FREE, get_value
from mamr_host.identify.logdata import log_from_rows
from mamr_host.identify.synthetic import as_captured, truth_robot

PROTO = PRESETS["prototype"]
TRUTH = truth_robot()
LATENCY = 0.017


def logs(park: float, seed: int, seconds: float = 0.0, kinds=None):
    """The four experiments (each repeated until it lasts ``seconds``), and a parking run."""
    mocap = MocapParams(latency=LATENCY, sigma_xy=0.0005, sigma_theta=math.radians(0.2))
    out = []
    for i, kind in enumerate(kinds or ex.KINDS):
        sched = ex.schedule(kind, PROTO)
        reps = max(1, math.ceil(seconds / sched.duration))
        sched = ex.Schedule(kind, sched.phases * reps)
        rows = ex.run_on_model(sched, TRUTH, mocap, seed=seed + i)
        out.append(log_from_rows(kind, {}, ex.rows_to_columns(rows)))
    if park > 0:
        from mamr_host.scenarios import get_scenario
        from mamr_host.sil.closed_loop import run

        lat = 0.02  # a whole number of frames, as the closed loop delivers them
        sc = get_scenario("full_parking").with_overrides(mocap_latency=lat)
        res = run(sc, "float", duration=park, robot_params=TRUTH)
        m = MocapParams(latency=lat, sigma_xy=0.0005, sigma_theta=math.radians(0.2))
        rows = as_captured(res.rows, m, np.random.default_rng(seed + 9))
        out.append(log_from_rows("parking", {}, rows))
    return out


def fit_once(data, workers: int = 0, substep=None, max_evals: int = 30,
             solver: str = "lsmr", quiet: bool = False) -> dict:
    """One fit of the default free set; wall and CPU seconds (CPU of every thread)."""
    t0, c0 = time.monotonic(), time.process_time()
    res = fit(data, PROTO, list(DEFAULT_FREE), latency0=0.01,
              opts=FitOptions(substep=substep, max_nfev=max_evals, solver=solver,
                              workers=workers),
              progress=None if quiet else lambda line: print(line, file=sys.stderr, flush=True))
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    est = {}
    for name in res.names:
        true = LATENCY if name == "latency" else get_value(TRUTH, LATENCY, name)
        est[name] = {"truth": true, "estimate": res.values[name], "sigma": res.sigma[name],
                     "error_pct": 100 * (res.values[name] - true) / true,
                     "error_ms": 1000 * (res.values[name] - true)}
    return {"workers": workers, "evaluations": res.nfev, "wall_s": round(wall, 1),
            "cpu_s": round(cpu, 1), "reduced_chi2": res.reduced_chi2, "fixed": res.fixed,
            "estimates": est}


def measure(park: float = 30.0, seconds: float = 30.0, seeds=(0, 1), workers=(1, 0),
            max_evals: int = 30, kinds=None) -> dict:
    """The issue's budget (5 logs of 30 s) fitted on each seed's logs with each worker count
    (0: one thread per CPU, at most 4); load average at the start, for the wall times."""
    load = [round(v, 2) for v in os.getloadavg()]
    runs = []
    for seed in seeds:
        data = logs(park, seed, seconds, kinds)
        for w in workers:
            r = fit_once(data, w, max_evals=max_evals, quiet=True)
            r["seed"] = seed
            runs.append(r)
    worst = {}
    for r in runs:
        for name, e in r["estimates"].items():
            key = "error_ms" if name in ("delay_on", "delay_off", "tau_on", "tau_off",
                                         "latency") else "error_pct"
            worst[name] = max(worst.get(name, 0.0), abs(e[key]))
    return {"logs": len(data), "log_seconds": round(sum(g.duration for g in data), 1),
            "cpus": os.cpu_count(), "load_average_1_5_15_at_start": load, "runs": runs,
            "worst_abs_error": worst}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--park", type=float, default=0.0, help="add a parking run of S s")
    ap.add_argument("--seconds", type=float, default=0.0,
                    help="repeat each experiment until it lasts S s (30 with --park 30: the "
                    "issue's 5 logs of 30 s)")
    ap.add_argument("--substep", type=float, default=None, help="model step, s (default 1 ms)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-evals", type=int, default=30)
    ap.add_argument("--solver", default="lsmr", choices=("auto", "exact", "lsmr"))
    ap.add_argument("--workers", type=int, default=0,
                    help="threads simulating segments (0: one per CPU, at most 4)")
    add_json_option(ap)
    a = ap.parse_args()
    data = logs(a.park, a.seed, a.seconds)
    r = fit_once(data, a.workers, a.substep, a.max_evals, a.solver)
    return emit({"logs": [g.name for g in data], "log_seconds": sum(g.duration for g in data),
                 "substep_s": a.substep or 0.001, "solver": a.solver, **r}, a.json)


if __name__ == "__main__":
    sys.exit(main())
