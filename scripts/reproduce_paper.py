#!/usr/bin/env python3
"""Regenerate docs/paper-reproduction.md and its figures from fresh SIL runs.

    python3 scripts/reproduce_paper.py            # everything (a few minutes on two cores)
    python3 scripts/reproduce_paper.py --quick    # skip the region-of-attraction sweep

Every number in the report comes from a run made by this script: the paper's scenarios on the
SIL (the firmware C core and the generated lookup table) and on the float design, the printed
rule table against the antisymmetric one, the presets, and a region-of-attraction sweep. Nothing
is typed in by hand except what the paper itself says (kept in mamr_host.scenarios) and the
history of the tuning (TUNING below).
"""

from __future__ import annotations

import argparse
import io
import math
import multiprocessing
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mamr_codegen.paths import require_checkout

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "paper-reproduction.md"
FIGS = ROOT / "docs" / "figures"
SPEC = ROOT / "codegen" / "mamr_codegen" / "specs" / "paper.toml"
MAX_FIG_BYTES = 150_000

# The rule table's e_theta = N row: ours (antisymmetric) and as printed in the paper.
ROW_N_OURS = 'N = "N N P   | N N P   | N N P"'
ROW_N_PRINTED = 'N = "P N N   | P N N   | P N N"'

# Times of the paper's scenarios (t_align, t_park, s) in docs/paper-reproduction.md at b4814cf,
# the controller before issue 12 (differenced-heading rate filter, ALIGN always forward,
# PARKED on |e_x| alone): the report explains every change beyond 10 %.
BEFORE_ISSUE_12 = {
    "full_parking": (19.1, 26.6), "free_x": (19.8, 19.8), "hf_y0.8_th-40": (19.9, 27.7),
    "hf_y0.5_th30": (23.2, 26.9), "hf_y-0.5_th-40": (25.1, 25.6), "wide_y1_th0": (28.4, 49.1),
    "wide_y1_th-60": (21.2, 46.2), "wide_y1_th60": (39.2, 56.1), "wide_y1.5_th0": (40.1, 55.7),
    "wide_y1.5_th-60": (30.3, 51.3), "wide_y1.5_th60": (50.7, 62.6), "beta22": (23.3, 44.5),
}

# How the design got here (old -> new, and why); the evidence is in the tables this script
# writes. Values that are still in force are read from the spec and PARAMS, not from here.
TUNING = [
    ("e_theta N/P sigmoids", "centre +-15 deg, slope 0.2/deg", "centre +-15 deg, slope 0.15/deg",
     ("a gentler slope keeps N/P at 0.095 at the origin, which narrows the brake-free band "
      "about theta = 0 near the goal")),
    ("e_theta Z Gaussian", "sigma 12 deg", "sigma 30 deg",
     ("sets the approach angle (where P meets Z): 14 deg before, 22.5 deg now; full_parking "
      "aligned at 28-35 s before, about 21 s now (the paper: 18 s)")),
    ("e_y N/P sigmoids", "centre +-0.17 m, slope 18/m", "centre +-0.12 m, slope 30/m",
     ("keeps the full approach angle down to 0.15 m, then turns out over the last 0.1 m; before, "
      "the robot crept along the last 10 cm at 5-7 deg")),
    ("e_y Z Gaussian", "sigma 0.14 m", "sigma 0.08 m", "same reason"),
    ("drive_min_mN", "1500", "3000",
     "1.5 N is exactly the DC model's gearbox stiction: APPROACH_X stalled at its minimum force"),
    ("kp_x_mN_per_m / drive_max_mN", "4000 / 6000", "10000 / 8000",
     "the x approach took 12-21 s; the paper reports about 7 s"),
    ("parked_brakes", "0 (the paper)", "1",
     ("with both brakes released and no drive the model (then without roller resistance) kept "
      "any residual yaw rate, so a parked robot slowly turned away; on its brakes it stays put")),
    ("tol_theta_bam / tol_y_um", "364 (2 deg) / 20000 (2 cm)", "546 (3 deg) / 30000 (3 cm)",
     ("with a 2 deg gate the moment ALIGN ends depended on luck, and the SIL and the float "
      "design left ALIGN seconds apart (28 cm apart on full_parking); 3 deg / 3 cm is still "
      "inside the 5 cm / 5 deg bands")),
    ("model: omni rollers", "frictionless (the paper)", "0.02 of the load (_dc presets)",
     ("without them nothing resisted yaw with the brakes off and the yaw mode is unstable, so "
      "a brake edge one control period apart changed the rest of the run (the section on the "
      "omni rollers above measures it); the SIL and float runs were up to 3.8 cm / 9.7 deg "
      "apart on full_parking and free_x")),
    ("Algorithm 1 threshold / release", "0.2 / 0.15", "0.13 / 0.09",
     ("once a coasting turn dies out the robot holds the heading the last pulse left, so the "
      "band must be narrower than the 3 deg gate: at the goal 0.2 let it coast at 3.75 deg "
      "without ever converging; 0.13 is +-2.5 deg. Searched with the rollers on, 0.12-0.15 x "
      "4-4.5 N; this pair moved least when F was perturbed by up to +-0.008")),
    ("align_drive_mN", "4000", "4500",
     ("the rollers slow the turn-out pulses; 4.5 N (0.12 m/s) brings the alignment back to "
      "about 20 s, the paper's figure")),
    ("heading-rate estimate (issue 12)", "rate_alpha_q8 = 16: a first-order filter of "
     "differenced headings", "an alpha-beta heading tracker on the capture clock with the "
     "brakes as known input: est_alpha_q8 = 192, est_beta_q16 = 700, est_coast_q8 = 128",
     ("0.3 deg of heading noise with 30 ms latency gave 500-1,100 brake switches and no park "
      "with the filter; the tracker parks it with 26-30 (19 without noise). Without the known "
      "input (released brakes: the rollers stop the turn) the tracker's low rate gain lagged "
      "the 8 N x approach and beta22 parked 55 % later: docs/controller.md")),
    ("rate_alpha_q8 (before the tracker)", "96 (time constant 26 ms)", "16 (160 ms)",
     ("the heading rate is a difference of mocap headings: with 0.2 deg of heading noise at "
      "100 Hz the old filter passed about 14 deg/s of noise into de_theta and the brakes "
      "chattered (2492 switches, full_parking never parked); 16 parked it with the 0.2 band, "
      "at about 3 s more alignment time without noise. With today's 0.13 band, 16 is for up "
      "to about 0.1 deg of noise and 0.2 deg needs 8 (docs/streaming.md)")),
    ("hf_* durations", "40 s", "50 s", "they park at 28-35 s; the tests want 3 s parked after"),
    ("beta22 scenario", "[0, 0, 0] to [3, 0, 22 deg]", "[0, 1.0, 0] to 7 m along x' at 22 deg",
     ("the paper says beta = 0 and 22 deg start from the same configuration; our beta = 0 twin "
      "is then exactly wide_y1_th0. From [0, 0, 0] the goal was 1.1 m off x' with only 2.8 m "
      "to go, so the robot aligned past the goal")),
]


# --- runs (module level: worker processes run them) -------------------------------------------

def _job(job: dict) -> dict:
    from mamr_host.scenarios import SCENARIOS
    from mamr_host.sil.closed_loop import run

    sc = job.get("scenario_obj") or SCENARIOS[job["scenario"]]
    if job.get("changes"):
        sc = sc.with_overrides(**job["changes"])
    engine_kwargs = dict(job.get("engine_kwargs", {}))
    if job.get("spec"):
        engine_kwargs["spec_path"] = job["spec"]
    kw = {"engine_kwargs": engine_kwargs}
    if job.get("mocap") is not None:
        kw["mocap"] = job["mocap"]
    if job.get("robot_changes"):
        from mamr_host.dynamics import get_preset
        kw["robot_params"] = get_preset(sc.preset).replace(**job["robot_changes"])
    res = run(sc, job["engine"], **kw)
    out = {"key": job["key"], "summary": res.summary()}
    if job.get("keep_rows"):
        out["rows"] = res.rows
    return out


def run_all(jobs: list[dict], workers: int) -> dict:
    from mamr_host.progress import Progress

    bar = Progress("runs")
    out = {}
    if workers <= 1:
        for i, j in enumerate(jobs, 1):
            r = _job(j)
            out[r["key"]] = r
            bar(i, len(jobs))
        return out
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        for i, r in enumerate(pool.imap_unordered(_job, jobs), 1):
            out[r["key"]] = r
            bar(i, len(jobs))
    return out


def printed_table_spec() -> Path:
    """Our spec with only the e_theta = N row replaced by the paper's printed row."""
    text = SPEC.read_text()
    if text.count(ROW_N_OURS) != 1:
        raise SystemExit(f"cannot find the rule row {ROW_N_OURS!r} in {SPEC}")
    tmp = Path(tempfile.mkdtemp()) / "paper_printed_rows.toml"
    tmp.write_text(text.replace(ROW_N_OURS, ROW_N_PRINTED))
    return tmp


# --- figures ----------------------------------------------------------------------------------

def shrink_png(path: Path, width: int = 1000) -> None:
    """Downscale and palette-quantise a figure so the repository stays small."""
    from PIL import Image

    img = Image.open(path).convert("RGB")
    if img.width > width:
        img = img.resize((width, round(img.height * width / img.width)), Image.LANCZOS)
    colours = 96
    while True:
        buf = io.BytesIO()
        img.quantize(colours, method=Image.Quantize.MEDIANCUT).save(buf, "PNG", optimize=True)
        if buf.tell() <= MAX_FIG_BYTES or colours <= 16:
            break
        colours //= 2
    path.write_bytes(buf.getvalue())


def goal_frame_rows(rows: dict, sc) -> dict:
    """Rows of a run seen in its goal frame (x' along beta through the goal, theta - beta)."""
    b = sc.goal.beta
    dx, dy = rows["x"] - sc.goal.x, rows["y"] - sc.goal.y
    out = dict(rows)
    out["x"] = dx * math.cos(b) + dy * math.sin(b)
    out["y"] = dy * math.cos(b) - dx * math.sin(b)
    out["theta"] = rows["theta"] - sc.goal.beta_deg
    return out


def figure(name: str, sc, rows: dict, overlay: dict | None, overlay_label: str,
           label: str = "SIL") -> str:
    from mamr_host.plot import plot_run

    path = FIGS / f"repro_{name}.png"
    meta = {"preset": sc.preset, "goal": [sc.goal.x, sc.goal.y, sc.goal.beta_deg],
            "free_x": sc.goal.free_x, "label": label}
    ov = ({"label": overlay_label, "preset": sc.preset}, overlay) if overlay is not None else None
    plot_run(rows, path, overlay=ov, title=f"{name}: {sc.description}", metadata=meta)
    shrink_png(path)
    return path.relative_to(DOC.parent).as_posix()


# --- report -----------------------------------------------------------------------------------

def _t(v) -> str:
    return "never" if v is None else f"{v:.1f}"


def _ok(s: dict) -> str:
    return "yes" if s["converged"] else "**no**"


def deviation(a: dict, b: dict) -> tuple[float, float]:
    n = min(len(a["t"]), len(b["t"]))
    dp = np.hypot(a["x"][:n] - b["x"][:n], a["y"][:n] - b["y"][:n]).max()
    dth = np.abs(a["theta"][:n] - b["theta"][:n]).max()
    return float(dp), float(dth)


NOTES = {
    "full_parking": "The sequence is the paper's: constant drive with fuzzy brakes until y and "
    "theta converge, then the saturated P drive in x with a minimum force (the 'offset' of the "
    "paper's drive plot). Brake 2 acts first, as the paper says for a positive y0.",
    "free_x": "As in the paper, brake 2 first, then the robot parks along the x axis. The paper "
    "stops the robot by hand; our firmware goes to PARKED and holds both brakes.",
    "hf_y0.8_th-40": "The paper says the increased friction made these runs converge faster "
    "than the full parking run. In our model it does not, and cannot much: a stuck braked wheel "
    "turns the robot at a rate set by the drive force and the inertia, not by mu, and the "
    "heavier robot (ballast) turns more slowly (docs/dynamics.md). Friction only helps where a "
    "wheel would slide, which a 4.5 N drive against 23.5 N of brake capacity never makes it do. "
    "The paper's model assumes always-sliding brakes, where mu does scale the yaw torque.",
    "hf_y0.5_th30": "Starts heading away from the axis, so it first turns through about 50 deg "
    "on brake 2. Same remark on friction as above.",
    "hf_y-0.5_th-40": "The mirror case (negative y0): brake 1 first. It starts heading away "
    "from the axis at 40 deg, so it aligns last of the three and only about 0.2 m before the "
    "goal, which makes its x phase the shortest.",
    "beta22": "Parking at beta = 22 deg by the paper's frame change (the firmware rotates the "
    "errors by -beta about the goal). The figure overlays the run in the x' frame on its "
    "beta = 0 twin (wide_y1_th0): the two converge alike, which is the paper's point.",
}
WIDE_NOTE = ("The paper shows these six simulations converging without times. Far from the axis "
             "the e_y input is saturated, so the robot approaches at the design's approach "
             "angle (22.5 deg); starting at +-60 deg costs a turn first.")


def lut_description() -> str:
    """What the generated header the SIL ran says about itself."""
    text = (ROOT / "firmware" / "include" / "mamr_lut_table.h").read_text()

    def get(name):
        m = re.search(rf"#define {name} (\S+)", text)
        return m.group(1) if m else "?"

    return (f"spec hash {get('MAMR_LUT_SPEC_HASH')}, {get('MAMR_LUT_N_E_THETA')}x"
            f"{get('MAMR_LUT_N_E_Y')}x{get('MAMR_LUT_N_DE_THETA')} points, "
            f"{get('MAMR_LUT_ENTRY_BITS')}-bit entries")


TEMPLATE = Path(__file__).with_name("paper_reproduction.template.md")


@dataclass
class Report:
    """What the report is made from: the runs by key (and "fig:NAME" figure paths), the
    command line, the wall time and the region-of-attraction sweep (None with --quick)."""

    res: dict
    args: argparse.Namespace
    t_wall: float
    sweep: dict | None

    def s(self, key: str) -> dict:
        return self.res[key]["summary"]

    def dev(self, name: str) -> tuple[float, float]:
        """SIL vs float, largest distance at the same instant (m, deg)."""
        return deviation(self.res[f"sil:{name}"]["rows"], self.res[f"float:{name}"]["rows"])


def _outcome_row(label: str, s: dict) -> str:
    """A row of the presets and robustness tables."""
    return (f"| {label} | {_ok(s)} | {_t(s['t_align'])} | {_t(s['t_park'])} | "
            f"{s['e_x'] * 100:+.1f} / {s['e_y'] * 100:+.1f}, {s['e_theta']:+.1f} | "
            f"{s['brake_switches']} |")


def _header(r: Report) -> dict:
    from mamr_host.sil.closed_loop import TOL_THETA_DEG, TOL_X, TOL_Y

    runs = sum(not key.startswith("fig:") for key in r.res)  # r.res also holds the figures
    return {"runs": runs, "wall_s": f"{r.t_wall:.0f}", "cores": os.cpu_count(),
            "tol_y_cm": f"{TOL_Y * 100:.0f}", "tol_theta_deg": f"{TOL_THETA_DEG:.0f}",
            "tol_x_cm": f"{TOL_X * 100:.0f}", "lut": r.args.lut}


def _results(r: Report) -> dict:
    from mamr_host.scenarios import SCENARIOS

    rows = []
    for name, sc in SCENARIOS.items():
        s = r.s(f"sil:{name}")
        dp, dth = r.dev(name)
        paper = []
        if sc.paper_t_align is not None:
            paper.append(f"align ~{sc.paper_t_align:g} s")
        if sc.paper_t_park is not None:
            paper.append(f"park ~{sc.paper_t_park:g} s")
        goal = ("[-, 0, 0]" if sc.goal.free_x
                else f"[{sc.goal.x:g}, {sc.goal.y:g}, {sc.goal.beta_deg:g}]")
        ex = "-" if sc.goal.free_x else f"{s['e_x'] * 100:+.1f}"
        rows.append(f"| {name} | [{sc.c0[0]:g}, {sc.c0[1]:g}, {sc.c0[2]:g}] -> {goal} | "
                    f"{sc.preset} | {', '.join(paper) or 'converges'} | {_t(s['t_align'])} | "
                    f"{_t(s['t_park'])} | {ex} / {s['e_y'] * 100:+.1f}, "
                    f"{s['e_theta']:+.1f} | {_ok(s)} | {dp * 100:.2f} / {dth:.2f} |")
    return {"results_rows": "\n".join(rows)}


def _times(r: Report) -> dict:
    from mamr_host.scenarios import SCENARIOS

    rows, slower = [], []
    for name in SCENARIOS:
        s, runs = r.s(f"sil:{name}"), r.res[f"sil:{name}"]["rows"]
        ta, tp = BEFORE_ISSUE_12[name]
        now = s["t_park"]
        change = (now - tp) / tp * 100 if now is not None else float("nan")
        ax = runs["mode"] == "APPROACH_X"
        ax_sw = int(np.count_nonzero(np.diff(runs["brake1"][ax])) +
                    np.count_nonzero(np.diff(runs["brake2"][ax])))
        ax_t = float(ax.sum()) * float(runs["t"][1] - runs["t"][0])
        if abs(change) > 10:
            slower.append((name, change, ax_sw, ax_t, tp - ta))
        rows.append(f"| {name} | {ta:g} -> {_t(s['t_align'])} | {tp:g} -> {_t(now)} | "
                    f"{change:+.0f} % | {s['brake_switches']} | {ax_sw}, {ax_t:.1f} |")
    later = [x for x in slower if x[1] > 0]
    sooner = [x for x in slower if x[1] < 0]
    verdict = ""
    if later:
        verdict += "Slower by more than 10 %: " + "; ".join(
            f"{n} {c:+.0f} % (x approach {t:.1f} s with {k} brake switches, {t0:.1f} s before)"
            for n, c, k, t, t0 in later) + ". " + SLOWER_WHY + "\n\n"
    if sooner:
        verdict += "Faster by more than 10 %: " + "; ".join(
            f"{n} {c:+.0f} % (x approach {t:.1f} s, {t0:.1f} s before)"
            for n, c, k, t, t0 in sooner) + ". " + SOONER_WHY + "\n"
    if not slower:
        verdict += "No t_park changed by more than 10 %.\n"
    return {"times_rows": "\n".join(rows), "times_verdict": verdict}


def _scenarios(r: Report) -> dict:
    from mamr_host.scenarios import SCENARIOS

    lines = []
    for name, sc in SCENARIOS.items():
        s = r.s(f"sil:{name}")
        lines += ["", f"### {name}", "", f"{sc.description}. Preset `{sc.preset}`, "
                  f"{sc.duration:g} s.", "", f"- Paper: {sc.paper}.",
                  f"- Ours (SIL): left ALIGN at {_t(s['t_align'])} s, parked at "
                  f"{_t(s['t_park'])} s, final x = {s['x']:.3f} m, y = {s['y']:.3f} m, "
                  f"theta = {s['theta']:.2f} deg, {s['brake_switches']} brake switches."]
        if sc.paper_t_align is not None and s["t_align"] is not None:
            park = (f"; park {s['t_park']:.1f} s vs about {sc.paper_t_park:g} s "
                    f"(x phase {s['t_park'] - s['t_align']:.1f} s vs about "
                    f"{sc.paper_t_park - sc.paper_t_align:g} s)"
                    if sc.paper_t_park is not None and s["t_park"] is not None else "")
            lines.append(f"- Times against the paper: align {s['t_align']:.1f} s vs about "
                         f"{sc.paper_t_align:g} s{park}.")
        lines += [f"- Differences and why: {NOTES.get(name, WIDE_NOTE)}", "",
                  f"![{name}]({r.res[f'fig:{name}']})"]
    return {"scenarios": "\n".join(lines)}


def _rule_table(r: Report) -> dict:
    from mamr_host.scenarios import SCENARIOS

    rows, n_ours, n_printed = [], 0, 0
    for name in SCENARIOS:
        a, p = r.s(f"float:{name}"), r.s(f"printed:{name}")
        n_ours += a["converged"]
        n_printed += p["converged"]
        rows.append(f"| {name} | {_ok(a)}, {_t(a['t_park'])} | {_ok(p)}, {_t(p['t_park'])}, "
                    f"{p['e_y'] * 100:+.1f} / {p['e_theta']:+.1f} |")
    asym = {k: float(np.abs(r.res[f"{src}:full_parking"]["rows"]["y"]
                            + r.res[f"mirror:{k}"]["rows"]["y"]).max())
            for k, src in (("ours", "float"), ("printed", "printed"))}
    return {"rule_rows": "\n".join(rows), "n_ours": n_ours, "n_printed": n_printed,
            "n_scenarios": len(SCENARIOS), "asym_ours_cm": f"{asym['ours'] * 100:.2f}",
            "asym_printed_cm": f"{asym['printed'] * 100:.1f}",
            "t_mirror_ours": _t(r.s("mirror:ours")["t_park"]),
            "t_mirror_printed": _t(r.s("mirror:printed")["t_park"]),
            "t_printed_full": _t(r.s("printed:full_parking")["t_park"]),
            "printed_verdict": PRINTED_AS_OFTEN if n_printed == n_ours else PRINTED_WORSE}


def _presets(r: Report) -> dict:
    return {"preset_rows": "\n".join(_outcome_row(p, r.s(f"preset:{p}")) for p in PRESETS),
            "hf_rows": "\n".join(
                f"| {name} | {_t(a['t_align'])} / {_t(a['t_park'])} | {_t(b['t_align'])} / "
                f"{_t(b['t_park'])}{'' if b['converged'] else ' (not parked)'} |"
                for name in HF for a, b in [(r.s(f"sil:{name}"), r.s(f"lowmu:{name}"))]),
            "robust_rows": "\n".join(_outcome_row(label, r.s(key)) for key, label in ROBUST)}


def _rollers(r: Report) -> dict:
    rows = []
    for label, key in (("frictionless (the paper)", "free"), ("roller_resistance 0.02", "ours")):
        base = r.res["float:full_parking" if key == "ours" else f"sens:{key}:0"]["rows"]
        cells = [deviation(r.res[f"sens:{key}:{sign}"]["rows"], base) for sign in ("+", "-")]
        rows.append(f"| {label} | " + " | ".join(f"{d * 100:.2f} / {t:.2f}" for d, t in cells)
                    + " |")
    return {"f_offset": f"{F_OFFSET:g}", "sens_rows": "\n".join(rows)}


def _gaps(r: Report) -> dict:
    from mamr_host.scenarios import SCENARIOS

    asked = {n: r.dev(n) for n in ("free_x", "full_parking")}
    (rest_dp, rest_dth), rest = max((r.dev(n), n) for n in SCENARIOS if n not in asked)
    proto = r.s("robust:prototype")
    return {"free_x_dev": f"{asked['free_x'][0] * 100:.2f} cm / {asked['free_x'][1]:.2f} deg",
            "full_parking_dev": (f"{asked['full_parking'][0] * 100:.2f} cm / "
                                 f"{asked['full_parking'][1]:.2f} deg"),
            "rest_dev": f"{rest_dp * 100:.1f} cm / {rest_dth:.1f} deg", "rest_name": rest,
            "prototype_gap": (PROTOTYPE_PARKS if proto["converged"] else PROTOTYPE_FAILS).format(
                switches=proto["brake_switches"])}


def _roa(r: Report) -> dict:
    if not r.sweep:
        return {"roa": ""}
    st = r.sweep["stats"]
    return {"roa": ROA.format(command=r.sweep["command"], converged=st["converged"],
                              runs=st["runs"], rate=f"{st['success_rate']:.0%}",
                              median=_t(st["t_park_median"]), figure=r.sweep["figure"])}


def _tuning(r: Report) -> dict:
    from mamr_codegen import protocol as definition
    from mamr_codegen.spec import load_spec

    spec = load_spec(SPEC)
    defaults = {p.name: p.default for p in definition.PARAMS}
    terms = {v.name: {t.name: t.params for t in v.terms} for v in spec.inputs}
    in_force = ("; ".join(f"{name}: " + ", ".join(f"{t} {list(p)}" for t, p in ts.items())
                          for name, ts in terms.items())
                + f"; Algorithm 1 threshold {spec.brake.threshold:g}, release "
                  f"{spec.brake.release:g}; "
                + ", ".join(f"{k} = {defaults[k]}" for k in IN_FORCE_PARAMS))
    return {"tuning_rows": "\n".join(f"| {what} | {old} | {new} | {why} |"
                                      for what, old, new, why in TUNING),
            "in_force": in_force}


#: The report's slots, each filled by one function of the runs (the prose is the template's).
SLOTS = (_header, _results, _times, _scenarios, _rule_table, _presets, _rollers, _gaps, _roa,
         _tuning)

SLOWER_WHY = (
    "The cause is the heading tracker: its rate estimate lags an engaging brake more than the "
    "old filter did (which, fast but noise-blind, did not park at all with capture noise), so "
    "in a long x approach at the saturated 8 N drive the robot limit-cycles with brake pulses "
    "that slow it; docs/controller.md ('The price') has the trade and the measured "
    "alternatives. Since issue 13 the drive's speed loop (docs/controller.md) changes the force "
    "through ALIGN and the x approach: a few percent either way, more where y hovers at the "
    "ALIGN gate (one pulse later, the dwell is met seconds later); and the steeper approach "
    "beyond 0.7 m of e_y ends beta22's ALIGN sooner and farther from the goal's x, so its x "
    "approach is longer. Since issue 19 the speed loop's correction at a pose takes the lag the "
    "poses before it left (its interval is integrated after the reply), one pose later than "
    "before, which moves these limit cycles too, either way.")
SOONER_WHY = ("ALIGN ended later (the tracker's estimate differs from the filter's, so the dwell "
              "gate is met at another moment) and so nearer the goal's x, and the x approach is "
              "that much shorter.")
PRINTED_AS_OFTEN = (
    "On the model without roller resistance that overshoot cost it a scenario (11/12); with the "
    "rollers stopping each coasting turn, the tuned membership functions absorb it and it parks "
    "as often, so the decision now rests on symmetry, not on convergence. ")
PRINTED_WORSE = "That is why it overshoots where ours parks. "
PROTOTYPE_PARKS = (
    "- **The `prototype` preset parks, but roughly** ({switches} brake switches, against about "
    "20 on paper_093_dc). Its inertia is a sixth of the paper's, so a brake pulse turns it six "
    "times faster, and its 15/25 ms brake delays add one to three control periods of lag: the "
    "heading loop overshoots before it settles. Tune against the real robot's identified "
    "parameters before trusting it there.")
PROTOTYPE_FAILS = (
    "- **The `prototype` preset does not park** (the robustness table: {switches} brake "
    "switches). Its inertia is a sixth of the paper's, so a brake pulse turns it six times "
    "faster, and its 15/25 ms brake delays add one to three control periods of lag: the heading "
    "loop overshoots and limit-cycles. Tune against the real robot's identified parameters "
    "before trusting it there.")
ROA = ("## Region of attraction\n\n`{command}`: {converged} of {runs} starts parked ({rate}), "
       "median time to park {median} s. The paper could not measure this in its capture volume; "
       "it conjectured the robot 'would perform similarly over a larger operating region'.\n\n"
       "![region of attraction]({figure})\n\n")
IN_FORCE_PARAMS = ("align_drive_mN", "kp_x_mN_per_m", "drive_max_mN", "drive_min_mN", "tol_y_um",
                   "tol_theta_bam", "tol_x_um", "dwell_ms", "est_alpha_q8", "est_beta_q16",
                   "parked_brakes")


def render_report(r: Report) -> str:
    """The report's text: the template with every slot filled."""
    slots: dict = {}
    for fill in SLOTS:
        slots.update(fill(r))
    return TEMPLATE.read_text().format_map(slots)


def write_report(res: dict, args, t_wall: float, sweep_info: dict | None) -> None:
    DOC.write_text(render_report(Report(res, args, t_wall, sweep_info)))


PRESETS = ("paper", "paper_093", "paper_093_dc", "high_friction_093_dc", "prototype")
HF = ("hf_y0.8_th-40", "hf_y0.5_th30", "hf_y-0.5_th-40")
F_OFFSET = 0.001  # output units: the sensitivity runs perturb the float design's F by this
ROBUST = (("robust:mocap", ("full_parking, mocap 30 ms latency, 1 mm / 0.3 deg noise, "
                            "default tracker (issue 12's capture)")),
          ("robust:mocap_fine", ("full_parking, mocap 10 ms latency, 0.5 mm / 0.1 deg noise, "
                                 "default tracker")),
          ("robust:mocap_default", ("full_parking, mocap 10 ms latency, 0.5 mm / 0.2 deg noise, "
                                    "default tracker")),
          ("robust:prototype", "full_parking on `prototype` (I = 0.16, brake delays 15/25 ms)"),
          ("robust:dropouts", ("full_parking, mocap noise (0.2 deg, default tracker) plus 5 % "
                               "dropouts in bursts of 3")))


def runs(printed: str) -> list[dict]:
    """Every closed-loop run the report reads, by key (``printed``: the printed-row spec)."""
    from mamr_host.dynamics import MocapParams
    from mamr_host.scenarios import SCENARIOS

    def run(key: str, engine: str, scenario: str = "full_parking", **kw) -> dict:
        return {"key": key, "scenario": scenario, "engine": engine, **kw}

    def mocap(latency: float, sigma_xy: float, sigma_theta_deg: float, **kw) -> MocapParams:
        return MocapParams(rate_hz=100, latency=latency, sigma_xy=sigma_xy,
                           sigma_theta=math.radians(sigma_theta_deg), **kw)

    c0 = SCENARIOS["full_parking"].c0
    mirrored = {"c0": (c0[0], -c0[1], -c0[2])}  # for the symmetry the paper claims
    slow_rate: dict = {}  # the default tracker (the filter needed rate_alpha_q8 = 8 here)
    return [
        *(j for name in SCENARIOS for j in (
            run(f"sil:{name}", "sil", name, keep_rows=True),
            run(f"float:{name}", "float", name, keep_rows=True),
            run(f"printed:{name}", "float", name, spec=printed,
                keep_rows=name == "full_parking"))),
        run("mirror:ours", "float", changes=mirrored, keep_rows=True),
        run("mirror:printed", "float", changes=mirrored, spec=printed, keep_rows=True),
        *(run(f"preset:{preset}", "sil", changes={"preset": preset}) for preset in PRESETS),
        *(run(f"lowmu:{name}", "sil", name, changes={"preset": "paper_093_dc"}) for name in HF),
        run("robust:mocap", "sil", mocap=mocap(0.030, 0.001, 0.3), changes=slow_rate),
        run("robust:mocap_default", "sil", mocap=mocap(0.010, 0.0005, 0.2)),
        *(run(f"sens:{key}:{sign}", "float", robot_changes=changes, keep_rows=True,
              engine_kwargs={"f_offset": offset})
          for key, changes in (("free", {"roller_resistance": 0.0}), ("ours", {}))
          for sign, offset in (("0", 0.0), ("+", F_OFFSET), ("-", -F_OFFSET))
          if not (key == "ours" and sign == "0")),  # that one is the float:full_parking run
        run("robust:mocap_fine", "sil", mocap=mocap(0.010, 0.0005, 0.1)),
        run("robust:prototype", "sil", changes={"preset": "prototype"}),
        run("robust:dropouts", "sil", changes=slow_rate,
            mocap=mocap(0.010, 0.0005, 0.2, dropout_prob=0.05, dropout_burst=3)),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the region-of-attraction sweep")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default 2: the machine is shared)")
    args = ap.parse_args()
    require_checkout(ROOT, "scripts/reproduce_paper.py")
    from mamr_host.scenarios import SCENARIOS
    from mamr_host.sil.sil_engine import SilEngine

    args.lut = lut_description()  # read with the build: the header may change during the run
    SilEngine().close()  # build the firmware library once, before the workers start
    t0 = time.monotonic()
    FIGS.mkdir(parents=True, exist_ok=True)
    jobs = runs(str(printed_table_spec()))
    print(f"{len(jobs)} runs on {args.jobs} workers", file=sys.stderr)
    res = run_all(jobs, args.jobs)
    for name, sc in SCENARIOS.items():
        sil, flt = res[f"sil:{name}"]["rows"], res[f"float:{name}"]["rows"]
        if name == "beta22":
            res[f"fig:{name}"] = figure(name, sc, goal_frame_rows(sil, sc),
                                        res["sil:wide_y1_th0"]["rows"],
                                        "beta = 0 (wide_y1_th0)", label="beta = 22, x' frame")
        else:
            res[f"fig:{name}"] = figure(name, sc, sil, flt, "float design")
    sweep_info = None if args.quick else roa_sweep(args.jobs)
    write_report({k: v for k, v in res.items()}, args, time.monotonic() - t0, sweep_info)
    print(f"wrote {DOC.relative_to(ROOT)} and {len(list(FIGS.glob('repro_*.png')))} figures",
          file=sys.stderr)
    return 0


def roa_sweep(workers: int) -> dict:
    from mamr_host import sweep
    from mamr_host.progress import Progress
    from mamr_host.scenarios import Goal

    y0s, th0s = sweep.parse_axis("-1.5:1.5:7", "y0"), sweep.parse_axis("-90:90:7", "theta0")
    spec = sweep.SweepSpec(Goal(7.0, 0.0, 0.0), engine="sil", duration=120.0)
    print("region-of-attraction sweep", file=sys.stderr)
    rows = sweep.run_sweep(spec, sweep.grid([0.0], y0s, th0s), jobs=workers,
                           progress=Progress("runs"))
    png = FIGS / "repro_roa.png"
    sweep.plot_heatmap(rows, png, title="region of attraction, goal [7, 0, 0], paper_093_dc, SIL")
    shrink_png(png)
    sweep.write_csv(rows, FIGS / "repro_roa.csv")
    return {"stats": sweep.stats(rows), "figure": png.relative_to(DOC.parent).as_posix(),
            "command": "mamr-host sweep --x0 0 --y0 -1.5:1.5:7 --theta0 -90:90:7 --goal 7,0,0 "
                       "--duration 120"}


if __name__ == "__main__":
    sys.exit(main())
