"""What the sweep and robustness heatmaps share: the colour maps (perceptually uniform and
readable with any colour vision: cividis for rates, viridis for times), the house axis label
``name [unit]``, and the value written in each cell when the grid is small enough to read."""

from __future__ import annotations

import numpy as np

RATE_CMAP = "cividis"
TIME_CMAP = "viridis"
#: Cells up to which each one carries its value (beyond, the numbers would not fit).
MAX_ANNOTATED_CELLS = 144


def label(name: str, unit: str = "") -> str:
    return f"{name} [{unit}]" if unit else name


def edges(values) -> np.ndarray:
    """Cell edges around sorted centre values (a single value gets a unit-wide cell)."""
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def annotate_cells(ax, mesh, xe, ye, data, fmt: str) -> int:
    """Write each finite cell's value at its centre, dark on light cells and light on dark
    ones; nothing when the grid has more than MAX_ANNOTATED_CELLS cells. Returns the count."""
    data = np.asarray(data, dtype=float)
    if data.size > MAX_ANNOTATED_CELLS:
        return 0
    n = 0
    for i in range(data.shape[0]):
        for j in range(data.shape[1]):
            v = data[i, j]
            if not np.isfinite(v):
                continue
            r, g, b, _a = mesh.cmap(mesh.norm(v))
            light = 0.299 * r + 0.587 * g + 0.114 * b > 0.5
            ax.text((xe[j] + xe[j + 1]) / 2, (ye[i] + ye[i + 1]) / 2, format(v, fmt),
                    ha="center", va="center", fontsize="x-small",
                    color="black" if light else "white", gid="cell-value")
            n += 1
    return n
