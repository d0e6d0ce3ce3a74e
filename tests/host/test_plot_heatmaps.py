"""Sweep and robustness heatmaps: theta0 across and y0 up whatever the grid's shape, house
labels, colour-blind-safe maps, and each cell's value written when the grid is small."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from mamr_host.robustness.report import map_figure
from mamr_host.sweep import heatmap_figure, plot_heatmap


def sweep_rows(y0s, th0s):
    out = []
    for y0, th in itertools.product(y0s, th0s):
        ok = abs(th) < 40 or y0 < 0.5  # a pattern that is not symmetric in the two axes
        out.append({"x0": 0.0, "y0": y0, "theta0": th, "converged": ok,
                    "t_park": 10 + 5 * y0 + abs(th) / 10 if ok else None})
    return out


@pytest.mark.parametrize("y0s, th0s", [([0.2, 0.4, 0.6, 0.8], [-40, 0, 40]),   # more y0
                                        ([0.2, 0.6], [-60, -30, 0, 30, 60])])  # more theta0
def test_axes_are_fixed_whatever_the_grid_shape(y0s, th0s):
    fig = heatmap_figure(sweep_rows(y0s, th0s))
    for ax in fig.axes[:2]:
        assert ax.get_xlabel() == "theta0 [deg]" and ax.get_ylabel() == "y0 [m]"
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        assert x0 < min(th0s) < max(th0s) < x1 and y0 < min(y0s) < max(y0s) < y1
    assert [im.get_cmap().name for im in fig.axes[0].collections[:1] + fig.axes[1].collections[:1]] \
        == ["cividis", "viridis"]


def test_small_grids_carry_each_cells_value():
    rows = sweep_rows([0.2, 0.6], [-60, 0, 60])
    fig = heatmap_figure(rows)
    cells = [t for t in fig.axes[0].texts if t.get_gid() == "cell-value"]
    assert len(cells) == 6
    by_pos = {(round(t.get_position()[0]), round(t.get_position()[1], 1)): t.get_text()
              for t in cells}
    assert by_pos[(60, 0.6)] == "0.00" and by_pos[(0, 0.6)] == "1.00"
    times = [t.get_text() for t in fig.axes[1].texts if t.get_gid() == "cell-value"]
    assert len(times) == 4 and "13.0" in times  # y0 0.6, theta0 0: 10 + 3 + 0


def test_large_grids_carry_no_numbers(tmp_path):
    rows = sweep_rows(list(np.linspace(0.1, 1.0, 13)), list(np.linspace(-60, 60, 13)))
    fig = heatmap_figure(rows)
    assert not [t for t in fig.axes[0].texts if t.get_gid() == "cell-value"]
    assert plot_heatmap(rows, tmp_path / "h.png").read_bytes()[:4] == b"\x89PNG"


def test_robustness_map_labels_colours_and_cell_values():
    rng = np.random.default_rng(3)
    rows = [{"mu": m, "latency_ms": lat, "converged": bool(m < 0.5 or lat < 40)}
            for m, lat in zip(rng.uniform(0.1, 0.9, 64), rng.uniform(0, 80, 64))]
    summary = {"influence": [{"name": "mu", "rho": 0.4}, {"name": "latency_ms", "rho": 0.3}],
               "park_rate_ci95": (0.6, 0.8), "set": "demo", "parked": 45, "samples": 64,
               "park_rate": 45 / 64}
    fig = map_figure(summary, rows, {"mu": "", "latency_ms": "ms"})
    (ax,) = [a for a in fig.axes if a.get_xlabel()]
    assert ax.get_xlabel() == "mu" and ax.get_ylabel() == "latency_ms [ms]"
    assert ax.collections[0].get_cmap().name == "cividis"
    values = [float(t.get_text()) for t in ax.texts if t.get_gid() == "cell-value"]
    assert values and all(0.0 <= v <= 1.0 for v in values)
