"""``mamr-host identify``: fit the dynamics model's parameters to run logs; ``--check`` a fit."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .. import validate as V
from ..errors import UserError

EPILOG = """\
examples:
  mamr-host identify runs/coast.csv runs/pivot.csv runs/pulses.csv runs/step.csv \\
      --base prototype -o lab.toml                  fit, write lab.toml and lab.png
  mamr-host identify runs/park*.csv --base prototype --free I,damping,latency -o lab.toml
  mamr-host identify --check lab.toml runs/park7.csv runs/park8.csv   held-out runs
  mamr-host sim --preset lab.toml                   then simulate, sweep, tune with it

what it does:
  Replays each log's brake and drive commands through the dynamics model (mamr_host.dynamics)
  and fits the --free parameters (default: I, mu1, mu2, roller_resistance, force_max, damping,
  stiction, the brake delays and time constants, the mocap latency) so that the model's poses
  match the logged ones (scipy least_squares, weighted by --sigma-mm / --sigma-deg). Each log is
  cut into --segment s pieces that restart from their own fitted pose and velocity, so a long
  log cannot diverge. Prints each estimate with its 1-sigma uncertainty (from the Jacobian), the
  fit RMS per log, and warns about parameters the logs do not excite or cannot tell apart (they
  stay at the base value). Logs: `mamr-host stream`, `mamr-host experiment`, `mamr-host sim --log`
  (same columns; a sim log's poses are the model's own, latency 0). docs/identification.md.

--check FITTED.toml LOG...: re-simulates logs the fit did not see with the preset fixed (only
  each segment's start is fitted) and prints their error next to the base preset's.
"""


def _free_names():
    """``--free``: parameter names of the fit (checked by name; the base preset's drive model is
    checked again once the base is known)."""
    def parse(text: str) -> str:
        from ..identify.freeparams import PARAMS

        names = [n.strip() for n in text.split(",") if n.strip()]
        unknown = [n for n in names if n not in PARAMS]
        if unknown:
            raise UserError(f"unknown parameter(s) {', '.join(unknown)}; expected some of "
                            f"{', '.join(PARAMS)}")
        if not names:
            raise UserError(f"expected parameter names from {', '.join(PARAMS)}, found {text!r}")
        return text

    return V.parsed(parse, bad=["", "no_such", "I,no_such"], kind="parameter list",
                    keep_text=True, example="I,mu1")


def register(sub) -> None:
    p = sub.add_parser("identify", help="fit the model's parameters to run logs (grey box)",
                       description="Identify the robot's dynamics parameters from run logs: a "
                       "grey-box fit of the dynamics model, written as a preset file.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="*", metavar="LOG", type=V.input_file(), help="run logs (CSV or MCAP)")
    p.add_argument("--base", default="prototype", metavar="PRESET", type=V.preset_name(),
                   help="starting point and fixed values: a preset name or file "
                   "(default prototype)")
    p.add_argument("--free", metavar="NAME,...", type=_free_names(),
                   help="parameters to fit (default: all but the mass); see above")
    p.add_argument("-o", "--output", metavar="FITTED.toml",
                   type=V.output_file((".toml",), make_parents=True), help="the fitted preset file")
    p.add_argument("--plot", metavar="FILE.png",
                   type=V.output_file((".png", ".pdf", ".svg"), make_parents=True),
                   help="validation figure (default: the output's name with .png)")
    p.add_argument("--check", metavar="FITTED.toml", type=V.preset_name(),
                   help="validate this preset on the logs instead of fitting")
    p.add_argument("--segment", type=V.positive("s", hi=600.0), default=3.0, metavar="S",
                   help="segment length in s (default 3)")
    p.add_argument("--substep", type=V.number(1e-5, 0.05, unit="s"), metavar="S",
                   help="model step in the fit, s (default the simulator's 0.001; 0.005 with "
                   "--engine python)")
    p.add_argument("--engine", default="c", choices=("c", "python"),
                   help="c: the batch engine's C copy of the model, bit for bit the same, ~25x "
                   "faster (default); python: mamr_host.dynamics.Robot itself")
    p.add_argument("--sigma-mm", type=V.number(0.0, 1000.0, unit="mm", lo_open=True), default=0.5,
                   help="mocap position noise, mm (default 0.5)")
    p.add_argument("--sigma-deg", type=V.number(0.0, 180.0, unit="deg", lo_open=True), default=0.2,
                   help="mocap heading noise, deg (default 0.2)")
    p.add_argument("--latency", type=V.number(0.0, 1.0, unit="s"), metavar="S",
                   help="mocap latency, s: the start value (or the value, if not free); "
                   "default the base file's [mocap] latency, else 0.01 (0 for sim logs)")
    p.add_argument("--max-evals", type=V.integer(1, 100_000), default=30,
                   help="model evaluations of the optimiser at most (default 30)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def _options(args):
    from ..identify.fit import FitOptions

    for name, v, lo, hi in (("--segment", args.segment, 0.3, 60.0),
                            ("--substep", args.substep or 0.001, 1e-4, 0.02),
                            ("--sigma-mm", args.sigma_mm, 1e-3, 100.0),
                            ("--sigma-deg", args.sigma_deg, 1e-4, 20.0)):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise UserError(f"{name}: expected a value in [{lo:g}, {hi:g}], found {v}")
    if args.max_evals < 1:
        raise UserError(f"--max-evals: expected >= 1, found {args.max_evals}")
    return FitOptions(segment=args.segment, substep=args.substep, engine=args.engine,
                      sigma_xy=args.sigma_mm / 1000.0, sigma_theta=math.radians(args.sigma_deg),
                      max_nfev=args.max_evals)


def _base(name: str):
    """(RobotParams, built-in base name, mocap latency or None) of --base / --check."""
    from ..dynamics import get_preset
    from ..dynamics.preset_file import is_preset_path, load_preset_file

    if is_preset_path(name):
        pf = load_preset_file(name)
        return pf.params, pf.base, pf.mocap.latency
    return get_preset(name), name, None


def _latency0(args, file_latency, logs) -> float:
    if args.latency is not None:
        if not (math.isfinite(args.latency) and 0 <= args.latency <= 0.1):
            raise UserError(f"--latency: expected a value in [0, 0.1] s, found {args.latency}")
        return args.latency
    if file_latency is not None:
        return min(file_latency, 0.1)
    return 0.0 if all(log.is_simulated_truth() for log in logs) else 0.01


def run(args) -> int:
    from ..identify.freeparams import parse_free
    from ..identify.logdata import load_log

    if not args.logs:
        raise UserError("identify: give at least one run log (LOG...)")
    opts = _options(args)
    logs = [load_log(p) for p in args.logs]
    progress = (lambda line: None) if args.quiet else (
        lambda line: print(line, file=sys.stderr, flush=True))
    if args.check:
        return _check(args, logs, opts, progress)
    if not args.output:
        raise UserError("identify: -o FITTED.toml is required (where the fitted preset goes)")
    base, base_name, file_latency = _base(args.base)
    free = parse_free(args.free, base)
    latency0 = _latency0(args, file_latency, logs)
    from ..identify.fit import fit
    from ..identify.report import (
        assess,
        estimate_lines,
        fitted_toml,
        plot_validation,
        quality_lines,
    )

    progress(f"identify: {len(logs)} log(s), {sum(g.duration for g in logs):.1f} s, "
             f"free {', '.join(free)}")
    result = fit(logs, base, free, latency0=latency0, opts=opts, progress=progress)
    warns, undetermined = assess(result)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(fitted_toml(result, base_name, logs), encoding="utf-8")
    png = args.plot or str(out.with_suffix(".png"))
    plot_validation(result, logs, png, title=f"mamr-host identify -> {out.name}")
    if args.json:
        print(json.dumps({"values": result.values, "sigma": result.sigma,
                          "fixed": result.fixed, "undetermined": undetermined,
                          "rms_mm": [v * 1000 for v in result.rms_xy],
                          "rms_deg": [math.degrees(v) for v in result.rms_theta],
                          "reduced_chi2": result.reduced_chi2, "evaluations": result.nfev,
                          "wall_s": result.wall, "warnings": warns, "output": str(out),
                          "figure": png}))
        return 0
    print(f"fitted {len(result.names)} parameter(s) in {result.wall:.1f} s "
          f"({result.nfev} model evaluations); reduced chi-square {result.reduced_chi2:.2f}")
    print("\n".join(estimate_lines(result, base, latency0)))
    print("fit RMS per log:")
    print("\n".join(quality_lines(result, logs)))
    for w in warns:
        print(f"warning: {w}")
    print(f"determined: {', '.join(n for n in result.names if n not in undetermined) or 'none'}")
    print(f"not determined: {', '.join(undetermined) or 'none'}")
    print(f"preset: {out}   figure: {png}")
    return 0


def _check(args, logs, opts, progress) -> int:
    from ..identify.fit import check
    from ..identify.report import plot_validation, quality_lines

    fitted, _, fitted_lat = _base(args.check)
    base, _, base_lat = _base(args.base)
    lat0 = _latency0(args, fitted_lat, logs)
    progress(f"check: {args.check} on {len(logs)} log(s)")
    res = check(logs, fitted, lat0, opts=opts, progress=progress)
    ref = check(logs, base, _latency0(args, base_lat, logs), opts=opts, progress=progress)
    if args.plot:
        plot_validation(res, logs, args.plot, title=f"mamr-host identify --check {args.check}")
    if args.json:
        print(json.dumps({"preset": args.check, "rms_mm": [v * 1000 for v in res.rms_xy],
                          "rms_deg": [math.degrees(v) for v in res.rms_theta],
                          "base": args.base, "base_rms_mm": [v * 1000 for v in ref.rms_xy],
                          "base_rms_deg": [math.degrees(v) for v in ref.rms_theta]}))
        return 0
    print(f"{args.check} re-simulating {len(logs)} log(s) in {opts.segment:g} s segments:")
    print("\n".join(quality_lines(res, logs)))
    print(f"base preset {args.base} on the same logs:")
    print("\n".join(quality_lines(ref, logs)))
    return 0
