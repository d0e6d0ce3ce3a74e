#!/usr/bin/env python3
"""Regenerate docs/envelope.md: where the parking controller parks, measured by closed-loop runs.

    python3 scripts/envelope.py              # everything (a few minutes on two cores)
    python3 scripts/envelope.py --jobs 1     # in this process only

Every number in the page comes from a run this script makes with ``closed_loop.run``: start
geometries around goals at every parking angle the issue names (ahead, behind, beside, short,
facing away, far lateral), on two dynamics presets, on the SIL (the firmware C) and on the float
design; the full parking run and two envelope cases under capture noise, latency and dropouts
over several seeds; and the integration sub-step the closed loop needs.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np
from mamr_codegen.paths import require_checkout

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "envelope.md"

#: Start geometries in the goal frame: (name, X, Y, Theta, duration s) with the goal at the
#: origin facing +X, i.e. X < 0 is behind the goal (it lies ahead of the robot), Theta relative
#: to beta; each duration leaves the case time to park and stay.
GEOMETRIES = (
    ("ahead 3 m", -3.0, 0.6, 0.0, 60.0),
    ("behind 2 m", 2.0, 0.4, 0.0, 60.0),
    ("beside 1 m", 0.0, 1.0, 0.0, 90.0),
    ("short 0.8 m", -0.8, 0.5, 0.0, 80.0),
    ("facing away", -3.0, 0.5, 180.0, 120.0),
    ("turned 90 deg", -2.0, -0.5, 90.0, 90.0),
    ("far lateral +3 m", -4.0, 3.0, 0.0, 150.0),
    ("far lateral -3 m", -4.0, -3.0, -30.0, 150.0),
)
#: Parking angles; each geometry runs at one of them, and the first geometry at all of them on
#: paper_093_dc. (The controller works in the goal frame and the model is isotropic, so beta is
#: a rotation of the whole problem: the beta sweep checks exactly that, at the cost of six runs
#: per engine, not six times the table.)
BETAS = (0.0, 45.0, 90.0, 135.0, 180.0, -90.0)
PRESETS = ("paper_093_dc", "prototype")
ENGINES = ("sil", "float")
GOAL = (1.0, -0.5)  # world position of every goal (m): not the origin, so the frame change works
#: Capture systems, over seeds (SIL, paper_093_dc).
CAPTURE = (("exact", dict()),
           ("0.3 deg / 1 mm, 30 ms", dict(mocap_noise_deg=0.3, mocap_noise_m=0.001,
                                          mocap_latency=0.030)),
           ("0.3 deg / 1 mm, 30 ms, 5 % dropouts in bursts of 3",
            dict(mocap_noise_deg=0.3, mocap_noise_m=0.001, mocap_latency=0.030,
                 mocap_dropout=0.05, mocap_dropout_burst=3.0)))
SEEDS = (1, 2, 3, 4)
SUBSTEPS_MS = (2.0, 1.0, 0.5, 0.25)


def world_start(beta_deg: float, x: float, y: float, th: float) -> tuple[float, float, float]:
    b = math.radians(beta_deg)
    wx = GOAL[0] + x * math.cos(b) - y * math.sin(b)
    wy = GOAL[1] + x * math.sin(b) + y * math.cos(b)
    wth = math.remainder(beta_deg + th, 360.0)
    return (round(wx, 4), round(wy, 4), round(wth, 3))


def cases() -> list[dict]:
    """Every envelope case (geometry x beta x preset x engine)."""
    out = []
    picks = [(GEOMETRIES[0], b, PRESETS[:1] if b else PRESETS) for b in BETAS]
    picks += [(g, BETAS[i % len(BETAS)], PRESETS) for i, g in enumerate(GEOMETRIES[1:], 1)]
    for (name, x, y, th, duration), beta, presets in picks:
        for preset in presets:
            for engine in ENGINES:
                out.append({"kind": "envelope", "case": name, "beta": beta, "preset": preset,
                            "engine": engine, "c0": world_start(beta, x, y, th),
                            "duration": duration})
    return out


def capture_jobs() -> list[dict]:
    out = []
    for label, fields in CAPTURE:
        for case, start in (("full parking", None), ("behind 2 m", GEOMETRIES[1]),
                            ("short 0.8 m", GEOMETRIES[3])):
            for seed in (SEEDS if fields else (0,)):
                c0 = (-0.2, 0.6, 0.0) if start is None else world_start(0.0, *start[1:4])
                out.append({"kind": "capture", "case": case, "capture": label, "seed": seed,
                            "fields": fields, "c0": c0, "beta": 0.0, "preset": "paper_093_dc",
                            "engine": "sil",
                            "goal": (2.3, 0.0) if start is None else GOAL})
    return out


def substep_jobs() -> list[dict]:
    return [{"kind": "substep", "case": "full parking", "preset": preset, "substep": ms,
             "c0": (-0.2, 0.6, 0.0), "goal": (2.3, 0.0), "beta": 0.0, "engine": "sil"}
            for preset in PRESETS for ms in SUBSTEPS_MS]


def run_job(job: dict) -> dict:
    from mamr_host.scenarios import Goal, Scenario
    from mamr_host.sil.closed_loop import run

    gx, gy = job.get("goal", GOAL)
    sc = Scenario("envelope", job["case"], job["c0"], Goal(gx, gy, job["beta"]),
                  preset=job["preset"], duration=job.get("duration", 60.0),
                  **job.get("fields", {}))
    substep = job["substep"] / 1000.0 if "substep" in job else None
    res = run(sc, job["engine"], seed=job.get("seed", 0), substep=substep)
    s = res.summary()
    modes = res.rows["mode"]
    s["sequence"] = " > ".join(m for i, m in enumerate(modes) if i == 0 or m != modes[i - 1])
    return {**{k: v for k, v in job.items() if k != "fields"}, "summary": s}


def _indexed(item):
    i, job = item
    return i, run_job(job)


def outcome(s: dict) -> str:
    if s["converged"]:
        return "parks"
    if s["final_mode"] == "HALTED":
        return f"**HALTED ({s['halt_reason']})**"
    return f"**ends in {s['final_mode']}**"


def _t(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def write_doc(results: list[dict], wall: float, jobs: int) -> None:
    from mamr_host import protocol
    from mamr_host.wire import default_params

    env = [r for r in results if r["kind"] == "envelope"]
    ok = sum(r["summary"]["converged"] for r in env)
    p = default_params()
    lines: list[str] = []
    w = lines.append
    w("# Parking envelope")
    w("")
    w(f"Generated by `python3 scripts/envelope.py` (do not edit by hand); {len(results)} "
      f"closed-loop runs, {wall:.0f} s with {jobs} worker(s). Protocol hash "
      f"0x{protocol.PROTOCOL_HASH:08X}; the controller is described in docs/controller.md.")
    w("")
    w("A case parks when the run ends in PARKED with |e_x|, |e_y| <= 5 cm and |e_theta| <= "
      "5 deg (the firmware's own PARKED gate is tighter: tol_x "
      f"{p['tol_x_um'] / 1000:g} mm, park_tol_y {p['park_tol_y_um'] / 1000:g} mm, "
      f"park_tol_theta {p['park_tol_theta_bam'] * 360 / 65536:.1f} deg). Every goal is at "
      f"world ({GOAL[0]:g}, {GOAL[1]:g}) m with the parking angle beta; starts are given in the "
      "goal frame (X along the goal's heading, negative = behind the goal, Theta relative to "
      "beta) and in the world. Mocap exact at 100 Hz unless stated; 60-150 s per run (by case); "
      "sub-step 1 ms (what the step changes: last section).")
    w("")
    w(f"## Geometry: {ok} of {len(env)} cases park")
    w("")
    w("| case | goal-frame start X, Y (m), Theta (deg) | beta (deg) | world C0 | preset | engine "
      "| outcome | t_align (s) | t_park (s) | e_x / e_y (cm), e_theta (deg) | switches "
      "| re-alignments | mode sequence |")
    w("| --- | --- | ---: | --- | --- | --- | --- | ---: | ---: | --- | ---: | ---: | --- |")
    geo = {g[0]: g[1:4] for g in GEOMETRIES}
    for r in env:
        s = r["summary"]
        x, y, th = geo[r["case"]]
        w(f"| {r['case']} | {x:g}, {y:g}, {th:g} | {r['beta']:g} | {list(r['c0'])} | "
          f"{r['preset']} | {r['engine']} | {outcome(s)} | {_t(s['t_align'])} | "
          f"{_t(s['t_park'])} | {s['e_x'] * 100:+.1f} / {s['e_y'] * 100:+.1f}, "
          f"{s['e_theta']:+.1f} | {s['brake_switches']} | {s['attempts']} | {s['sequence']} |")
    w("")
    fails = [r for r in env if not r["summary"]["converged"]]
    if fails:
        w("Cases that do not park, and how they fail: " + "; ".join(
            f"{r['case']} at beta {r['beta']:g} on {r['preset']}/{r['engine']}: "
            f"{outcome(r['summary'])}, sequence {r['summary']['sequence']}" for r in fails)
          + ".")
    else:
        w("Every case parks.")
    w("")
    # SIL vs float: the same decisions.
    pairs = {}
    for r in env:
        pairs.setdefault((r["case"], r["beta"], r["preset"]), {})[r["engine"]] = r["summary"]
    same = sum(v["sil"]["sequence"] == v["float"]["sequence"] for v in pairs.values())
    w(f"SIL and float design run the same mode sequence in {same} of {len(pairs)} cases.")
    w("")
    w("## Capture noise, latency and dropouts (SIL, paper_093_dc, statistics over seeds)")
    w("")
    w("| case | capture | seeds | parked | t_park mean (min-max) s | brake switches mean "
      "(min-max) | max abs e_y (cm) / e_theta (deg) |")
    w("| --- | --- | ---: | ---: | --- | --- | --- |")
    cap = [r for r in results if r["kind"] == "capture"]
    for label, _ in CAPTURE:
        for case in ("full parking", "behind 2 m", "short 0.8 m"):
            rs = [r["summary"] for r in cap if r["capture"] == label and r["case"] == case]
            tp = [s["t_park"] for s in rs if s["t_park"] is not None]
            sw = [s["brake_switches"] for s in rs]
            tps = (f"{np.mean(tp):.1f} ({min(tp):.1f}-{max(tp):.1f})" if tp else "-")
            w(f"| {case} | {label} | {len(rs)} | {sum(s['converged'] for s in rs)} | {tps} | "
              f"{np.mean(sw):.1f} ({min(sw)}-{max(sw)}) | "
              f"{max(abs(s['e_y']) for s in rs) * 100:.1f} / "
              f"{max(abs(s['e_theta']) for s in rs):.1f} |")
    w("")
    w("## Integration sub-step (full parking run, SIL)")
    w("")
    w("| preset | sub-step (ms) | parked | t_align (s) | t_park (s) | brake switches |")
    w("| --- | ---: | --- | ---: | ---: | ---: |")
    for r in (r for r in results if r["kind"] == "substep"):
        s = r["summary"]
        w(f"| {r['preset']} | {r['substep']:g} | {'yes' if s['converged'] else 'no'} | "
          f"{_t(s['t_align'])} | {_t(s['t_park'])} | {s['brake_switches']} |")
    w("")
    sub = [r for r in results if r["kind"] == "substep"]
    notes = []
    for preset in PRESETS:
        rs = {r["substep"]: r["summary"] for r in sub if r["preset"] == preset}
        fine = rs[min(rs)]
        for ms in sorted(rs, reverse=True):
            s = rs[ms]
            if ms == min(rs) or not (s["converged"] and fine["converged"]):
                continue
            dt = abs(s["t_park"] - fine["t_park"]) / fine["t_park"] * 100
            dsw = s["brake_switches"] - fine["brake_switches"]
            notes.append(f"{preset} at {ms:g} ms: t_park {dt:.1f} % and {dsw:+d} brake switches "
                         f"from {min(rs):g} ms")
    w("The closed loop's default sub-step (mamr_host.sil.closed_loop.SUBSTEP) is 1 ms. "
      "Against the finest step: " + "; ".join(notes) + ".")
    w("")
    DOC.write_text("\n".join(lines) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default 2: the machine is shared)")
    args = ap.parse_args()
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    require_checkout(ROOT, "scripts/envelope.py")
    from mamr_host.sil.sil_engine import SilEngine

    SilEngine().close()  # build the firmware library once, before the workers start
    jobs = cases() + capture_jobs() + substep_jobs()
    t0 = time.monotonic()
    results: list = [None] * len(jobs)

    def done(k: int) -> None:
        print(f"\r{k}/{len(jobs)} runs, {time.monotonic() - t0:.0f} s", end="", file=sys.stderr,
              flush=True)

    if args.jobs == 1:
        for k, j in enumerate(jobs):
            results[k] = run_job(j)
            done(k + 1)
    else:
        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            for k, (i, r) in enumerate(pool.imap_unordered(_indexed, list(enumerate(jobs))), 1):
                results[i] = r
                done(k)
    print(file=sys.stderr)
    write_doc(results, time.monotonic() - t0, args.jobs)
    print(f"wrote {DOC.relative_to(ROOT)} ({len(results)} runs, "
          f"{time.monotonic() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
