"""The robustness map as text, markdown, CSV and a figure (only the CLI decides the paths)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from . import analysis, classify


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def lines(summary: dict) -> list[str]:
    """The human summary, one fact per line (printed, and the body of the markdown)."""
    lo, hi = summary["park_rate_ci95"]
    out = [f"{summary['parked']}/{summary['samples']} samples parked: "
           f"{_pct(summary['park_rate'])} (95 % CI {_pct(lo)} - {_pct(hi)}, Wilson)"]
    tp = summary["t_park"]
    if tp:
        out.append(f"time to park (parked runs): median {tp['p50']:.1f} s, 5-95 % "
                   f"{tp['p5']:.1f}-{tp['p95']:.1f} s, max {tp['max']:.1f} s")
    bs = summary["brake_switches"]
    if bs:
        out.append(f"brake switches: median {bs['p50']:.0f}, 5-95 % {bs['p5']:.0f}-"
                   f"{bs['p95']:.0f}, max {bs['max']:.0f}")
    fails = {c: n for c, n in summary["classes"].items() if c != classify.PARKED and n}
    if fails:
        out.append("failures: " + ", ".join(f"{c} {n}" for c, n in
                                            sorted(fails.items(), key=lambda kv: -kv[1])))
    strong = [d for d in summary["influence"] if d["rho"] is not None][:5]
    if strong:
        out.append("parameters that go with failure (Spearman rho; failure rate in the lowest / "
                   "highest quarter):")
        for d in strong:
            p = d["p_value"]
            pv = "n/a" if p is None else ("< 1e-10" if p < 1e-10 else f"{p:.3g}")
            out.append(f"  {d['name']:<24} rho {d['rho']:+.2f} (p {pv}); "
                       f"{_pct(d['fail_rate_low_quarter'] or 0)} / "
                       f"{_pct(d['fail_rate_high_quarter'] or 0)}")
    return out


def markdown(summary: dict, figure: str | None = None) -> str:
    head = (f"# Robustness of `{summary.get('spec', 'the default design')}` over "
            f"`{summary['set']}`\n\n"
            f"Command: `{summary.get('command', '')}`\n\n")
    body = "\n".join(f"- {ln}" if not ln.startswith("  ") else f"    - {ln.strip()}"
                     for ln in lines(summary))
    table = ["", "| class | runs | meaning |", "|---|---:|---|"]
    table += [f"| {c} | {summary['classes'][c]} | {classify.DESCRIPTIONS[c].replace('|', '&#124;')} |"
              for c in classify.CLASSES]
    fig = f"\n\n![park rate map]({figure})\n" if figure else "\n"
    return head + body + "\n" + "\n".join(table) + fig


def write_csv(rows: list[dict], path: Path) -> Path:
    if not rows:
        path.write_text("")
        return path
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return path


def plot_map(summary: dict, rows: list[dict], path: Path, units: dict[str, str]) -> Path | None:
    """:func:`map_figure` written to ``path`` (None: nothing to map)."""
    fig = map_figure(summary, rows, units)
    if fig is None:
        return None
    fig.savefig(path, dpi=90)
    return path


def map_figure(summary: dict, rows: list[dict], units: dict[str, str]):
    """Park rate over the two most influential parameters (binned): each cell's rate written
    in it, failed samples on top."""
    names = analysis.top_two(summary)
    if not names or not rows:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .. import heatmap as H

    ok = np.array([r["converged"] for r in rows])
    x = np.array([r[names[0]] for r in rows], dtype=float)
    y = np.array([r[names[1]] for r in rows], dtype=float) if len(names) > 1 else \
        np.zeros_like(x)
    bins = analysis.bins_for(len(rows))
    xe, ye, rate = analysis.binned_rate(x, y, ok, bins)
    fig = Figure(figsize=(7.2, 5.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    m = ax.pcolormesh(xe, ye, np.ma.masked_invalid(rate), cmap=H.RATE_CMAP, vmin=0, vmax=1)
    fig.colorbar(m, ax=ax, label="park rate [fraction of samples in the cell]")
    if not H.annotate_cells(ax, m, xe, ye, rate, ".2f"):
        ax.plot(x[ok], y[ok], ".", color="black", ms=2, alpha=0.4, label="parked")
    ax.plot(x[~ok], y[~ok], "x", color="#D55E00", ms=4, label="did not park")
    ax.set_xlabel(H.label(names[0], units.get(names[0], "")))
    ax.set_ylabel(H.label(names[1], units.get(names[1], "")) if len(names) > 1 else "")
    lo, hi = summary["park_rate_ci95"]
    ax.set_title(f"{summary['set']}: {summary['parked']}/{summary['samples']} parked "
                 f"({_pct(summary['park_rate'])}, 95 % CI {_pct(lo)}-{_pct(hi)})", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    return fig
