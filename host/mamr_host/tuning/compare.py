"""Two designs side by side on what a default must not lose: held-out samples of sets, the
region-of-attraction sweep and the paper's scenarios (docs/tuning/*.evaluation.md).

    python3 -m mamr_host.tuning.compare HAND.toml TUNED.toml -o docs/tuning/lab_tuned.evaluation

runs both specs (each with its own [params], nothing else passed) on ``--samples`` samples of
lab.toml and lab_any_goal.toml at ``--seed`` (one the tuner never drew: it draws 0 and 1000),
on the prototype sweep and on the paper's twelve scenarios, and writes OUT.md, OUT.png and
OUT.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SETS = ("lab", "lab_any_goal")


def _stats(results: list[dict]) -> dict:
    import numpy as np

    from ..robustness.stats import wilson

    parked = sum(bool(r["converged"]) for r in results)
    tp = [r["t_park"] for r in results if r["converged"] and r["t_park"] is not None]
    sw = [r["brake_switches"] for r in results]
    return {"parked": parked, "runs": len(results), "ci95": list(wilson(parked, len(results))),
            "t_park_p50": float(np.median(tp)) if tp else None,
            "switches_p50": float(np.median(sw)) if sw else None}


def evaluate_design(spec_path: Path, samples: int, seed: int, executor) -> dict:
    """Every figure of one design (its spec text carries its parameters)."""
    from ..batch import Experiment
    from ..robustness import evaluate, load_set, runner
    from ..scenarios import SCENARIOS
    from .roa import RoaConstraint

    text = spec_path.read_text(encoding="utf-8")
    out = {}
    for name in SETS:
        ev = evaluate(load_set(name), samples, seed=seed, spec_text=text, executor=executor)
        out[name] = {**_stats(ev.results), "classes": {k: v for k, v in
                                                      ev.summary["classes"].items() if v and k != "parked"}}
    sweep = runner.run_experiments(RoaConstraint().experiments(), executor, spec_text=text)
    out["prototype sweep"] = _stats(sweep)
    paper = runner.run_experiments([Experiment(scenario=sc) for sc in SCENARIOS.values()],
                                   executor, spec_text=text)
    out["paper"] = {**_stats(paper), "scenarios": {
        n: {"parked": bool(r["converged"]), "t_park": r["t_park"],
            "brake_switches": r["brake_switches"]} for n, r in zip(SCENARIOS, paper)}}
    return out


def markdown(labels: tuple[str, str], res: tuple[dict, dict], samples: int, seed: int) -> str:
    a, b = res
    lines = [f"# {labels[0]} against {labels[1]}", "",
             f"Written by `python3 -m mamr_host.tuning.compare` ({samples} samples of each set "
             f"at sampling seed {seed}, which the tuner never drew; the prototype sweep; the "
             f"paper's scenarios). Each design runs from its spec alone, [params] included.", "",
             f"| | {labels[0]} | {labels[1]} |", "|---|---|---|"]

    def rate(s):
        lo, hi = s["ci95"]
        return f"{s['parked']}/{s['runs']} ({100 * s['parked'] / s['runs']:.1f} %, CI " \
               f"{100 * lo:.1f}-{100 * hi:.1f} %)"

    def num(v, unit=""):
        return "n/a" if v is None else f"{v:.1f}{unit}"

    for key in (*SETS, "prototype sweep", "paper"):
        lines.append(f"| {key}: parked | {rate(a[key])} | {rate(b[key])} |")
        lines.append(f"| {key}: median time to park | {num(a[key]['t_park_p50'], ' s')} | "
                     f"{num(b[key]['t_park_p50'], ' s')} |")
        lines.append(f"| {key}: median brake switches | {num(a[key]['switches_p50'])} | "
                     f"{num(b[key]['switches_p50'])} |")
    for name in SETS:
        lines.append(f"| {name}: failures | {a[name]['classes'] or 'none'} | "
                     f"{b[name]['classes'] or 'none'} |")
    lost = [n for n, s in a["paper"]["scenarios"].items()
            if s["parked"] and not b["paper"]["scenarios"][n]["parked"]]
    lines += ["", f"Paper scenarios {labels[1]} loses: {', '.join(lost) or 'none'}.", "",
              "| paper scenario | " + " | ".join(f"{x}: t_park / switches" for x in labels)
              + " |", "|---|---|---|"]
    for n, s in a["paper"]["scenarios"].items():
        t = b["paper"]["scenarios"][n]
        lines.append(f"| {n} | {num(s['t_park'], ' s')} / {s['brake_switches']} | "
                     f"{num(t['t_park'], ' s')} / {t['brake_switches']} |")
    return "\n".join(lines) + "\n"


def figure(labels: tuple[str, str], res: tuple[dict, dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    keys = (*SETS, "prototype sweep", "paper")
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    x = np.arange(len(keys))
    for i, (label, r) in enumerate(zip(labels, res)):
        rates = np.array([r[k]["parked"] / r[k]["runs"] for k in keys])
        ci = np.array([r[k]["ci95"] for k in keys])
        axes[0].bar(x + 0.4 * i - 0.2, rates, 0.4, yerr=[rates - ci[:, 0], ci[:, 1] - rates],
                    capsize=3, label=label)
        axes[1].bar(x + 0.4 * i - 0.2, [r[k]["t_park_p50"] or 0 for k in keys], 0.4,
                    label=label)
        axes[2].bar(x + 0.4 * i - 0.2, [r[k]["switches_p50"] or 0 for k in keys], 0.4,
                    label=label)
    for ax, ylabel in zip(axes, ("park rate (95 % Wilson CI)", "median time to park, s",
                                 "median brake switches per run")):
        ax.set_xticks(x, [k.replace("_", "\n").replace(" ", "\n") for k in keys], fontsize=8)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
    axes[0].set_ylim(0.9, 1.0)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    from .. import validate as V
    from ..commands.robustness import executor_url
    from ..executor import make_executor

    p = argparse.ArgumentParser(prog="python3 -m mamr_host.tuning.compare",
                                description=__doc__.split("\n\n")[0])
    spec = V.input_file(suffixes=(".toml",), as_path=True)
    p.add_argument("first", type=spec, metavar="FIRST.toml", help="spec (e.g. the hand design)")
    p.add_argument("second", type=spec, metavar="SECOND.toml", help="spec (e.g. a tuned one)")
    p.add_argument("-o", "--output", type=V.output_file(as_path=True), required=True,
                   metavar="OUT", help="writes OUT.md, OUT.png, OUT.json")
    p.add_argument("--samples", type=V.integer(1, 1_000_000), default=1000, metavar="N",
                   help="samples of each set (default 1000)")
    p.add_argument("--seed", type=V.integer(0, 2**31 - 1), default=7, metavar="S",
                   help="sampling seed (default 7; the tuner draws 0 and 1000)")
    p.add_argument("--executor", type=executor_url(), default="local", metavar="URL",
                   help="local (all cores), local:N, or dask://HOST:PORT")
    args = p.parse_args(argv)
    labels = (args.first.stem, args.second.stem)
    executor = make_executor(args.executor)
    try:
        res = tuple(evaluate_design(s, args.samples, args.seed, executor)
                    for s in (args.first, args.second))
    finally:
        executor.close()
    # OUT + suffix, not with_suffix: OUT is "lab_tuned.evaluation", a stem with a dot.
    out = {ext: args.output.with_name(args.output.name + ext) for ext in (".md", ".png", ".json")}
    out[".json"].write_text(json.dumps(dict(zip(labels, res)), indent=2) + "\n")
    out[".md"].write_text(markdown(labels, res, args.samples, args.seed) +
                          f"\n![{labels[0]} against {labels[1]}]({out['.png'].name})\n")
    figure(labels, res, out[".png"])
    print(f"wrote {out['.md']}, {out['.png']}, {out['.json']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
