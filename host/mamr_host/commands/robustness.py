"""``mamr-host robustness``: park rate and failure causes over an uncertainty set."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import replace
from pathlib import Path


EPILOG = """\
examples:
  mamr-host robustness lab.toml                        shipped set, 256 samples, all cores
  mamr-host robustness lab.toml --samples 2000 --seed 1 --out lab-map
  mamr-host robustness my_robot.toml --spec tuned.toml     a tuned spec carries its [params]
  mamr-host robustness lab --param est_beta_q16=800 --json
  mamr-host robustness lab --executor dask://scheduler:8786
  mamr-host robustness lab --law smc --samples 300     the sliding-mode law's map

SET is a file, or the name of a shipped set (lab, lab_any_goal, and the weak corners
lab_low_roller, lab_heavy, lab_bad_mocap, lab_low_rate_low_roller); the format is in
docs/robustness.md. Writes OUT/samples.csv (one row per sample), OUT/summary.json,
OUT/report.md and OUT/map.png (park rate over the two parameters that go most with failure).
"""


def register(sub) -> None:
    from .. import validate as V

    p = sub.add_parser("robustness", help="park rate and failure causes over an uncertainty set",
                       description="Sample an uncertainty set (robot, mocap, starts and goals), "
                       "run every sample in closed loop, and report the park rate with its "
                       "confidence interval, time-to-park and brake-switch distributions, why "
                       "each failure failed, and which parameters go with failure.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("set", metavar="SET.toml", type=set_name(),
                   help="uncertainty set file or shipped set name")
    add_common(p)
    from .sim import add_law_option

    add_law_option(p)
    p.add_argument("--out", metavar="DIR", default=None, type=V.output_dir(as_path=True),
                   help="output folder (default robustness-<set name>)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run_command)


def set_name():
    """An uncertainty set file or the name of a shipped set."""
    from .. import validate as V

    def parse(text: str) -> str:
        from ..robustness.uncertainty import resolve

        resolve(text)
        return text

    return V.parsed(parse, bad=["", "no_such_set"], kind="uncertainty set", keep_text=True,
                    example="lab")


def executor_url():
    """``local``, ``local:N`` or ``dask://HOST:PORT`` (syntax only: nothing is contacted)."""
    from .. import validate as V

    def parse(text: str) -> str:
        from ..executor import check_url

        check_url(text)
        return text

    return V.parsed(parse, bad=["", "remote", "dask://", "dask://host", "local:0", "local:x"],
                    kind="executor URL", keep_text=True, example="local")


def add_preset_option(p) -> None:
    """``--preset``: the set's base preset replaced (shared with ``mamr-host tune``)."""
    from .. import validate as V

    p.add_argument("--preset", metavar="NAME|FILE.toml", default=None, type=V.preset_name(),
                   help="base dynamics preset instead of the set's meta.preset: a built-in "
                   "name or a preset file (mamr-host identify -o FILE.toml)")


def add_common(p) -> None:
    """Options shared with ``mamr-host tune``."""
    from .. import validate as V

    add_preset_option(p)
    p.add_argument("--samples", type=V.integer(1, 1_000_000), default=256, metavar="N",
                   help="samples of the set (default 256)")
    p.add_argument("--seed", type=V.integer(0, 2**32 - 1), default=0, metavar="S",
                   help="sampling seed (default 0)")
    p.add_argument("--sampler", default="lhs", choices=("lhs", "sobol", "random"),
                   help="unit-cube design (default lhs: Latin hypercube)")
    p.add_argument("--spec", type=V.input_file(suffixes=(".toml",), as_path=True),
                   default=None, metavar="SPEC",
                   help="controller spec TOML to run instead of the committed table")
    add_params(p)
    p.add_argument("--engine", default="sil", choices=("sil", "float"),
                   help="controller under test (default sil, the firmware core)")


def add_params(p) -> None:
    """--param, --params, --duration, --executor (robustness and tune)."""
    from .. import validate as V

    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   type=V.param_assignment(keep_text=True),
                   help="firmware parameter override, protocol units (repeatable)")
    p.add_argument("--params", type=V.input_file(suffixes=(".toml",), as_path=True),
                   default=None, metavar="FILE",
                   help="firmware parameter overrides file ([params] NAME = VALUE; a tuned "
                   "spec carries its own [params] and needs none)")
    p.add_argument("--duration", type=V.number(0, 3600, unit="s", lo_open=True), default=None,
                   metavar="S", help="simulated seconds per sample (default: the set's "
                   "run.duration)")
    p.add_argument("--executor", type=executor_url(), default="local", metavar="URL",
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
    if getattr(args, "preset", None):  # e.g. the preset file mamr-host identify fitted
        from ..dynamics.preset_file import is_preset_path

        preset = str(Path(args.preset).resolve()) if is_preset_path(args.preset) else args.preset
        uset = replace(uset, preset=preset)
    if args.duration is not None:  # range-checked by the option's type
        uset = replace(uset, duration=float(args.duration))
    return uset


def run_command(args) -> int:
    from ..errors import UserError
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
    if text is not None and args.law != "fuzzy":
        raise UserError(f"--spec is a fuzzy table: it does not apply to --law {args.law}")
    try:
        ev = evaluate(uset, args.samples, seed=args.seed, method=args.sampler, params=fw,
                      spec_text=text, executor=executor, engine=args.engine,
                      progress=Progress("samples"), meta=meta, law=args.law)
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
