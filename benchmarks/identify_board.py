"""The identification chain through the firmware: the four experiments run by
``mamr-host experiment --port`` on ``mamr-host virtual-board`` (the firmware core behind a real
pty at 250 kBd, its own process), the robot being the model of a preset that is no built-in one
(``--source sim:truth.toml`` with 0.5 mm / 0.2 deg mocap noise and 20 ms latency), then
``mamr_host.identify`` on those logs, all twelve default parameters free from the prototype.

    python3 benchmarks/identify_board.py [--seeds 1,2] [--json out.json]

Real time: each seed runs its four experiments one after another (58 s of schedule), each on its
own virtual board. Prints each estimate against the truth per seed.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from figures_out import add_json_option, emit

from mamr_host.dynamics import PRESETS, get_preset
from mamr_host.identify.experiments import KINDS
from mamr_host.identify.fit import FitOptions, fit
from mamr_host.identify.freeparams import DEFAULT_FREE, get_value
from mamr_host.identify.logdata import load_log
from mamr_host.identify.synthetic import TRUTH_TOML
from mamr_host.reliability.host_faults import virtual_board

CLI = [sys.executable, "-m", "mamr_host.cli"]
LATENCY = 0.02
MS = ("delay_on", "delay_off", "tau_on", "tau_off", "latency")


def run_seed(work: Path, truth_file: Path, seed: int) -> list[Path]:
    out = []
    for kind in KINDS:
        log = work / f"{kind}_{seed}.csv"
        src = f"sim:{truth_file}?noise=0.0005&noise_deg=0.2&latency={LATENCY}&seed={seed}"
        board_dir = work / f"board_{kind}_{seed}"
        board_dir.mkdir(parents=True, exist_ok=True)
        with virtual_board(board_dir) as port:
            # timeout_ms 1 s: a shared machine may deschedule a process for 250 ms
            p = subprocess.run([*CLI, "experiment", kind, "--port", port, "--arm", "--param",
                                "timeout_ms=1000", "--source", src, "--log", str(log)],
                               capture_output=True, text=True, timeout=120)
        if p.returncode != 0:
            raise RuntimeError(f"{kind} seed {seed}: exit {p.returncode}: {p.stderr[-400:]}")
        out.append(log)
    return out


def measure(seeds=(1, 2)) -> dict:
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        truth_file = work / "truth.toml"
        truth_file.write_text(TRUTH_TOML)
        truth = get_preset(str(truth_file))
        for seed in seeds:
            t0 = time.monotonic()
            logs = [load_log(p) for p in run_seed(work, truth_file, seed)]
            t_exp = time.monotonic() - t0
            t0, c0 = time.monotonic(), time.process_time()
            res = fit(logs, PRESETS["prototype"], list(DEFAULT_FREE), latency0=0.01,
                      opts=FitOptions())
            est = {}
            for name in res.names:
                true = get_value(truth, LATENCY, name)
                got = res.values[name]
                est[name] = {"truth": true, "estimate": got, "sigma": res.sigma[name],
                             "error": (1000 * (got - true)) if name in MS
                             else 100 * (got - true) / true,
                             "unit": "ms" if name in MS else "%"}
            runs.append({"seed": seed, "experiments_wall_s": round(t_exp, 1),
                         "fit_wall_s": round(time.monotonic() - t0, 1),
                         "fit_cpu_s": round(time.process_time() - c0, 1),
                         "reduced_chi2": res.reduced_chi2,
                         "rms_mm": [round(1000 * v, 3) for v in res.rms_xy], "estimates": est})
    return {"kinds": list(KINDS), "runs": runs}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2", help="comma-separated mocap noise seeds")
    add_json_option(ap)
    a = ap.parse_args()
    return emit(measure(tuple(int(s) for s in a.seeds.split(","))), a.json)


if __name__ == "__main__":
    sys.exit(main())
