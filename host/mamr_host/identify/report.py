"""What ``mamr-host identify`` tells the lab: estimates with uncertainties and warnings, the
fitted preset file, and the validation figure (logged vs re-simulated poses, per log)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..dynamics import RobotParams
from ..dynamics.preset_file import MocapOverrides, preset_to_toml
from .fit import FitResult
from .freeparams import PARAMS, get_value
from .logdata import LogData

POOR = 0.2  # relative 1-sigma above which an estimate counts as not determined by the logs
CONFOUNDED = 0.9  # |correlation| above which two estimates are reported as confounded
MISFIT = 4.0  # reduced chi-square above which the fit does not explain the logs to the noise


def assess(result: FitResult) -> tuple[list[str], list[str]]:
    """(warnings, undetermined names): parameters the logs did not excite, could not pin down,
    or could not tell apart from another one."""
    out = [f"{name}: {why}; kept at the base value" for name, why in result.fixed.items()]
    bad = list(result.fixed)
    if result.reduced_chi2 > MISFIT:
        out.append(f"the model leaves {math.sqrt(result.reduced_chi2):.1f}x the mocap noise "
                   f"unexplained (reduced chi-square {result.reduced_chi2:.1f}): free more "
                   f"parameters, check --sigma-mm/--sigma-deg, or the robot does something the "
                   f"model does not; the uncertainties below are scaled up accordingly")
    for name in result.names:
        v, s = result.values[name], result.sigma[name]
        if not math.isfinite(s) or s > POOR * max(abs(v), PARAMS[name].scale * 0.1):
            out.append(f"{name}: poorly determined by these logs ({v:.4g} +- {s:.2g} "
                       f"{PARAMS[name].unit}); excite it with {PARAMS[name].what}")
            bad.append(name)
    names = result.names
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            c = result.correlation[i, j]
            if abs(c) > CONFOUNDED:
                out.append(f"{names[i]} and {names[j]} are confounded in these logs "
                           f"(correlation {c:+.2f}): only a combination of them is determined")
                bad += [names[i], names[j]]
    return out, sorted(set(bad), key=list(PARAMS).index)


def estimate_lines(result: FitResult, base: RobotParams, base_latency: float) -> list[str]:
    lines = []
    for name in result.names:
        p = PARAMS[name]
        lines.append(f"  {name:<18} {result.values[name]:>10.5g} +- {result.sigma[name]:<9.2g} "
                     f"{p.unit:<7} (base {get_value(base, base_latency, name):.4g})")
    return lines


def quality_lines(result: FitResult, logs: list[LogData]) -> list[str]:
    lines = []
    for log, exy, eth in zip(logs, result.rms_xy, result.rms_theta):
        lines.append(f"  {log.name}: {log.duration:.1f} s, RMS {exy * 1000:.2f} mm, "
                     f"{math.degrees(eth):.3f} deg")
    return lines


def fitted_toml(result: FitResult, base_name: str, logs: list[LogData]) -> str:
    """The fitted preset file: base + every changed value, each fitted one with its +- sigma."""
    comments = {}
    for name in result.names:
        where = PARAMS[name].where
        key = name if where == "robot" else f"{where}.{name}"
        comments[key] = f"fitted, +- {result.sigma[name]:.2g} {PARAMS[name].unit}"
    mocap = MocapOverrides(latency=result.latency) if "latency" in result.names else None
    header = "\n".join([
        "fitted by mamr-host identify from " + ", ".join(log.name for log in logs),
        f"fit RMS {np.mean(result.rms_xy) * 1000:.2f} mm, "
        f"{math.degrees(float(np.mean(result.rms_theta))):.3f} deg; reduced chi-square "
        f"{result.reduced_chi2:.2f}",
        *[f"not fitted: {n} ({why})" for n, why in result.fixed.items()],
    ])
    return preset_to_toml(result.params, base_name, mocap=mocap, header=header,
                          comments=comments, only_changed=True)


def plot_validation(result: FitResult, logs: list[LogData], out_png: str | Path,
                    title: str = "") -> None:
    """One row per log: x, y and theta against time, logged (dots) and re-simulated (lines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(logs)
    fig, axes = plt.subplots(n, 3, figsize=(13, 2.6 * n + 0.6), squeeze=False)
    for li, log in enumerate(logs):
        meas = (log.x, log.y, np.degrees(log.theta))
        for ax, label, values in zip(axes[li], ("x m", "y m", "theta deg"), meas):
            ax.plot(log.t[log.valid], values[log.valid], ".", ms=1.5, color="0.55",
                    label="logged")
            ax.set_ylabel(label)
        for k, (t, pred) in enumerate(result.curves[li]):
            for axis, ax in enumerate(axes[li]):
                v = np.degrees(pred[:, 2]) if axis == 2 else pred[:, axis]
                ax.plot(t, v, "-", lw=1.0, color="C0", label="re-simulated" if k == 0 else None)
        axes[li][0].set_title(f"{log.name}: RMS {result.rms_xy[li] * 1000:.2f} mm, "
                              f"{math.degrees(result.rms_theta[li]):.3f} deg", loc="left",
                              fontsize=9)
        axes[li][0].legend(loc="best", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t s")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    Path(out_png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
