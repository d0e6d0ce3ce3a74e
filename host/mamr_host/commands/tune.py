"""``mamr-host tune``: CMA-ES over the controller's design, scored over an uncertainty set.

Why under mamr-host and not mamr-codegen: a candidate is scored by closed loops (the SIL
firmware core, the dynamics model, the batch engine, the executors), which live in mamr_host;
mamr_codegen must not depend on mamr_host. What the tuner writes is a plain spec that
``mamr-codegen build`` compiles and ``mamr-codegen report`` certifies like any other.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from ..errors import UserError
from .robustness import add_params, add_preset_option, firmware_params, load, set_name

EPILOG = """\
examples:
  mamr-host tune lab.toml -o tuned.toml                         all knobs, CMA-ES seed 0
  mamr-host tune lab.toml -o tuned.toml --samples 64 --generations 12 --popsize 10
  mamr-host tune my_robot.toml --spec paper.toml -o mine.toml --knobs brake.threshold,est_beta_q16
  mamr-host tune lab.toml -o tuned.toml                         (again: resumes from tuned.ckpt)
  mamr-host tune lab.toml -o tuned.toml --executor dask://scheduler:8786

Every candidate must also park every start of the region-of-attraction sweep (mamr-host
sweep's default grid, 169 starts to 7,0,0) on --roa-preset (default prototype); one lost start
scores worse than any candidate that keeps them all. --no-roa drops the constraint.

Writes TUNED.toml (the spec: membership functions, Algorithm 1 and, in [params], the tuned
firmware parameters as compiled defaults), TUNED.report.md + TUNED.png (before/after on
held-out samples, the sweep, the paper's scenarios, the table's certification) and
TUNED.json. Then:
  mamr-codegen build TUNED.toml -o my_table.h && mamr-codegen report TUNED.toml
  mamr-host robustness lab.toml --spec TUNED.toml
Knobs: see docs/robustness.md ("Tuning").
"""


def knob_list():
    """A comma list of knob names (docs/robustness.md, "Tuning")."""
    from .. import validate as V

    def parse(text: str) -> str:
        from ..tuning.space import select

        if not text.strip():
            raise UserError("--knobs: expected a comma list of knob names, found ''")
        select(text)
        return text

    return V.parsed(parse, bad=["", "e_z.slope", "brake.threshold,nope"], kind="knob list",
                    keep_text=True, example="brake.threshold")


def register(sub) -> None:
    from .. import validate as V
    from ..tuning.space import DEFAULT_KNOBS

    p = sub.add_parser("tune", help="tune the controller for an uncertainty set (CMA-ES)",
                       description="Search membership functions, the Algorithm 1 threshold and "
                       "hysteresis and firmware parameters to maximise the park rate over an "
                       "uncertainty set (then time to park and brake switches), with CMA-ES, "
                       "common random numbers and a checkpoint per generation.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("set", metavar="SET.toml", type=set_name(),
                   help="uncertainty set file or shipped set name")
    add_preset_option(p)
    p.add_argument("-o", "--output", type=V.output_file(suffixes=(".toml",), as_path=True),
                   required=True, metavar="TUNED.toml",
                   help="tuned spec to write, firmware parameters in its [params] (its "
                   "siblings: .report.md, .png, .json)")
    p.add_argument("--spec", type=V.input_file(suffixes=(".toml",), as_path=True), default=None,
                   metavar="START.toml", help="start design (default: the committed spec)")
    p.add_argument("--samples", type=V.integer(1, 100_000), default=48, metavar="N",
                   help="common samples per candidate (default 48)")
    p.add_argument("--validation-samples", type=V.integer(1, 1_000_000), default=None,
                   metavar="N", help="held-out samples for the before/after (default: 2 x "
                   "--samples)")
    p.add_argument("--seed", type=V.integer(0, 2**31 - 1), default=0, metavar="S",
                   help="seed of the samples and of CMA-ES (default 0)")
    p.add_argument("--generations", type=V.integer(1, 10_000), default=8, metavar="G",
                   help="default 8")
    p.add_argument("--popsize", type=V.integer(2, 1000), default=8, metavar="P",
                   help="default 8")
    p.add_argument("--sigma", type=V.number(0, 1, lo_open=True), default=0.15, metavar="S",
                   help="initial step, fraction of each knob's range (default 0.15)")
    p.add_argument("--knobs", type=knob_list(), default=None, metavar="A,B,...",
                   help=f"knobs to search (default all: {', '.join(DEFAULT_KNOBS)})")
    p.add_argument("--checkpoint", type=V.output_file(as_path=True), default=None,
                   metavar="FILE", help="optimiser state, saved each generation and resumed "
                   "(default TUNED.ckpt)")
    add_params(p)
    p.add_argument("--cert-points", type=V.integer(1000, 10_000_000), default=1_000_000,
                   metavar="N", help="random inputs of the certification (default 1000000)")
    p.add_argument("--cert-grid", type=V.integer(3, 301), default=101, metavar="N",
                   help="dense grid points per axis of the certification (default 101)")
    p.add_argument("--roa-preset", type=V.preset_name(), default="prototype",
                   metavar="NAME|FILE.toml", help="preset of the region-of-attraction sweep "
                   "every candidate must park entirely (default prototype)")
    p.add_argument("--no-roa", action="store_true",
                   help="no sweep constraint: the set's park rate alone ranks candidates")
    p.add_argument("--skip-paper", action="store_true",
                   help="do not run the paper's scenarios (quick trials: the verdict then "
                   "cannot recommend a default)")
    p.set_defaults(func=run_command, sampler="lhs")


def _say_to(progress):
    """The tuner's lines: run counts redrawn in place on a terminal only, the rest printed."""
    def say(line: str) -> None:
        if line.startswith("  runs"):
            progress.note(line)
        else:
            progress.end()
            print(line, file=sys.stderr, flush=True)
    return say


def run_command(args) -> int:
    from mamr_codegen.spec import DEFAULT_SPEC, load_spec

    from ..executor import make_executor
    from ..progress import Progress
    from dataclasses import replace

    from ..robustness import evaluate
    from ..wire import default_params
    from ..tuning import report, space
    from ..tuning.roa import RoaConstraint
    from ..tuning.tuner import CANDIDATE_NOTE, Tuner, best_of, score, spec_text

    uset = load(args)
    start_path = args.spec or DEFAULT_SPEC
    start = load_spec(start_path)
    knobs = space.select(args.knobs)
    # Only the user's overrides and the searched parameters go to the firmware: sending every
    # default would pin brake_on_raw/brake_off_raw to the start table's and hide the tuned
    # Algorithm 1 band, which a candidate's header compiles in as the new default.
    user = firmware_params(args)
    defaults = {**default_params(start_path), **user}
    fw_start = {**user, **{k.name: defaults[k.name] for k in knobs if k.kind == "param"}}
    out = args.output
    roa = None if args.no_roa else RoaConstraint(preset=args.roa_preset)
    executor = make_executor(args.executor)
    _say = _say_to(Progress())
    try:
        tuner = Tuner(uset, start, fw_start, knobs, executor, samples=args.samples,
                      seed=args.seed, popsize=args.popsize, generations=args.generations,
                      sigma0=args.sigma, checkpoint=args.checkpoint or out.with_suffix(".ckpt"),
                      progress=_say, roa=roa)
        state = tuner.run()
        best = best_of(state)
        spec, params, text = tuner.design(best.values)
        start_text = spec_text(start, CANDIDATE_NOTE)  # the text generation 0 ran: one build
        _say("held-out samples, paper scenarios and certification ...")
        n_val = args.validation_samples or 2 * args.samples
        val_seed = args.seed + 1000
        ev = {k: evaluate(uset, n_val, seed=val_seed, params=p, spec_text=t, executor=executor)
              for k, p, t in (("before", fw_start, start_text), ("after", params, text))}
        paper = {k: ({} if args.skip_paper else report.paper_scenarios(p, t, executor))
                 for k, p, t in (("before", fw_start, start_text), ("after", params, text))}
    finally:
        executor.close()
    cert = report.certify(spec, args.cert_points, args.cert_grid)
    b, a = ev["before"].summary, ev["after"].summary
    lost = [n for n, ok in paper["before"].items() if ok and not paper["after"][n]]
    # Better as the search ranks: more held-out samples parked, or as many and a lower score
    # (mean time to park, then brake switches).
    held = {k: score(ev[k].results, uset.duration)[0] for k in ev}
    better = a["parked"] > b["parked"] or (a["parked"] == b["parked"]
                                           and held["after"] < held["before"])
    # The sweep is noise-free and the same for every candidate: the search's own runs of it
    # are the before/after.
    sweep_lost = 0 if roa is None else best.roa_lost
    verdict = ("better on held-out samples, every sweep start parked, no paper scenario lost, "
               "table certified: a candidate for the default"
               if better and not lost and not sweep_lost and cert["certified"]
               and not args.skip_paper else
               "not a default: " + "; ".join(
                   ([] if better else ["not better on the held-out samples"])
                   + ([f"loses {sweep_lost} sweep start(s)"] if sweep_lost else [])
                   + ([f"loses {', '.join(lost)}"] if lost else [])
                   + (["paper scenarios not run"] if args.skip_paper else [])
                   + ([] if cert["certified"] else ["table not certified"])))
    info = {"set": uset.name, "seed": args.seed, "generations": state.generation,
            "popsize": args.popsize, "samples": args.samples, "evaluations": len(state.history),
            "validation_seed": val_seed, "before": b, "after": a,
            "held_out_score": held,
            "tuning_before": state.history[0].park_rate, "tuning_after": best.park_rate,
            "paper_before": paper["before"], "paper_after": paper["after"],
            "certification": cert, "verdict": verdict,
            "roa": None if roa is None else {
                "what": roa.describe(), "starts": len(roa.starts()),
                "before_lost": state.history[0].roa_lost, "after_lost": best.roa_lost},
            "command": "mamr-host tune " + " ".join(shlex.quote(x) for x in sys.argv[2:]),
            "knobs": [(k.name, space.current(start, fw_start, k), v, k.unit)
                      for k, v in zip(knobs, best.values)]}
    def shown(path) -> str:  # relative to the working folder when inside it (no home paths)
        path = Path(path).resolve()
        return str(path.relative_to(Path.cwd())) if path.is_relative_to(Path.cwd()) else str(path)

    note = (f"tuned by mamr-host tune over {uset.name} ({shown(uset.source)}) from "
            f"{shown(start_path)}\n{verdict}")
    tuned_params = {k.name: int(v) for k, v in zip(knobs, best.values) if k.kind == "param"}
    # The tuned firmware parameters become the spec's compiled defaults ([params]); the
    # user's --param overrides were a condition of the run, not part of the design.
    spec_params = {**dict(start.params), **tuned_params}
    # Its own name: the firmware reports it (INFO) beside the hash.
    spec = replace(spec, name=out.stem, params=tuple((p, spec_params[p]) for p in
                                                     default_params() if p in spec_params))
    out.write_text(spec_text(spec, note.replace("\n", "; ")), encoding="utf-8")
    fig = report.plot(info, state.history, out.with_suffix(".png"))
    out.with_suffix(".report.md").write_text(report.markdown(info, fig.name))
    out.with_suffix(".json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    print(f"park rate on {n_val} held-out samples: {b['park_rate']:.1%} -> {a['park_rate']:.1%}; "
          f"paper scenarios {sum(paper['before'].values())} -> {sum(paper['after'].values())}"
          f"/{len(paper['after'])}; certified: {cert['certified']}")
    print(f"verdict: {verdict}")
    print(f"  written: {out}, {out.with_suffix('.report.md')}, {fig}")
    return 0
