"""The run figure, shared by ``mamr-host sim --plot`` and ``mamr-host plot``.

What the paper's result figures show, for one run and optionally a second one overlaid (the
paper's "experiment vs simulation"): a strip of the controller's modes, y and theta against
time, the drive force and the brake states against time, and the path in the x-y plane with
the robot's outline drawn at intervals and the goal with its heading and its x' axis (the line
the robot parks on). With an overlay, each run has its legend entry and a residual panel shows
first minus second (y and theta, on the first run's time base).

Sizes come from a style (:data:`STYLES`): ``screen``, or ``paper`` for one journal column
(3.5 in) or both (7.16 in), at the fonts a printed page needs. The format follows the output's
extension: ``.pdf``/``.svg``/``.eps`` are vector, ``.png`` raster at the style's dpi.

The outline is the dynamics model's (:meth:`mamr_host.dynamics.Robot.outline`) for the preset
recorded in the log, else for ``paper_093``.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UserError
from .runlog import read_run_log, sample_rows

OUTLINE_EVERY = 2.0  # s of run time between two robot outlines on the path
FORMATS = (".png", ".pdf", ".svg", ".eps")

#: One colour per controller mode (Okabe-Ito, safe for colour-blind readers); unknown modes grey.
MODE_COLOURS = {"IDLE": "#BBBBBB", "ALIGN": "#56B4E9", "APPROACH_X": "#E69F00",
                "PARKED": "#009E73", "SAFE": "#D55E00", "STOPPED": "#999999",
                "HALTED": "#CC79A7"}
RUN_COLOURS = ("#0072B2", "#D55E00")          # first run, overlay
BRAKE_COLOURS = (("#009E73", "#CC79A7"), ("#56B4E9", "#E69F00"))  # per run: brake 1, brake 2


@dataclass(frozen=True)
class Style:
    """A figure size and the type and line sizes that go with it."""
    width_in: float
    height_in: float
    font_pt: float
    line_w: float
    dpi: int
    stacked: bool  # True: path panel below the time panels (narrow figures)


STYLES = {
    ("screen", 2): Style(13.0, 8.5, 9.0, 1.5, 110, False),
    ("screen", 1): Style(7.0, 10.0, 9.0, 1.5, 110, True),
    ("paper", 2): Style(7.16, 4.6, 7.0, 0.9, 300, False),   # two-column width (IEEE: 7.16 in)
    ("paper", 1): Style(3.5, 5.6, 6.5, 0.8, 300, True),     # one column (IEEE: 3.5 in)
}


def style(name: str = "screen", columns: int = 2) -> Style:
    try:
        return STYLES[(name, columns)]
    except KeyError:
        names = sorted({n for n, _c in STYLES})
        raise UserError(f"figure style: expected one of {names} with 1 or 2 columns, found "
                        f"{name!r} with {columns}") from None


def _load(run, metadata: dict | None = None):
    """(metadata, sample rows, valid mask, label, kind) from any accepted form of a run."""
    if isinstance(run, (str, Path)):
        meta, rows = read_run_log(run)
        label = Path(run).stem
    elif isinstance(run, tuple):
        meta, rows = run
        label = "run"
    elif hasattr(run, "rows") and hasattr(run, "scenario"):  # a closed_loop.RunResult
        sc = run.scenario
        meta = {"preset": sc.preset, "goal": [sc.goal.x, sc.goal.y, sc.goal.beta_deg],
                "free_x": sc.goal.free_x, "kind": run.engine}
        rows, label = run.rows, sc.name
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
    rows = sample_rows(rows)
    if "valid" in rows:  # poses the mocap lost carry no position
        ok = np.nan_to_num(rows["valid"].astype(float), nan=1.0) != 0
    else:
        ok = np.ones(len(rows["t"]), dtype=bool)
    source = meta.get("source")
    kind = meta.get("kind") or (source.get("kind", "") if isinstance(source, dict)
                                else str(source or ""))
    return meta, rows, ok, label, kind


def goal_of(meta: dict) -> tuple[float, float, float, bool] | None:
    """(x, y, beta [deg], free_x) of the goal, from a stream log's dict or a sim's list."""
    goal = meta.get("goal")
    if isinstance(goal, dict):
        return (float(goal.get("x", 0.0)), float(goal.get("y", 0.0)),
                float(goal.get("beta_deg", 0.0)), bool(goal.get("free_x")))
    if isinstance(goal, (list, tuple)) and len(goal) >= 2:
        beta = float(goal[2]) if len(goal) >= 3 else 0.0
        return float(goal[0]), float(goal[1]), beta, bool(meta.get("free_x"))
    return None


def _preset(meta: dict) -> str:
    for d in (meta, meta.get("source") or {}, meta.get("scenario") or {}):
        if isinstance(d, dict) and isinstance(d.get("preset"), str):
            return d["preset"]
    return "paper_093"


def _outline_fn(meta: dict):
    from .dynamics import Robot
    try:
        robot = Robot(_preset(meta))
    except Exception:  # noqa: BLE001 - unknown preset in an old log: fall back to the default
        robot = Robot("paper_093")
    return lambda x, y, th: robot.outline(robot.at_rest(x, y, th))


def mode_segments(rows) -> list[tuple[float, float, str]]:
    """(start, end, mode) of each stretch of one mode (rows without a mode belong to none)."""
    t, modes = rows["t"], rows["mode"]
    out: list[list] = []
    for i, m in enumerate(modes):
        m = str(m) if m is not None else ""
        if m in ("", "nan"):
            continue
        if out and out[-1][2] == m:
            out[-1][1] = float(t[i])
        else:
            if out:
                out[-1][1] = float(t[i])
            out.append([float(t[i]), float(t[i]), m])
    if out:
        out[-1][1] = max(out[-1][1], float(t[-1]))
    return [tuple(s) for s in out]


def _draw_modes(ax, rows, fig) -> None:
    """Coloured bands, one per mode stretch, with the name inside only where it fits (never
    clipped, never on top of another); every mode is in the strip's legend anyway."""
    segs = mode_segments(rows)
    seen = {}
    for t0, t1, m in segs:
        colour = MODE_COLOURS.get(m, "#DDDDDD")
        patch = ax.axvspan(t0, t1, color=colour, lw=0)
        seen.setdefault(m, patch)
    ax.set_yticks([])
    ax.set_ylim(0, 1)
    if seen:
        ax.legend(list(seen.values()), list(seen), loc="lower left", bbox_to_anchor=(0, 1.02),
                  ncol=len(seen), fontsize="small", frameon=False, borderaxespad=0,
                  handlelength=1.2, columnspacing=1.0)
    fig.draw_without_rendering()  # the layout, in pixels: where a name fits
    renderer = fig.canvas.get_renderer()
    box = ax.get_window_extent(renderer)
    placed = []
    for t0, t1, m in segs:
        x0, x1 = (ax.transData.transform([(t, 0.5)])[0][0] for t in (t0, t1))
        x0, x1 = max(x0, box.x0), min(x1, box.x1)
        text = ax.text((t0 + t1) / 2, 0.5, m.replace("_", " "), ha="center", va="center",
                       fontsize="small", clip_on=True)
        ext = text.get_window_extent(renderer)
        fits = (ext.width + 4 <= x1 - x0 and ext.x0 >= box.x0 and ext.x1 <= box.x1
                and not any(ext.overlaps(p) for p in placed))
        if fits:
            placed.append(ext)
        else:
            text.remove()


def _draw_goal(ax, goal, lw: float, arrow_m: float) -> None:
    """The goal's x' axis (the parking line, through the goal at beta) and, when x is held, the
    goal point with its heading arrow. With x free there is no point to mark: only the line."""
    gx, gy, beta, free_x = goal
    b = math.radians(beta)
    ax.axline((gx, gy), slope=math.tan(b) if abs(math.cos(b)) > 1e-9 else None,
              **({} if abs(math.cos(b)) > 1e-9 else {"xy2": (gx, gy + 1)}),
              color="0.3", lw=lw * 0.8, ls="-.", label=f"goal line x' (beta {beta:g} deg)"
              + (", x free" if free_x else ""), zorder=1)
    if free_x:
        return
    ax.plot([gx], [gy], marker="*", ms=10, color="k", ls="", label="goal", zorder=4)
    ax.annotate("", xy=(gx + arrow_m * math.cos(b), gy + arrow_m * math.sin(b)), xytext=(gx, gy),
                arrowprops={"arrowstyle": "-|>", "color": "k", "lw": lw}, zorder=4)


def _path_limits(ax, xs, ys, goal) -> float:
    """Scale the path panel to the run (and the goal point when x is held), equal aspect;
    returns the span drawn [m]."""
    px, py = list(xs), list(ys)
    if goal is not None and not goal[3]:
        px.append(goal[0])
        py.append(goal[1])
    if not px:
        return 1.0
    x0, x1, y0, y1 = min(px), max(px), min(py), max(py)
    span = max(x1 - x0, y1 - y0, 0.2)
    pad = 0.08 * span + 0.15  # room for the outline (the robot is ~0.3 m across)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal", adjustable="box")
    return span + 2 * pad


def _residual(ax, first, second, lw: float) -> None:
    _meta, ra, oka, la, _kind = first
    _meta, rb, okb, lb, _kind = second
    t = ra["t"][oka]
    if len(t) == 0 or okb.sum() < 2:
        return
    tb = rb["t"][okb]
    dy = (ra["y"][oka] - np.interp(t, tb, rb["y"][okb])) * 1000
    dth = ra["theta"][oka] - np.interp(t, tb, rb["theta"][okb])
    inside = (t >= tb[0]) & (t <= tb[-1])
    ax.plot(t[inside], dy[inside], color="k", lw=lw, label="y [mm]")
    ax.plot(t[inside], dth[inside], color="0.5", lw=lw, ls="--", label=r"$\theta$ [deg]")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set_ylabel(f"{la} - {lb}")
    ax.legend(loc="best", fontsize="small", ncol=2, framealpha=0.85)


def draw_run(run, overlay=None, title: str | None = None, metadata: dict | None = None,
             style_name: str = "screen", columns: int = 2):
    """The run figure as a matplotlib Figure (not saved; see :func:`plot_run`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    st = style(style_name, columns)
    runs = [_load(run, metadata)] + ([_load(overlay)] if overlay is not None else [])
    if not len(runs[0][1]["t"]):
        raise UserError(f"{runs[0][3]}: the log has no samples to plot")
    # a Figure of its own (not pyplot's): no global backend switch, nothing left open
    fig = Figure(figsize=(st.width_in, st.height_in), dpi=st.dpi, layout="constrained")
    FigureCanvasAgg(fig)
    fig.get_layout_engine().set(h_pad=0.02, w_pad=0.02)
    import matplotlib as mpl
    rc = {"font.size": st.font_pt, "axes.labelsize": st.font_pt, "xtick.labelsize": st.font_pt * 0.9,
          "ytick.labelsize": st.font_pt * 0.9, "legend.fontsize": st.font_pt * 0.85}
    with mpl.rc_context(rc):
        axes = _layout(fig, st, overlay is not None)
        _fill(fig, axes, runs, st)
        # wrapped to the figure's width: a long scenario description never runs off the page
        chars = max(20, int(st.width_in * 72 / (st.font_pt * 1.1 * 0.55)))
        fig.suptitle(textwrap.fill(title or runs[0][3], chars), fontsize=st.font_pt * 1.1)
    return fig


def _layout(fig, st: Style, residual: bool) -> dict:
    names = ["mode", "y", "theta", "drive", "brakes"] + (["residual"] if residual else [])
    heights = [0.35] + [1.0] * (len(names) - 1)
    if st.stacked:
        gs = fig.add_gridspec(len(names) + 1, 1, height_ratios=heights + [len(names) * 0.7])
        cells = [gs[i, 0] for i in range(len(names))]
        path_cell = gs[len(names), 0]
    else:
        gs = fig.add_gridspec(len(names), 2, width_ratios=(1.15, 1), height_ratios=heights)
        cells = [gs[i, 0] for i in range(len(names))]
        path_cell = gs[:, 1]
    axes = {}
    for name, cell in zip(names, cells):
        axes[name] = fig.add_subplot(cell, sharex=axes.get("y") if name != "mode" else None,
                                     label=name)
    axes["mode"].sharex(axes["y"])
    axes["path"] = fig.add_subplot(path_cell, label="path")
    return axes


def _fill(fig, axes: dict, runs: list, st: Style) -> None:
    lw = st.line_w
    styles = [{"color": RUN_COLOURS[0], "lw": lw}, {"color": RUN_COLOURS[1], "lw": lw, "ls": "--"}]
    ax_xy = axes["path"]
    all_x, all_y = [], []
    for k, ((meta, rows, ok, label, kind), sty) in enumerate(zip(runs, styles)):
        name = f"{label} ({kind})" if kind else label
        t = rows["t"]
        axes["y"].plot(t[ok], rows["y"][ok], label=name, **sty)
        axes["theta"].plot(t[ok], rows["theta"][ok], label=name, **sty)
        axes["drive"].plot(t, rows["drive"], label=name, **sty)
        b1c, b2c = BRAKE_COLOURS[k]
        off = 0.06 * k  # the overlay's brake traces sit just beside the first run's
        suffix = f" ({label})" if len(runs) > 1 else ""
        axes["brakes"].step(t, rows["brake1"] + off, where="post", color=b1c, lw=lw,
                            ls=sty.get("ls", "-"), label=f"brake 1{suffix}")
        axes["brakes"].step(t, -rows["brake2"] - off, where="post", color=b2c, lw=lw,
                            ls=sty.get("ls", "-"), label=f"brake 2{suffix}")
        ax_xy.plot(rows["x"][ok], rows["y"][ok], label=name, **sty)
        all_x += list(rows["x"][ok])
        all_y += list(rows["y"][ok])
        outline = _outline_fn(meta)
        next_t = -math.inf
        for i in np.flatnonzero(ok):
            if t[i] >= next_t:
                poly = outline(rows["x"][i], rows["y"][i], math.radians(rows["theta"][i]))
                ax_xy.plot(poly[:, 0], poly[:, 1], color=sty["color"], lw=lw * 0.5, alpha=0.6)
                all_x += list(poly[:, 0])
                all_y += list(poly[:, 1])
                next_t = t[i] + OUTLINE_EVERY
        if k == 0:
            for t0, _t1, _m in mode_segments(rows)[1:]:
                for name_ in ("y", "theta", "drive", "brakes"):
                    axes[name_].axvline(t0, color="0.6", lw=0.6, ls=":")
    goal = goal_of(runs[0][0])
    span = _path_limits(ax_xy, all_x, all_y, goal)
    if goal is not None:
        _draw_goal(ax_xy, goal, lw, arrow_m=0.1 * span)
    if len(runs) > 1:
        _residual(axes["residual"], runs[0], runs[1], lw)
    _label_axes(axes, len(runs))
    _draw_modes(axes["mode"], runs[0][1], fig)


def _label_axes(axes: dict, n_runs: int) -> None:
    axes["y"].set_ylabel("y [m]")
    axes["theta"].set_ylabel(r"$\theta$ [deg]")
    axes["drive"].set_ylabel("drive [N]")
    axes["brakes"].set_ylabel("brakes")
    axes["brakes"].set_yticks([-1, 0, 1], ["2 on", "off", "1 on"])
    axes["brakes"].set_ylim(-1.35, 1.35)
    axes["brakes"].legend(loc="best", fontsize="small", ncol=2 if n_runs > 1 else 1,
                          framealpha=0.85)
    bottom = "residual" if "residual" in axes else "brakes"
    axes[bottom].set_xlabel("t [s]")
    for name, ax in axes.items():
        if name not in ("mode", "path"):
            ax.grid(alpha=0.3)
        if name not in (bottom, "path"):
            ax.tick_params(labelbottom=False)
    if n_runs > 1:
        axes["y"].legend(loc="best", fontsize="small")
    ax_xy = axes["path"]
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.grid(alpha=0.3)
    ax_xy.legend(loc="best", fontsize="small")
    ax_xy.set_title(f"path (robot outline every {OUTLINE_EVERY:g} s)", fontsize="medium")


def plot_run(run, out: str | Path | None = None, overlay=None, title: str | None = None,
             metadata: dict | None = None, style_name: str = "screen", columns: int = 2):
    """The run figure as a matplotlib ``Figure``, also written to ``out`` when given (format by
    extension: png, pdf, svg, eps). A notebook shows the returned figure as it is.

    ``run`` and ``overlay`` are each a log path, a ``(metadata, rows)`` pair as
    :func:`mamr_host.runlog.read_run_log` returns, a dict of column arrays (a simulation's
    rows) or a :class:`mamr_host.sil.closed_loop.RunResult`; ``metadata`` adds to / overrides
    the first run's (preset, goal, free_x, label).
    """
    if out is not None:
        out = Path(out)
        if out.suffix.lower() not in FORMATS:
            raise UserError(f"{out}: figure format: expected one of {', '.join(FORMATS)}, found "
                            f"{out.suffix or 'no extension'!r}")
    fig = draw_run(run, overlay, title, metadata, style_name, columns)
    if out is not None:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(out, format=out.suffix.lower()[1:])
        except OSError as exc:
            raise UserError(f"{out}: cannot write the figure ({exc.strerror or exc})") from None
    return fig
