"""``mamr-host experiment``: run an excitation experiment and write its run log."""

from __future__ import annotations

import argparse
import math
import shlex
import sys

from .. import validate as V
from ..errors import UserError
from ..identify.experiments import KINDS

EPILOG = """\
kinds (docs/identification.md gives the order, floor space and repeats):
  coast_down    drive on, then off, at two forces, brakes released; two coasting turns
                (damping, stiction, roller resistance)
  pivot         a pivot on each brake at two drive forces (inertia, brake friction)
  brake_pulses  pulses of each brake of 30, 60, 120, 250 ms while driving, forward and back
                (brake delays and time constants, brake friction)
  drive_step    drive steps from rest, one above the stall force (stall force, damping, latency)

examples:
  mamr-host experiment pivot --source sim:prototype --log runs/pivot.csv
  mamr-host experiment drive_step --source "sim:lab.toml?noise=0.0005&noise_deg=0.2&latency=0.02" \\
      --log runs/step.csv --seed 3
  mamr-host identify runs/*.csv --base prototype -o lab.toml

--source sim[:PRESET][?noise=M&noise_deg=D&latency=S&rate=HZ&seed=N&c0=x,y,theta] runs the
schedule open loop on the dynamics model with that mocap model and logs what `mamr-host stream`
would log (poses as captured, commands in force). On the real robot (--port) the schedule needs
the firmware's host-driven open-loop mode, which this firmware does not have yet.
"""


def register(sub) -> None:
    p = sub.add_parser("experiment", help="run an excitation experiment (for identify)",
                       description="Run an open-loop excitation experiment and write its run "
                       "log, for `mamr-host identify`.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=KINDS, help="coast_down, pivot, brake_pulses or drive_step")
    p.add_argument("--source", default="sim", type=V.source_url(), help="pose source; sim[:PRESET][?...] (default sim)")
    p.add_argument("--port", type=V.port(), help="the board (needs the firmware's open-loop mode)")
    p.add_argument("--log", required=True, metavar="FILE.csv",
                   type=V.output_file((".csv", ".mcap"), make_parents=True), help="the run log to write")
    p.add_argument("--force", type=V.positive("N", hi=1000.0), metavar="N",
                   help="drive force of the experiment, N (default 40 %% of the stall force)")
    p.add_argument("--seed", type=V.integer(0, 2**32 - 1), help="seed of the mocap noise (overrides the URL's)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..dynamics import MocapParams, get_preset
    from ..identify.experiments import EXPERIMENT_COLUMNS, KINDS, run_on_model, schedule
    from ..runlog import RunLogWriter
    from ..sources import open_source
    from ..sources.sim import SimSource

    if args.kind not in KINDS:
        raise UserError(f"experiment kind: expected one of {', '.join(KINDS)}, found "
                        f"{args.kind!r}")
    if args.port:
        raise UserError("experiment --port: the firmware has no host-driven open-loop mode yet; "
                        "run it on the model with --source sim (docs/identification.md)")
    src = open_source(args.source)
    if not isinstance(src, SimSource):
        raise UserError(f"experiment --source {args.source!r}: without --port only sim[:PRESET]"
                        f"[?...] can run an experiment")
    params = get_preset(src.preset)
    sched = schedule(args.kind, params, args.force)
    mocap = MocapParams(rate_hz=src.rate, latency=src.latency, sigma_xy=src.noise_m,
                        sigma_theta=math.radians(src.noise_deg), dropout_prob=src.dropout)
    seed = src.seed if args.seed is None else args.seed
    c0 = (src.c0[0], src.c0[1], math.radians(src.c0[2]))
    rows = run_on_model(sched, params, mocap, seed=seed, c0=c0)
    meta = {"kind": "experiment", "experiment": args.kind, "source": src.describe(),
            "preset": src.preset, "command": shlex.join(["mamr-host", *sys.argv[1:]]),
            "units": "t s (pose arrival); x y m; theta deg; drive N; t_capture s"}
    with RunLogWriter(args.log, meta, EXPERIMENT_COLUMNS) as log:
        for r in rows:
            log.write_row(r)
    print(f"experiment {args.kind}: {sched.duration:.1f} s, {len(rows)} rows on the model "
          f"({src.preset}); log: {args.log}")
    return 0
