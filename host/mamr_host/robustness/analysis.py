"""From samples and run results to the robustness map: rates, distributions, classes, causes."""

from __future__ import annotations

import math

import numpy as np

from ..sil.closed_loop import goal_errors
from . import classify, stats


def sample_rows(samples, experiments, results) -> list[dict]:
    """One flat row per sample: its uncertain quantities, then what happened."""
    rows = []
    for i, (e, r) in enumerate(zip(experiments, results)):
        sc = e.scenario
        _ex, e_y0, _eth = goal_errors(sc, sc.c0[0], sc.c0[1], sc.c0[2])
        row = {"sample": i, "seed": samples.seeds[i], **samples.row(i)}
        row.update({"goal_x": sc.goal.x, "goal_y": sc.goal.y, "goal_beta_deg": sc.goal.beta_deg,
                    "class": classify.classify(r, e_y0), "converged": bool(r["converged"]),
                    "t_park": r["t_park"], "brake_switches": r["brake_switches"],
                    "final_mode": r["final_mode"], "e_x": r["e_x"], "e_y": r["e_y"],
                    "e_theta": r["e_theta"]})
        rows.append(row)
    return rows


def summarise(names: list[str], rows: list[dict], meta: dict) -> dict:
    """The robustness map of a run as plain JSON-able data (what --json prints)."""
    n = len(rows)
    parked = sum(r["converged"] for r in rows)
    lo, hi = stats.wilson(parked, n)
    counts = {c: 0 for c in classify.CLASSES}
    for r in rows:
        counts[r["class"]] += 1
    values = np.array([[r[k] for k in names] for r in rows], dtype=float).reshape(n, len(names))
    failed = np.array([not r["converged"] for r in rows], dtype=float)
    return {
        **meta,
        "samples": n, "parked": parked,
        "park_rate": round(parked / n, 4) if n else 0.0,
        "park_rate_ci95": [round(lo, 4), round(hi, 4)],
        "t_park": stats.distribution([r["t_park"] for r in rows if r["converged"]]),
        "brake_switches": stats.distribution([r["brake_switches"] for r in rows]),
        "classes": counts,
        "influence": stats.influence(names, values, failed) if names else [],
    }


def top_two(summary: dict) -> list[str]:
    """The two parameters most associated with failure (fewer when the set has fewer)."""
    ranked = [d["name"] for d in summary["influence"] if d["rho"] is not None]
    rest = [d["name"] for d in summary["influence"] if d["name"] not in ranked]
    return (ranked + rest)[:2]


def binned_rate(x: np.ndarray, y: np.ndarray, ok: np.ndarray, bins: int):
    """Park rate on a bins x bins grid over (x, y): (x edges, y edges, rate with NaN = empty)."""
    xe = _edges(x, bins)
    ye = _edges(y, bins)
    ix = np.clip(np.searchsorted(xe, x, side="right") - 1, 0, bins - 1)
    iy = np.clip(np.searchsorted(ye, y, side="right") - 1, 0, bins - 1)
    tot = np.zeros((bins, bins))
    good = np.zeros((bins, bins))
    np.add.at(tot, (iy, ix), 1)
    np.add.at(good, (iy, ix), ok.astype(float))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(tot > 0, good / tot, np.nan)
    return xe, ye, rate


def _edges(v: np.ndarray, bins: int) -> np.ndarray:
    lo, hi = float(np.min(v)), float(np.max(v))
    if not hi > lo:
        lo, hi = lo - 0.5, hi + 0.5
    return np.linspace(lo, hi, bins + 1)


def bins_for(n: int) -> int:
    """Grid cells per axis: about 8 samples per cell, between 2 and 10 per axis."""
    return int(min(10, max(2, math.floor(math.sqrt(n / 8)))))
