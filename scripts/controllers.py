#!/usr/bin/env python3
"""Regenerate docs/controllers.md: the fuzzy and the sliding-mode law side by side.

    python3 scripts/controllers.py             # everything (a few minutes on two cores)
    python3 scripts/controllers.py --jobs 1    # in this process only
    python3 scripts/controllers.py --samples 500   # samples of the robustness set per law and seed

Every number on the page comes from a run this script makes: the paper's scenarios and a
handful of envelope geometries (goal not at the origin, several parking angles, starts ahead,
behind, beside and facing away) on the SIL core built with each law (the batch engine, one core
library per law), the same cases under capture noise over seeds, and both UNO images
([env:uno], [env:uno_smc]): flash and static RAM from the offline build, the control step's
compute time from TELEMETRY.compute_us on the AVR in simavr (PIL, the first seconds of the full
parking run), and the robustness map of each law over the shipped uncertainty set lab.toml
(the same samples for both laws: same seeds, same design), on two seeds.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "controllers.md"
LAWS = ("fuzzy", "smc")
ENVS = {"fuzzy": "uno", "smc": "uno_smc"}
GOAL = (1.0, -0.5)  # world position of every envelope goal (m)
#: Envelope starts in the goal frame (name, X, Y, Theta deg, beta deg), goal at the origin
#: facing +X: X < 0 means the goal lies ahead of the robot.
ENVELOPE = (
    ("ahead 3 m", -3.0, 0.6, 0.0, 0.0),
    ("ahead 3 m, beta 90", -3.0, 0.6, 0.0, 90.0),
    ("behind 2 m", 2.0, 0.4, 0.0, 45.0),
    ("beside 1 m", 0.0, 1.0, 0.0, -90.0),
    ("short 0.8 m", -0.8, 0.5, 0.0, 135.0),
    ("facing away", -3.0, 0.5, 180.0, 0.0),
)
DURATION = 150.0  # s for the envelope cases
NOISE = dict(mocap_noise_deg=0.3, mocap_noise_m=0.001, mocap_latency=0.030)
SEEDS = (1, 2, 3, 4)
PIL_SECONDS = 8.0
ROBUST_SET = "lab"
ROBUST_SEEDS = (0, 1)  # the SMC gains were chosen on seed 5 (docs/controller.md): not these
FIGURES = ROOT / "docs" / "figures"


def envelope_scenario(name, X, Y, th, beta):
    from mamr_host.scenarios import Goal, Scenario

    b = math.radians(beta)
    x = GOAL[0] + X * math.cos(b) - Y * math.sin(b)
    y = GOAL[1] + X * math.sin(b) + Y * math.cos(b)
    return Scenario(f"env {name}", "envelope case", (x, y, th + beta),
                    Goal(GOAL[0], GOAL[1], beta), duration=DURATION)


def cases():
    """(label, scenario) of every noise-free case: the paper's, then the envelope's."""
    from mamr_host.scenarios import SCENARIOS

    return ([(name, sc) for name, sc in SCENARIOS.items()]
            + [(f"envelope: {e[0]}", envelope_scenario(*e)) for e in ENVELOPE])


def batch(law: str, experiments, jobs: int) -> list[dict]:
    from mamr_host.batch import run_batch
    from mamr_host.sil.core import library_path

    return run_batch(experiments, jobs=jobs, substep=None, library=str(library_path(law)))


def robustness(law: str, samples: int, jobs: int, seed: int, figure: bool) -> dict:
    """The robustness map of ``law`` over ROBUST_SET (mamr-host robustness --law LAW), with
    ``figure`` its map written beside the page."""
    from mamr_host.executor import make_executor
    from mamr_host.robustness import evaluate, load_set, report

    uset = load_set(ROBUST_SET)
    executor = make_executor(f"local:{jobs}")
    try:
        ev = evaluate(uset, samples, seed=seed, executor=executor, law=law)
    finally:
        executor.close()
    written = None
    if figure:
        fig = FIGURES / f"controllers_robustness_{law}.png"
        units = {n: uset.unit(n) for n in uset.names}
        written = report.plot_map(ev.summary, ev.rows, fig, units)
    return {**ev.summary, "figure": written.name if written else None,
            "duration": uset.duration}


def measure(jobs: int, samples: int) -> dict:
    from dataclasses import replace

    from mamr_host.batch import Experiment

    out: dict = {"cases": [label for label, _ in cases()], "samples": samples}
    for law in LAWS:
        print(f"{law}: noise-free cases", file=sys.stderr)
        out[law, "exact"] = batch(law, [Experiment(sc) for _, sc in cases()], jobs)
        noisy = [Experiment(replace(sc, **NOISE), seed=s) for _, sc in cases() for s in SEEDS]
        print(f"{law}: {len(noisy)} noisy runs", file=sys.stderr)
        res = batch(law, noisy, jobs)
        out[law, "noisy"] = [res[i * len(SEEDS):(i + 1) * len(SEEDS)]
                             for i in range(len(out["cases"]))]
        out[law, "uno"] = uno_figures(law)
        for i, seed in enumerate(ROBUST_SEEDS):
            print(f"{law}: robustness over {ROBUST_SET}.toml, {samples} samples, seed {seed}",
                  file=sys.stderr)
            out[law, "robust", seed] = robustness(law, samples, jobs, seed, figure=i == 0)
    return out


def uno_figures(law: str) -> dict:
    from mamr_host.firmware_build import build_firmware

    build = build_firmware(ENVS[law])
    us = np.array(pil_compute_us(law, build.elf))
    return {"flash": build.flash_bytes, "ram": build.ram_bytes, "lut": build.lut_flash_bytes,
            "steps": len(us), "us_mean": float(us.mean()), "us_max": int(us.max())}


def pil_compute_us(law: str, elf) -> list[int]:
    """TELEMETRY.compute_us of every step of the first PIL_SECONDS of the full parking run
    (the closed loop of closed_loop.run, kept here to read the engine's raw frames)."""
    from mamr_host.scenarios import get_scenario
    from mamr_host.sil import closed_loop
    from mamr_host.sil.engine import make_engine

    eng = make_engine("pil", law=law, elf=elf)
    closed_loop.run(get_scenario("full_parking"), eng, duration=PIL_SECONDS)
    return [f["compute_us"] for f in eng.telemetry_frames]


def _fmt_t(v):
    return "-" if v is None else f"{v:.1f}"


def _deg(bam: int) -> str:
    return f"{bam * 360 / 65536:.1f}".rstrip("0").rstrip(".")


def render(m: dict) -> str:
    from mamr_codegen import protocol as definition

    g = {p.name: p.default for p in definition.PARAMS}
    sw_exact = {law: float(np.median([r["brake_switches"] for r in m[law, "exact"]]))
                for law in LAWS}
    first = {law: m[law, "robust", ROBUST_SEEDS[0]] for law in LAWS}
    rs = {law: first[law]["brake_switches"]["p50"] for law in LAWS}
    rt = {law: first[law]["t_park"]["p50"] for law in LAWS}
    lines = [
        "# Two control laws on one robot: fuzzy and sliding mode",
        "",
        "<!-- generated by scripts/controllers.py; do not edit by hand -->",
        "",
        "The paper's fuzzy law (`mamr_law_fuzzy.c`) and the sliding-mode law (`mamr_law_smc.c`,",
        "derived in `docs/controller.md`) on the same sequence, safety rules, dynamics model and",
        "firmware, each the SIL core built with its `-DMAMR_LAW` (the batch engine). Same default",
        "parameters; the SMC gains are its `smc_*` defaults, not tuned per case.",
        "",
        "## Noise-free: time to PARKED and brake switches",
        "",
        "| case | fuzzy: parked at (s) | fuzzy: switches | smc: parked at (s) | smc: switches |",
        "|---|---:|---:|---:|---:|",
    ]
    for i, label in enumerate(m["cases"]):
        f, s = m["fuzzy", "exact"][i], m["smc", "exact"][i]
        cell = [(_fmt_t(r["t_park"]) if r["converged"] else f"no ({r['final_mode']})",
                 str(r["brake_switches"])) for r in (f, s)]
        lines.append(f"| {label} | {cell[0][0]} | {cell[0][1]} | {cell[1][0]} | {cell[1][1]} |")
    lines += [
        "",
        f"## Under capture noise ({NOISE['mocap_noise_deg']} deg / "
        f"{NOISE['mocap_noise_m'] * 1000:g} mm, {NOISE['mocap_latency'] * 1000:g} ms latency, "
        f"seeds {', '.join(map(str, SEEDS))})",
        "",
        "Park rate over the seeds, median time to PARKED of the runs that parked, median brake "
        "switches.",
        "",
        "| case | fuzzy: parked | fuzzy: t (s) | fuzzy: switches | smc: parked | smc: t (s) "
        "| smc: switches |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    totals = {law: [0, 0] for law in LAWS}
    for i, label in enumerate(m["cases"]):
        cells = []
        for law in LAWS:
            runs = m[law, "noisy"][i]
            ok = [r for r in runs if r["converged"]]
            totals[law][0] += len(ok)
            totals[law][1] += len(runs)
            t = _fmt_t(float(np.median([r["t_park"] for r in ok]))) if ok else "-"
            sw = int(np.median([r["brake_switches"] for r in runs]))
            cells += [f"{len(ok)}/{len(runs)}", t, str(sw)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| **all** | " + " | ".join(
        f"**{totals[law][0]}/{totals[law][1]}** | | " for law in LAWS).rstrip(" |") + " |")
    lines += [
        "",
        "## On the UNO",
        "",
        f"Offline AVR build of each environment; compute time of the control step is "
        f"TELEMETRY.compute_us on the image in simavr over the first {PIL_SECONDS:g} s of the "
        "full parking run (16 cycles per us).",
        "",
        "| law (env) | flash (B) | fuzzy table + lookup (B) | static RAM (B) | step compute mean "
        "(us) | max (us) | max (cycles) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for law in LAWS:
        u = m[law, "uno"]
        lines.append(f"| {law} ({ENVS[law]}) | {u['flash']:,} | {u['lut']:,} | {u['ram']:,} | "
                     f"{u['us_mean']:.0f} | {u['us_max']} | {u['us_max'] * 16:,} |")
    lines += robustness_section(m)
    lines += [
        "",
        "## Reading it",
        "",
        "- Both laws run the same sequence (ALIGN gate, honest PARKED, re-alignment, watchdog)",
        "  and the same drive speed loop on the force their law returns, so a difference is the",
        f"  law's. The SMC law turns onto a {_deg(g['smc_theta_max_bam'])} deg approach line at "
        "once and then",
        "  follows `e_theta = -k e_y`; the fuzzy table's approach angle is set by its membership",
        "  functions (and the steeper approach far from the line, `steer_*`).",
        f"- The SMC's defaults: lead `smc_tau_ms` {g['smc_tau_ms']} ms, boundary layer "
        f"{_deg(g['smc_band_on_bam'])} deg on /",
        f"  {_deg(g['smc_band_off_bam'])} deg off, chosen on seed 5 of `lab.toml` "
        "(docs/controller.md, \"Why these",
        "  numbers\"), not on the robustness seeds here; the noisy runs above were watched",
        "  during that scan (every candidate with a lead of 300 ms or more parked all of them). A brake",
        "  changes the turn rate, not the heading, so the lead is what makes the surface reachable;",
        "  the first defaults (a 100 ms lead, a 2.5 / 1 deg layer) limit-cycled about the surface",
        "  in APPROACH_X and lost the wide runs, beta22 and most of the lab's low-roller-resistance",
        "  robots.",
        f"- Brake switches, median over the noise-free cases: fuzzy {sw_exact['fuzzy']:.0f}, "
        f"smc {sw_exact['smc']:.0f}; over",
        f"  the robustness samples (seed {ROBUST_SEEDS[0]}): fuzzy {rs['fuzzy']:.0f}, smc "
        f"{rs['smc']:.0f}. Time to PARKED, same samples: fuzzy {rt['fuzzy']:.1f} s, smc "
        f"{rt['smc']:.1f} s.",
        "- The SMC image carries no table: the flash difference is the fuzzy table and its",
        "  lookup; its step costs more cycles (three divisions by 1000 and the x cap).",
        "",
        "Regenerate: `python3 scripts/controllers.py`.",
        "",
    ]
    return "\n".join(lines)


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def robustness_section(m: dict) -> list[str]:
    """Park rate, failure classes and the two most influential parameters of each law and seed;
    the maps of the first seed."""
    r0 = m[LAWS[0], "robust", ROBUST_SEEDS[0]]
    seeds = " and ".join(str(s) for s in ROBUST_SEEDS)
    lines = ["", "## Robustness over the lab's uncertainty set", "",
             f"`mamr-host robustness {ROBUST_SET} --law LAW --samples {m['samples']} --seed "
             f"SEED`, seeds {seeds}: the same {m['samples']} samples (Latin hypercube) of "
             f"`{ROBUST_SET}.toml` per seed (robot parameters, mocap noise and latency, starts "
             f"and goals; {r0['duration']:g} s per run) for both laws, default parameters. "
             "Neither seed was used to choose the SMC's gains (docs/controller.md).", "",
             "| law | seed | parked | park rate (95 % CI) | t park median (s) | brake switches "
             "median | failure classes | most influential (Spearman rho with failure) |",
             "|---|---:|---:|---:|---:|---:|---|---|"]
    for law in LAWS:
        for seed in ROBUST_SEEDS:
            r = m[law, "robust", seed]
            lo, hi = r["park_rate_ci95"]
            fails = ", ".join(f"{k} {v}" for k, v in sorted(r["classes"].items())
                              if k != "parked" and v) or "none"
            infl = ", ".join(f"{d['name']} {d['rho']:+.2f}" for d in r["influence"][:2]
                             if d["rho"] is not None) or "-"
            tp = r["t_park"]["p50"] if r["t_park"] else None
            bs = r["brake_switches"]["p50"] if r["brake_switches"] else None
            lines.append(f"| {law} | {seed} | {r['parked']}/{r['samples']} | "
                         f"{_pct(r['park_rate'])} ({_pct(lo)} - {_pct(hi)}) | {_fmt_t(tp)} | "
                         f"{'-' if bs is None else f'{bs:.0f}'} | {fails} | {infl} |")
    lines += [""]
    for law in LAWS:
        fails: dict[str, int] = {}
        for seed in ROBUST_SEEDS:
            for k, v in m[law, "robust", seed]["classes"].items():
                if k != "parked" and v:
                    fails[k] = fails.get(k, 0) + v
        if fails:
            worst = max(fails, key=fails.get)
            n = sum(fails.values())
            lines.append(f"- {law}: {n} failure{'s' if n > 1 else ''} over both seeds, most of "
                         f"them `{worst}` ({fails[worst]}); classes as in docs/robustness.md.")
        else:
            lines.append(f"- {law}: no failure on either seed.")
    lines += ["", f"Park rate over the two parameters that go most with failure (seed "
              f"{ROBUST_SEEDS[0]}; each law its own two; failed samples marked):"]
    for law in LAWS:
        fig = m[law, "robust", ROBUST_SEEDS[0]]["figure"]
        if fig:
            lines += ["", f"![{law}: robustness map](figures/{fig})"]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--samples", type=int, default=500,
                    help=f"samples of {ROBUST_SET}.toml per law and seed (default 500)")
    args = ap.parse_args()
    DOC.write_text(render(measure(args.jobs, args.samples)))
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
