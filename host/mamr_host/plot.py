"""The run figure, shared by ``mamr-host sim --plot`` and ``mamr-host plot``.

What the paper's result figures show, for one run and optionally a second one overlaid (the
paper's "experiment vs simulation"): y and theta against time, the drive force and the brake
states against time, and the path in the x-y plane with the robot's outline drawn at intervals.
Mode changes are marked on the time axes. The outline is the dynamics model's
(:meth:`mamr_host.dynamics.Robot.outline`, a rectangle around the three wheel contacts) for the
preset recorded in the log, else for ``paper_093``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import UserError
from .runlog import data_rows, read_run_log

OUTLINE_EVERY = 2.0  # s of run time between two robot outlines on the path


def _load(run, metadata: dict | None = None):
    """(metadata, sample rows, valid mask, label, kind) from any accepted form of a run."""
    if isinstance(run, (str, Path)):
        meta, rows = read_run_log(run)
        label = Path(run).stem
    elif isinstance(run, tuple):
        meta, rows = run
        label = "run"
    else:  # a dict of column arrays, as a simulation returns it
        meta, rows = {}, run
        label = "run"
    meta = {**meta, **(metadata or {})}
    label = meta.get("label", label)
    rows = {k: np.asarray(v) for k, v in rows.items()}
    missing = [c for c in ("t", "x", "y", "theta", "brake1", "brake2", "drive") if c not in rows]
    if missing:
        raise UserError(f"{label}: run has no column(s) {missing} to plot")
    rows.setdefault("mode", np.array([""] * len(rows["t"]), dtype=object))
    keep = data_rows(rows)
    rows = {k: v[keep] for k, v in rows.items()}
    if "valid" in rows:  # poses the mocap lost carry no position
        ok = np.nan_to_num(rows["valid"].astype(float), nan=1.0) != 0
    else:
        ok = np.ones(len(rows["t"]), dtype=bool)
    source = meta.get("source")
    kind = meta.get("kind") or (source.get("kind", "") if isinstance(source, dict)
                                else str(source or ""))
    return meta, rows, ok, label, kind


def _goal(meta: dict) -> tuple[float, float, bool] | None:
    """(x, y, free_x) of the goal, from a stream log's dict or a sim log's [x, y, beta] list."""
    goal = meta.get("goal")
    if isinstance(goal, dict):
        return float(goal.get("x", 0.0)), float(goal.get("y", 0.0)), bool(goal.get("free_x"))
    if isinstance(goal, (list, tuple)) and len(goal) >= 2:
        return float(goal[0]), float(goal[1]), bool(meta.get("free_x"))
    return None


def _preset(meta: dict) -> str:
    for d in (meta, meta.get("source") or {}, meta.get("scenario") or {}):
        if isinstance(d, dict) and isinstance(d.get("preset"), str):
            return d["preset"]
    return "paper_093"


def _outline_fn(meta: dict):
    try:
        from .dynamics import Robot
        robot = Robot(_preset(meta))
    except Exception:  # noqa: BLE001 - unknown preset in an old log: fall back to the default
        from .dynamics import Robot
        robot = Robot("paper_093")
    return lambda x, y, th: robot.outline(robot.at_rest(x, y, th))


def _mode_changes(rows) -> list[tuple[float, str]]:
    out, last = [], None
    for t, m in zip(rows["t"], rows["mode"]):
        if m and m != last:
            out.append((float(t), str(m)))
            last = m
    return out


def plot_run(run, out_png: str | Path, overlay=None, title: str | None = None,
             metadata: dict | None = None) -> Path:
    """Draw the run figure to ``out_png``.

    ``run`` and ``overlay`` are each a log path, a ``(metadata, rows)`` pair as
    :func:`mamr_host.runlog.read_run_log` returns, or a dict of column arrays (a simulation's
    rows); ``metadata`` adds to / overrides the first run's (preset, goal, label).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [_load(run, metadata)] + ([_load(overlay)] if overlay is not None else [])
    if not len(runs[0][1]["t"]):
        raise UserError(f"{runs[0][3]}: the log has no samples to plot")
    fig = plt.figure(figsize=(13, 8.5), constrained_layout=True)
    gs = fig.add_gridspec(4, 2, width_ratios=(1.15, 1))
    ax_y, ax_th = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0])
    ax_f, ax_b = fig.add_subplot(gs[2, 0]), fig.add_subplot(gs[3, 0])
    ax_xy = fig.add_subplot(gs[:, 1])
    styles = [{"color": "C0", "lw": 1.6}, {"color": "C3", "lw": 1.3, "ls": "--"}]
    for (meta, rows, ok, label, kind), st in zip(runs, styles):
        name = f"{label} ({kind})" if kind else label
        t = rows["t"]
        ax_y.plot(t[ok], rows["y"][ok], label=name, **st)
        ax_th.plot(t[ok], rows["theta"][ok], **st)
        ax_f.plot(t, rows["drive"], **st)
        ax_b.step(t, rows["brake1"] + 0.04 * (st is styles[1]), where="post",
                  label=f"brake 1 {label}", **{**st, "color": "C2" if st is styles[0] else "C8"})
        ax_b.step(t, rows["brake2"] * -1 - 0.04 * (st is styles[1]), where="post",
                  label=f"brake 2 {label}", **{**st, "color": "C1" if st is styles[0] else "C6"})
        ax_xy.plot(rows["x"][ok], rows["y"][ok], label=name, **st)
        outline = _outline_fn(meta)
        next_t = -math.inf
        for i in np.flatnonzero(ok):
            if t[i] >= next_t:
                poly = outline(rows["x"][i], rows["y"][i], math.radians(rows["theta"][i]))
                ax_xy.plot(poly[:, 0], poly[:, 1], color=st["color"], lw=0.7, alpha=0.6)
                next_t = t[i] + OUTLINE_EVERY
        if st is styles[0]:
            for tc, mode in _mode_changes(rows)[1:]:
                for ax in (ax_y, ax_th, ax_f, ax_b):
                    ax.axvline(tc, color="0.6", lw=0.7, ls=":")
                ax_y.annotate(mode, (tc, 1.0), xycoords=("data", "axes fraction"),
                              fontsize=7, color="0.4", rotation=90, va="top", ha="right")
        goal = _goal(meta)
        if goal is not None and st is styles[0]:
            ax_xy.plot([goal[0]], [goal[1]], marker="*", ms=12, color="k", ls="",
                       label="goal" + (" (x free)" if goal[2] else ""))
    ax_y.set_ylabel("y [m]")
    ax_th.set_ylabel(r"$\theta$ [deg]")
    ax_f.set_ylabel("drive force [N]")
    ax_b.set_ylabel("brakes")
    ax_b.set_yticks([-1, 0, 1], ["brake 2 on", "off", "brake 1 on"])
    ax_b.set_xlabel("t [s]")
    for ax in (ax_y, ax_th, ax_f, ax_b):
        ax.grid(alpha=0.3)
    ax_y.legend(fontsize=8, loc="best")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.grid(alpha=0.3)
    ax_xy.legend(fontsize=8, loc="best")
    ax_xy.set_title(f"path (robot outline every {OUTLINE_EVERY:g} s)", fontsize=9)
    fig.suptitle(title or runs[0][3])
    out = Path(out_png)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise UserError(f"{out}: cannot write the figure ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)
    return out
