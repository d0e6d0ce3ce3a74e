"""``mamr-host robustness``: park rate and failure causes over an uncertainty set."""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from dataclasses import replace
from pathlib import Path

from ..errors import UserError
from .. import validate as V

EPILOG = """\
examples:
  mamr-host robustness lab.toml                        shipped set, 256 samples, all cores
  mamr-host robustness lab.toml --samples 2000 --seed 1 --out lab-map
  mamr-host robustness my_robot.toml --spec tuned.toml --params tuned.params.toml
  mamr-host robustness lab --param rate_alpha_q8=8 --json
  mamr-host robustness lab --executor dask://scheduler:8786

SET is a file, or the name of a shipped set (lab, lab_any_goal); the format is in
docs/robustness.md. Writes OUT/samples.csv (one row per sample), OUT/summary.json,
OUT/report.md and OUT/map.png (park rate over the two parameters that go most with failure).
"""


def register(sub) -> None:
    p = sub.add_parser("robustness", help="park rate and failure causes over an uncertainty set",
                       description="Sample an uncertainty set (robot, mocap, starts and goals), "
                       "run every sample in closed loop, and report the park rate with its "
                       "confidence interval, time-to-park and brake-switch distributions, why "
                       "each failure failed, and which parameters go with failure.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("set", metavar="SET.toml", type=V.text(what="uncertainty set"), help="uncertainty set file or shipped set name")
    add_common(p)
    p.add_argument("--out", metavar="DIR", default=None, type=V.output_dir(),
                   help="output folder (default robustness-<set name>)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run_command)


def add_common(p) -> None:
    """Options shared with ``mamr-host tune``."""
    p.add_argument("--samples", type=V.integer(1, 10**6), default=256, metavar="N",
                   help="samples of the set (default 256)")
    p.add_argument("--seed", type=V.integer(0, 2**32 - 1), default=0, metavar="S", help="sampling seed (default 0)")
    p.add_argument("--sampler", default="lhs", choices=("lhs", "sobol", "random"),
                   help="unit-cube design (default lhs: Latin hypercube)")
    p.add_argument("--spec", type=V.input_file(as_path=True), default=None, metavar="SPEC",
                   help="controller spec TOML to run instead of the committed table")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   type=V.param_assignment(keep_text=True),
                   help="firmware parameter override, protocol units (repeatable)")
    p.add_argument("--params", type=V.input_file(as_path=True), default=None, metavar="FILE",
                   help="firmware parameters file (as mamr-host tune writes)")
    p.add_argument("--duration", type=V.positive("s", hi=3600), default=None, metavar="S",
                   help="simulated seconds per sample (default: the set's run.duration)")
    p.add_argument("--engine", default="sil", choices=("sil", "float"),
                   help="controller under test (default sil, the firmware core)")
    p.add_argument("--executor", default="local", metavar="URL", type=V.text(what="executor"),
                   help="local (all cores), local:N, or dask://HOST:PORT")


def firmware_params(args) -> dict[str, int]:
    from ..robustness import params

    out = params.load_file(args.params) if args.params else {}
    out.update(params.parse_items(args.param))
    return out


def spec_text(path: Path | None) -> str | None:
    if path is None:
        return None
    from mamr_codegen.spec import load_spec

    load_spec(path)  # a bad spec fails here with its file and key, not in a worker
    return path.read_text(encoding="utf-8")


def load(args):
    from ..robustness import load_set

    uset = load_set(args.set)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
            raise UserError(f"--duration: expected seconds in (0, 3600], found {args.duration}")
        uset = replace(uset, duration=float(args.duration))
    if not 1 <= args.samples <= 1_000_000:
        raise UserError(f"--samples: expected 1..1000000, found {args.samples}")
    return uset


def run_command(args) -> int:
    from ..executor import make_executor
    from ..robustness import evaluate, report
    from ..progress import Progress

    uset = load(args)
    fw = firmware_params(args)
    text = spec_text(args.spec)
    executor = make_executor(args.executor)
    command = "mamr-host robustness " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 2 else f"mamr-host robustness {args.set}"
    meta = {"spec": str(args.spec) if args.spec else "committed table", "command": command}
    try:
        ev = evaluate(uset, args.samples, seed=args.seed, method=args.sampler, params=fw,
                      spec_text=text, executor=executor, engine=args.engine,
                      progress=Progress("samples"), meta=meta)
    finally:
        executor.close()
    out = Path(args.out or f"robustness-{uset.name}")
    out.mkdir(parents=True, exist_ok=True)
    report.write_csv(ev.rows, out / "samples.csv")
    units = {n: uset.unit(n) for n in uset.names}
    fig = report.plot_map(ev.summary, ev.rows, out / "map.png", units)
    (out / "summary.json").write_text(json.dumps(ev.summary, indent=2) + "\n")
    (out / "report.md").write_text(report.markdown(ev.summary, fig.name if fig else None))
    if args.json:
        print(json.dumps(ev.summary))
    else:
        for line in report.lines(ev.summary):
            print(line)
        print(f"  written: {out}/samples.csv, summary.json, report.md"
              + (", map.png" if fig else ""))
    return 0
