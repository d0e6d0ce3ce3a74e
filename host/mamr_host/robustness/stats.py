"""Statistics of a robustness run: park rate with its interval, distributions, influences."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (good at 0 % and 100 %, unlike k/n +- ...)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def distribution(values: Sequence[float]) -> dict | None:
    """Count, mean, min, max and the 5/25/50/75/95 % quantiles (None for no values)."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return None
    q = np.quantile(v, QUANTILES)
    out = {"count": int(v.size), "mean": round(float(v.mean()), 3),
           "min": round(float(v.min()), 3), "max": round(float(v.max()), 3)}
    out.update({f"p{int(p * 100)}": round(float(x), 3) for p, x in zip(QUANTILES, q)})
    return out


def influence(names: Sequence[str], values: np.ndarray, failed: np.ndarray) -> list[dict]:
    """How each parameter goes with failure, strongest first.

    ``rho``: Spearman rank correlation of the parameter with the failure indicator (positive:
    larger values fail more), its p-value, and the failure rate among the lowest and highest
    quarter of the parameter's samples, which is what a reader can act on.
    """
    from scipy.stats import spearmanr

    failed = np.asarray(failed, dtype=float)
    out = []
    for j, name in enumerate(names):
        col = values[:, j]
        rho, pval = float("nan"), float("nan")
        if np.ptp(col) > 0 and 0 < failed.sum() < failed.size:
            res = spearmanr(col, failed)
            rho, pval = float(res.statistic), float(res.pvalue)
        lo, hi = np.quantile(col, [0.25, 0.75]) if col.size else (0.0, 0.0)
        low, high = failed[col <= lo], failed[col >= hi]
        p_sig = float(f"{pval:.3g}") if math.isfinite(pval) else None  # tiny p: keep its digits
        out.append({"name": name, "rho": _r(rho), "p_value": p_sig,
                    "fail_rate_low_quarter": _r(low.mean() if low.size else float("nan")),
                    "fail_rate_high_quarter": _r(high.mean() if high.size else float("nan"))})
    out.sort(key=lambda d: -abs(d["rho"]) if d["rho"] is not None else 0.0)
    return out


def _r(x: float, digits: int = 3) -> float | None:
    return None if not math.isfinite(x) else round(float(x), digits)
