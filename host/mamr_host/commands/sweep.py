"""``mamr-host sweep``: the region-of-attraction map over a grid of initial configurations."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .. import validate as V
from ..cliargs import allow_negative_triples
from ..errors import UserError
from ..run_options import EPILOG as RUN_OPTIONS_EPILOG
from ..run_options import add_run_options, scenario_changes
from ..scenarios import Goal, parse_config
from ..specopt import add_spec_option

EPILOG = """\
examples:
  mamr-host sweep                                     y0 x theta0 grid to the goal 7,0,0
  mamr-host sweep --y0 -1.5:1.5:13 --theta0 -90:90:13 --x0 0 --goal 7,0,0 --csv roa.csv --png roa.png
  mamr-host sweep --goal 2.3,0,0 --preset high_friction_093_dc --duration 60 --jobs 2
  mamr-host sweep --goal 0,0,0 --free-x --y0 0.2:1.0:5 --theta0 0
  mamr-host sweep --law smc --goal 2.3,0,0 --duration 60       the sliding-mode law's map
  mamr-host sweep --spec lab.toml --csv lab_roa.csv --png lab_roa.png   your design's map
  mamr-host sweep --executor dask://scheduler:8786 --y0 -3:3:61 --theta0 -180:180:73   on a cluster

axes: A:B:N is N values from A to B, ends included; A,B,C lists values; A is one value.
A run counts as parked when it ends in PARKED inside 5 cm / 5 deg (and 5 cm in x unless
--free-x), the acceptance bands of the paper reproduction.

exit status: 0 when the sweep ran (and at least --min-park-rate of the starts parked, when
given), 1 when fewer parked than --min-park-rate, 2 on bad input.

""" + RUN_OPTIONS_EPILOG


def register(sub) -> None:
    from .. import sweep

    p = sub.add_parser("sweep", help="region-of-attraction map over a grid of starts",
                       description="Run the closed loop from every initial configuration of a "
                       "grid to one goal, on all cores, and write the results as CSV and a "
                       "heatmap of success and time to park.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    allow_negative_triples(p)
    p.add_argument("--x0", default=sweep.DEFAULT_X0, metavar="A:B:N", type=_axis("--x0"), help="initial x values, m (default 0)")
    p.add_argument("--y0", default=sweep.DEFAULT_Y0, metavar="A:B:N", type=_axis("--y0"),
                   help="initial y values, m (default -1.5:1.5:13)")
    p.add_argument("--theta0", default=sweep.DEFAULT_THETA0, metavar="A:B:N", type=_axis("--theta0"),
                   help="initial heading values, deg (default -90:90:13)")
    p.add_argument("--goal", default=",".join(f"{v:g}" for v in sweep.DEFAULT_GOAL), metavar="X,Y,BETA", type=V.triple("--goal"),
                   help="goal (m, m, deg; default 7,0,0)")
    p.add_argument("--free-x", action="store_true", help="x uncontrolled: park once y, theta converge")
    p.add_argument("--preset", default="paper_093_dc", metavar="NAME|FILE.toml", type=V.preset_name(),
                   help="dynamics preset: a built-in name or a preset file (default "
                   "paper_093_dc; `mamr-host presets`, docs/dynamics.md)")
    from .sim import add_law_option

    add_law_option(p)
    p.add_argument("--engine", default="sil", choices=("sil", "float"),
                   help="controller under test (default sil)")
    p.add_argument("--duration", type=V.positive("s", hi=3600), default=120.0, metavar="S",
                   help="simulated seconds per run (default 120)")
    p.add_argument("--jobs", type=V.integer(1, 1024), default=None, metavar="N",
                   help="worker processes (default: all cores)")
    p.add_argument("--csv", default="sweep.csv", metavar="FILE", type=V.output_file((".csv",), make_parents=True),
                   help="CSV out (default sweep.csv)")
    p.add_argument("--png", default="sweep.png", metavar="FILE",
                   type=V.output_file((".png", ".pdf", ".svg"), make_parents=True, allow_empty=True),
                   help="heatmap out (default sweep.png; '' for none)")
    from .robustness import executor_url

    p.add_argument("--executor", type=executor_url(), default=None, metavar="URL",
                   help="where the runs go: local (all cores, as without it), local:N, or "
                   "dask://HOST:PORT (an existing Dask cluster; a --preset file must "
                   "be readable at the same path on its workers). Not with --jobs")
    p.add_argument("--json", action="store_true", help="print the statistics as one JSON line")
    add_spec_option(p, "the batch engine (sil) is built with that spec's table, float runs its "
                    "float design (cached by the spec's digest)")
    p.add_argument("--min-park-rate", type=V.number(0, 1), default=None, metavar="R",
                   help="exit 1 when fewer than this fraction of the starts park (0..1; CI "
                   "gates, tuning scripts)")
    add_run_options(p)
    p.set_defaults(func=run_command)


def _axis(what: str):
    def parse(text: str):
        import numpy as np

        from ..sweep import parse_axis

        with np.errstate(all="ignore"):  # 0:inf:3 is refused by parse_axis, without a warning
            return parse_axis(text, what)

    return V.parsed(parse, kind="axis", keep_text=True, bad=["", "a:b:c", "0:1:0", "nan", "0:inf:3"])




def run_command(args) -> int:
    from .. import sweep
    from ..progress import Progress
    from ..dynamics import get_preset
    from ..dynamics.preset_file import is_preset_path

    gx, gy, beta = parse_config(args.goal, "--goal")
    if not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
        raise UserError(f"--duration must be in (0, 3600] s, got {args.duration}")
    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs must be >= 1, got {args.jobs}")
    get_preset(args.preset)  # an unknown preset (or a bad preset file) fails here, by name
    if is_preset_path(args.preset):  # the worker processes load it too: give them all one path
        args.preset = str(Path(args.preset).resolve())
    axes = [sweep.parse_axis(v, name) for v, name in
            ((args.x0, "--x0"), (args.y0, "--y0"), (args.theta0, "--theta0"))]
    for vals in axes[:2]:
        if any(abs(v) > 100 for v in vals):
            raise UserError("--x0/--y0: |value| must be <= 100 m (the firmware's pose range)")
    points = sweep.grid(*axes)
    if len(points) > 100000:
        raise UserError(f"the grid has {len(points)} points; at most 100000")
    run_changes = scenario_changes(args)
    spec = sweep.SweepSpec(Goal(gx, gy, beta, free_x=bool(args.free_x)), preset=args.preset,
                           engine=args.engine, duration=args.duration,
                           params=run_changes.pop("params", {}), run=run_changes,
                           spec_text=args.spec.text if args.spec else None, law=args.law)
    if args.executor is not None and args.jobs is not None:
        raise UserError("--jobs and --executor both say where the runs go: give one "
                        "(--executor local:N is --jobs N)")
    executor = None
    if args.executor is not None:
        from ..executor import make_executor

        executor = make_executor(args.executor)
    try:
        rows = sweep.run_sweep(spec, points, jobs=args.jobs, progress=Progress("runs"),
                               executor=executor)
    finally:
        if executor is not None:
            executor.close()
    sweep.write_csv(rows, args.csv)
    if args.png:
        sweep.plot_heatmap(rows, args.png, title=f"goal {gx:g},{gy:g},{beta:g} deg "
                           f"({args.preset}, {args.engine}, {args.law}"
                           + (f", spec {Path(args.spec.label).name})" if args.spec else ")"))
    st = sweep.stats(rows)
    if args.json:
        print(json.dumps(st))
    else:
        med = "n/a" if st["t_park_median"] is None else f"{st['t_park_median']:.1f} s"
        print(f"{st['converged']}/{st['runs']} starts parked ({st['success_rate']:.0%}); "
              f"median time to park {med}")
        print(f"  csv: {args.csv}" + (f"\n  heatmap: {args.png}" if args.png else ""))
    if args.min_park_rate is not None and st["success_rate"] < args.min_park_rate:
        print(f"mamr-host: error: {st['success_rate']:.1%} of the starts parked, below "
              f"--min-park-rate {args.min_park_rate:g}", file=sys.stderr)
        return 1
    return 0
