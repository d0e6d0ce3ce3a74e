"""What a robustness map and a tuning candidate cost on this machine.

    python3 benchmarks/robustness_cost.py [--samples 200] [--set lab] [--json F]

* map: ``mamr_host.robustness.evaluate`` of ``--samples`` samples of the set on the local
  executor (all cores), wall clock of the whole call (sampling, batches, classification);
* candidate: compiling a spec that differs from the committed one into its table, header and
  batch library (what ``mamr-host tune`` pays once per candidate with new membership functions
  or Algorithm 1 band), on a fresh cache.
Wall clock on a shared machine: one measurement each.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from figures_out import add_json_option, emit  # a sibling script (benchmarks/)
from mamr_codegen.spec import DEFAULT_SPEC
from mamr_host.robustness import evaluate, load_set


def measure(samples: int = 200, set_name: str = "lab") -> dict:
    uset = load_set(set_name)
    evaluate(uset, 1)  # builds/loads the batch library outside the timing
    t0 = time.perf_counter()
    ev = evaluate(uset, samples)
    wall = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MAMR_BUILD_DIR"] = tmp
        from mamr_host.robustness import candidate

        text = DEFAULT_SPEC.read_text().replace("threshold = 0.13", "threshold = 0.131")
        t1 = time.perf_counter()
        candidate.library_for(text)
        build = time.perf_counter() - t1
        del os.environ["MAMR_BUILD_DIR"]
    return {"set": uset.name, "samples": samples, "duration_s": uset.duration,
            "cores": os.cpu_count(), "map_wall_s": round(wall, 1),
            "samples_per_s": round(samples / wall, 2),
            "wall_s_for_2000": round(2000 * wall / samples, 0),
            "park_rate": ev.summary["park_rate"], "candidate_build_s": round(build, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--set", default="lab")
    add_json_option(ap)
    args = ap.parse_args()
    return emit(measure(args.samples, args.set), args.json)


if __name__ == "__main__":
    raise SystemExit(main())
