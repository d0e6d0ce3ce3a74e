"""The evidence for (or against) a tuned design: before/after on samples it was not tuned on,
the paper's scenarios, and the table's certification."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..robustness.stats import wilson


def paper_scenarios(params: dict[str, int], spec_text: str | None, executor) -> dict[str, bool]:
    """Which of the paper's scenarios park with a design (its params over each scenario's)."""
    from ..batch import Experiment
    from ..robustness import runner
    from ..scenarios import SCENARIOS

    exps = [Experiment(scenario=replace(sc, params={**sc.params, **params}))
            for sc in SCENARIOS.values()]
    results = runner.run_experiments(exps, executor, spec_text=spec_text)
    return {name: bool(r["converged"]) for name, r in zip(SCENARIOS, results)}


def certify(spec, random_points: int, grid: int) -> dict:
    """``mamr-codegen report``'s figures at the spec's grid size, and whether they pass."""
    from mamr_codegen import report

    (size,) = report.measure(spec, [tuple(spec.lut.points)], random_points, grid)
    worst = min(size.random.agreement_percent, size.grid.agreement_percent)
    dist = max(size.random.max_disagreement_distance, size.grid.max_disagreement_distance)
    return {"agreement_percent": round(worst, 4), "max_disagreement_distance": round(dist, 4),
            "flash_bytes": size.flash_bytes, "random_points": random_points, "grid": grid,
            "certified": bool(worst >= 99.9 and dist <= 0.02)}


def markdown(info: dict, figure: str | None) -> str:
    b, a = info["before"], info["after"]

    def rate(s):
        lo, hi = s["park_rate_ci95"]
        return f"{s['parked']}/{s['samples']} ({100 * s['park_rate']:.1f} %, CI {100 * lo:.1f}-" \
               f"{100 * hi:.1f} %)"

    def med(s):
        return "n/a" if not s["t_park"] else f"{s['t_park']['p50']:.1f} s"

    lines = [f"# Tuning over `{info['set']}`", "", f"Command: `{info['command']}`", "",
             f"CMA-ES (package `cma`), seed {info['seed']}, {info['generations']} generations of "
             f"{info['popsize']}, {info['samples']} common samples per candidate "
             f"({info['evaluations']} candidates). Judged on {b['samples']} held-out samples "
             f"(sampling seed {info['validation_seed']}), not the ones it was tuned on.", "",
             "| | start design | tuned design |", "|---|---|---|",
             f"| park rate, tuning samples | {info['tuning_before']:.1%} | "
             f"{info['tuning_after']:.1%} |",
             f"| park rate, held-out samples | {rate(b)} | {rate(a)} |",
             f"| median time to park (held-out) | {med(b)} | {med(a)} |",
             *([f"| score on held-out samples (lower is better) | "
                f"{info['held_out_score']['before']:.4f} | {info['held_out_score']['after']:.4f} |"]
               if "held_out_score" in info else []),
             f"| paper scenarios parked | {sum(info['paper_before'].values())}/"
             f"{len(info['paper_before'])} | {sum(info['paper_after'].values())}/"
             f"{len(info['paper_after'])} |"]
    roa = info.get("roa")
    if roa:
        n = roa["starts"]
        lines.append(f"| sweep starts parked (constraint) | {n - roa['before_lost']}/{n} | "
                     f"{n - roa['after_lost']}/{n} |")
    lines.append("")
    lines.append("Constraint: " + (f"every start of the {roa['what']} must park."
                                   if roa else "none (--no-roa)."))
    lost = [n for n, ok in info["paper_before"].items() if ok and not info["paper_after"][n]]
    lines.append(f"Paper scenarios lost: {', '.join(lost) or 'none'}.")
    c = info["certification"]
    lines.append(f"Certification of the tuned table: {c['agreement_percent']} % brake-decision "
                 f"agreement, disagreements within {c['max_disagreement_distance']} of a "
                 f"threshold ({c['random_points']} random points, {c['grid']}^3 grid): "
                 f"{'certified' if c['certified'] else 'NOT certified'}.")
    lines += ["", f"Verdict: {info['verdict']}", "", "Knobs (start -> tuned):", ""]
    lines += [f"- `{k}`: {s:g} -> {t:g} {u}" for k, s, t, u in info["knobs"]]
    if figure:
        lines += ["", f"![tuning]({figure})"]
    return "\n".join(lines) + "\n"


def plot(info: dict, history, path: Path) -> Path:
    """Three panels: every candidate's score by generation (those losing sweep starts marked),
    the park rates with their intervals, and the held-out time to park."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    gens = np.array([c.generation for c in history])
    scores = np.array([c.score for c in history])
    lost = np.array([bool(getattr(c, "roa_lost", None)) for c in history])
    ax1.semilogy(gens[~lost], scores[~lost], "o", color="grey", ms=4, alpha=0.6,
                 label="candidate")
    if lost.any():
        ax1.semilogy(gens[lost], scores[lost], "x", color="C3", ms=5,
                     label="loses sweep starts")
    steps = sorted(set(gens))
    best = np.minimum.accumulate([min(scores[gens == g]) for g in steps])
    ax1.semilogy(steps, best, "-", color="C0", label="best so far")
    ax1.set_xlabel("generation (0 = start design)")
    ax1.set_ylabel("score on the tuning samples (lower is better)")
    ax1.legend(fontsize=8)
    labels = ["tuning\n(start)", "tuning\n(tuned)", "held-out\n(start)", "held-out\n(tuned)"]
    b, a = info["before"], info["after"]
    vals = [info["tuning_before"], info["tuning_after"], b["park_rate"], a["park_rate"]]
    ci = [None, None, wilson(b["parked"], b["samples"]), wilson(a["parked"], a["samples"])]
    err = np.array([[v - c[0], c[1] - v] if c else [0, 0] for v, c in zip(vals, ci)]).T
    ax2.bar(labels, vals, yerr=err, color=["#bbb", "C0", "#bbb", "C0"], capsize=4)
    low = min(v - e for v, e in zip(vals, err[0]))
    ax2.set_ylim(max(0.0, low - 0.05 * (1.0 - low) - 0.01), 1.0)
    ax2.set_ylabel("park rate (95 % Wilson CI on held-out)")
    ax2.set_title(info["set"])
    med = [s["t_park"]["p50"] if s["t_park"] else np.nan for s in (b, a)]
    ax3.bar(["held-out\n(start)", "held-out\n(tuned)"], med, color=["#bbb", "C0"])
    ax3.set_ylabel("median time to park, s")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
