"""Trajectory features of a run beyond its summary (what the robustness map classifies on).

Computed from the rows of one run (the true pose at every control period and the mode the
firmware was in), so the single-run and batch engines are compared on the same definition:

* ``max_abs_e_y`` (m): the largest |e_y| of the true pose in the goal frame;
* ``x_overshoot`` (m, >= 0): how far the robot went past the goal along the goal axis, i.e.
  beyond e_x = 0 on the side away from the start;
* ``path_length`` (m): the distance G travelled, summed period by period in time order;
* ``time_in_mode`` ({mode: s}): control periods spent in each mode, times the period;
* ``modes``: the distinct modes in the order they first appeared.
"""

from __future__ import annotations

import math

import numpy as np


def goal_frame(goal, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e_x, e_y) arrays of world positions in the goal frame (as closed_loop.goal_errors)."""
    b = goal.beta
    cb, sb = math.cos(b), math.sin(b)
    dx, dy = x - goal.x, y - goal.y
    return -(dx * cb + dy * sb), -(dy * cb - dx * sb)


def from_rows(goal, t: np.ndarray, x: np.ndarray, y: np.ndarray, modes: np.ndarray,
              period: float | None = None) -> dict:
    """The features of one run's rows (t, x, y in s and m; modes as names). ``period``: s per
    row, exactly (1 / mocap rate; the engines pass it); None takes t[1] - t[0] (the rows' t are
    rounded to the microsecond, so give it for a rate whose period is not a whole us)."""
    if period is None:
        period = float(t[1] - t[0]) if len(t) > 1 else 0.0
    e_x, e_y = goal_frame(goal, np.asarray(x, float), np.asarray(y, float))
    side = 1.0 if e_x[0] >= 0.0 else -1.0
    steps = np.hypot(np.diff(x), np.diff(y))
    path = float(np.cumsum(steps)[-1]) if steps.size else 0.0  # cumsum: strictly in time order
    return assemble(max_abs_e_y=float(np.max(np.abs(e_y))),
                    overshoot=max(0.0, float(np.max(-side * e_x))), path_length=path,
                    mode_counts=_counts(modes[:-1]), modes=_distinct(modes), period=period)


def assemble(*, max_abs_e_y: float, overshoot: float, path_length: float,
             mode_counts: dict[str, int], modes: list[str], period: float) -> dict:
    """The features dict from its raw figures (rounded as the summary rounds)."""
    return {"max_abs_e_y": round(max_abs_e_y, 4), "x_overshoot": round(overshoot, 4),
            "path_length": round(path_length, 4),
            "time_in_mode": {m: round(c * period, 3) for m, c in mode_counts.items()},
            "modes": list(modes)}


def _counts(modes) -> dict[str, int]:
    """{mode: rows in it}, in order of first appearance (by runs: modes change rarely)."""
    modes = np.asarray(modes, dtype=str)
    if modes.size == 0:
        return {}
    starts = np.concatenate(([0], np.flatnonzero(modes[1:] != modes[:-1]) + 1))
    lengths = np.diff(np.concatenate((starts, [modes.size])))
    out: dict[str, int] = {}
    for i, n in zip(starts, lengths):
        out[str(modes[i])] = out.get(str(modes[i]), 0) + int(n)
    return out


def _distinct(modes) -> list[str]:
    return list(_counts(modes))
