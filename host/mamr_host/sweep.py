"""Region-of-attraction sweep: one closed-loop run per initial configuration of a grid.

The paper could only try a handful of starts inside its capture volume; in simulation a grid of
(x0, y0, theta0) costs seconds. On the ``sil`` engine every grid point is one experiment of the
batch engine (:func:`mamr_host.batch.run_batch`: the firmware cores of all starts stepped
together, the same runs as :func:`closed_loop.run` to the bit), shared among worker
processes; the ``float`` design still runs one :func:`closed_loop.run` per point. The result is
one row per start (CSV) and a map of success and time-to-park over the two axes that vary
(PNG).
"""

from __future__ import annotations

import csv
import math
import multiprocessing
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UserError
from .scenarios import Goal, Scenario

#: The default region-of-attraction grid (``mamr-host sweep`` without --x0/--y0/--theta0/--goal;
#: the tuner's sweep constraint): 13 x 13 starts at x = 0 to the goal 7 m ahead.
DEFAULT_X0, DEFAULT_Y0, DEFAULT_THETA0 = "0", "-1.5:1.5:13", "-90:90:13"
DEFAULT_GOAL = (7.0, 0.0, 0.0)  # m, m, deg

#: CSV columns, one row per run.
CSV_COLUMNS = ("x0", "y0", "theta0", "converged", "t_align", "t_park", "e_x", "e_y", "e_theta",
               "final_mode")


def parse_axis(text: str, what: str) -> list[float]:
    """``A:B:N`` (N equally spaced values from A to B, ends included), ``A,B,...`` or ``A``."""
    text = text.strip()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or n > 1000:
                raise UserError(f"{what}: the count in A:B:N must be in 1..1000, got {n}")
            values = [lo] if n == 1 else list(np.linspace(lo, hi, n))
        else:
            values = [float(p) for p in text.split(",")]
    except ValueError:
        raise UserError(f"{what}: expected A:B:N, a comma list or one number; got {text!r}") \
            from None
    if not values or not all(math.isfinite(v) for v in values):
        raise UserError(f"{what}: values must be finite numbers; got {text!r}")
    return [round(float(v), 9) for v in values]


@dataclass(frozen=True)
class SweepSpec:
    """What every run of the sweep shares."""

    goal: Goal
    preset: str = "paper_093_dc"
    engine: str = "sil"
    duration: float = 120.0  # s
    params: dict = field(default_factory=dict)  # firmware parameter overrides
    spec_text: str | None = None  # a controller spec's TOML to run instead of the committed table
    run: dict = field(default_factory=dict)  # other Scenario fields: mocap model, substep
    law: str = "fuzzy"  # control law compiled into the controller (firmware_build.law_names)

    def scenario(self, c0: tuple[float, float, float]) -> Scenario:
        x0, y0, th0 = c0
        return Scenario(f"sweep_x{x0:g}_y{y0:g}_th{th0:g}", "region-of-attraction sweep point",
                        c0, self.goal, preset=self.preset, duration=self.duration,
                        params=dict(self.params), **self.run)


def grid(x0s: Sequence[float], y0s: Sequence[float], th0s: Sequence[float]) -> list[tuple]:
    """Every (x0, y0, theta0), theta0 fastest."""
    return [(x, y, th) for x in x0s for y in y0s for th in th0s]


def _row(c0, summary: dict) -> dict:
    x0, y0, th0 = c0
    return {"x0": x0, "y0": y0, "theta0": th0, "converged": bool(summary["converged"]),
            "t_align": summary["t_align"], "t_park": summary["t_park"],
            "e_x": summary["e_x"], "e_y": summary["e_y"], "e_theta": summary["e_theta"],
            "final_mode": summary["final_mode"]}


def run_point(job: tuple[SweepSpec, tuple]) -> dict:
    """One grid point (module level so that worker processes can run it)."""
    from .sil.closed_loop import run

    spec, c0 = job
    kwargs = None
    if spec.spec_text is not None:
        from .sil.spec_library import SpecDesign

        kwargs = {"spec": SpecDesign(spec.spec_text, "sweep spec")}
    if spec.law != "fuzzy":
        kwargs = {**(kwargs or {}), "law": spec.law}
    return _row(c0, run(spec.scenario(c0), spec.engine, engine_kwargs=kwargs).summary())


def run_sweep(spec: SweepSpec, points: Iterable[tuple], jobs: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              executor=None) -> list[dict]:
    """Run every point; rows come back in the order of ``points``.

    ``jobs`` worker processes (default: all cores; 1 runs in this process, which is what the
    tests and a debugger want). ``progress(done, total)`` is called after each run.
    ``executor`` (from :func:`mamr_host.executor.make_executor`, e.g. a Dask cluster): the grid
    is cut into slices of points and each slice is one ``run_sweep(..., jobs=1)`` on some
    worker, so a remote worker runs the batch engine on its slice (and builds the spec's or the
    law's library itself). ``jobs`` is then unused.
    """
    points = list(points)
    if executor is not None:
        return _run_on_executor(spec, points, executor, progress)
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    if jobs < 1:
        raise UserError(f"--jobs must be >= 1, got {jobs}")
    if spec.engine == "sil":
        from .batch import Experiment, run_batch

        library = None
        if spec.spec_text is not None:
            from .sil.spec_library import library_for

            library = library_for(spec.spec_text)
        if spec.law != "fuzzy":
            from .sil.core import library_path

            if spec.spec_text is not None:
                raise UserError(f"a spec is a fuzzy table: it does not apply to law {spec.law}")
            library = str(library_path(spec.law))
        summaries = run_batch([Experiment(spec.scenario(c0)) for c0 in points], jobs=jobs,
                              progress=progress, library=library,
                              substep=None)  # each scenario's sub-step, as run() takes it
        return [_row(c0, s) for c0, s in zip(points, summaries)]
    work = [(spec, c0) for c0 in points]
    rows: list[dict | None] = [None] * len(work)
    if jobs == 1 or len(work) <= 1:
        for i, job in enumerate(work):
            rows[i] = run_point(job)
            if progress:
                progress(i + 1, len(work))
        return rows  # type: ignore[return-value]
    ctx = multiprocessing.get_context("spawn" if os.name == "nt" else "fork")
    with ctx.Pool(min(jobs, len(work))) as pool:
        indexed = pool.imap_unordered(_indexed, list(enumerate(work)))
        for done, (i, row) in enumerate(indexed, 1):
            rows[i] = row
            if progress:
                progress(done, len(work))
    return rows  # type: ignore[return-value]


#: Slices per executor worker: the progress moves and slow slices balance out, while each
#: slice stays big enough for the batch engine to step many robots at once.
SLICES_PER_WORKER = 4


def _run_on_executor(spec: SweepSpec, points: list, executor, progress) -> list[dict]:
    size = max(1, math.ceil(len(points) / max(1, executor.workers * SLICES_PER_WORKER)))
    slices = [(spec, tuple(points[i:i + size])) for i in range(0, len(points), size)]
    parts = executor.map(run_slice, slices, progress=progress,
                         weights=[len(pts) for _, pts in slices])
    return [row for part in parts for row in part]


def run_slice(item: tuple[SweepSpec, tuple]) -> list[dict]:
    """One executor work item: a slice of the grid, in this process (module level, so that
    worker processes and Dask can import it)."""
    spec, points = item
    return run_sweep(spec, points, jobs=1)


def _indexed(item):
    i, job = item
    return i, run_point(job)


def write_csv(rows: Sequence[dict], path: str | Path) -> Path:
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in CSV_COLUMNS})
    return path


def read_csv(path: str | Path) -> list[dict]:
    """Rows as :func:`write_csv` wrote them (numbers parsed, empty = None)."""
    out = []
    with Path(path).open(newline="") as f:
        for r in csv.DictReader(f):
            row: dict = {}
            for k, v in r.items():
                if k == "final_mode":
                    row[k] = v
                elif k == "converged":
                    row[k] = v == "True"
                else:
                    row[k] = None if v == "" else float(v)
            out.append(row)
    return out


def stats(rows: Sequence[dict]) -> dict:
    """Success rate and time-to-park statistics of a sweep."""
    ok = [r for r in rows if r["converged"]]
    times = [r["t_park"] for r in ok if r["t_park"] is not None]
    return {"runs": len(rows), "converged": len(ok),
            "success_rate": len(ok) / len(rows) if rows else 0.0,
            "t_park_median": float(np.median(times)) if times else None,
            "t_park_max": float(max(times)) if times else None}


#: The map's axes, whatever the grid's shape: theta0 across, y0 up (x0 is aggregated).
H_KEY, V_KEY = "theta0", "y0"
UNITS = {"x0": "m", "y0": "m", "theta0": "deg"}


def plot_heatmap(rows: Sequence[dict], path: str | Path, title: str = "") -> Path:
    """:func:`heatmap_figure` written to ``path``."""
    path = Path(path)
    heatmap_figure(rows, title).savefig(path, dpi=90)
    return path


def heatmap_figure(rows: Sequence[dict], title: str = ""):
    """Two panels over theta0 (across) and y0 (up), always in that place so maps of different
    grids compare: success rate, and median time to park of the runs that parked (cells
    aggregate any x0). Small grids carry each cell's value."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from . import heatmap as H

    if not rows:
        raise UserError("no sweep rows to plot")
    vk, hk = V_KEY, H_KEY
    vs, hs = sorted({r[vk] for r in rows}), sorted({r[hk] for r in rows})
    succ = np.zeros((len(vs), len(hs)))
    cnt = np.zeros_like(succ)
    tpark: list[list[list[float]]] = [[[] for _ in hs] for _ in vs]
    for r in rows:
        i, j = vs.index(r[vk]), hs.index(r[hk])
        cnt[i, j] += 1
        if r["converged"]:
            succ[i, j] += 1
            if r["t_park"] is not None:
                tpark[i][j].append(r["t_park"])
    rate = np.where(cnt > 0, succ / np.maximum(cnt, 1), np.nan)
    tmed = np.array([[np.median(c) if c else np.nan for c in row] for row in tpark])
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    st = stats(rows)
    panels = ((rate, "success [fraction parked]", H.RATE_CMAP, 0.0, 1.0, ".2f"),
              (tmed, "time to park [s] (parked runs)", H.TIME_CMAP, None, None, ".1f"))
    xe, ye = H.edges(hs), H.edges(vs)
    for ax, (data, name, cmap, lo, hi, fmt) in zip(axes, panels):
        m = ax.pcolormesh(xe, ye, np.ma.masked_invalid(data), cmap=cmap,
                          vmin=lo, vmax=hi, shading="flat")
        fig.colorbar(m, ax=ax, label=name)
        H.annotate_cells(ax, m, xe, ye, data, fmt)
        if len(hs) <= 12 and len(vs) <= 12:  # ticks on the cells' centres: the grid's values
            ax.set_xticks(hs)
            ax.set_yticks(vs)
        ax.set_xlabel(H.label(hk, UNITS[hk]))
        ax.set_ylabel(H.label(vk, UNITS[vk]))
        ax.set_title(name)
        failed = [(r[hk], r[vk]) for r in rows if not r["converged"]]
        if failed and data is tmed:
            fx, fy = zip(*failed)
            ax.plot(fx, fy, "x", color="#D55E00", ms=5, label="did not park")
            ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{title}  ({st['converged']}/{st['runs']} parked)".strip())
    return fig
